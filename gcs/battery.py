"""The battery scheduler: who leaves the tessellation to recharge on the USV, and who flies again.

Pure policy: it sees the mission phase of each UAV and the USV, and says who should leave and
who should be launched; the fleet manager carries it out.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from gcs.config import ScheduledEvent


class Phase(enum.IntEnum):
    """Where a UAV is in the mission (the fleet manager's view, not the autopilot's)."""

    COVERING = 0  # in the tessellation, flying to its centroid
    RETURNING = 1  # flying to the USV
    LANDING = 2  # descending onto the USV
    CHARGING = 3  # on the USV's pad
    LAUNCHING = 4  # climbing from the USV, about to rejoin

    @property
    def label(self) -> str:
        return self.name.lower()


class UavStatus(NamedTuple):
    """What the scheduler knows of one UAV."""

    id: str
    phase: int  # a Phase code
    position: NDArray[np.float64]
    since: float  # when it entered this phase, s
    battery: float | None = None


@dataclass(frozen=True)
class Decisions:
    leave: list[str] = field(default_factory=list)
    charged: list[str] = field(default_factory=list)
    launch: list[str] = field(default_factory=list)


class ScheduleScheduler:
    """``battery.policy: schedule``: the paper's scripted events.

    ``{at: T, leave: N}`` sends the N covering UAVs nearest to the USV (shortest trip; ties by
    id) at time T, or exactly the UAVs listed (``leave: [uav7, uav8]``). ``{at: T, return: N}``
    ends the charge of the N UAVs that have been on the pad longest and launches them; a UAV
    that has not landed yet by then is launched as soon as it has.
    """

    def __init__(self, schedule: Sequence[ScheduledEvent]) -> None:
        self._events = sorted(schedule, key=lambda ev: ev.at)
        self._next = 0
        self._returns_owed = 0

    def decide(self, t: float, fleet: Sequence[UavStatus], usv_position: NDArray[np.float64]) -> Decisions:
        leave: list[str] = []
        while self._next < len(self._events) and self._events[self._next].at <= t + 1e-9:
            event = self._events[self._next]
            self._next += 1
            if event.leave is None:
                self._returns_owed += event.return_ or 0
                continue
            covering = [u for u in fleet if u.phase == Phase.COVERING and u.id not in leave]
            if isinstance(event.leave, list):
                leave += [u.id for u in covering if u.id in event.leave]
            else:
                nearest = sorted(covering, key=lambda u: (float(np.linalg.norm(u.position - usv_position)), u.id))
                leave += [u.id for u in nearest[: event.leave]]
        launch: list[str] = []
        if self._returns_owed:
            on_pad = sorted((u for u in fleet if u.phase == Phase.CHARGING), key=lambda u: (u.since, u.id))
            launch = [u.id for u in on_pad[: self._returns_owed]]
            self._returns_owed -= len(launch)
        return Decisions(leave=leave, charged=list(launch), launch=launch)
