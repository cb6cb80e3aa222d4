"""The fleet manager: one control tick, telemetry -> region/density -> CVT -> control -> setpoints.

It owns no socket and does not know which backend it drives: it talks to ``Vehicle`` objects and
a ``Backend`` only through their interface (gcs.vehicles.base). A tick runs its stages in order,
each in a module of its own (docs/design.md, "One tick"):

1. the telemetry gate (here): every UAV's and the USV's report, what the autopilots said, the
   flood D(t) and the fence around it;
2. ``phases``: what the reports move the mission on by (landed, rejoined, lost, grounded);
3. ``column``: the battery scheduler's decisions, carried out through the boat's column;
4. ``targets``: who is controlled, their centroids (the CVT) or transit waypoints, and c_dot;
5. control (here): the controller's velocity commands;
6. ``guards``: the commands held to the separation and the fence;
7. commands (here): the setpoints sent, each landing UAV told where its pad is;
8. ``outcome``: what the tick saw, and its ``TickRecord``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from gcs.battery import Scheduler
from gcs.config import FleetConfig
from gcs.control import Controller
from gcs.coverage.region import RegionMotion
from gcs.mission.codes import CHARGING, COVERING, FLYING
from gcs.mission.column import BoatColumn
from gcs.mission.guards import Guards
from gcs.mission.outcome import Outcome
from gcs.mission.phases import PhaseMoves
from gcs.mission.records import Event, TickRecord
from gcs.mission.state import MissionState
from gcs.mission.targets import Controlled, Targets
from gcs.safety.fence import Fence
from gcs.vehicles.base import Backend, FleetTelemetry, UsvTelemetry


class FleetManager:
    def __init__(
        self,
        config: FleetConfig,
        backend: Backend,
        controller: Controller,
        scheduler: Scheduler,
        region: RegionMotion,
        stopping: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None = None,
        fence: Fence | None = None,
    ) -> None:
        """``stopping``: each UAV's response tail (n, L - 1; ``VelocityResponse.tail``),
        acceleration limit (n,; inf: none) and top speed (n,; inf: none), for separation by
        buffered Voronoi cells (gcs.safety.separation) and the fence; default: the ideal vehicle,
        which stops within its tick. ``fence``: where every setpoint must keep its UAV
        (gcs.safety.fence; None: nowhere)."""
        self.config = config
        self.backend = backend
        self.controller = controller
        self.scheduler = scheduler
        self.region = region
        self.fence = fence
        self.state = MissionState(config)
        self.ids = self.state.ids
        self.guards = Guards(self.state, config, controller, stopping)
        radius, keep = self.guards.separation_radius, self.guards.keep_radius
        self.phases = PhaseMoves(self.state, backend, controller, config.transit)
        accel, land_radius = self.guards.accel, config.transit.land_radius
        self.column = BoatColumn(self.state, backend, controller, scheduler, fence, radius, keep, accel, land_radius)
        self.targets = Targets(self.state, region, config, scheduler, keep)
        self.outcome = Outcome(self.state, fence, radius)
        self._usv_fresh = True  # a real boat heard within the link timeout (the fleet file's: always)

    def tick(self, t: float, dt: float) -> TickRecord:
        started = time.perf_counter()
        events: list[Event] = []
        # 1. The telemetry gate.
        tel = self.backend.telemetry()
        usv = self.backend.usv()
        phase = self.state.phase
        if phase[0] < 0:  # first tick: whoever is in the air covers, the rest wait on the pad
            phase[:] = np.where(tel.flight == FLYING, COVERING, CHARGING)
        for uav, kind, detail in self.backend.drain_events():  # what the autopilots said
            events.append(Event(t, uav, kind, detail))
        if usv.fresh != self._usv_fresh:
            self._usv_fresh = usv.fresh
            events.append(usv_event(t, usv))
        region, repaired = self.region.outline_at(t)
        fence_shape = self.fence.shape_at(region, t) if self.fence is not None else None
        # 2. Phases, 3. the scheduler through the boat's column.
        seen_mask, heard_up = self.phases.move(t, dt, tel, usv.position, repaired, events)
        decisions = self.column.decide(t, tel, usv, seen_mask)
        up = self.column.apply(t, decisions, tel, usv, seen_mask, heard_up, events)
        # 4. Targets.
        who, target, mass, command = self.targets.who(tel)
        cells = self.targets.coverage(who, tel.position, region, usv.position, target, mass)
        feedforward = self.targets.transit(who, tel, usv, up, target, dt)
        ids = self.targets.ids_of(who.rows)
        c_dot = self.targets.velocity(ids, target[who.rows], tel.position[who.rows], dt)
        if who.rows.size:
            # 5. Control, 6. guards, 7. commands.
            command[who.rows] = self._control(t, dt, who, ids, tel, usv, target, mass, c_dot, feedforward)
            self.guards.hold(command, who, ids, dt, tel, usv, fence_shape, heard_up)
            self.backend.send_velocities(ids, command[who.rows])
        self._track_pads(who, tel, usv)
        self.guards.remember(command)
        # 8. Outcome.
        return self.outcome.record(
            t, started, tel, usv.position, region, fence_shape, heard_up, who, target, mass, command, cells, events
        )

    def _control(
        self,
        t: float,
        dt: float,
        who: Controlled,
        ids: Sequence[str],
        tel: FleetTelemetry,
        usv: UsvTelemetry,
        target: NDArray[np.float64],
        mass: NDArray[np.float64],
        c_dot: NDArray[np.float64],
        feedforward: NDArray[np.float64] | None,
    ) -> NDArray[np.float64]:
        """The controller's velocity commands for the controlled rows, from e = p - c."""
        controlled, positions = who.rows, tel.position
        e = positions[controlled] - target[controlled]
        motion = None
        if getattr(self.controller, "uses_centroid_motion", False):
            motion = self.targets.centroid_motion(t, controlled, who.cover_rows, usv.velocity)
        return self.controller.step(
            t,
            dt,
            ids,
            e,
            c_dot,
            mass[controlled],
            self.guards.max_speed[controlled],
            feedforward=feedforward[controlled] if feedforward is not None else np.zeros((controlled.size, 2)),
            centroid_motion=motion,
            position=positions[controlled],
            covering=who.covering[controlled],
        )

    def _track_pads(self, who: Controlled, tel: FleetTelemetry, usv: UsvTelemetry) -> None:
        """Each landing UAV is told where the pad is relative to it: a MAVLink UAV hands its last
        metres to LAND only over the pad and moving with it (docs/sitl.md, landings)."""
        if not who.landing_count:
            return
        vehicles = self.backend.vehicles
        for row in np.flatnonzero(who.landing):
            vehicles[self.ids[row]].track_pad(tel.position[row] - usv.position, tel.velocity[row] - usv.velocity)

    def hold_all(self) -> None:
        """Tell every vehicle to stop: on exit, interrupt or error, nothing keeps streaming."""
        for vehicle in self.backend.vehicles.values():
            vehicle.hold()


def usv_event(t: float, usv: UsvTelemetry) -> Event:
    """A real boat lost (its position older than the link timeout) or heard again."""
    if usv.fresh:
        return Event(t, "usv", "usv_heard", "its position is fresh again: landings resume")
    where = f"({usv.position[0]:.0f}, {usv.position[1]:.0f})"
    return Event(
        t,
        "usv",
        "usv_lost",
        f"its position is {usv.age_s:.1f} s old: nobody lands until it is heard again;"
        f" UAVs sent home wait in their layers near where it was, {where}",
    )
