"""Stage "targets": who the tick controls, and where each is to go.

Covering UAVs go to their centroids: ``cvt`` of their positions in D(t) under the Gaussian of
eq. (17) centred on the USV (gcs.coverage). UAVs returning, waiting or landing follow a waypoint
that flies to the USV at ``transit.speed`` and then rides on it; the waypoint's own velocity is
known and does not depend on the UAV, so it is fed forward (the UAV follows it without the lag
|c_dot| / k, and FATII takes it out of the c_dot it integrates). c_dot itself is each target's
displacement over the last tick, by UAV id (gcs.coverage.motion).

Reads the telemetry, the flood, the USV and the shared phases, waypoints and transit layers;
writes the waypoints (gcs.mission.state) and the tick's targets and masses.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from gcs.battery import Scheduler, intercept
from gcs.config import FleetConfig
from gcs.control import CentroidMotion
from gcs.coverage.cvt import CVTResult, cvt
from gcs.coverage.density import Gaussian
from gcs.coverage.motion import TargetHistory
from gcs.coverage.region import RegionMotion
from gcs.coverage.voronoi import Region
from gcs.mission.codes import RETURNING
from gcs.mission.kernels import who_is_controlled
from gcs.mission.state import MissionState
from gcs.safety import ALTITUDE_GAP_M
from gcs.safety.takeoff import CLIMBED_M
from gcs.vehicles.base import FleetTelemetry, UsvTelemetry

NO_ROWS = np.zeros(0, dtype=np.intp)
NO_POINTS = np.zeros((0, 2))
RISING_CLEAR_S = 3.0  # a UAV climbing to its transit layer heads home at once if none is this near


@dataclass(slots=True)
class Controlled:
    """Who this tick controls, by row (gcs.mission.kernels.who_is_controlled)."""

    covering: NDArray[np.bool_]  # flying, heard, COVERING
    homing: NDArray[np.bool_]  # flying, heard, RETURNING or WAITING
    landing: NDArray[np.bool_]  # heard, LANDING, and its autopilot landing
    to_usv: NDArray[np.bool_]  # homing or landing
    cover_rows: NDArray[np.intp]
    rows: NDArray[np.intp]  # covering, or on the way to the USV: the rows commanded, ascending
    homing_count: int
    landing_count: int


@dataclass(slots=True)
class Cells:
    """The covering UAVs' cells as oriented boundary segments a -> b (the cell on the left of
    each, its owner a row of the fleet), their locational cost, and the step's wall time."""

    a: NDArray[np.float64]
    b: NDArray[np.float64]
    owner: NDArray[np.intp]
    cost: float
    cvt_s: float


NO_CELLS = (NO_POINTS, NO_POINTS, NO_ROWS)  # (none covering: shared, never written)


