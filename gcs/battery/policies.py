"""The battery scheduler: who leaves the tessellation to recharge on the USV, who lands, who flies.

Pure policy: it sees each UAV's mission phase, position and state of charge, and the USV, and
says who should leave, who may land, whose charge is done, who is launched, and who can no
longer make it home. The fleet manager carries it out.

- ``schedule``: the paper's scripted events (``{at: 30, leave: 2}``, ``{at: 60, return: 2}``).
- ``soc``: a UAV leaves when its energy falls to what it needs to reach the USV's meeting point
  and land, plus the reserve and a margin; departures are staggered to keep ``min_airborne``
  covering, an idle pad takes the emptiest UAV early, and charged UAVs fly while fewer than the
  pads can sustain are up.
- ``naive``: for comparison, leave at a fixed state of charge and fly to where the boat is now.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from collections.abc import Set as AbstractSet
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from gcs.battery.energy import PowerModel, ReturnPlan, plan_return
from gcs.battery.pads import ChargeModel, pad_waits


class Phase(enum.IntEnum):
    """Where a UAV is in the mission (the fleet manager's view, not the autopilot's)."""

    COVERING = 0  # in the tessellation, flying to its centroid
    RETURNING = 1  # flying to the USV
    WAITING = 2  # at the USV, holding near it until a pad is clear to land on
    LANDING = 3  # descending onto a pad
    CHARGING = 4  # on the USV, charging on a pad (or on the deck, waiting for one)
    READY = 5  # charged, on the USV, waiting to be launched
    LAUNCHING = 6  # climbing from the USV, about to rejoin
    DOWN = 7  # could not make it home: landed where it was, out of the mission

    @property
    def label(self) -> str:
        return self.name.lower()


class UavStatus(NamedTuple):
    """What the scheduler knows of one UAV."""

    id: str
    phase: int  # a Phase code
    position: NDArray[np.float64]
    since: float  # when it entered this phase, s
    soc: float = math.nan  # state of charge, 0..1 (NaN: unknown)
    altitude: float = 0.0


@dataclass(frozen=True)
class UsvState:
    position: NDArray[np.float64]
    velocity: NDArray[np.float64]


@dataclass(frozen=True)
class Decisions:
    leave: list[str] = field(default_factory=list)
    land: list[str] = field(default_factory=list)  # waiting UAVs cleared to land now
    charged: list[str] = field(default_factory=list)  # their charge is done: ready to launch
    launch: list[str] = field(default_factory=list)
    critical: list[str] = field(default_factory=list)  # cannot reach the USV: land where it is
    why: dict[str, str] = field(default_factory=dict)  # uav -> the reason for its leave or launch


@dataclass(frozen=True)
class BasePlan:
    """What the policies need to know of the fleet's batteries and of the USV as a base."""

    power: PowerModel = field(default_factory=PowerModel)
    charge: ChargeModel = field(default_factory=ChargeModel)
    pads: int = 2
    reserve: float = 0.2  # state of charge to land with
    margin: float = 0.05  # added to every estimate
    transit_speed: float = 10.0
    descent_rate: float = 1.5
    full_soc: float = 0.95  # charged: ready to fly (it charges on until it is launched)


