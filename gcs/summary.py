"""The run summary of CONTRACT.md, computed from per-tick samples.

A live run appends each tick's samples to a ``RunMetrics``; ``gcs inspect`` fills one from the
arrays read back from a recording. Both compute the summary with the same vectorised function,
``summarize``, so they print the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree


@lru_cache(maxsize=65)
def _pairs(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    return np.triu_indices(n, 1)


def min_pairwise_distance(points: NDArray[np.float64]) -> float:
    """The smallest distance between two of the points (inf for fewer than two)."""
    if points.shape[0] < 2:
        return float("inf")
    if points.shape[0] <= 64:
        i, j = _pairs(points.shape[0])
        gap = points[i] - points[j]
        return float(np.sqrt(np.min(gap[:, 0] ** 2 + gap[:, 1] ** 2)))
    distance, _ = cKDTree(points).query(points, k=2)
    return float(distance[:, 1].min())


def min_covering_separation(position: NDArray[np.float64], covering: NDArray[np.bool_]) -> float:
    """Smallest horizontal distance between two covering UAVs over all ticks: (ticks, n, 2)."""
    n = position.shape[1] if position.ndim == 3 else 0
    if n < 2 or position.shape[0] == 0:
        return float("inf")
    if n <= 64:
        i, j = _pairs(n)
        gap = position[:, i, :] - position[:, j, :]
        d2 = np.where(covering[:, i] & covering[:, j], gap[..., 0] ** 2 + gap[..., 1] ** 2, np.inf)
        return float(np.sqrt(d2.min()))
    rows = np.flatnonzero(covering.sum(axis=1) >= 2)
    return min((min_pairwise_distance(position[r][covering[r]]) for r in rows), default=float("inf"))


@dataclass(frozen=True)
class RunArrays:
    """Per-tick samples of a run: (ticks,) or (ticks, n) arrays, n UAVs in fleet-file order."""

    t: NDArray[np.float64]
    covering: NDArray[np.bool_]
    airborne: NDArray[np.bool_]
    error: NDArray[np.float64]  # |p - c|, NaN where not covering
    position: NDArray[np.float64]  # (ticks, n, 2)
    command_speed: NDArray[np.float64]
    inside: NDArray[np.bool_]
    coverage_cost: NDArray[np.float64]  # (ticks,)
    soc: NDArray[np.float64]  # state of charge, 0..1, NaN where unknown


def transit_time_s(events: list[dict[str, Any]]) -> float | None:
    """Mean time a battery cycle spends in transit: leave -> landed, plus launch -> rejoin."""
    out: dict[str, float] = {}
    legs: list[float] = []
    for e in events:
        kind, uav = e["kind"], e["uav"]
        if kind in ("leave", "launch"):
            out[uav] = e["t"]
        elif kind in ("landed", "rejoin") and uav in out:
            legs.append(e["t"] - out.pop(uav))
    cycles = len(legs) / 2
    return sum(legs) / cycles if cycles >= 1 else None


def battery_summary(run: RunArrays, events: list[dict[str, Any]], base: dict[str, Any] | None) -> dict[str, Any]:
    """Lowest charge in the air, and the covering bound of the fleet's batteries and pads."""
    airborne_soc = np.where(run.airborne, run.soc, np.nan)
    low = float(np.nanmin(airborne_soc)) if np.isfinite(airborne_soc).any() else None
    critical = sum(1 for e in events if e["kind"] == "battery_critical")
    out: dict[str, Any] = {"min_soc_airborne": low, "critical": critical}
    if base:
        from gcs.battery.energy import covering_bound

        flight = base["capacity_wh"] * 3600.0 * (1.0 - base["reserve"]) / base["hover_w"]
        charge = base["swap_time_s"] if base.get("swap_time_s") else (1.0 - base["reserve"]) * base["charge_time_s"]
        transit = transit_time_s(events)
        n = run.covering.shape[1] if run.covering.ndim == 2 else 0
        out["policy"] = base["policy"]
        out["bound"] = {
            "flight_s": round(flight, 3),
            "charge_s": round(charge, 3),
            "transit_s": None if transit is None else round(transit, 3),
            "pads": base["pads"],
            "covering": round(covering_bound(n, flight, charge, transit or 0.0, base["pads"]), 4),
        }
    return out


def settled_mask(t: NDArray[np.float64], covering: NDArray[np.bool_], settle_s: float) -> NDArray[np.bool_]:
    """Ticks at least settle_s after the start and after every change of the covering set."""
    if t.size == 0:
        return np.zeros(0, dtype=bool)
    changed = np.zeros(t.size, dtype=bool)
    changed[0] = True
    changed[1:] = np.any(covering[1:] != covering[:-1], axis=1)
    last_change = np.maximum.accumulate(np.where(changed, t, -np.inf))
    return t - last_change >= settle_s - 1e-9


def first_arrivals(t: NDArray[np.float64], error: NDArray[np.float64], arrival_m: float) -> NDArray[np.float64]:
    """When each UAV first came within ``arrival_m`` of its centroid (n,); NaN: it never did."""
    close = np.nan_to_num(error, nan=np.inf) <= arrival_m
    first = np.argmax(close, axis=0) if close.size else np.zeros(error.shape[1] if error.ndim == 2 else 0, int)
    return np.where(close.any(axis=0), t[first] if t.size else np.nan, np.nan)


def arrived_mask(t: NDArray[np.float64], error: NDArray[np.float64], arrival_m: float) -> NDArray[np.bool_]:
    """(ticks, n): from each UAV's first arrival on. Before it, a UAV is on its way from wherever
    it started (SITL: its home, maybe far away), which says nothing of how well it tracks; a UAV
    that never arrives is never left out."""
    arrived = first_arrivals(t, error, arrival_m)
    return t[:, None] >= np.nan_to_num(arrived, nan=-np.inf)[None, :]