class Targets:
    def __init__(
        self,
        state: MissionState,
        region: RegionMotion,
        config: FleetConfig,
        scheduler: Scheduler,
        keep_radius: float,
    ) -> None:
        self.state = state
        self.region = region
        self.scheduler = scheduler
        self.transit_speed = config.transit.speed
        self.keep_radius = keep_radius
        self.sigma = np.array(config.density.sigma, dtype=float)
        self._density = Gaussian((0.0, 0.0), self.sigma)  # eq. (17), moved to the USV each tick
        self.last_cvt: CVTResult | None = None
        self._history = TargetHistory()
        self._controlled: tuple[bytes, list[str]] = (b"", [])  # the last tick's controlled rows and their ids

    def who(
        self, tel: FleetTelemetry
    ) -> tuple[Controlled, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Who the tick controls, and its arrays to fill: targets (NaN), masses and commands (0)."""
        covering, homing, landing, to_usv, cover_rows, rows, homing_count, landing_count, target, mass, command = (
            who_is_controlled(self.state.phase, tel.flight, tel.link_ok)
        )
        who = Controlled(covering, homing, landing, to_usv, cover_rows, rows, homing_count, landing_count)
        return who, target, mass, command

    def coverage(
        self,
        who: Controlled,
        positions: NDArray[np.float64],
        region: Region,
        usv: NDArray[np.float64],
        target: NDArray[np.float64],
        mass: NDArray[np.float64],
    ) -> Cells:
        """The CVT of the covering UAVs: their centroids and masses into ``target`` and ``mass``."""
        cell_a, cell_b, cell_owner = NO_CELLS
        cost = cvt_s = 0.0
        cover_rows = who.cover_rows
        if cover_rows.size:
            cvt_started = time.perf_counter()
            result = cvt(positions[cover_rows], region, self._density.centred_at(usv))
            cvt_s = time.perf_counter() - cvt_started
            self.last_cvt = result
            target[cover_rows] = result.centroid
            mass[cover_rows] = result.mass
            if result.tessellation is not None:
                tess = result.tessellation
                cell_a, cell_b, cell_owner = tess.edge_a, tess.edge_b, cover_rows[tess.edge_owner]
            cost = result.locational_cost()
        return Cells(cell_a, cell_b, cell_owner, cost, cvt_s)

    def transit(
        self,
        who: Controlled,
        tel: FleetTelemetry,
        usv: UsvTelemetry,
        up: NDArray[np.bool_],
        target: NDArray[np.float64],
        dt: float,
    ) -> NDArray[np.float64] | None:
        """The waypoints of those on the way to the USV moved on, into ``target``; returns their
        velocities to feed forward (n, 2), or None when nobody is on the way. ``up``: who is in
        the air and heard, and who was launched this tick."""
        if not (who.homing_count or who.landing_count):
            return None
        s, positions, to_usv = self.state, tel.position, who.to_usv
        feedforward = np.zeros((len(s), 2))
        before = s.waypoint[to_usv].copy()
        # Climbing to its transit layer: it holds where it left until it is a layer up, if
        # another UAV of the layer it leaves is near (within what it flies in RISING_CLEAR_S).
        rising = (
            (s.phase == RETURNING) & np.isfinite(s.transit) & (tel.altitude < s.transit - (CLIMBED_M - ALTITUDE_GAP_M))
        )
        for row in np.flatnonzero(rising):
            gap = positions - positions[row]
            reach = 2.0 * self.keep_radius + self.transit_speed * RISING_CLEAR_S
            near = up & (np.hypot(gap[:, 0], gap[:, 1]) < reach)
            near &= np.abs(tel.altitude - tel.altitude[row]) < ALTITUDE_GAP_M
            near[row] = False
            rising[row] = bool(near.any())
        self._fly_waypoints(to_usv & ~rising, usv.position, usv.velocity, self.transit_speed, dt)
        target[to_usv] = s.waypoint[to_usv]
        # The waypoint's own velocity is known: fed forward, the UAV follows it without lag.
        feedforward[to_usv] = (s.waypoint[to_usv] - before) / dt
        return feedforward

    def ids_of(self, rows: NDArray[np.intp]) -> list[str]:
        """The ids of ``rows`` (kept from the last tick when they are the same rows: most ticks)."""
        rows_key = rows.tobytes()
        if rows_key != self._controlled[0]:
            self._controlled = (rows_key, [self.state.ids[row] for row in rows])
        return self._controlled[1]

    def velocity(
        self, ids: list[str], targets: NDArray[np.float64], positions: NDArray[np.float64], dt: float
    ) -> NDArray[np.float64]:
        """c_dot of the controlled UAVs ``ids`` (gcs.coverage.motion.TargetHistory)."""
        return self._history.velocity(ids, targets, positions, dt)

    def centroid_motion(
        self, t: float, controlled: NDArray[np.intp], cover_rows: NDArray[np.intp], usv_velocity: NDArray[np.float64]
    ) -> CentroidMotion:
        """dc/dt and dc/dp of this tick's CVT, for the controlled rows (zero for those in transit)."""
        m = controlled.size
        if cover_rows.size == 0 or self.last_cvt is None:
            return CentroidMotion(np.zeros((m, 2)), sp.csr_matrix((2 * m, 2 * m)))
        derivs = self.last_cvt.derivatives(usv_velocity, self.region.boundary_velocity_at(t))
        at = np.searchsorted(controlled, cover_rows)  # covering rows among the controlled
        partial = np.zeros((m, 2))
        partial[at] = derivs.partial
        rows, cols, values = derivs.entries
        moved = 2 * at[rows // 2] + rows % 2, 2 * at[cols // 2] + cols % 2
        return CentroidMotion(partial, sp.coo_matrix((values, moved), shape=(2 * m, 2 * m)))

    def _fly_waypoints(
        self,
        returning: NDArray[np.bool_],
        usv: NDArray[np.float64],
        usv_velocity: NDArray[np.float64],
        speed: float,
        dt: float,
    ) -> None:
        """Each returning UAV's waypoint flies at transit speed to meet the USV, then rides on it.

        It heads for the meeting point of a moving boat (the intercept) when the policy says so,
        else for where the boat is now (a pursuit, which a moving boat makes longer).
        """
        s = self.state
        step = speed * dt
        gap = usv - s.waypoint
        distance = np.hypot(gap[:, 0], gap[:, 1])
        arrive = returning & (s.caught_up | (distance <= step))
        s.caught_up |= arrive
        s.waypoint[arrive] = usv
        for row in np.flatnonzero(returning & ~arrive):
            aim = usv
            if self.scheduler.aim_at_intercept:
                met = intercept(s.waypoint[row], speed, usv, usv_velocity)
                aim = met[0] if met is not None else usv
            heading = aim - s.waypoint[row]
            s.waypoint[row] = s.waypoint[row] + heading * (step / max(float(np.hypot(*heading)), step))
