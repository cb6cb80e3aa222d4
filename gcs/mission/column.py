"""Stage "scheduling": the battery scheduler's decisions carried out, the boat's column kept.

The scheduler (``battery.policy``, docs/battery.md) says who leaves, who may land (one per pad
at a time), whose charge is done, who is launched and who can no longer make it home. The boat's
column is one UAV's at a time (docs/safety.md): a UAV starts down, or up, only when no other is
landing and nothing else in the air is in the way, within the separation, of the altitudes it
will pass through; the others hold (waiting at their altitudes, or ready on the deck) and are
cleared again on a later tick. UAVs that share an altitude fly home in transit layers of their
own, above the others, and step down a layer as the layers below free up.

Reads the telemetry and the USV; writes the shared phases, waypoints and transit layers
(gcs.mission.state), tells vehicles to take off, land, land where they are and hold a layer,
releases UAVs from the controller, and says each move as an event.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from gcs.battery import Decisions, Scheduler, UavStatus, UsvState
from gcs.control import Controller
from gcs.mission.codes import (
    COVERING,
    DOWN,
    FLYING,
    LANDING,
    LAUNCHING,
    READY,
    RETURNING,
    WAITING,
    in_phases,
    phase_set,
)
from gcs.mission.records import Event
from gcs.mission.state import MissionState, altitude_shared
from gcs.safety import ALTITUDE_GAP_M
from gcs.safety.fence import Fence
from gcs.safety.takeoff import CLIMBED_M, transit_layer
from gcs.vehicles.base import Backend, FleetTelemetry, UsvTelemetry


class BoatColumn:
    def __init__(
        self,
        state: MissionState,
        backend: Backend,
        controller: Controller,
        scheduler: Scheduler,
        fence: Fence | None,
        separation_radius: float,
        keep_radius: float,
        accel: NDArray[np.float64],
        land_radius: float = math.inf,
    ) -> None:
        """``separation_radius``: half the separation (0: none kept); ``keep_radius``: what the
        buffered cells keep; ``accel``: each UAV's acceleration limit (inf: none);
        ``land_radius``: how far from the pad a landing begins (``transit.land_radius``)."""
        self.state = state
        self.backend = backend
        self.controller = controller
        self.scheduler = scheduler
        self.fence = fence
        self.separation_radius = separation_radius
        self.keep_radius = keep_radius
        self.accel = accel
        self.land_radius = land_radius
        self._shared = altitude_shared(state.cruise, ALTITUDE_GAP_M)  # home in a transit layer
        self._any_shared = bool(self._shared.any())
        self._transit_held = False  # some UAV holds a transit layer (transit is not all NaN)

    def decide(self, t: float, tel: FleetTelemetry, usv: UsvTelemetry, seen_mask: int) -> Decisions:
        """The scheduler's decisions for this tick. A UAV not heard is nobody's to send home or
        launch: the scheduler sees it as out. Each is seen at the altitude it would land from: a
        UAV of a shared layer flies home above it."""
        s = self.state
        if self.scheduler.idle(t, phase_set(seen_mask)):  # nothing it could decide now (most ticks of a schedule)
            return Decisions()
        seen = np.where(tel.link_ok, s.phase, DOWN).tolist()
        home_altitude = tel.altitude
        if self._any_shared and self.separation_radius > 0.0:
            held = np.isfinite(s.transit)
            ceiling = self.fence.high if self.fence is not None else None
            first = self._shared.argmax()
            next_layer = transit_layer(int(first), s.cruise, s.transit[held], ceiling)
            home_altitude = np.where(held, np.fmax(tel.altitude, s.transit), tel.altitude)
            home_altitude = np.where(self._shared & ~held, np.maximum(home_altitude, next_layer), home_altitude)
        statuses = list(  # (map: a comprehension unpacking zip's tuples costs a third more)
            map(
                UavStatus,
                s.ids,
                seen,
                tel.position,
                s.since.tolist(),
                tel.battery.tolist(),
                home_altitude.tolist(),
            )
        )
        return self.scheduler.decide(t, statuses, UsvState(usv.position, usv.velocity))

    def apply(
        self,
        t: float,
        decisions: Decisions,
        tel: FleetTelemetry,
        usv: UsvTelemetry,
        seen_mask: int,
        heard_up: NDArray[np.bool_],
        events: list[Event],
    ) -> NDArray[np.bool_]:
        """Carry out ``decisions``; ``heard_up``: who is in the air and heard (read only). Returns
        who is in the air and heard, or was launched now: who is in the way of a UAV leaving."""
        s, vehicles = self.state, self.backend.vehicles
        for uav in decisions.critical:  # it cannot reach the USV: down where it is, and say so
            row = s.row[uav]
            vehicles[uav].land_here()
            self.controller.release(uav)
            s.set_phase(row, DOWN, t)
            events.append(Event(t, uav, "battery_critical", f"{100 * tel.battery[row]:.0f}% left"))
        up = heard_up.copy()  # and who is in the way of the next launch (grows as they are told to go)
        landing_now = bool(seen_mask >> LANDING & 1)  # a UAV heard is landing (none of those is critical)
        # Launches go before the next landing: a charged UAV climbs off the deck in a few seconds,
        # while UAVs waiting to land hold at their altitudes; the other way round, landings one
        # after another kept a relief on the deck until a UAV held by min_airborne had to leave
        # (18 s, three landings, in the MAVLink endurance watch). A launch under way (at the pad)
        # keeps the next landing out of the column (_path_clear), as a landing keeps launches out.
        for uav in decisions.charged:
            s.set_phase(s.row[uav], READY, t)
            events.append(Event(t, uav, "charged"))
        self._launch(t, decisions, tel, usv, up, landing_now, events)
        # Nobody lands on a boat not heard for the link timeout: they wait where it was last heard.
        for uav in self._cleared_to_land(decisions, tel, usv, up, landing_now) if usv.fresh else ():
            vehicles[uav].land()  # it keeps tracking the USV on the way down
            s.set_phase(s.row[uav], LANDING, t)
        # A layer is held on the way home and while waiting: one landing leaves it (and the boat's
        # column rules keep those above it clear of it on its way down).
        if self._transit_held:  # (most ticks nobody holds one)
            s.transit[~in_phases(s.phase, RETURNING, WAITING)] = np.nan
            self._transit_held = bool(np.isfinite(s.transit).any())
            if self.separation_radius > 0.0 and self._transit_held:
                self._step_down(tel.position, tel.altitude, up)
        self._leave(t, decisions, tel.position, events)
        return up

    def _launch(
        self,
        t: float,
        decisions: Decisions,
        tel: FleetTelemetry,
        usv: UsvTelemetry,
        up: NDArray[np.bool_],
        landing_now: bool,
        events: list[Event],
    ) -> None:
        """Launch those the scheduler says, in its order, while the column is clear for them."""
        s, vehicles = self.state, self.backend.vehicles
        keep = self.separation_radius > 0.0
        for uav in decisions.launch:
            row = s.row[uav]
            if keep:
                # Covering UAVs make way once it climbs (it is an obstacle to them); the rest must
                # be out of its way first: each launch is in the next one's way (from when it is
                # told to go, before its autopilot says it has left the deck) until it is a layer
                # up, bound a layer above the next.
                target = float(s.cruise[row])
                climbing = (s.phase == LAUNCHING) & tel.link_ok
                ahead = climbing & (tel.altitude >= ALTITUDE_GAP_M + 1.0) & (s.cruise >= target + ALTITUDE_GAP_M)
                others = (up | climbing) & (s.phase != COVERING) & ~ahead
                # Off a moving deck it goes on with the boat's velocity until it has braked: that
                # much further from where the check sees it (0 for a vehicle that stops at once).
                boat_speed = float(np.hypot(*usv.velocity))
                carried = boat_speed * boat_speed / (2.0 * self.accel[row]) if np.isfinite(self.accel[row]) else 0.0
                clear = self._path_clear(row, 0.0, target, tel.position, tel.altitude, others, carried)
                if landing_now or not clear:
                    break
            vehicles[uav].takeoff(float(s.cruise[row]))
            s.set_phase(row, LAUNCHING, t)
            events.append(Event(t, uav, "launch", decisions.why.get(uav, "")))
            up[row] = True  # in the way of the next, from now

    def _stops_over_pad(self, row: int, tel: FleetTelemetry, boat: UsvTelemetry) -> bool:
        """Whether a UAV at the boat can stop against it within the land radius (its speed
        relative to the boat, at its acceleration limit; at once for one without a limit). One
        cleared as it flew through the radius at 8.6 m/s (real ArduCopter SITL, after the UAV
        ahead of it in the line was lost) overshot the pad by 17 m, and the covering UAVs were
        held 3-10 m off their centroids, outside the pad's disc grown by that swing, for 15 s."""
        accel = float(self.accel[row])
        if not math.isfinite(accel) or accel <= 0.0:
            return True
        relative = float(np.hypot(*(tel.velocity[row] - boat.velocity)))
        return relative * relative / (2.0 * accel) <= self.land_radius

    def _cleared_to_land(
        self,
        decisions: Decisions,
        tel: FleetTelemetry,
        boat: UsvTelemetry,
        up: NDArray[np.bool_],
        landing_now: bool,
    ) -> list[str]:
        """Who of those the scheduler lets land goes down now: only one that can stop over the
        pad (``_stops_over_pad``). Keeping the separation: the lowest of those holding or on
        their way goes first, so that none descends through another (of those in one layer, one
        altitude for several, the one nearest the boat), and only when nobody is landing and the
        column is clear."""
        s, usv = self.state, boat.position
        cleared = [uav for uav in decisions.land if self._stops_over_pad(s.row[uav], tel, boat)]
        if not cleared or self.separation_radius <= 0.0:
            return cleared
        positions = tel.position
        homing = np.flatnonzero(in_phases(s.phase, WAITING, RETURNING) & (tel.flight == FLYING) & tel.link_ok)
        lowest = -1
        if homing.size:
            layer = homing[tel.altitude[homing] < tel.altitude[homing].min() + ALTITUDE_GAP_M]
            lowest = int(layer[np.argmin(np.hypot(*(positions[layer] - usv).T))])
        clear = (
            lowest >= 0
            and not landing_now
            and s.phase[lowest] == WAITING
            and s.ids[lowest] in cleared
            and self._path_clear(lowest, 0.0, float(tel.altitude[lowest]), positions, tel.altitude, up, at=usv)
        )
        return [s.ids[lowest]] if clear else []

    def _leave(self, t: float, decisions: Decisions, positions: NDArray[np.float64], events: list[Event]) -> None:
        """Send home those the scheduler says: their waypoint starts where they are."""
        s, vehicles = self.state, self.backend.vehicles
        for uav in decisions.leave:
            row = s.row[uav]
            s.set_phase(row, RETURNING, t)
            s.waypoint[row] = positions[row]
            s.caught_up[row] = False
            why = decisions.why.get(uav, "")
            if (
                self.separation_radius > 0.0
            ):  # one altitude for several UAVs: home in a layer of its own, above them all
                ceiling = self.fence.high if self.fence is not None else None
                layer = transit_layer(row, s.cruise, s.transit[np.isfinite(s.transit)], ceiling)
                if layer != s.cruise[row]:
                    s.transit[row] = layer
                    self._transit_held = True
                    vehicles[uav].hold_altitude(layer)
                    why = f"{why}; home at {layer:.0f} m" if why else f"home at {layer:.0f} m"
            events.append(Event(t, uav, "leave", why))

    def _path_clear(
        self,
        row: int,
        low: float,
        high: float,
        positions: NDArray[np.float64],
        altitude: NDArray[np.float64],
        candidates: NDArray[np.bool_],
        extra_m: float = 0.0,
        at: NDArray[np.float64] | None = None,
    ) -> bool:
        """No other of ``candidates`` within the separation (and ``extra_m``) of ``row`` in the
        plane (and of ``at``, where it is going: the pad) and within a layer (ALTITUDE_GAP_M) of
        the altitudes from ``low`` to ``high`` it is about to fly through."""
        gap = positions - positions[row]
        within = np.hypot(gap[:, 0], gap[:, 1]) < 2.0 * self.keep_radius + extra_m
        if at is not None:
            to_pad = positions - at
            within |= np.hypot(to_pad[:, 0], to_pad[:, 1]) < 2.0 * self.separation_radius
        level = (altitude > low - ALTITUDE_GAP_M) & (altitude < high + ALTITUDE_GAP_M)
        blocking = candidates & within & level
        blocking[row] = False
        return not blocking.any()

    def _step_down(self, positions: NDArray[np.float64], altitude: NDArray[np.float64], up: NDArray[np.bool_]) -> None:
        """UAVs in transit layers move down a layer (CLIMBED_M) where it is free, down to the first:
        the next to land comes down from the lowest layer, not from where it was when it left (each
        layer is 2.7 s more of MAVLink's 1.5 m/s descent, in battery). A layer is free when
        no other UAV holds it, and nobody is within the separation in the plane and a layer of the
        altitudes on the way down."""
        s = self.state
        first = float(s.cruise.max()) + CLIMBED_M
        for row in np.flatnonzero(np.isfinite(s.transit))[np.argsort(s.transit[np.isfinite(s.transit)])]:
            lower = float(s.transit[row]) - CLIMBED_M
            if lower < first - 1e-9 or altitude[row] < s.transit[row] - 1.0:  # at the first, or not up yet
                continue
            others = np.delete(s.transit, row)
            if np.any(np.abs(others[np.isfinite(others)] - lower) < ALTITUDE_GAP_M):
                continue
            if self._path_clear(int(row), lower, float(s.transit[row]), positions, altitude, up):
                s.transit[row] = lower
                self.backend.vehicles[s.ids[row]].hold_altitude(lower)