class Scheduler:
    """What every policy shares: clearing UAVs to land, the end of a charge, launches of
    charged UAVs, and UAVs that can no longer make it home."""

    name = "base"
    aim_at_intercept = True  # transit waypoints fly to where the boat will be

    def __init__(self, plan: BasePlan) -> None:
        self.plan = plan
        self.warnings: list[str] = []  # what the fleet file asks that this policy cannot do

    def idle(self, t: float, phases: AbstractSet[int]) -> bool:
        """Whether ``decide`` at t would decide nothing, whatever the UAVs' positions and charges,
        when the UAVs are in ``phases`` (Phase codes; a UAV not heard is DOWN): the fleet manager
        then skips it. Never, unless a policy knows better."""
        return False

    def decide(self, t: float, fleet: Sequence[UavStatus], usv: UsvState) -> Decisions:
        why: dict[str, str] = {}
        leave = self.departures(t, fleet, usv, why)
        charged = self.charged(t, [u for u in fleet if u.phase == Phase.CHARGING])
        ready = [u for u in fleet if u.phase == Phase.READY or u.id in charged]
        launch = self.launches(t, fleet, ready, leave)
        land = self.landings(fleet)
        critical = self.critical(fleet, usv)
        return Decisions(leave=leave, land=land, charged=charged, launch=launch, critical=critical, why=why)

    def departures(self, t: float, fleet: Sequence[UavStatus], usv: UsvState, why: dict[str, str]) -> list[str]:
        """Which covering UAVs leave for the USV now (with the reason, in ``why``)."""
        return []

    def launches(
        self, t: float, fleet: Sequence[UavStatus], ready: Sequence[UavStatus], leaving: list[str]
    ) -> list[str]:
        """Which charged UAVs take off now: by default, all of them."""
        return [u.id for u in ready]

    def landings(self, fleet: Sequence[UavStatus]) -> list[str]:
        """The UAVs holding at the boat that may land now: one per pad at a time, emptiest first."""
        holding = [u for u in fleet if u.phase == Phase.WAITING]
        if not holding:  # most ticks
            return []
        busy = sum(1 for u in fleet if u.phase == Phase.LANDING)
        holding.sort(key=lambda u: (_soc(u), u.id))
        return [u.id for u in holding[: max(0, self.plan.pads - busy)]]

    def charged(self, t: float, on_board: Sequence[UavStatus]) -> list[str]:
        """UAVs on the USV whose charge is done (a swap, too, reports a full battery)."""
        return [u.id for u in on_board if _soc(u) >= self.plan.full_soc]

    def critical(self, fleet: Sequence[UavStatus], usv: UsvState) -> list[str]:
        """Airborne UAVs whose energy no longer covers even the bare trip home (no reserve)."""
        out = []
        for u in fleet:
            if u.phase not in (Phase.COVERING, Phase.RETURNING, Phase.WAITING) or math.isnan(u.soc):
                continue
            if u.soc * self.plan.power.capacity_wh < self.return_plan(u, usv).energy_wh:
                out.append(u.id)
        return out

    def return_plan(self, u: UavStatus, usv: UsvState) -> ReturnPlan:
        """What flying home from where ``u`` is would take: to the meeting point, and down."""
        p = self.plan
        return plan_return(p.power, u.position, u.altitude, usv.position, usv.velocity, p.transit_speed, p.descent_rate)


class ScheduleScheduler(Scheduler):
    """``battery.policy: schedule``: the paper's scripted events.

    ``{at: T, leave: N}`` sends the N covering UAVs nearest to the USV (shortest trip; ties by
    id) at time T, or exactly the UAVs listed (``leave: [uav7, uav8]``). ``{at: T, return: N}``
    ends the charge of the N UAVs that have been on the USV longest and launches them; a UAV
    that has not landed yet by then is launched as soon as it has.
    """

    name = "schedule"

    def __init__(self, schedule: Sequence[object], plan: BasePlan | None = None) -> None:
        super().__init__(plan or BasePlan())
        self._events = sorted(schedule, key=lambda ev: ev.at)  # type: ignore[attr-defined]
        self._next = 0
        self._returns_owed = 0

    def idle(self, t: float, phases: AbstractSet[int]) -> bool:
        """No scripted event due, no charge to end (returns owed, and a UAV charging), nobody
        ready to launch or waiting to land; and nobody is ever critical."""
        due = self._next < len(self._events) and self._events[self._next].at <= t + 1e-9
        ending = bool(self._returns_owed) and Phase.CHARGING in phases
        return not due and not ending and Phase.READY not in phases and Phase.WAITING not in phases

    def departures(self, t: float, fleet: Sequence[UavStatus], usv: UsvState, why: dict[str, str]) -> list[str]:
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
                nearest = sorted(covering, key=lambda u: (float(np.linalg.norm(u.position - usv.position)), u.id))
                leave += [u.id for u in nearest[: event.leave]]
        return leave

    def charged(self, t: float, on_board: Sequence[UavStatus]) -> list[str]:
        """A charge ends when the schedule says: the N that have been on the USV longest."""
        if not self._returns_owed:
            return []
        done = [u.id for u in sorted(on_board, key=lambda u: (u.since, u.id))][: self._returns_owed]
        self._returns_owed -= len(done)
        return done

    def critical(self, fleet: Sequence[UavStatus], usv: UsvState) -> list[str]:
        return []  # scripted: the paper's UAVs do not run out


