"""The one vehicle plant of both mocks.

``gcs run --mock`` (``sim_backend.kinematic``) and the MAVLink mock vehicles of ``gcs sim``
(``sim_backend.server``) both move their vehicles with this: per row a vehicle profile
(``sim_backend.profiles``: ideal, arducopter, px4), a motion law set by whoever plays the
autopilot (``Law``), the velocity setpoint in effect, and the configured disturbance as wind.

Positions are in the shared ENU frame (x east, y north, z up, metres). Rows with the ``ideal``
profile move exactly as eq. (1) says, p' = u + xi, all at once with numpy. The others go
through their profile's velocity loop (shaper, position reference, PI, tilt limit, tilt lag,
drag; see ``sim_backend.profiles``), integrated at ``physics_hz``, one row after the other in
complex arithmetic (x + iy), compiled with numba (``_profile_steps``): for the few to few hundred
vehicles a mock hosts that is many times faster than numpy, whose per-call cost dominates arrays
of eight, and than the same loop in Python (measured: docs/performance.md). The wind xi is
added to the ground velocity on top of the vehicle's own: it is what the autopilot's loops do
not see and so do not reject.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence

import numba
import numpy as np
from numpy.typing import NDArray

from sim_backend.disturbance import FromMissionStart, RotatingWind
from sim_backend.profiles import IDEAL, VehicleProfile

INTEGRAL_MAX = 10.0  # m/s^2, ArduPilot's PSC_NE_VEL_IMAX


class Law(enum.IntEnum):
    """How a vehicle moves: what its autopilot's current mode makes of it."""

    GROUND = 0  # disarmed on the ground (or a pad): not moving on its own
    VELOCITY = 1  # follow the velocity setpoint (GUIDED, OFFBOARD, the mock in flight)
    HOLD = 2  # brake to a stop and hold position and altitude (BRAKE, Hold)
    CLIMB = 3  # take-off: up to the target altitude, holding position
    DESCEND = 4  # LAND: down to the ground, braking and holding position; then the land detector
    CRUISE = 5  # a boat on its mission: a constant velocity


# Plain ints for the per-row loop (an enum member lookup costs as much as the comparison).
_GROUND, _VELOCITY, _HOLD, _CLIMB, _DESCEND, _CRUISE = (int(law) for law in Law)


class _Loop:
    """One row's profile numbers, as plain floats (its velocity loop's state is in the plant's arrays)."""

    __slots__ = (
        "accel",
        "accel_z",
        "climb",
        "delay",
        "descent",
        "drag",
        "gain",
        "jerk",
        "land_alt",
        "land_brake_delay",
        "land_lean",
        "land_speed",
        "land_spool",
        "land_trigger",
        "lean",
        "max_speed",
        "pos_p",
        "shaped",
        "tau",
        "vel_i",
        "vel_p",
    )

    def __init__(self, p: VehicleProfile) -> None:
        self.delay, self.shaped = p.delay_s, p.shaped
        self.accel, self.jerk = p.accel_max, p.jerk_max
        self.gain = p.jerk_max / p.accel_max if p.shaped else 0.0
        self.pos_p, self.vel_p, self.vel_i = p.pos_p, p.vel_p, p.vel_i
        self.lean, self.tau, self.drag, self.max_speed = p.lean_accel_max, p.attitude_tau_s, p.drag, p.max_speed
        self.climb, self.descent, self.accel_z = p.climb_rate, p.descent_rate, p.accel_z
        self.land_speed, self.land_alt = p.land_speed, p.land_alt_low
        self.land_lean, self.land_trigger = p.land_lean_accel, p.land_trigger_s
        self.land_brake_delay, self.land_spool = p.land_brake_delay_s, p.land_spool_s

    def numbers(self) -> tuple:
        """The numbers the per-row loop reads (``_profile_steps`` scales the rates by its step h)."""
        linear = self.jerk / (self.gain * self.gain) if self.shaped else 0.0  # sqrt_controller's
        pos_linear = self.accel / (self.pos_p * self.pos_p) if self.pos_p > 0 else 0.0
        return (
            self.shaped, self.accel, self.jerk, self.gain, self.max_speed, linear, self.pos_p, pos_linear,
            self.vel_p, self.vel_i, self.lean, self.drag, self.tau, self.max_speed < math.inf,
            self.climb, self.descent, self.land_speed, self.land_alt, self.land_lean, self.land_trigger - 1e-9,
            self.land_spool, self.accel_z, self.land_brake_delay,
        )  # fmt: skip