def skipped_in(t: NDArray[np.float64], dt: float) -> int:
    """Ticks missing between the recorded ones (a loop that skipped ticks to stay on time)."""
    if t.size < 2:
        return 0
    gaps = np.rint(np.diff(np.sort(t)) / dt).astype(np.int64) - 1
    return int(gaps[gaps > 0].sum())


def summarize(run: RunArrays, settle_s: float, dt: float, arrival_m: float = 5.0, **meta: Any) -> dict[str, Any]:
    """The CONTRACT.md summary; ``meta`` supplies mode, controller, uavs, events, rrd, wall time,
    and the loop's pacing (late_ticks, skipped_ticks).

    Settled: every tick at least settle_s after the start and after every change of the covering
    set, and for each UAV after its first arrival (within ``arrival_m`` of its centroid)."""
    ticks = run.t.size
    if ticks == 0:  # stopped before the mission began: every per-tick array is empty
        n = int(meta.get("uavs") or 0)
        empty_b, empty_f = np.zeros((0, n), dtype=bool), np.zeros((0, n))
        run = RunArrays(run.t, empty_b, empty_b, empty_f, np.zeros((0, n, 2)), empty_f, empty_b, np.zeros(0), empty_f)
    err = np.where(run.covering, run.error, np.nan)
    settled = settled_mask(run.t, run.covering, settle_s)[:, None] & arrived_mask(run.t, err, arrival_m)
    arrivals = first_arrivals(run.t, err, arrival_m)
    settled_err = err[settled]
    settled_err = settled_err[np.isfinite(settled_err)]
    final = err[-1][np.isfinite(err[-1])] if ticks else np.zeros(0)

    separation = min_covering_separation(run.position, run.covering)

    def counts(values: NDArray[np.int_]) -> dict[str, float | None]:
        if not values.size:  # no tick: not "none of them", but nothing known
            return {"min": None, "max": None, "mean": None}
        return {"min": int(values.min()), "max": int(values.max()), "mean": round(float(values.mean()), 4)}

    outside_ticks = int(np.sum(np.any(run.covering & ~run.inside, axis=1))) if ticks else 0
    out: dict[str, Any] = {
        "mode": meta.get("mode"),
        "controller": meta.get("controller"),
        "sim_time_s": round(float(run.t[-1] - run.t[0] + dt), 6) if ticks else 0.0,
        "wall_time_s": round(float(meta.get("wall_time_s", 0.0)), 3),
        "ticks": int(ticks),
        "uavs": meta.get("uavs"),
        "events": meta.get("events", []),
        "tracking_error_m": {
            "final_max": float(final.max()) if final.size else None,  # None: nobody covered at the end
            "settled_max": float(settled_err.max()) if settled_err.size else None,
            "settled_rms": float(np.sqrt(np.mean(settled_err**2))) if settled_err.size else None,
            # when the last UAV first arrived at its centroid (None: some never did)
            "first_arrival_s": (
                round(float(arrivals.max()), 6) if arrivals.size and np.isfinite(arrivals).all() else None
            ),
        },
        "airborne": counts(run.airborne.sum(axis=1)),
        "covering": counts(run.covering.sum(axis=1)),
        "coverage_cost": {
            "mean": float(run.coverage_cost.mean()) if ticks else None,
            "final": float(run.coverage_cost[-1]) if ticks else None,
        },
        "min_separation_m": None if separation == float("inf") else separation,
        "max_command_speed_mps": float(run.command_speed.max()) if run.command_speed.size else None,
        "time_outside_region_s": round(outside_ticks * dt, 6),
        # The loop's pacing (over MAVLink; 0 on the mock): ticks that began more than half a period
        # late, and ticks skipped because the loop was more than a period behind. Not given (a
        # summary recomputed from a recording's ticks): None for the first, the gaps in t for the second.
        "late_ticks": None if meta.get("late_ticks") is None else int(meta["late_ticks"]),
        "skipped_ticks": int(meta["skipped_ticks"]) if meta.get("skipped_ticks") is not None else skipped_in(run.t, dt),
        "battery": battery_summary(run, meta.get("events", []), meta.get("battery_base")),
        "rrd": meta.get("rrd"),
    }
    if meta.get("interrupted"):
        out["interrupted"] = True
    return out


@dataclass
class RunMetrics:
    """Collects a live run's samples tick by tick (cheap appends) for ``summarize``."""

    settle_s: float
    dt: float
    arrival_m: float = 5.0
    _rows: dict[str, list[Any]] = field(default_factory=lambda: {name: [] for name in RunArrays.__dataclass_fields__})

    @property
    def ticks(self) -> int:
        return len(self._rows["t"])

    def add(
        self,
        t: float,
        covering: NDArray[np.bool_],
        airborne: NDArray[np.bool_],
        error: NDArray[np.float64],
        position: NDArray[np.float64],
        command_speed: NDArray[np.float64],
        inside: NDArray[np.bool_],
        coverage_cost: float,
        soc: NDArray[np.float64],
    ) -> None:
        rows = self._rows
        rows["t"].append(t)
        rows["covering"].append(covering)
        rows["airborne"].append(airborne)
        rows["error"].append(error)
        rows["position"].append(position)
        rows["command_speed"].append(command_speed)
        rows["inside"].append(inside)
        rows["coverage_cost"].append(coverage_cost)
        rows["soc"].append(soc)

    def arrays(self) -> RunArrays:
        return RunArrays(**{name: np.array(values) for name, values in self._rows.items()})

    def summary(self, **meta: Any) -> dict[str, Any]:
        return summarize(self.arrays(), self.settle_s, self.dt, self.arrival_m, **meta)
