"""Stage "phases": what the vehicles report moves the mission on (gcs.mission.kernels.phase_moves).

A UAV silent too long is lost, out of the tessellation until it is heard again; one landed
charges; one launched and flying covers. One not down in time (a land detector that never fires,
a refusal) is counted out, rather than waited for for ever: it holds where it is for the
operator. One on the ground while the mission had it in the air (restarted, disarmed) flies no
more, whatever it was doing: ready to be launched again if it was covering, else waiting where it
is, as if charging, for the schedule. One on its way home at the boat waits for a pad (or holds
near it).

Reads the telemetry and the USV's position; writes the shared phases, their times, the landing
UAVs' swing and the links as seen (gcs.mission.state), and the events of each move. The flood's
repair is said here too, in the order the moves are: after the links', before the others'.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gcs.battery import Phase
from gcs.config import TransitConfig
from gcs.control import Controller
from gcs.mission.kernels import (
    LINK_LOST,
    LINK_RECOVERED,
    MOVE_GROUNDED,
    MOVE_LANDED,
    MOVE_REJOIN,
    MOVE_TIMEOUT,
    phase_moves,
)
from gcs.mission.records import Event
from gcs.mission.state import MissionState
from gcs.vehicles.base import Backend, FleetTelemetry

# A UAV landing on the boat is somewhere within its recent straying from the pad: the largest
# offset, forgotten over this long (a vehicle that cannot cancel the disturbance swings about it).
SWING_MEMORY_S = 2.0


class PhaseMoves:
    def __init__(self, state: MissionState, backend: Backend, controller: Controller, transit: TransitConfig) -> None:
        self.state = state
        self.backend = backend
        self.controller = controller
        self.transit = transit
        self._repaired = False  # the flood's polygon needed repair on the last tick it was said

    def move(
        self,
        t: float,
        dt: float,
        tel: FleetTelemetry,
        usv: NDArray[np.float64],
        repaired: bool,
        events: list[Event],
    ) -> tuple[int, NDArray[np.bool_]]:
        """Apply this tick's moves; returns the phases the scheduler sees the UAVs in now (a UAV
        not heard is DOWN) as a bit mask, and who is in the air and heard."""
        s = self.state
        moves, seen_mask, heard_up = phase_moves(
            s.phase, s.since, tel.flight, tel.link_ok, s.link_ok, t, self.transit.landing_timeout_s,
            tel.position, usv, s.swing, float(np.exp(-dt / SWING_MEMORY_S)), s.caught_up,
            self.transit.land_radius,
        )  # fmt: skip
        said_region = repaired == self._repaired
        vehicles = self.backend.vehicles
        for row, move, was in moves.tolist():
            if move > LINK_RECOVERED and not said_region:
                said_region = self._say_region(t, repaired, events)
            uav = s.ids[row]
            if move in (LINK_LOST, LINK_RECOVERED):
                events.append(Event(t, uav, "recovered" if move == LINK_RECOVERED else "lost"))
            elif move == MOVE_LANDED:
                self.controller.release(uav)
                events.append(Event(t, uav, "landed"))
            elif move == MOVE_REJOIN:
                events.append(Event(t, uav, "rejoin"))
            elif move == MOVE_TIMEOUT:
                vehicles[uav].hold()
                self.controller.release(uav)
                detail = f"not landed {self.transit.landing_timeout_s:.0f} s after it began; unavailable"
                events.append(Event(t, uav, "landing_timeout", detail))
            elif move == MOVE_GROUNDED:
                self.controller.release(uav)
                label = Phase(was).label
                events.append(Event(t, uav, "grounded", f"on the ground while {label}; out of the tessellation"))
        if not said_region:
            self._say_region(t, repaired, events)
        return seen_mask, heard_up

    def _say_region(self, t: float, repaired: bool, events: list[Event]) -> bool:
        """An event when the flood polygon has become self-intersecting (split by make_valid), or
        valid again."""
        detail = "self-intersecting flood polygon split by make_valid" if repaired else ""
        events.append(Event(t, "", "region_repaired" if repaired else "region_valid", detail))
        self._repaired = repaired
        return True
