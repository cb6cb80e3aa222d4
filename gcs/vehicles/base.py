"""The one vehicle interface the fleet manager drives, whatever is behind it.

Two backends implement it: the kinematic mock (``gcs.vehicles.mock``) and MAVLink autopilots.
Positions and velocities are in the shared local ENU frame, metres and m/s, horizontal only;
each vehicle holds its own altitude.
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray


class Flight(enum.IntEnum):
    """Where a vehicle is in its own flight, as it reports it (integers, to sit in arrays)."""

    LANDED = 0
    TAKING_OFF = 1
    FLYING = 2  # airborne and accepting velocity setpoints
    LANDING = 3


class UavTelemetry(NamedTuple):
    """One vehicle's latest report."""

    id: str
    position: NDArray[np.float64]  # (2,) ENU m
    velocity: NDArray[np.float64]  # (2,) ENU m/s
    altitude: float  # m above the take-off surface
    flight: Flight
    battery: float = float("nan")  # state of charge, 0..1; NaN when unknown
    link_ok: bool = True
    mode: str = ""


@dataclass(slots=True)  # every tick: a frozen dataclass's __init__ costs twice as much; never changed
class FleetTelemetry:
    """Every vehicle's latest report at once, one row per vehicle in fleet-file order."""

    position: NDArray[np.float64]  # (n, 2)
    velocity: NDArray[np.float64]  # (n, 2)
    altitude: NDArray[np.float64]  # (n,)
    flight: NDArray[np.int_]  # (n,) Flight codes
    battery: NDArray[np.float64]  # (n,) NaN where unknown
    link_ok: NDArray[np.bool_]  # (n,)
    modes: tuple[str, ...] = ()  # (n,) the autopilot's flight mode names ("" for the mock)

    @classmethod
    def of(cls, reports: list[UavTelemetry]) -> FleetTelemetry:
        return cls(
            modes=tuple(r.mode for r in reports),
            position=np.array([r.position for r in reports], dtype=float).reshape(-1, 2),
            velocity=np.array([r.velocity for r in reports], dtype=float).reshape(-1, 2),
            altitude=np.array([r.altitude for r in reports], dtype=float),
            flight=np.array([int(r.flight) for r in reports], dtype=int),
            battery=np.array([r.battery for r in reports], dtype=float),
            link_ok=np.array([r.link_ok for r in reports], dtype=bool),
        )


@dataclass(slots=True)  # every tick, as FleetTelemetry
class UsvTelemetry:
    position: NDArray[np.float64]  # (2,) ENU m: the density's centre and the landing pad
    velocity: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))
    # False while a real boat's position is older than the link timeout: ``position`` is then
    # where it was last heard (velocity zero), and nobody lands on it.
    fresh: bool = True
    age_s: float = 0.0  # how old ``position`` is (0: the fleet file's boat, always now)


class Vehicle(ABC):
    """A UAV the fleet manager can command."""

    id: str

    @abstractmethod
    def telemetry(self) -> UavTelemetry:
        """The latest known state."""

    @abstractmethod
    def send_velocity(self, velocity: NDArray[np.float64]) -> None:
        """Fly at this horizontal ENU velocity (m/s), holding altitude, until the next command."""

    @abstractmethod
    def hold_altitude(self, altitude: float) -> None:
        """From now on, hold ``altitude`` metres under the velocity commands (a transit layer:
        docs/safety.md). A vehicle not flying under them keeps it for when it is."""

    @abstractmethod
    def land(self) -> None:
        """Land on the USV's pad (the USV is where the vehicle is told to be)."""

    @abstractmethod
    def land_here(self) -> None:
        """Land straight down where it is (it cannot make it to the USV)."""

    @abstractmethod
    def takeoff(self, altitude: float) -> None:
        """Take off from where it stands to ``altitude`` metres and hover there."""

    @abstractmethod
    def hold(self) -> None:
        """Stop and hold position (used on exit, interrupt or error)."""

    def track_pad(self, offset: NDArray[np.float64], relative_velocity: NDArray[np.float64]) -> None:  # noqa: B027
        """While landing: the UAV's offset from the pad and velocity relative to it (ENU).

        A vehicle that hands its last metres to the autopilot waits until it is over the pad and
        moving with it; one that lands on the pad by itself (the mock) needs nothing.
        """


class PreflightError(Exception):
    """Vehicles that never became ready to cover, with the reason each gave."""


class Backend(ABC):
    """A fleet of vehicles plus the USV, and the passage of time."""

    vehicles: dict[str, Vehicle]  # in fleet-file order
    mode: str  # "mock" or "mavlink": reported in the run summary, never branched on by the fleet
    late_ticks: int = 0  # ticks that began more than half a period late (a wall-clock backend)

    def telemetry(self) -> FleetTelemetry:
        """Every vehicle's latest report, in fleet-file order."""
        return FleetTelemetry.of([vehicle.telemetry() for vehicle in self.vehicles.values()])

    def send_velocities(self, uavs: Sequence[str], velocities: NDArray[np.float64]) -> None:
        """``send_velocity`` to each of ``uavs`` with its row of ``velocities`` (m, 2): the whole
        tick's setpoints in one call (a backend that can take them at once does)."""
        for uav, velocity in zip(uavs, velocities, strict=True):
            self.vehicles[uav].send_velocity(velocity)

    @abstractmethod
    def usv(self) -> UsvTelemetry:
        """The USV's latest state."""

    @abstractmethod
    def advance_to(self, t: float) -> None:
        """Let time run until mission time t (s): integrate the mock, or wait for the clock."""

    def next_tick(self, k: int) -> int:
        """The tick to run after tick k - 1: k, unless a wall clock has passed its deadline."""
        return k

    def drain_events(self) -> list[tuple[str, str, str]]:
        """What the vehicles said since the last call: (uav id, kind, detail); none by default."""
        return []

    def drain_final_events(self) -> list[tuple[str, str, str]]:
        """What is still to say when the mission ends (repeats counted and not yet said); none
        by default."""
        return []

    def drain_preflight_events(self) -> list[tuple[float, str, str, str]]:
        """What was said while getting ready: (t, uav id, kind, detail), t in seconds before the
        mission's start (negative); none by default."""
        return []

    def preflight(  # noqa: B027 (vehicles that start in the air need nothing)
        self,
        altitudes: dict[str, float],
        timeout_s: float,
        report: Callable[[str], None],
        stop: Callable[[], bool],
        show: Callable[[dict[str, str]], None] | None = None,
    ) -> None:
        """Bring every vehicle into the air, ready for velocity setpoints, before the mission.

        ``report`` takes a line per step; ``show``, if given, what each vehicle waits for."""

    def start_mission(self) -> None:  # noqa: B027
        """Mission time 0 is now."""

    def hold_all_and_wait(self) -> None:  # noqa: B027
        """After every vehicle was told to hold: wait briefly for them to acknowledge."""

    def link_report(self) -> dict[str, object] | None:
        """What the links dropped as not the fleet's (foreign system ids, other addresses,
        unsigned or wrongly signed messages, STATUSTEXT beyond its rate); None without links."""
        return None

    def close(self) -> None:  # noqa: B027 (a backend with nothing to release need not override it)
        """Release links and processes; vehicles have already been told to hold."""
