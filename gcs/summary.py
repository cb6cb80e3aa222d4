"""The run summary of CONTRACT.md, accumulated from per-tick samples.

A live run feeds each tick's samples to a ``RunMetrics``, which keeps running figures, not the
samples: its memory does not grow with the run (a watch of hours, docs/reliability.md).
``gcs inspect`` feeds it the ticks read back from a recording, so both print the same numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from gcs.battery import Phase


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
    altitude: NDArray[np.float64] | None = None  # m, for the separation
    phase: NDArray[np.int_] | None = None  # Phase codes, for the separation
    fence_out: NDArray[np.float64] | None = None  # m outside the fence's polygon, for the fence
    band_out: NDArray[np.float64] | None = None  # m outside the altitude band


ALTITUDE_GAP_M = 3.0  # two UAVs at least this far apart in altitude are apart, whatever the plane says
PHASES = len(Phase)
MAX_PHASED_UAVS = 64  # closest approaches per pair of phases up to this fleet size; per pair beyond
PAIR_INDEX: dict[int, tuple[NDArray[np.intp], NDArray[np.intp]]] = {}  # n -> np.triu_indices(n, 1)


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


def battery_summary(
    min_soc_airborne: float | None, n: int, events: list[dict[str, Any]], base: dict[str, Any] | None
) -> dict[str, Any]:
    """Lowest charge in the air, and the covering bound of the fleet's batteries and pads."""
    critical = sum(1 for e in events if e["kind"] == "battery_critical")
    out: dict[str, Any] = {"min_soc_airborne": min_soc_airborne, "critical": critical}
    if base:
        from gcs.battery.energy import covering_bound

        flight = base["capacity_wh"] * 3600.0 * (1.0 - base["reserve"]) / base["hover_w"]
        charge = base["swap_time_s"] if base.get("swap_time_s") else (1.0 - base["reserve"]) * base["charge_time_s"]
        transit = transit_time_s(events)
        out["policy"] = base["policy"]
        out["bound"] = {
            "flight_s": round(flight, 3),
            "charge_s": round(charge, 3),
            "transit_s": None if transit is None else round(transit, 3),
            "pads": base["pads"],
            "covering": round(covering_bound(n, flight, charge, transit or 0.0, base["pads"]), 4),
        }
    return out