# A row's velocity loop state (complex x + iy, VehiclePlant._state): the shaper's velocity and
# acceleration (vd, ad), the position reference (p_ref, integrating vd), where the autopilot thinks
# it is (p_own: the wind's drift unseen), the PI's integral, the tilt's horizontal acceleration
# (thrust), the own velocity v; ArduPilot's anti-windup direction (``limit``: while the tilt limits
# the request, the reference and the integral do not advance along it; a unit vector, or 0) and the
# last position and velocity errors; LAND's entry velocity. And its clocks (VehiclePlant._clock):
# seconds on the ground with the land detector's conditions met, on the ground in LAND, since LAND began.
_VD, _AD, _P_REF, _P_OWN, _INTEGRAL, _THRUST, _V, _LIMIT, _LAST_POS, _LAST_V, _LAND_V0 = range(11)
_GROUND_S, _ON_GROUND_S, _LAND_ELAPSED = range(3)
QUEUE_START = 8  # delayed setpoints a row's ring holds at first (doubled when full)


class VehiclePlant:
    """State of n vehicles, each with its own profile (``profiles[i]``)."""

    def __init__(
        self,
        position: NDArray[np.float64],
        profiles: Sequence[VehicleProfile] | None,
        wind: RotatingWind | FromMissionStart,
        physics_hz: float = 100.0,
    ) -> None:
        self.position = np.array(position, dtype=float).reshape(-1, 3)
        n = self.position.shape[0]
        self.profiles = list(profiles) if profiles else [IDEAL] * n
        if len(self.profiles) != n:
            raise ValueError(f"{n} vehicles but {len(self.profiles)} profiles")
        self.wind = wind
        self.physics_hz = float(physics_hz)
        self.ideal = np.array([p.ideal for p in self.profiles], dtype=bool)
        self._max_speed = np.array([p.max_speed for p in self.profiles])
        self._climb_rate = np.array([p.climb_rate for p in self.profiles])
        self._descent_rate = np.array([p.descent_rate for p in self.profiles])
        self.velocity = np.zeros((n, 3))  # the vehicle's own velocity (what its autopilot controls)
        self.ground_velocity = np.zeros((n, 3))  # own velocity plus the wind, while airborne
        self.law = np.full(n, int(Law.GROUND))
        self.setpoint = np.zeros((n, 3))  # velocity setpoint in effect (after its delay)
        self.target_altitude = np.zeros(n)
        self.cruise = np.zeros((n, 3))
        self.on_ground = self.position[:, 2] <= 0.0  # in contact with the surface
        self.touched_down = np.zeros(n, dtype=bool)  # contact made during the last advance
        self.landed = np.zeros(n, dtype=bool)  # the land detector fired during the last advance
        self.lean_request = np.zeros(n)  # |acceleration| the position controller asks for, m/s^2
        self._loops = [_Loop(p) for p in self.profiles]
        self._state = np.zeros((n, 11), dtype=np.complex128)
        self._clock = np.zeros((n, 3))
        self._state[:, _P_REF] = self._state[:, _P_OWN] = self.position[:, 0] + 1j * self.position[:, 1]
        self._numbers = np.array([loop.numbers() for loop in self._loops], dtype=np.float64).reshape(n, 23)
        self._uncapped = bool(np.isinf(self._max_speed).all())
        self._all_ideal = bool(self.ideal.all())
        self._none, self._every = np.zeros(n, dtype=bool), np.ones(n, dtype=bool)
        self._just_landed = np.zeros(n, dtype=bool)  # scratch: who touched down in this step
        self._delay = np.array([loop.delay for loop in self._loops], dtype=np.float64)
        self.surface_velocity = np.zeros((n, 2))  # what a row standing on a moving deck moves with
        self._tracking = np.zeros(n, dtype=bool)  # the hold reference follows a moving target
        self._track_p = np.zeros(n, dtype=complex)
        self._track_v = np.zeros(n, dtype=complex)
        # Setpoints sent and not yet in effect (the profile's delay), per row a ring: due times,
        # setpoints, the first's slot and how many. Arrays, so that the compiled loop takes them.
        self._queue_due = np.zeros((n, QUEUE_START))
        self._queue_sp = np.zeros((n, QUEUE_START, 3))
        self._queue_head = np.zeros(n, dtype=np.int64)
        self._queue_len = np.zeros(n, dtype=np.int64)

    @property
    def n(self) -> int:
        return self.position.shape[0]

    # -- what the autopilot side does ------------------------------------------------------------

    def command_velocity(self, i: int, velocity_enu: NDArray[np.float64], now: float) -> None:
        """A velocity setpoint (ENU, m/s; 2 or 3 components), in effect after the profile's delay."""
        vz = velocity_enu[2] if len(velocity_enu) > 2 else 0.0
        queued = int(self._queue_len[i])
        if self._loops[i].delay <= 0.0 and not queued:  # at once (called every tick: kept cheap)
            sp = self.setpoint[i]
            sp[0], sp[1], sp[2] = velocity_enu[0], velocity_enu[1], vz
            return
        size = self._queue_due.shape[1]
        if queued == size:
            self._grow_queue()
            size = self._queue_due.shape[1]
        slot = (int(self._queue_head[i]) + queued) % size
        self._queue_due[i, slot] = now + self._loops[i].delay
        sp = self._queue_sp[i, slot]
        sp[0], sp[1], sp[2] = velocity_enu[0], velocity_enu[1], vz
        self._queue_len[i] = queued + 1

    def command_velocities(
        self, rows: NDArray[np.intp], velocity: NDArray[np.float64], now: float, hold: tuple[float, float, float]
    ) -> None:
        """``command_velocity`` for each of ``rows`` that flies on velocity setpoints (VELOCITY),
        with its horizontal ``velocity`` (m x 2) and the climb back to its target altitude that
        GUIDED and OFFBOARD hold: ``hold`` = (gain 1/s, top climb m/s, deadband m; within it, none).
        One compiled pass for the tick's setpoints."""
        velocity = np.ascontiguousarray(velocity, dtype=np.float64)
        arrays = self.law, self.position, self.target_altitude, self._delay, self.setpoint
        while not _push_setpoints(rows, velocity, now, *hold, *arrays, *self._rings()):
            self._grow_queue()  # a ring was full: twice the room, and again

    def _rings(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
        return self._queue_due, self._queue_sp, self._queue_head, self._queue_len

    def _grow_queue(self) -> None:
        """Twice the rings' room, each ring laid out from slot 0."""
        n, size = self._queue_due.shape
        order = (self._queue_head[:, None] + np.arange(size)[None, :]) % size  # oldest first
        rows = np.arange(n)[:, None]
        due, sp = np.zeros((n, 2 * size)), np.zeros((n, 2 * size, 3))
        due[:, :size], sp[:, :size] = self._queue_due[rows, order], self._queue_sp[rows, order]
        self._queue_due, self._queue_sp = due, sp
        self._queue_head[:] = 0

    def clear_setpoint(self, i: int) -> None:
        self._queue_len[i] = self._queue_head[i] = 0
        self.setpoint[i] = 0.0

    def set_law(self, i: int, law: Law) -> None:
        """Change row i's motion law (a mode change, a take-off, a landing)."""
        before = int(self.law[i])
        self.law[i] = int(law)
        if law is not Law.VELOCITY:
            self.clear_setpoint(i)
        if law in (Law.GROUND, Law.CRUISE) or before in (Law.GROUND, Law.CRUISE):
            self._reset_loop(i)
        if law is not Law.DESCEND:
            self._clock[i, _GROUND_S] = self._clock[i, _ON_GROUND_S] = 0.0
        elif before != int(Law.DESCEND):  # LAND begins: it keeps its velocity for its brake delay
            self._state[i, _LAND_V0], self._clock[i, _LAND_ELAPSED] = self._state[i, _V], 0.0
        if law not in (Law.HOLD, Law.CLIMB, Law.DESCEND):
            self._tracking[i] = False

    def onto_deck(
        self, aboard: NDArray[np.bool_], deck: NDArray[np.float64], deck_velocity: NDArray[np.float64]
    ) -> None:
        """Before a step, for rows ``aboard`` a moving deck (the boat's, at ``deck`` now): those
        taking off from it or landing on it (CLIMB, DESCEND) held over it (``track``), and every
        row aboard standing on it (``surface_velocity``), the others on still ground. Compiled:
        as numpy, a dozen calls every tick a UAV is on the boat."""
        _onto_deck(
            aboard, self.law, deck, deck_velocity, self._tracking, self._track_p, self._track_v, self.surface_velocity
        )

    def ride_deck(self, aboard: NDArray[np.bool_], deck: NDArray[np.float64]) -> None:
        """After a step: rows ``aboard`` that are down (GROUND, on the ground) moved to the deck's
        point ``deck`` (``carry``: their autopilots see it)."""
        _ride_deck(aboard, self.law, self.on_ground, deck, self.position, self._state)

    def carry(self, rows: NDArray[np.intp], displacement: NDArray[np.float64]) -> None:
        """Move rows standing on something that moves (the boat's deck); their autopilots see it.
        (A row in LAND on the ground moves with its ``surface_velocity`` instead, step by step.)"""
        d = np.broadcast_to(np.asarray(displacement, dtype=float), (len(rows), 2))
        self.position[rows, :2] += d
        self._state[rows, _P_OWN] += d[:, 0] + 1j * d[:, 1]

    def _reset_loop(self, i: int) -> None:
        # At rest where it is; LAND's entry velocity and clock are set when LAND begins.
        land_v0 = self._state[i, _LAND_V0]
        self._state[i] = 0j
        self._state[i, _P_REF] = self._state[i, _P_OWN] = complex(self.position[i, 0], self.position[i, 1])
        self._state[i, _LAND_V0] = land_v0
        self._clock[i, _GROUND_S] = self._clock[i, _ON_GROUND_S] = 0.0
        self.velocity[i] = 0.0
        self.ground_velocity[i] = 0.0
        self.lean_request[i] = 0.0

    # -- integration ----------------------------------------------------------------------------

    def advance(self, now: float, dt: float, wind_t: float, substeps: int = 1) -> None:
        """Integrate dt from clock time ``now`` (that of the setpoints); the wind's time is wind_t.

        Ideal rows, and rows not flying (on the ground, a boat), move in one step: their
        kinematics are exact over a held command, the wind integrated over it by the midpoint
        rule on ``substeps`` points. Rows with a profile's dynamics are integrated in steps of at
        most 1 / physics_hz, their delayed setpoints taking effect at the step they fall due.
        """
        # count_nonzero, not .any(): a C call, where .any() is numpy's Python-level reduction (4x the cost).
        if np.count_nonzero(self.touched_down):
            self.touched_down[:] = False
        if np.count_nonzero(self.landed):
            self.landed[:] = False
        if dt <= 0:
            return
        if self._all_ideal:
            dynamic = self._none
            rest = self._every
        else:
            dynamic = ~self.ideal & (self.law != _GROUND) & (self.law != _CRUISE)
            rest = ~dynamic
        if np.count_nonzero(rest):
            self._apply_due(now, rest)
            k = max(1, substeps)
            self._ideal_step(dt, self.wind.drift(wind_t, dt, k), rest)
        if np.count_nonzero(dynamic):
            self._dynamic_steps(now, dt, wind_t, np.flatnonzero(dynamic))

    def _apply_due(self, now: float, rows: NDArray[np.bool_]) -> None:
        if not np.count_nonzero(self._queue_len):
            return
        for i in np.flatnonzero(rows & (self._queue_len > 0)).tolist():
            _fall_due(i, now, self.setpoint, self._queue_due, self._queue_sp, self._queue_head, self._queue_len)

    def _ideal_step(self, h: float, drift: tuple[float, float], rows: NDArray[np.bool_]) -> None:
        """One exact step of h seconds for ``rows``; ``drift`` is the wind's displacement over it.
        Compiled (``_ideal_rows``): as numpy, thirty calls on arrays of a few rows were most of
        the mock's time in a fleet whose UAVs take turns on the boat."""
        if _ideal_rows(
            h, drift[0], drift[1], rows, self.law, self.setpoint, self._max_speed, self._climb_rate,
            self._descent_rate, self.cruise, self._tracking, self._track_p, self._track_v, self.target_altitude,
            self.position, self.velocity, self.ground_velocity, self.on_ground, self.touched_down, self.landed,
            self._just_landed,
        ):  # fmt: skip
            for i in np.flatnonzero(self._just_landed):
                self.set_law(int(i), Law.GROUND)

    def _dynamic_steps(self, now: float, dt: float, wind_t: float, rows: NDArray[np.intp]) -> None:
        """The profiles' loops (sim_backend.profiles) for ``rows``, in steps of 1 / physics_hz."""
        steps = max(1, math.ceil(dt * self.physics_hz - 1e-9))
        h = dt / steps
        wind = np.asarray(self.wind.at_list([wind_t + h * (s + 0.5) for s in range(steps)]), dtype=np.complex128)
        surface = self.surface_velocity[rows]
        out = _profile_steps(
            np.ascontiguousarray(rows, dtype=np.int64),
            h,
            now,
            steps,
            self.law,
            self.position,
            self.target_altitude,
            self._tracking,
            self._track_p,
            self._track_v,
            self.on_ground,
            self.velocity,
            self.ground_velocity,
            self.lean_request,
            self.touched_down,
            self.setpoint,
            self._queue_due,
            self._queue_sp,
            self._queue_head,
            self._queue_len,
            surface[:, 0] + 1j * surface[:, 1],
            wind,
            self._numbers,
            self._state,
            self._clock,
        )
        for i in np.flatnonzero(out).tolist():  # the land detector fired
            self.landed[i] = True
            self.set_law(i, Law.GROUND)


@numba.njit(cache=True, nogil=True)
def _ideal_rows(
    h, drift_x, drift_y, rows, law, setpoint, max_speed, climb_rate, descent_rate, cruise, tracking, track_p,
    track_v, target_altitude, position, velocity, ground_velocity, on_ground, touched_down, landed, just_landed,
):  # fmt: skip
    """One exact step of h s for the ideal ``rows``: p' = u + xi (eq. 1), the drift (wind
    displacement) spread over the step, per motion law; speeds capped at each row's top speed.
    Writes the plant's arrays in place; ``just_landed`` is who touched down descending (an ideal
    land detector fires at once), and whether anyone did is returned. The usual tick (every
    row flying on velocity, none tracking) clamps only below the ground, as it always has."""
    n = law.shape[0]
    usual = True
    for i in range(n):
        if not rows[i] or law[i] != _VELOCITY or tracking[i]:
            usual = False
            break
    wind_x, wind_y = drift_x / h, drift_y / h
    anyone = False
    for i in range(n):
        just_landed[i] = False
        if not rows[i]:
            continue
        mode = law[i]
        z = position[i, 2]
        vx = vy = vz = 0.0
        if mode == _VELOCITY:
            vx, vy, vz = setpoint[i, 0], setpoint[i, 1], setpoint[i, 2]
            speed = math.hypot(vx, vy)
            if speed > max_speed[i]:
                scale = max_speed[i] / speed
                vx, vy = vx * scale, vy * scale
        elif mode == _CLIMB:
            vz = min(max((target_altitude[i] - z) / h, -climb_rate[i]), climb_rate[i])
        elif mode == _HOLD:
            vz = min(max(target_altitude[i] - z, -1.0), 1.0)
        elif mode == _DESCEND:
            vz = max(-descent_rate[i], -z / h)
        elif mode == _CRUISE:
            vx, vy, vz = cruise[i, 0], cruise[i, 1], cruise[i, 2]
        tracked = tracking[i] and mode != _GROUND
        if tracked:
            vx, vy = track_v[i].real, track_v[i].imag
        gx, gy = vx, vy
        if mode != _GROUND and mode != _CRUISE:
            gx, gy = vx + wind_x, vy + wind_y
        velocity[i, 0], velocity[i, 1], velocity[i, 2] = vx, vy, vz
        ground_velocity[i, 0], ground_velocity[i, 1], ground_velocity[i, 2] = gx, gy, vz
        position[i, 0] += gx * h
        position[i, 1] += gy * h
        position[i, 2] += vz * h
        if usual:
            position[i, 2] = max(position[i, 2], 0.0)
            continue
        if tracked:  # exactly over the target
            target = track_p[i] + track_v[i] * h
            position[i, 0], position[i, 1] = target.real, target.imag
            track_p[i] = target
        below = position[i, 2] <= 1e-9 and mode != _CRUISE
        if below:
            position[i, 2] = 0.0
        on_ground[i] = below
        if below and mode == _DESCEND:
            touched_down[i] = landed[i] = just_landed[i] = True
            anyone = True
    return anyone


@numba.njit(cache=True, nogil=True)
def _push_setpoints(
    rows, velocity, now, gain, top_climb, deadband, law, position, target_altitude, delay, setpoint, due, queued,
    head, length,
):  # fmt: skip
    """VehiclePlant.command_velocities: for each of ``rows`` on VELOCITY, its setpoint at once
    where it has no delay and nothing queued, else at the end of its ring, due ``delay`` after
    ``now``. False, and nothing sent, if a ring it needs is full."""
    size = due.shape[1]
    for r in range(rows.shape[0]):
        i = rows[r]
        if law[i] == _VELOCITY and (delay[i] > 0.0 or length[i] > 0) and length[i] >= size:
            return False
    for r in range(rows.shape[0]):
        i = rows[r]
        if law[i] != _VELOCITY:
            continue
        gap = target_altitude[i] - position[i, 2]
        climb = min(top_climb, max(-top_climb, gain * gap)) if abs(gap) > deadband else 0.0
        if delay[i] <= 0.0 and length[i] == 0:
            setpoint[i, 0], setpoint[i, 1], setpoint[i, 2] = velocity[r, 0], velocity[r, 1], climb
            continue
        slot = (head[i] + length[i]) % size
        due[i, slot] = now + delay[i]
        queued[i, slot, 0], queued[i, slot, 1], queued[i, slot, 2] = velocity[r, 0], velocity[r, 1], climb
        length[i] += 1
    return True


@numba.njit(cache=True, nogil=True)
def _onto_deck(aboard, law, deck, deck_velocity, tracking, track_p, track_v, surface_velocity):  # fmt: skip
    """VehiclePlant.onto_deck's arithmetic (track for those rising from or coming down onto it)."""
    for i in range(law.shape[0]):
        if not aboard[i]:
            surface_velocity[i, 0] = surface_velocity[i, 1] = 0.0
            continue
        surface_velocity[i, 0], surface_velocity[i, 1] = deck_velocity[0], deck_velocity[1]
        if law[i] == _CLIMB or law[i] == _DESCEND:
            tracking[i] = True
            track_p[i] = complex(deck[0], deck[1])
            track_v[i] = complex(deck_velocity[0], deck_velocity[1])


@numba.njit(cache=True, nogil=True)
def _ride_deck(aboard, law, on_ground, deck, position, state):  # fmt: skip
    """VehiclePlant.ride_deck's arithmetic (carry by the gap to the deck's point)."""
    for i in range(law.shape[0]):
        if aboard[i] and on_ground[i] and law[i] == _GROUND:
            dx, dy = deck[0] - position[i, 0], deck[1] - position[i, 1]
            position[i, 0] += dx
            position[i, 1] += dy
            state[i, _P_OWN] += complex(dx, dy)


@numba.njit(cache=True, nogil=True)
def _fall_due(i, t, setpoint, due, queued, head, length):  # fmt: skip
    """Row i's delayed setpoints due by time t take effect, in order: the last one is in effect."""
    size = due.shape[1]
    while length[i] > 0 and due[i, head[i]] <= t + 1e-9:
        setpoint[i, 0], setpoint[i, 1], setpoint[i, 2] = (
            queued[i, head[i], 0],
            queued[i, head[i], 1],
            queued[i, head[i], 2],
        )
        head[i] = (head[i] + 1) % size
        length[i] -= 1
    if length[i] == 0:
        head[i] = 0


@numba.njit(cache=True, nogil=True)
def _profile_steps(
    rows, h, now, steps, law_of, position, target_alt, tracking, track_p, track_v, on_ground, velocity,
    ground_velocity, lean_request, touched_down, setpoint, queue_due, queue_sp, queue_head, queue_len,
    surfaces, wind, numbers, state, clock,
):  # fmt: skip
    """Each row's velocity loop (sim_backend.profiles) over ``steps`` steps of h from clock time
    ``now``, compiled: the state (``state``, ``clock``) and the plant's arrays are updated in place,
    and each delayed setpoint takes effect at the step it falls due. Returns which rows' land
    detectors fired."""
    landed_out = np.zeros(law_of.size, np.bool_)
    for k in range(rows.size):
        i = rows[k]
        law = law_of[i]
        row = numbers[i]  # the profile's numbers (_Loop.numbers); rates times the step h
        shaped, accel, jerk, gain, max_speed, shaper_linear = row[0], row[1], row[2], row[3], row[4], row[5]
        pos_p, pos_linear, vel_p, i_step, lean, drag = row[6], row[7], row[8], row[9] * h, row[10], row[11]
        alpha = min(1.0, h / row[12]) if row[12] > 0 else 1.0  # the tilt's lag over one step
        jerk_step, capped, climb, descent, land_speed, land_alt = jerk * h, row[13], row[14], row[15], row[16], row[17]
        land_lean, land_trigger, spool, accel_z_step, brake_delay = row[18], row[19], row[20], row[21] * h, row[22]
        vd, ad, p_ref, p_own = state[i, _VD], state[i, _AD], state[i, _P_REF], state[i, _P_OWN]
        integral, thrust, v, limit = state[i, _INTEGRAL], state[i, _THRUST], state[i, _V], state[i, _LIMIT]
        last_pos_err, last_v_err, land_v0 = state[i, _LAST_POS], state[i, _LAST_V], state[i, _LAND_V0]
        grounded_s, on_ground_s, land_elapsed = clock[i, _GROUND_S], clock[i, _ON_GROUND_S], clock[i, _LAND_ELAPSED]
        p = complex(position[i, 0], position[i, 1])
        z = position[i, 2]
        stuck = on_ground[i] and law == _DESCEND
        tracked = tracking[i]
        tp, tv = track_p[i], track_v[i]
        alt = target_alt[i]
        request = 0j
        request_n = 0.0
        vz = velocity[i, 2]
        landed = False
        for s in range(steps):
            if queue_len[i] > 0:
                _fall_due(i, now + s * h, setpoint, queue_due, queue_sp, queue_head, queue_len)
            if law == _VELOCITY:
                target = complex(setpoint[i, 0], setpoint[i, 1])
            elif law == _DESCEND and land_elapsed < brake_delay:  # LAND brakes late
                target = land_v0
                land_elapsed += h
            else:
                target = 0j
            if capped > 0.0 and abs(target) > max_speed:
                target *= max_speed / abs(target)
            # The shaper: a jerk- and acceleration-limited desired velocity.
            if tracked:
                vd, ad = tv, 0j
            elif shaped > 0.0:
                err = target - vd
                err_n = abs(err)
                # ArduPilot's square-root controller on the error's length: linear (gain p) near
                # zero, then the rate from which a constant limit L brings the error to zero,
                # sqrt(2 L (e - e0 / 2)), e0 = L / p^2; here p = jerk / accel, L = jerk.
                if err_n > 1e-12:
                    if err_n > shaper_linear:
                        want = math.sqrt(2.0 * jerk * (err_n - 0.5 * shaper_linear))
                    else:
                        want = gain * err_n
                    want = min(want, accel, err_n / h)
                    change = err * (want / err_n) - ad
                else:
                    change = -ad
                change_n = abs(change)
                if change_n > jerk_step:
                    change *= jerk_step / change_n
                ad += change
                dv = ad * h
                if limit != 0j:  # not along the limit while that would grow the velocity error
                    along = (dv * limit.conjugate()).real
                    if along > 0 and (last_v_err * limit.conjugate()).real > 0:
                        dv -= along * limit
                vd += dv
            else:
                vd, ad = target, 0j
            if tracked:
                p_ref = tp
            else:
                dp = vd * h
                if limit != 0j:  # nor the position reference, while that would grow its error
                    along = (dp * limit.conjugate()).real
                    if along > 0 and (last_pos_err * limit.conjugate()).real > 0:
                        dp -= along * limit
                p_ref += dp
            # The position loop back onto the reference (the same square-root controller, p =
            # pos_p, L = accel), then the PI velocity loop.
            v_target = vd
            if pos_p > 0:
                pos_err = p_ref - p_own
                last_pos_err = pos_err
                pos_n = abs(pos_err)
                if pos_n > 1e-12:
                    if pos_n > pos_linear:
                        v_target += pos_err * (math.sqrt(2.0 * accel * (pos_n - 0.5 * pos_linear)) / pos_n)
                    else:
                        v_target += pos_p * pos_err
            v_err = v_target - v
            last_v_err = v_err
            di = i_step * v_err
            if limit != 0j:
                along = (di * limit.conjugate()).real
                if along > 0:
                    di -= along * limit
            integral += di
            if abs(integral) > INTEGRAL_MAX:
                integral *= INTEGRAL_MAX / abs(integral)
            request = ad + vel_p * v_err + integral
            request_n = abs(request)
            if request_n > lean:
                limit = request / request_n
                request *= lean / request_n
                request_n = lean
            else:
                limit = 0j
            # The tilt follows with a lag; the airframe flies against drag.
            thrust += (request - thrust) * alpha
            v += (thrust - drag * abs(v) * v) * h
            if stuck:  # on the surface: it moves with it, whatever its controller asks for
                v = surfaces[k]
                p += v * h
            else:
                p += (v + wind[s]) * h
            p_own += v * h
            if tracked:
                tp += tv * h
            # Vertical: direct (the vertical loops are not what coverage depends on).
            if law == _VELOCITY:
                vz = setpoint[i, 2]
            elif law == _CLIMB:
                vz = max(-climb, min(climb, (alt - z) / h))
            elif law == _HOLD:
                vz = max(-1.0, min(1.0, alt - z))
            elif stuck:
                vz = 0.0
            else:  # LAND: to its descent rate from whatever it was doing, at accel_z
                wanted = -(descent if z > land_alt else land_speed)
                vz = max(vz - accel_z_step, min(vz + accel_z_step, wanted), -z / h)
            z += vz * h
            if z <= 1e-9:
                z = 0.0
                if law == _DESCEND and not stuck:
                    stuck = True
                    touched_down[i] = True
            # The land detector: on the ground, and no large lean asked for, for a while.
            if stuck:
                on_ground_s += h  # its throttle winds down to the lower limit first
                quiet = request_n <= land_lean and on_ground_s >= spool
                grounded_s = grounded_s + h if quiet else 0.0
                if grounded_s >= land_trigger:
                    landed = True
                    break
        state[i, _VD], state[i, _AD], state[i, _P_REF], state[i, _P_OWN] = vd, ad, p_ref, p_own
        state[i, _INTEGRAL], state[i, _THRUST], state[i, _V], state[i, _LIMIT] = integral, thrust, v, limit
        state[i, _LAST_POS], state[i, _LAST_V] = last_pos_err, last_v_err
        clock[i, _GROUND_S], clock[i, _ON_GROUND_S], clock[i, _LAND_ELAPSED] = grounded_s, on_ground_s, land_elapsed
        position[i, 0], position[i, 1], position[i, 2] = p.real, p.imag, z
        track_p[i] = tp
        on_ground[i] = stuck
        velocity[i, 0], velocity[i, 1], velocity[i, 2] = v.real, v.imag, vz
        g = v if stuck else v + wind[-1]
        ground_velocity[i, 0], ground_velocity[i, 1], ground_velocity[i, 2] = g.real, g.imag, vz
        lean_request[i] = abs(request)
        landed_out[i] = landed
    return landed_out


__all__ = ["Law", "VehiclePlant"]
