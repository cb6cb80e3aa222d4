"""Vehicle profiles: how a simulated vehicle answers a velocity setpoint, lands and climbs.

A profile is a set of numbers for the one plant (``sim_backend.plant``) that both mocks use:
``ideal`` is the paper's p' = u; ``arducopter`` is fitted to what real ArduCopter SITL did with
gcs's setpoints in GUIDED (``sim_backend/data/arducopter-sitl/``), ``px4`` to what real PX4 SITL
(its built-in SIH quad) did with the same setpoints in OFFBOARD (``sim_backend/data/px4-sitl/``),
each by ``python -m sim_backend.fit`` (docs/sitl.md has both fits).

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
   for an acceleration, limited by the tilt (``lean_accel_max`` = g tan(angle max)). PX4's is a
   PID whose D (``vel_d``) acts on the measured acceleration, low-passed at ``vel_d_lp_hz``, not
   on the error: a step of the setpoint gives it no kick.
5. The airframe tilts to it with a lag ``attitude_tau_s``, and flies against quadratic drag
   (``drag``: a = -drag |v| v; ArduCopter SITL's) and linear drag (``drag_linear``: a =
   -drag_linear v; PX4 SIH's). Against a linear drag a PI loop's P alone holds only
   P / (P + drag_linear) of a step, and the integrator brings the rest slowly: PX4 SITL's creep.

Landing (mode LAND): down at ``descent_rate``, slowing to ``land_speed`` below ``land_alt_low``
(from the vertical speed it had, at ``accel_z``); horizontally it keeps the velocity it came in
with for ``land_brake_delay_s``, then brakes through the same loop and holds where it stopped. On the
ground the vehicle cannot move, but its position controller still asks for whatever lean its
errors call for: the land detector declares a landing only after ``land_trigger_s`` on the
ground with that request below ``land_lean_accel`` (ArduCopter: a 15 degree lean; PX4's detector
does not look at it), once ``land_spool_s`` has passed there. A copter that touches down before
its brake has ended keeps asking, its integrator winding up, and never lands, as ArduCopter SITL
did (the data's README).

Every number has a default that leaves the loop without it (no D, no linear drag, ...): a profile
that does not name one computes exactly what it did before the number existed.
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
    vel_d: float = 0.0  # s: D on the measured acceleration, not on the error (PX4's MPC_XY_VEL_D_ACC)
    vel_d_lp_hz: float = math.inf  # the D's low-pass on that acceleration (PX4's MPC_VELD_LP; inf: none)
    lean_accel_max: float = math.inf  # m/s^2
    attitude_tau_s: float = 0.0
    drag: float = 0.0  # 1/m: quadratic, a = -drag |v| v
    drag_linear: float = 0.0  # 1/s: linear, a = -drag_linear v (PX4 SIH's SIH_KDV / SIH_MASS)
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
        lean, quadratic, linear = self.lean_accel_max, self.drag, self.drag_linear
        if linear > 0.0:  # lean = quadratic v^2 + linear v, in the form that holds for quadratic 0
            cruise = 2.0 * lean / (linear + math.sqrt(linear * linear + 4.0 * quadratic * lean))
        else:
            cruise = math.sqrt(lean / quadratic) if quadratic > 0.0 else math.inf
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

# Fitted to PX4 SITL's offboard-velocity-response.csv by ``python -m sim_backend.fit --profile px4``
# (docs/sitl.md; the data's README says what shapes it). OFFBOARD velocity-only setpoints go
# straight into PX4's velocity PID: no shaper, no position hold, only the tilt limit caps the
# acceleration (MPC_ACC_HOR, MPC_JERK_* have no effect). The airframe is SIH's quad, whose drag
# is linear. What the fit searched and what it kept is ``sim_backend.fit.PX4_SITL_DATA``.
PX4 = VehicleProfile(
    name="px4",
    measured=True,
    source=(
        "fitted to PX4 SITL (PX4-Autopilot main 02e73e3b, SIH sihsim_quadx, airframe 10040, default"
        " parameters), OFFBOARD velocity setpoints"
    ),
    delay_s=0.1280,  # fitted; from the send (the data's dead time: 0.11-0.21 s)
    shaped=False,
    pos_p=0.0,
    vel_p=1.8,  # MPC_XY_VEL_P_ACC
    vel_i=0.4,  # MPC_XY_VEL_I_ACC
    vel_d=0.06754,  # fitted (MPC_XY_VEL_D_ACC is 0.2: sim_backend.fit says why the model needs less)
    vel_d_lp_hz=5.0,  # MPC_VELD_LP
    lean_accel_max=G * math.tan(math.radians(45.0)),  # MPC_TILTMAX_AIR (the data's tilt: 44.2-44.8 deg)
    attitude_tau_s=0.1137,  # fitted
    drag=0.0,
    drag_linear=1.005,  # fitted; SIH_KDV / SIH_MASS = 1 N/(m/s) / 1 kg
    max_speed=12.0,  # MPC_XY_VEL_MAX (never reached: tilt and drag end at 9.8 m/s)
    # Take-off, as the data's copter took off (in OFFBOARD on a position setpoint 10 m up): 9.7 m
    # 8.2 s after arming, "Takeoff detected" at 1.8 s, then MPC_TKO_RAMP_T's 3 s ramp up to
    # MPC_Z_VEL_MAX_UP 3 m/s and the position loop's approach: 1.2 m/s on average from arming.
    climb_rate=1.2,
    # LAND (NAV_LAND, accepted): MPC_Z_V_AUTO_DN 1.5 m/s above MPC_LAND_ALT1 10 m, slowing linearly
    # to MPC_LAND_SPEED 0.7 m/s at MPC_LAND_ALT2 5 m (PX4 main's defaults). The plant has one step,
    # from descent_rate to land_speed: at 6.88 m it takes the 4.76 s PX4's ramp takes from 10 to 5 m.
    descent_rate=1.5,
    land_speed=0.7,
    land_alt_low=6.88,
    accel_z=3.0,  # MPC_ACC_DOWN_MAX
    land_lean_accel=math.inf,  # PX4's land detector does not look at the lean asked for
    # "Landing detected" came 13-21 s after NAV_LAND from 6-16 m (the data's README), 4.3-4.8 s
    # after the descent above reaches the ground. The land detector's hystereses are 0.9 s
    # (ground contact 0.35, maybe landed 0.25, landed 0.3: MulticopterLandDetector.h); the rest
    # is the throttle's fall to the detector's low-thrust level (the z velocity loop,
    # MPC_Z_VEL_P_ACC 4, I 2, winding down against the 0.7 m/s it cannot descend): inferred,
    # 3.6 s. "Disarmed by landing" came 2 s later (COM_DISARM_LAND).
    land_spool_s=3.6,
    land_trigger_s=0.9,
)

PROFILES: dict[str, VehicleProfile] = {p.name: p for p in (IDEAL, ARDUCOPTER, PX4)}
PROFILE_NAMES = tuple(PROFILES)


def profile(name: str) -> VehicleProfile:
    try:
        return PROFILES[name]
    except KeyError:
        raise KeyError(f"unknown vehicle profile {name!r}; known: {', '.join(PROFILE_NAMES)}") from None