@dataclass
class RunMetrics:
    """The summary's figures, accumulated tick by tick in memory that does not grow with the run
    (O(UAVs)): a live run feeds it as it flies, ``gcs inspect`` the ticks read back from a
    recording, so both print the same numbers from the same arithmetic.

    Settled errors: every tick at least settle_s after the start and after every change of the
    covering set, and for each UAV from its first arrival (within ``arrival_m`` of its
    centroid) on; a UAV that never arrives is never left out, so its settled errors are held
    aside (per UAV) until it arrives, when they are dropped, or the run ends, when they count."""

    settle_s: float
    dt: float
    arrival_m: float = 5.0
    ticks: int = 0
    _t0: float = 0.0
    _t_last: float = 0.0
    _gaps: int = 0
    _covering: NDArray[np.bool_] | None = None
    _last_change: float = -math.inf
    _arrival: NDArray[np.float64] | None = None  # (n,) first arrival, NaN: not yet
    _sq: float = 0.0  # sum of squared settled errors (of arrived UAVs), their count and largest
    _count: int = 0
    _max: float = -math.inf
    _held_sq: NDArray[np.float64] | None = None  # (n,) the same, of UAVs not arrived yet
    _held_count: NDArray[np.int64] | None = None
    _held_max: NDArray[np.float64] | None = None
    _final: float | None = None
    _separation: float = math.inf
    _airborne: list[float] = field(default_factory=lambda: [math.inf, -math.inf, 0.0])  # min, max, sum
    _cover: list[float] = field(default_factory=lambda: [math.inf, -math.inf, 0.0])
    _cost_sum: float = 0.0
    _cost_last: float = 0.0
    _command_max: float = -math.inf
    _outside: int = 0
    _low_soc: float = math.inf
    _n: int = 0
    min_separation_m: float = 5.0  # safety.min_separation_m: closer (and within ALTITUDE_GAP_M) is a breach
    _pair_best: NDArray[np.float64] | None = None  # (pairs, phase pairs) closest approach in the plane
    _breach_ticks: int = 0
    _fence_ticks: int = 0  # ticks with a UAV outside the fence's polygon, and the farthest out
    _fence_max: float = 0.0
    _band_ticks: int = 0  # the same for the altitude band
    _band_max: float = 0.0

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
        altitude: NDArray[np.float64] | None = None,
        phase: NDArray[np.int_] | None = None,
        fence_out: NDArray[np.float64] | None = None,
        band_out: NDArray[np.float64] | None = None,
    ) -> None:
        """One tick's figures; ``fence_out``/``band_out`` (n,): m outside the fence's polygon and
        altitude band (None: no fence)."""
        covering = np.asarray(covering, dtype=bool)
        n = covering.size
        if self.ticks == 0:
            self._t0, self._n = t, n
            self._arrival = np.full(n, np.nan)
            self._held_sq, self._held_count, self._held_max = np.zeros(n), np.zeros(n, np.int64), np.full(n, -np.inf)
        elif self.dt > 0:
            self._gaps += max(0, round((t - self._t_last) / self.dt) - 1)
        if self._covering is None or not np.array_equal(covering, self._covering):
            self._last_change = t
        self._covering = covering.copy()
        self.ticks += 1
        self._t_last = t

        err = np.where(covering, error, np.nan)
        arrival = self._arrival
        assert arrival is not None and self._held_sq is not None
        assert self._held_count is not None and self._held_max is not None
        newly = np.isnan(arrival) & (np.nan_to_num(err, nan=np.inf) <= self.arrival_m)
        if newly.any():  # what they were held for, before they arrived, does not count
            arrival[newly] = t
            self._held_sq[newly], self._held_count[newly], self._held_max[newly] = 0.0, 0, -np.inf
        finite = np.isfinite(err)
        if t - self._last_change >= self.settle_s - 1e-9:
            counted = finite & ~np.isnan(arrival)
            values = err[counted]
            if values.size:
                self._sq += float(np.dot(values, values))
                self._count += int(values.size)
                self._max = max(self._max, float(values.max()))
            held = finite & np.isnan(arrival)
            if held.any():
                self._held_sq[held] += err[held] ** 2
                self._held_count[held] += 1
                self._held_max[held] = np.maximum(self._held_max[held], err[held])
        self._final = float(err[finite].max()) if finite.any() else None

        if n >= 2 and int(covering.sum()) >= 2:
            self._separation = min(self._separation, min_pairwise_distance(np.asarray(position)[covering]))
        if n >= 2 and altitude is not None and phase is not None:
            self._add_pairs(np.asarray(position), np.asarray(airborne, dtype=bool), np.asarray(altitude), phase)
        for counts, value in ((self._airborne, float(np.sum(airborne))), (self._cover, float(covering.sum()))):
            counts[0], counts[1], counts[2] = min(counts[0], value), max(counts[1], value), counts[2] + value
        self._cost_sum += float(coverage_cost)
        self._cost_last = float(coverage_cost)
        if np.size(command_speed):
            self._command_max = max(self._command_max, float(np.max(command_speed)))
        self._outside += int(np.any(covering & ~np.asarray(inside, dtype=bool)))
        if fence_out is not None and np.size(fence_out):
            far = float(np.max(fence_out))
            self._fence_ticks += far > 0.0
            self._fence_max = max(self._fence_max, far)
        if band_out is not None and np.size(band_out):
            far = float(np.max(band_out))
            self._band_ticks += far > 0.0
            self._band_max = max(self._band_max, far)
        up = np.asarray(soc, dtype=float)[np.asarray(airborne, dtype=bool)]
        up = up[np.isfinite(up)]
        if up.size:
            self._low_soc = min(self._low_soc, float(up.min()))

    def _add_pairs(
        self, position: NDArray[np.float64], airborne: NDArray[np.bool_], altitude: NDArray[np.float64], phase: Any
    ) -> None:
        """Every airborne pair within ALTITUDE_GAP_M of each other's altitude: its distance in the
        plane, kept per pair of phases (the closest approach), and whether any is a breach."""
        n = position.shape[0]
        if n not in PAIR_INDEX:
            PAIR_INDEX[n] = np.triu_indices(n, 1)
        a, b = PAIR_INDEX[n]
        near = airborne[a] & airborne[b] & (np.abs(altitude[a] - altitude[b]) < ALTITUDE_GAP_M)
        if self._pair_best is None:
            self._pair_best = np.full((a.size, PHASES * PHASES if n <= MAX_PHASED_UAVS else 1), np.inf)
        if not near.any():
            return
        a, b = a[near], b[near]
        d = np.hypot(position[a, 0] - position[b, 0], position[a, 1] - position[b, 1])
        phase = np.clip(np.asarray(phase, dtype=np.int64), 0, PHASES - 1)
        combo = phase[a] * PHASES + phase[b] if self._pair_best.shape[1] > 1 else np.zeros(a.size, np.int64)
        where = (np.flatnonzero(near), combo)  # each pair once: plain indexing, not ufunc.at
        self._pair_best[where] = np.minimum(self._pair_best[where], d)
        self._breach_ticks += bool((d < self.min_separation_m).any())

    def separation(self, ids: list[str] | None = None) -> dict[str, Any]:
        """The summary's ``separation``: the closest approach of every pair of airborne UAVs in
        every pair of phases they met in (within ALTITUDE_GAP_M of altitude), and the ticks with a
        pair closer than ``min_separation_m``."""
        out: dict[str, Any] = {
            "min_separation_m": self.min_separation_m,
            "altitude_gap_m": ALTITUDE_GAP_M,
            "closest_m": None,
            "breach_ticks": self._breach_ticks,
            "pairs": {},
        }
        best = self._pair_best
        if best is None or not np.isfinite(best).any():
            return out
        out["closest_m"] = float(best[np.isfinite(best)].min())
        n = self._n
        names = ids if ids is not None and len(ids) == n else [f"uav{i + 1}" for i in range(n)]
        a, b = np.triu_indices(n, 1)
        labels = [p.label for p in Phase]
        for pair, combo in zip(*np.nonzero(np.isfinite(best)), strict=True):
            key = f"{names[a[pair]]}-{names[b[pair]]}"
            phases = f"{labels[combo // PHASES]}/{labels[combo % PHASES]}" if best.shape[1] > 1 else "any"
            out["pairs"].setdefault(key, {})[phases] = round(float(best[pair, combo]), 3)
        return out

    def fence(self, described: dict[str, Any] | None) -> dict[str, Any] | None:
        """The summary's ``fence``: what it was (None: off), and how long and how far any airborne
        UAV was outside its polygon or its altitude band."""
        if described is None:
            return None
        return {
            **described,
            "time_outside_s": round(self._fence_ticks * self.dt, 6),
            "max_outside_m": round(self._fence_max, 3),
            "time_outside_altitude_s": round(self._band_ticks * self.dt, 6),
            "max_outside_altitude_m": round(self._band_max, 3),
        }

    def summary(self, **meta: Any) -> dict[str, Any]:
        """The CONTRACT.md summary; ``meta`` supplies mode, controller, uavs, events, rrd, wall
        time, and the loop's pacing (late_ticks, skipped_ticks)."""
        ticks = self.ticks
        sq, count, largest = self._sq, self._count, self._max
        if ticks and self._held_count is not None and self._held_sq is not None and self._held_max is not None:
            never = np.isnan(self._arrival) & (self._held_count > 0)  # never arrived: never left out
            sq += float(self._held_sq[never].sum())
            count += int(self._held_count[never].sum())
            if never.any():
                largest = max(largest, float(self._held_max[never].max()))
        arrivals = self._arrival if self._arrival is not None else np.zeros(0)

        def counts(c: list[float]) -> dict[str, float | None]:
            if not ticks:  # no tick: not "none of them", but nothing known
                return {"min": None, "max": None, "mean": None}
            return {"min": int(c[0]), "max": int(c[1]), "mean": round(c[2] / ticks, 4)}

        events = meta.get("events", [])
        out: dict[str, Any] = {
            "mode": meta.get("mode"),
            "controller": meta.get("controller"),
            "sim_time_s": round(self._t_last - self._t0 + self.dt, 6) if ticks else 0.0,
            "wall_time_s": round(float(meta.get("wall_time_s", 0.0)), 3),
            "ticks": int(ticks),
            "uavs": meta.get("uavs"),
            "events": events,
            "tracking_error_m": {
                "final_max": self._final if ticks else None,  # None: nobody covered at the end
                "settled_max": largest if count else None,
                "settled_rms": math.sqrt(sq / count) if count else None,
                # when the last UAV first arrived at its centroid (None: some never did)
                "first_arrival_s": (
                    round(float(arrivals.max()), 6) if arrivals.size and np.isfinite(arrivals).all() else None
                ),
            },
            "airborne": counts(self._airborne),
            "covering": counts(self._cover),
            "coverage_cost": {
                "mean": self._cost_sum / ticks if ticks else None,
                "final": self._cost_last if ticks else None,
            },
            "min_separation_m": None if self._separation == math.inf else self._separation,
            "separation": self.separation(meta.get("ids")),
            "fence": self.fence(meta.get("fence")),
            "max_command_speed_mps": self._command_max if self._command_max > -math.inf else None,
            "time_outside_region_s": round(self._outside * self.dt, 6),
            # The loop's pacing (over MAVLink; 0 on the mock): ticks that began more than half a period
            # late, and ticks skipped because the loop was more than a period behind. Not given (a
            # summary recomputed from a recording's ticks): None for the first, the gaps in t for the second.
            "late_ticks": None if meta.get("late_ticks") is None else int(meta["late_ticks"]),
            "skipped_ticks": int(meta["skipped_ticks"]) if meta.get("skipped_ticks") is not None else self._gaps,
            "battery": battery_summary(
                self._low_soc if self._low_soc < math.inf else None, self._n, events, meta.get("battery_base")
            ),
            "rrd": meta.get("rrd"),
        }
        if meta.get("interrupted"):
            out["interrupted"] = True
        return out


def summarize(
    run: RunArrays, settle_s: float, dt: float, arrival_m: float = 5.0, min_separation_m: float = 5.0, **meta: Any
) -> dict[str, Any]:
    """The summary of a run's per-tick arrays (``gcs inspect``): fed to ``RunMetrics`` tick by
    tick, as the live run was, so that the numbers are the same to the last bit."""
    metrics = RunMetrics(settle_s=settle_s, dt=dt, arrival_m=arrival_m, min_separation_m=min_separation_m)
    for k in range(run.t.size):
        metrics.add(
            float(run.t[k]),
            run.covering[k],
            run.airborne[k],
            run.error[k],
            run.position[k],
            run.command_speed[k],
            run.inside[k],
            float(run.coverage_cost[k]),
            run.soc[k],
            None if run.altitude is None else run.altitude[k],
            None if run.phase is None else run.phase[k],
            None if run.fence_out is None else run.fence_out[k],
            None if run.band_out is None else run.band_out[k],
        )
    return metrics.summary(**meta)