class SocScheduler(Scheduler):
    """``battery.policy: soc``: go home when the energy left is what the trip home needs.

    Departures, one rule after the other:

    - must: a covering UAV whose charge is down to what it needs to fly to the USV's meeting
      point (the intercept of a moving boat) and land, plus the reserve and a margin. The lowest
      goes first; others go only while ``min_airborne`` keep covering (a charged UAV is launched
      to relieve them first), unless their margin is gone too.
    - surplus: more cover than ``target_airborne``; the emptiest goes home to wait on the USV.
    - early: a pad would stand idle when it got there, so the emptiest UAV below ``early_soc``
      goes now: the pads keep charging, and the fleet's batteries spread out instead of running
      down together.

    Launches: the fullest charged UAVs, while fewer than ``target_airborne`` cover. A pad gives
    back a battery's worth of flight per charge time, so P pads sustain P x endurance / charge
    time UAVs in the air; ``target_airborne`` is that, rounded up (and at most the fleet). Above
    what the pads sustain the charged UAVs run out and the number flying settles by itself.
    """

    name = "soc"

    def __init__(
        self, plan: BasePlan, min_airborne: int = 1, early_soc: float = 0.6, target_airborne: int | None = None
    ) -> None:
        super().__init__(plan)
        self.early_soc = early_soc
        self.target_airborne = target_airborne if target_airborne is not None else sustained_airborne(plan)
        if min_airborne > self.target_airborne:  # relieving UAVs the pads cannot recharge only churns
            self.warnings.append(
                f"battery.min_airborne {min_airborne} is more than the pads sustain ({self.target_airborne}): "
                f"keeping {self.target_airborne}"
            )
            min_airborne = self.target_airborne
        self.min_airborne = min_airborne
        self._relay = False  # a UAV that should go home is held by min_airborne: launch one to relieve it

    def need_soc(self, u: UavStatus, usv: UsvState) -> float:
        """The charge ``u`` must have to leave now and land with the reserve and the margin."""
        p = self.plan
        return self.return_plan(u, usv).energy_wh / p.power.capacity_wh + p.reserve + p.margin

    def departures(self, t: float, fleet: Sequence[UavStatus], usv: UsvState, why: dict[str, str]) -> list[str]:
        p = self.plan
        covering = sorted(
            (u for u in fleet if u.phase == Phase.COVERING and not math.isnan(u.soc)), key=lambda u: (u.soc, u.id)
        )
        count = sum(1 for u in fleet if u.phase == Phase.COVERING)
        leave: list[str] = []
        self._relay = False
        for u in covering:  # the lowest first
            need = self.need_soc(u, usv)
            if u.soc > need:
                continue
            if count - 1 >= self.min_airborne or u.soc <= need - p.margin / 2:  # held no longer than half the margin
                leave.append(u.id)
                why[u.id] = f"must: {100 * u.soc:.0f}% left, home takes {100 * need:.0f}% with reserve and margin"
                count -= 1
            else:
                self._relay = True
        rest = [u for u in covering if u.id not in leave]
        if leave or not rest:
            return leave
        u = rest[0]  # the emptiest covering UAV: home early, or as surplus
        surplus = count > self.target_airborne
        if not surplus:
            if u.soc > self.early_soc or not self._pads_short(t, fleet, usv, covering):
                return leave
            arrival = t + self.return_plan(u, usv).flight_s
            if self._pad_wait(t, arrival, u, fleet, usv) > 0.0:
                return leave
        if count - 1 < self.min_airborne:
            self._relay = True
            return leave
        leave.append(u.id)
        why[u.id] = (
            f"surplus: {count} cover, the pads sustain {self.target_airborne}"
            if surplus
            else f"early: {100 * u.soc:.0f}% left and a pad will be free"
        )
        return leave

    def _pads_short(self, t: float, fleet: Sequence[UavStatus], usv: UsvState, covering: list[UavStatus]) -> bool:
        """Are the pads what limits the fleet: fewer than can fly are sustained, or, if every
        covering UAV came home only when it must, some would queue on board for a pad?"""
        if self.target_airborne < sum(1 for u in fleet if u.phase != Phase.DOWN):
            return True
        p = self.plan
        drain = 1.0 / p.power.endurance_s
        due = []
        for u in covering:
            need = self.need_soc(u, usv)
            home = self.return_plan(u, usv)
            leaves = t + max(0.0, u.soc - need) / drain
            due.append((leaves + home.flight_s, need - home.energy_wh / p.power.capacity_wh))
        queue = self._queue(t, fleet, usv) + sorted(due)
        return max(pad_waits(p.pads, t, queue, p.charge), default=0.0) > 0.0

    def _queue(self, t: float, fleet: Sequence[UavStatus], usv: UsvState) -> list[tuple[float, float]]:
        """(arrival, charge then) of the UAVs on board that still charge, then those heading home."""
        p = self.plan
        cap = p.power.capacity_wh
        on_board = sorted(_soc(v) for v in fleet if v.phase in (Phase.LANDING, Phase.CHARGING) and _soc(v) < p.full_soc)
        heading: list[tuple[float, float]] = []
        for v in fleet:
            if v.phase == Phase.WAITING:
                heading.append((t, _soc(v)))
            elif v.phase == Phase.RETURNING:
                home = self.return_plan(v, usv)
                heading.append((t + home.flight_s, max(0.0, _soc(v) - home.energy_wh / cap)))
        return [(t, soc) for soc in on_board] + sorted(heading)

    def _pad_wait(self, t: float, arrival: float, u: UavStatus, fleet: Sequence[UavStatus], usv: UsvState) -> float:
        """How long ``u``, arriving then, would wait on board for a pad: the UAVs on board that
        still charge go first, then those already heading home."""
        p = self.plan
        soc_then = max(0.0, _soc(u) - self.return_plan(u, usv).energy_wh / p.power.capacity_wh)
        return pad_waits(p.pads, t, [*self._queue(t, fleet, usv), (arrival, soc_then)], p.charge)[-1]

    def launches(
        self, t: float, fleet: Sequence[UavStatus], ready: Sequence[UavStatus], leaving: list[str]
    ) -> list[str]:
        """The fullest charged UAVs, while fewer than ``target_airborne`` cover (or climb to);
        one more when a UAV that should go home is held only by ``min_airborne``."""
        up = sum(1 for u in fleet if u.phase in (Phase.COVERING, Phase.LAUNCHING) and u.id not in leaving)
        out = [u.id for u in sorted(ready, key=lambda u: (-_soc(u), u.id))][: max(0, self.target_airborne - up)]
        if self._relay and not out and not any(u.phase == Phase.LAUNCHING for u in fleet):
            # A relief for the UAV held by min_airborne: the fullest on board, charged or not, if
            # it has enough to be worth flying (above early_soc it would not be sent home).
            on_board = [u for u in fleet if u.phase in (Phase.CHARGING, Phase.READY) and _soc(u) >= self.early_soc]
            if on_board:
                out.append(max(on_board, key=lambda u: (_soc(u), u.id)).id)
        return out


