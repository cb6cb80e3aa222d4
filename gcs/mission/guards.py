"""Stage "guards": the controller's commands held to the separation and the fence (docs/safety.md).

Every UAV is predicted to stop where the setpoints already sent take it (its response's tail,
``VelocityResponse.tail``) and then as its acceleration allows; the covering UAVs' commands keep
those stopping points in their buffered Voronoi cells (gcs.safety.separation), those on the way
to the boat keep apart among themselves and clear of the column under one landing, and every
controlled UAV's stopping point stays inside the fence's walls (gcs.safety.fence). Commands are
also capped at each vehicle's top speed where that is below the fleet file's ``max_speed``: a
setpoint the vehicle never reaches only winds up its controller and makes a prediction of where
it stops that it does not keep.

Reads the telemetry, the USV, the shared phases and landing swings; holds the commands in place;
keeps the setpoints sent (newest first) for the next tick's stopping points.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from gcs.config import FleetConfig
from gcs.control import Controller
from gcs.control.response import pending
from gcs.mission.codes import LANDING
from gcs.mission.kernels import guarded_commands
from gcs.mission.state import MissionState
from gcs.mission.targets import NO_POINTS, NO_ROWS, Controlled
from gcs.safety import ALTITUDE_GAP_M
from gcs.safety.fence import FenceShape, fence_walls
from gcs.safety.separation import limit_to_buffered_cells
from gcs.vehicles.base import FleetTelemetry, UsvTelemetry

Walls = tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]]  # rows, normals, distances
NO_WALLS = (NO_ROWS, NO_POINTS, np.zeros(0))
SEPARATION_MARGIN_M = 0.25  # the buffered cells' radius over half the separation
# Stopping points are held this far inside the fence: what a tick misses of a drift that changes
# within it (the paper's 20 m/s disturbance turns at 63 m/s^2 and took the ideal vehicle 0.3 m out).
FENCE_INSET_M = 0.5


class Guards:
    def __init__(
        self,
        state: MissionState,
        config: FleetConfig,
        controller: Controller,
        stopping: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None,
    ) -> None:
        """``stopping``: each UAV's response tail (n, L - 1), acceleration limit (n,; inf: none)
        and top speed (n,; inf: none); default: the ideal vehicle, which stops within its tick."""
        self.state = state
        self.controller = controller
        n = len(state)
        self.separation_radius = 0.5 * config.safety.min_separation_m
        # What the buffered cells keep: a little more, for what a tick of measurement misses.
        self.keep_radius = self.separation_radius + SEPARATION_MARGIN_M if self.separation_radius > 0.0 else 0.0
        self.tail, self.accel, top_speed = (
            stopping if stopping is not None else (np.zeros((n, 1)), np.full(n, np.inf), np.full(n, np.inf))
        )
        self.max_speed = np.minimum(np.array([config.uav_max_speed(i) for i in range(n)]), top_speed)
        with np.errstate(divide="ignore", invalid="ignore"):  # how far each stops from full speed, m
            self._braking = np.where(np.isfinite(self.accel), self.max_speed**2 / (2.0 * self.accel), 0.0)
        self._sent = np.zeros((n, self.tail.shape[1], 2))  # the setpoints sent, newest first
        self._stops_at_once = not np.count_nonzero(self.tail)  # the ideal vehicle: nothing of a setpoint is left
        # The velocity response's pulse g_m = tail_(m-1) - tail_m (tail_(-1) = 1), per UAV: fixed.
        self._pulse = (
            np.concatenate([np.ones((n, 1)), self.tail], axis=1) - np.concatenate([self.tail, np.zeros((n, 1))], axis=1)
        )[:, None, : self._sent.shape[1]]
        self.separation_limited = 0  # ticks x UAVs whose command the buffered cells changed

    def hold(
        self,
        command: NDArray[np.float64],
        who: Controlled,
        ids: Sequence[str],
        dt: float,
        tel: FleetTelemetry,
        usv: UsvTelemetry,
        fence: FenceShape | None,
        heard_up: NDArray[np.bool_],
    ) -> None:
        """Hold the controlled UAVs' commands (rows of ``command``) in place. ``ids``: the
        controlled UAVs' ids; ``fence``: this tick's fence (None: none); ``heard_up``: who is in
        the air and heard."""
        positions, controlled, cover_rows = tel.position, who.rows, who.cover_rows
        walls = None
        sep = self.separation_radius > 0.0 and cover_rows.size > 0
        # Where each would stop if told to now: the separation's and the fence's reference.
        if not (sep or fence is not None):
            stop_at = positions
        elif self._stops_at_once:  # nothing sent is still to come: it stops where it is
            stop_at = positions.copy()
        else:
            stop_at = positions + pending(self.tail, self._sent, dt)
        if sep or fence is not None:
            walls = self._guard(
                command, stop_at, controlled, cover_rows if sep else NO_ROWS, dt, tel, usv, fence, heard_up
            )
        if self.separation_radius > 0.0 and who.homing_count:
            homing = np.flatnonzero(who.homing)
            self._homing_apart(command, stop_at, homing, dt, heard_up, tel.altitude, tel.velocity)
        if walls is not None:  # those in transit (not in the buffered cells): the fence alone
            transit = controlled[~who.covering[controlled]] if self.separation_radius > 0.0 else controlled
            self._hold_to_fence(command, positions, transit, dt, tel.velocity, walls)
            told = getattr(self.controller, "limited", None)
            if told is not None and walls[0].size:  # FATII freezes its adaptation along the wall
                walled = np.zeros(len(self.state), dtype=bool)
                walled[walls[0]] = True
                fenced = walled[controlled]
                if np.count_nonzero(fenced):
                    told([uav for uav, hit in zip(ids, fenced, strict=True) if hit], command[controlled[fenced]])

    def remember(self, command: NDArray[np.float64]) -> None:
        """The setpoints sent this tick (zeros for those not commanded), for the stopping points."""
        if self._sent.shape[1] > 1:  # newest first: one shift, in place (an ideal vehicle keeps one)
            self._sent[:, 1:] = self._sent[:, :-1].copy()
        self._sent[:, 0] = command

    def _predicted_velocity_all(self) -> NDArray[np.float64]:
        """_predicted_velocity of every row (n, 2)."""
        if self._stops_at_once:  # g = [1]: it flies the last setpoint
            return self._sent[:, 0, :].copy()
        return (self._pulse @ self._sent)[:, 0, :]

    def _predicted_velocity(self, rows: NDArray[np.intp]) -> NDArray[np.float64]:
        """The velocity each UAV's response makes of the setpoints sent (sum_m g_m u_(k-m), with
        g_m = tail_(m-1) - tail_m): what it flies now were nothing else moving it."""
        return (self._pulse @ self._sent)[rows, 0, :]  # every UAV's at once: a batched dot product

    def _guard(
        self,
        command: NDArray[np.float64],
        stop_at: NDArray[np.float64],
        controlled: NDArray[np.intp],
        cover_rows: NDArray[np.intp],
        dt: float,
        tel: FleetTelemetry,
        usv: UsvTelemetry,
        fence: FenceShape | None,
        airborne: NDArray[np.bool_],
    ) -> Walls | None:
        """The fence's walls at the controlled rows' stopping points, and the covering rows'
        commands held (in place) to their buffered cells and those walls, in one compiled pass
        (``guarded_commands``). Returns the walls as rows of the fleet (None: no fence).
        ``airborne``: who is in the air and heard.

        The buffered cells are built on the UAVs' stopping points (gcs.safety.separation). A UAV
        landing is kept clear of as the pad (``usv``) grown by how far it has strayed from it
        lately (``swing``): where it will be is known no better than that when it cannot cancel
        the disturbance, and the pad moves as the boat does.
        The controller is not told of the cells (it is of the walls): fed back into FATII's
        adaptation (as its speed cap is) or into model_based's history, the held command made a
        fleet started from one point converge worse (arducopter profile, 40 s: FATII 18.2 m settled
        rms against 13.6 m, model_based 43.9 m against 15.9 m; docs/safety.md)."""
        s = self.state
        dense = fence is not None and fence.tree is None and fence.a.shape[0] > 0
        given = NO_WALLS
        if fence is not None and not dense:  # a fence of many segments: through its tree
            rows, normal, distance = self._fence_walls(stop_at, controlled, fence, dt)
            given = rows.astype(np.intp), np.ascontiguousarray(normal, dtype=np.float64).reshape(-1, 2), distance
        predicted = self._predicted_velocity_all() if cover_rows.size else tel.velocity
        rows, normal, distance, changed = guarded_commands(
            command, stop_at, cover_rows, controlled, s.phase, airborne, tel.altitude, s.cruise, s.caught_up,
            ALTITUDE_GAP_M + 1.0, tel.velocity, predicted, self.keep_radius, dt, self.accel, self.max_speed,
            self._braking, usv.position, usv.velocity, s.swing, dense, fence.a if dense else NO_POINTS,
            fence.b if dense else NO_POINTS, FENCE_INSET_M, *given,
        )  # fmt: skip
        self.separation_limited += changed
        return (rows, normal, distance) if fence is not None else None

    def _homing_apart(
        self,
        command: NDArray[np.float64],
        stop_at: NDArray[np.float64],
        homing: NDArray[np.intp],
        dt: float,
        airborne: NDArray[np.bool_],
        altitude: NDArray[np.float64],
        velocity: NDArray[np.float64],
    ) -> None:
        """UAVs on their way to the boat or holding at it, in one layer (fleets that give several
        UAVs one altitude), are held in buffered cells among themselves: they wait their turn
        apart, not on one point. And each keeps clear of the column under one landing."""
        alt = altitude[homing]
        mates = np.abs(alt[:, None] - alt[None, :]) < ALTITUDE_GAP_M
        np.fill_diagonal(mates, False)
        landing = np.flatnonzero(airborne & (self.state.phase == LANDING))
        under = alt[:, None] < altitude[landing][None, :] + ALTITUDE_GAP_M + 1.0
        pick = mates.any(axis=1) | under.any(axis=1)
        if not pick.any():
            return
        rows = homing[pick]
        command[rows] = limit_to_buffered_cells(
            command[rows],
            stop_at[rows],
            self.keep_radius if mates[pick].any() else 0.0,
            np.full(rows.size, dt),
            self.accel[rows],
            self.max_speed[rows],
            obstacles=stop_at[landing],
            near=under[pick],
            obstacle_velocity=velocity[landing],
            drift=velocity[rows] - self._predicted_velocity(rows),
        )

    def _fence_walls(self, stop_at: NDArray[np.float64], rows: NDArray[np.intp], fence: FenceShape, dt: float) -> Walls:
        """The fence's walls (gcs.safety.fence) at the stopping points (n, 2) of ``rows``, as rows of the fleet."""
        # A stop from full speed, and a metre for what a tick misses.
        reach = self.max_speed[rows] * dt + self._braking[rows] + (1.0 + FENCE_INSET_M)
        at, normal, distance = fence_walls(stop_at[rows], fence, reach)
        return rows[at], normal, distance - FENCE_INSET_M

    @staticmethod
    def _walls_of(walls: Walls | None, rows: NDArray[np.intp]) -> Walls | None:
        """The walls of ``rows`` only, numbered by their place in ``rows``."""
        if walls is None or walls[0].size == 0:
            return None
        of_rows = np.zeros(int(max(walls[0].max(), rows.max(initial=0))) + 1, dtype=bool)
        of_rows[rows] = True
        mine = of_rows[walls[0]]
        return np.searchsorted(rows, walls[0][mine]).astype(np.intp), walls[1][mine], walls[2][mine]

    def _hold_to_fence(
        self,
        command: NDArray[np.float64],
        positions: NDArray[np.float64],
        rows: NDArray[np.intp],
        dt: float,
        velocity: NDArray[np.float64],
        walls: Walls,
    ) -> None:
        """Hold the commands of ``rows`` so that each stops inside the fence (no buffered cells)."""
        if rows.size == 0:
            return
        own = self._walls_of(walls, rows)
        if own is None or own[0].size == 0:
            return
        command[rows] = limit_to_buffered_cells(
            command[rows],
            positions[rows],
            0.0,
            np.full(rows.size, dt),
            self.accel[rows],
            self.max_speed[rows],
            drift=velocity[rows] - self._predicted_velocity(rows),
            walls=own,
        )
