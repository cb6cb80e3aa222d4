"""The one vehicle plant of both mocks.

``gcs run --mock`` (``sim_backend.kinematic``) and the MAVLink mock vehicles of ``gcs sim``
(``sim_backend.server``) both move their vehicles with this: per row a vehicle profile
(``sim_backend.profiles``: ideal, arducopter, px4), a motion law set by whoever plays the
autopilot (``Law``), the velocity setpoint in effect, and the configured disturbance as wind.

Positions are in the shared ENU frame (x east, y north, z up, metres). Rows with the ``ideal``
profile move exactly as eq. (1) says, p' = u + xi, all at once with numpy. The others go
through their profile's velocity loop (shaper, position reference, PI or PID, tilt limit, tilt
lag, quadratic or linear drag; see ``sim_backend.profiles``), integrated at ``physics_hz``, one
row after the other in complex arithmetic (x + iy), compiled with numba (``_profile_steps``,
sim_backend.plant_kernels): for the few to few hundred vehicles a mock hosts that is many times
faster than numpy, whose per-call cost dominates arrays of eight, and than the same loop in
Python (measured: docs/performance.md). The wind xi is added to the ground velocity on top of
the vehicle's own: it is what the autopilot's loops do not see and so do not reject.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from sim_backend.disturbance import FromMissionStart, RotatingWind
from sim_backend.laws import (
    _CRUISE,
    _GROUND,
    _GROUND_S,
    _LAND_ELAPSED,
    _LAND_V0,
    _ON_GROUND_S,
    _P_OWN,
    _P_REF,
    _V,
    Law,
)
from sim_backend.plant_kernels import (
    STATE_COLUMNS,
    _fall_due,
    _ideal_rows,
    _onto_deck,
    _profile_steps,
    _push_setpoints,
    _ride_deck,
)
from sim_backend.profiles import IDEAL, VehicleProfile


class _Loop:
    """One row's profile numbers, as plain floats (its velocity loop's state is in the plant's arrays)."""

    __slots__ = (
        "accel",
        "accel_z",
        "climb",
        "d_tau",
        "delay",
        "descent",
        "drag",
        "drag_linear",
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
        "vel_d",
        "vel_i",
        "vel_p",
    )

    def __init__(self, p: VehicleProfile) -> None:
        self.delay, self.shaped = p.delay_s, p.shaped
        self.accel, self.jerk = p.accel_max, p.jerk_max
        self.gain = p.jerk_max / p.accel_max if p.shaped else 0.0
        self.pos_p, self.vel_p, self.vel_i, self.vel_d = p.pos_p, p.vel_p, p.vel_i, p.vel_d
        self.lean, self.tau, self.drag, self.max_speed = p.lean_accel_max, p.attitude_tau_s, p.drag, p.max_speed
        self.drag_linear = p.drag_linear
        self.d_tau = 1.0 / (2.0 * math.pi * p.vel_d_lp_hz)  # 0 for inf: unfiltered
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
            self.land_spool, self.accel_z, self.land_brake_delay, self.drag_linear, self.vel_d,
            self.d_tau,
        )  # fmt: skip


NUMBERS = 26  # the length of _Loop.numbers(), a row of the compiled loop's table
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
        self._state = np.zeros((n, STATE_COLUMNS), dtype=np.complex128)
        self._clock = np.zeros((n, 3))
        self._state[:, _P_REF] = self._state[:, _P_OWN] = self.position[:, 0] + 1j * self.position[:, 1]
        self._numbers = np.array([loop.numbers() for loop in self._loops], dtype=np.float64).reshape(n, NUMBERS)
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


__all__ = ["QUEUE_START", "Law", "VehiclePlant"]
