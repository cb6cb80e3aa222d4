"""What a tick says and sees: its ``Event``s and its ``TickRecord``, which the recording, the
summary and the live view read."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from gcs.coverage.voronoi import Region


@dataclass(frozen=True)
class Event:
    t: float
    uav: str
    kind: str
    detail: str = ""

    def as_dict(self) -> dict[str, object]:
        out: dict[str, object] = {"t": round(self.t, 6), "uav": self.uav, "kind": self.kind}
        if self.detail:
            out["detail"] = self.detail
        return out


@dataclass(slots=True)  # not frozen: its frozen __init__ was a fortieth of the tick; it is never changed
class TickRecord:
    """Everything one tick saw and did; arrays have one row per UAV, in fleet-file order."""

    t: float
    ids: list[str]
    phase: NDArray[np.int_]  # (n,) Phase codes
    position: NDArray[np.float64]  # (n, 2)
    altitude: NDArray[np.float64]  # (n,)
    airborne: NDArray[np.bool_]  # (n,) not on the ground
    covering: NDArray[np.bool_]  # (n,) in the tessellation this tick
    target: NDArray[np.float64]  # (n, 2) centroid or transit waypoint; NaN if not controlled
    error: NDArray[np.float64]  # (n,) |p - c| for covering UAVs; NaN otherwise
    command: NDArray[np.float64]  # (n, 2) velocity sent; zeros if none
    soc: NDArray[np.float64]  # (n,) state of charge, 0..1 (NaN: unknown)
    mass: NDArray[np.float64]  # (n,) m_i for covering UAVs; NaN otherwise
    inside: NDArray[np.bool_]  # (n,) inside D(t)
    region: Region  # D(t); as_geometry gives its polygon
    cell_a: NDArray[np.float64]  # (S, 2) every covering UAV's cell boundary as segments a -> b,
    cell_b: NDArray[np.float64]  # (S, 2) the cell on the left of each
    cell_owner: NDArray[np.intp]  # (S,) the row (fleet-file order) of the UAV whose cell it bounds
    usv: NDArray[np.float64]  # (2,)
    coverage_cost: float
    events: list[Event] = field(default_factory=list)
    cvt_s: float = 0.0  # wall time of the coverage step
    tick_s: float = 0.0  # wall time of the whole tick (telemetry to setpoints)
    started: float = 0.0  # when the tick began (time.perf_counter): successive ones give the period
    link_ok: NDArray[np.bool_] | None = None  # (n,) heard within the link timeout
    modes: tuple[str, ...] = ()  # (n,) the autopilots' flight modes (MAVLink; empty on the mock)
    fence_out: NDArray[np.float64] | None = None  # (n,) m outside the fence's polygon (0: inside, or on the ground)
    band_out: NDArray[np.float64] | None = None  # (n,) m outside its altitude band (0: within, or not held to it)