def sustained_airborne(plan: BasePlan) -> int:
    """How many UAVs the pads keep in the air: P x endurance / charge time, rounded up.

    A pad turns charge time into flight time at endurance / charge time (the reserve, on both
    sides, cancels); rounded up, the last UAV flies while there is a charged one to spare.
    """
    if plan.charge.swap_time_s is not None:
        flight = plan.power.endurance_s * (1.0 - plan.reserve)
        return max(1, math.ceil(plan.pads * flight / plan.charge.swap_time_s - 1e-9))
    return max(1, math.ceil(plan.pads * plan.power.endurance_s / plan.charge.charge_time_s - 1e-9))


class NaiveScheduler(Scheduler):
    """``battery.policy: naive``: leave at a fixed state of charge, fly to where the boat is now."""

    name = "naive"
    aim_at_intercept = False

    def __init__(self, plan: BasePlan, threshold: float = 0.3) -> None:
        super().__init__(plan)
        self.threshold = threshold

    def departures(self, t: float, fleet: Sequence[UavStatus], usv: UsvState, why: dict[str, str]) -> list[str]:
        leave = [u.id for u in fleet if u.phase == Phase.COVERING and u.soc <= self.threshold]
        why.update({uav: f"at {100 * self.threshold:.0f}%" for uav in leave})
        return leave


def _soc(u: UavStatus) -> float:
    return 1.0 if math.isnan(u.soc) else u.soc
