"""Vehicle profiles: how a simulated vehicle answers a velocity setpoint, lands and climbs.

A profile is a set of numbers for the one plant (``sim_backend.plant``) that both mocks use:
``ideal`` is the paper's p' = u; ``arducopter`` is fitted to what real ArduCopter SITL did with
gcs's setpoints (``sim_backend/data/arducopter-sitl/``, docs/sitl.md has the fit); ``px4``
comes from PX4's documented default parameters and has not been measured.

The horizontal velocity loop of a profile, in the order a setpoint goes through it:

1. ``delay_s``: the setpoint takes effect this much later (link, scheduling, the autopilot's
   loop); the fit also absorbs the telemetry's own latency here.
2. The shaper (ArduPilot's ``shape_vel_accel_xy``): a desired velocity that moves to the
   setpoint with its acceleration at most ``accel_max`` and its jerk at most ``jerk_max``
   (a square-root controller on the velocity error with gain jerk / accel). PX4 has no shaper
   for offboard velocity setpoints (``shaped`` false): the setpoint is the desired velocity.
3. A position reference integrates the desired velocity and a P loop (``pos_p``, square-root
   limited by ``accel_max``) pulls the vehicle back onto it (ArduPilot stabilises position in
   GUIDED velocity control; PX4 does not for velocity-only setpoints: ``pos_p`` 0).
4. A PI velocity loop (``vel_p``, ``vel_i``) plus the shaper's acceleration as feed-forward asks
   for an acceleration, limited by the tilt (``lean_accel_max`` = g tan(angle max)).
5. The airframe tilts to it with a lag ``attitude_tau_s``, and flies against quadratic drag
   (``drag``: a = -drag |v| v).

Landing (mode LAND): down at ``descent_rate``, slowing to ``land_speed`` below ``land_alt_low``
(from the vertical speed it had, at ``accel_z``); horizontally it keeps the velocity it came in
with for ``land_brake_delay_s``, then brakes through the same loop and holds where it stopped. On the
ground the vehicle cannot move, but its position controller still asks for whatever lean its
errors call for: the land detector declares a landing only after ``land_trigger_s`` on the
ground with that request below ``land_lean_accel`` (ArduCopter: a 15 degree lean). A copter that
touches down before its brake has ended keeps asking, its integrator winding up, and never
lands, as SITL did (the data's README).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

G = 9.80665  # m/s^2


@dataclass(frozen=True)
class VehicleProfile:
    """The numbers of one kind of vehicle (SI units throughout)."""

    name: str
    measured: bool  # fitted to measurements (True) or taken from documented defaults (False)
    source: str  # where the numbers come from
    ideal: bool = False  # p' = u exactly: everything below is ignored for the horizontal motion
    delay_s: float = 0.0
    shaped: bool = True
    accel_max: float = math.inf  # m/s^2, the shaper's acceleration limit
    jerk_max: float = math.inf  # m/s^3, the shaper's jerk limit
    pos_p: float = 0.0  # 1/s
    vel_p: float = 0.0  # 1/s
    vel_i: float = 0.0  # 1/s^2
    lean_accel_max: float = math.inf  # m/s^2
    attitude_tau_s: float = 0.0
    drag: float = 0.0  # 1/m
    max_speed: float = math.inf  # m/s, the autopilot's own cap on a velocity setpoint
    climb_rate: float = 5.0  # m/s, take-off
    descent_rate: float = 5.0  # m/s, LAND above land_alt_low
    land_speed: float = 5.0  # m/s, LAND below land_alt_low
    accel_z: float = math.inf  # m/s^2: how fast LAND's vertical speed changes (from a descent gcs began)
    land_alt_low: float = 10.0  # m
    land_brake_delay_s: float = 0.0  # LAND keeps the velocity it came in with this long, then brakes
    land_lean_accel: float = math.inf  # m/s^2: the land detector's limit on the requested lean
    land_spool_s: float = 0.0  # s on the ground before its throttle is at the lower limit
    land_trigger_s: float = 0.0  # s on the ground, all conditions met, before "landed"

    @property
    def top_speed(self) -> float:
        """The fastest it flies level, m/s: its own cap, or where the tilt's thrust meets the drag
        (a setpoint beyond it is never reached; inf for the ideal vehicle)."""
        if self.ideal:
            return math.inf
        cruise = math.sqrt(self.lean_accel_max / self.drag) if self.drag > 0.0 else math.inf
        return min(self.max_speed, cruise)

    def replace(self, **changes: float) -> VehicleProfile:
        """This profile with some numbers changed (a sweep, a fit, a user's own tuning)."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise KeyError(f"no profile parameter {unknown[0]!r}")
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return VehicleProfile(**values)


IDEAL = VehicleProfile(
    name="ideal",
    measured=False,
    source="the paper's kinematics, p' = u (eq. 1)",
    ideal=True,
)

# Fitted to guided-velocity-response.csv by ``python -m sim_backend.fit`` (docs/sitl.md). The
# structure and the starting point are ArduPilot's defaults (WPNAV_ACCEL 2.5 m/s^2, PSC_JERK_XY
# 5 m/s^3, PSC_POSXY_P 1, PSC_VELXY_P 2, I 1); the fit lands near them.
ARDUCOPTER = VehicleProfile(
    name="arducopter",
    measured=True,
    source="fitted to ArduCopter SITL (Copter 4.7-dev, copter.parm defaults), GUIDED velocity setpoints",
    delay_s=0.1008,
    shaped=True,
    accel_max=2.545,
    jerk_max=5.234,
    pos_p=1.0,  # PSC_POSXY_P
    vel_p=2.0,  # PSC_VELXY_P: the trace cannot tell it from the tilt lag, so ArduPilot's default
    vel_i=1.0,  # PSC_VELXY_I: likewise
    lean_accel_max=3.912,
    attitude_tau_s=0.05367,
    drag=0.03119,
    max_speed=math.inf,  # no cap in GUIDED velocity control; tilt and drag end at about 11 m/s
    climb_rate=1.2,  # 10 m in about 9 s, as SITL took off (MAVLINK.md)
    descent_rate=1.5,  # WPNAV_SPEED_DN
    land_speed=0.5,  # LAND_SPEED
    accel_z=1.0,  # WPNAV_ACCEL_Z
    land_alt_low=10.0,  # LAND_ALT_LOW
    # LAND brakes late, as ArduCopter's loiter controller does after LOIT_BRK_DELAY (1 s) and its
    # loop's lag: 1.25 s is what reproduces the landing in the data (a copter switched to LAND at
    # 1.5 m on its way down while moving at about 3 m/s touched down before its brake had ended
    # and never landed; one that came in slower did): at 2.5 m/s it lands, at 3 m/s not.
    land_brake_delay_s=1.25,
    land_lean_accel=G * math.tan(math.radians(15.0)),  # land_detector.cpp: no "large angle request"
    land_spool_s=1.0,  # the throttle's fall from hover to the lower limit (PSC_ACCZ_P, _I): estimated
    land_trigger_s=1.0,  # LAND_DETECTOR_TRIGGER_SEC
)

# Not measured: PX4's documented defaults for a multicopter in OFFBOARD velocity control.
# Velocity-only setpoints go straight to the velocity PID (no trajectory smoothing, no position
# hold); MPC_XY_VEL_P_ACC 1.8, MPC_XY_VEL_I_ACC 0.4, MPC_TILTMAX_AIR 45 deg, MPC_XY_VEL_MAX 12 m/s,
# MPC_TKO_SPEED 1.5 m/s, MPC_LAND_SPEED 0.7 m/s; the land detector (LNDMC_*) declares a landing
# about 0.9 s after ground contact at low thrust. Delay, tilt lag and drag are assumptions (an
# airframe like the one fitted above).
PX4 = VehicleProfile(
    name="px4",
    measured=False,
    source="PX4 default parameters (MPC_*, LNDMC_*), not measured",
    delay_s=0.05,
    shaped=False,
    pos_p=0.0,
    vel_p=1.8,
    vel_i=0.4,
    lean_accel_max=G * math.tan(math.radians(45.0)),
    attitude_tau_s=0.1,
    drag=0.0343,
    max_speed=12.0,
    climb_rate=1.5,
    descent_rate=1.0,
    land_speed=0.7,
    accel_z=3.0,  # MPC_ACC_DOWN_MAX
    land_alt_low=10.0,
    land_lean_accel=math.inf,
    land_trigger_s=0.9,
)

PROFILES: dict[str, VehicleProfile] = {p.name: p for p in (IDEAL, ARDUCOPTER, PX4)}
PROFILE_NAMES = tuple(PROFILES)


def profile(name: str) -> VehicleProfile:
    try:
        return PROFILES[name]
    except KeyError:
        raise KeyError(f"unknown vehicle profile {name!r}; known: {', '.join(PROFILE_NAMES)}") from None
