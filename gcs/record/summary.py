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
from gcs.safety import BREACH_GAP_M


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


def _in_order(total: float, terms: NDArray[np.float64]) -> float:
    """``total`` plus the terms one by one, as a tick-by-tick sum would round (cumsum is sequential)."""
    return float(np.cumsum(np.concatenate(([total], terms)))[-1])


def _top(values: NDArray[np.float64]) -> float:
    """The largest of (ticks, m) values, a tick with a NaN left out whole (-inf: none), as
    ``max(figure, float(np.max(row)))`` tick by tick has it."""
    per = values.max(axis=1)
    per = per[~np.isnan(per)]
    return float(per.max()) if per.size else -math.inf


def _closest_covering(position: NDArray[np.float64], covering: NDArray[np.bool_]) -> float:
    """The smallest ``min_pairwise_distance`` among the covering UAVs over (ticks, n) rows; a tick
    with a NaN distance counts for nothing, as ``min(figure, nan)`` tick by tick has it (inf: none)."""
    ticks, n = covering.shape
    if n > 64:  # min_pairwise_distance's k-d tree, tick by tick
        out = math.inf
        for row in range(ticks):
            if int(covering[row].sum()) >= 2:
                out = min(out, min_pairwise_distance(position[row][covering[row]]))
        return out
    a, b = _pairs(n)
    out = math.inf
    step = max(1, PAIR_CHUNK // a.size)
    for lo in range(0, ticks, step):
        p, c = position[lo : lo + step], covering[lo : lo + step]
        gap_x, gap_y = p[:, a, 0] - p[:, b, 0], p[:, a, 1] - p[:, b, 1]
        per = np.where(c[:, a] & c[:, b], gap_x**2 + gap_y**2, np.inf).min(axis=1)
        per = per[~np.isnan(per)]
        if per.size:
            out = min(out, float(np.sqrt(per.min())))
    return out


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


BLOCK_TICKS = 256  # ticks buffered before they are folded into the figures (fewer for large fleets)
BLOCK_SAMPLES = 1 << 14  # at most about this many (tick, UAV) samples a block
PAIR_CHUNK = 1 << 16  # (tick, pair) samples folded at a time: the fold's scratch stays small


class _Block:
    """Up to ``rows`` ticks' inputs, copied in (callers may reuse their arrays), for one fold."""

    def __init__(self, n: int) -> None:
        rows = max(1, min(BLOCK_TICKS, BLOCK_SAMPLES // max(n, 1)))
        self.rows, self.k = rows, 0
        self.t = np.empty(rows)
        self.covering, self.airborne, self.inside = (np.empty((rows, n), bool) for _ in range(3))
        self.error, self.command_speed, self.soc = (np.empty((rows, n)) for _ in range(3))
        self.position = np.empty((rows, n, 2))
        self.altitude, self.fence_out, self.band_out = (np.empty((rows, n)) for _ in range(3))
        self.phase = np.empty((rows, n), np.int64)
        self.given = (False, False, False)  # these rows have (altitude and phase, fence_out, band_out)


@dataclass
class RunMetrics:
    """The summary's figures, accumulated tick by tick in memory that does not grow with the run
    (O(UAVs x block)): a live run feeds it as it flies, ``gcs inspect`` the ticks read back from
    a recording, so both print the same numbers from the same arithmetic.

    ``add`` only copies a tick's inputs into a block of up to BLOCK_TICKS ticks; a full block, and
    any read of the figures, folds the block into them with whole-block numpy (the per-tick
    arithmetic of each figure, in tick order: the figures do not depend on where blocks end).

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
    _covering: NDArray[np.bool_] | None = None  # the covering set of the last folded tick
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
    min_separation_m: float = 5.0  # safety.min_separation_m: closer (and within BREACH_GAP_M) is a breach
    _pair_best: NDArray[np.float64] | None = None  # (pairs, phase pairs) closest approach in the plane
    _breach_ticks: int = 0
    _fence_ticks: int = 0  # ticks with a UAV outside the fence's polygon, and the farthest out
    _fence_max: float = 0.0
    _band_ticks: int = 0  # the same for the altitude band
    _band_max: float = 0.0
    _block: _Block | None = field(default=None, repr=False)  # the ticks not folded yet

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
        """One tick's figures: (n,) arrays (``position`` (n, 2)), n fixed by the first tick;
        ``fence_out``/``band_out``: m outside the fence's polygon and altitude band (None: no
        fence)."""
        block = self._block
        if block is None:
            n = np.asarray(covering, dtype=bool).size
            self._t0, self._n = t, n
            self._arrival = np.full(n, np.nan)
            self._held_sq, self._held_count, self._held_max = np.zeros(n), np.zeros(n, np.int64), np.full(n, -np.inf)
            block = self._block = _Block(n)
        elif self.dt > 0:
            self._gaps += max(0, round((t - self._t_last) / self.dt) - 1)
        given = (altitude is not None and phase is not None, fence_out is not None, band_out is not None)
        if given != block.given:  # a block's rows all have the same optional inputs
            self._fold()
            block.given = given
        k = block.k
        block.t[k] = t
        block.covering[k] = covering
        block.airborne[k] = airborne
        block.error[k] = error
        block.position[k] = position
        block.command_speed[k] = command_speed
        block.inside[k] = inside
        block.soc[k] = soc
        if given[0]:
            block.altitude[k], block.phase[k] = altitude, phase
        if given[1]:
            block.fence_out[k] = fence_out
        if given[2]:
            block.band_out[k] = band_out
        block.k = k + 1
        self.ticks += 1
        self._t_last = t
        self._cost_sum += float(coverage_cost)
        self._cost_last = float(coverage_cost)
        if block.k == block.rows:
            self._fold()

    def _fold(self) -> None:
        """The buffered ticks into the figures, each figure as its tick-by-tick rule would have it."""
        block = self._block
        if block is None or block.k == 0:
            return
        k, n = block.k, self._n
        block.k = 0
        t, covering, airborne = block.t[:k], block.covering[:k], block.airborne[:k]
        position = block.position[:k]

        # The settle window restarts at every tick whose covering set differs from the one before.
        changed = np.empty(k, bool)
        changed[0] = self._covering is None or not np.array_equal(covering[0], self._covering)
        changed[1:] = (covering[1:] != covering[:-1]).any(axis=1)
        at = np.where(changed, np.arange(k), -1)
        np.maximum.accumulate(at, out=at)
        since = np.where(at >= 0, t[at], self._last_change)
        settled = (t - since >= self.settle_s - 1e-9)[:, None]
        self._last_change = float(since[-1])
        self._covering = covering[-1].copy()

        err = np.where(covering, block.error[:k], np.nan)
        finite = np.isfinite(err)
        arrival = self._arrival
        assert arrival is not None and self._held_sq is not None
        assert self._held_count is not None and self._held_max is not None
        waiting = np.isnan(arrival)
        reach = waiting & (np.nan_to_num(err, nan=np.inf) <= self.arrival_m)
        newly = reach.any(axis=0)
        first = np.argmax(reach, axis=0)  # the tick of a UAV's arrival in this block
        arrival[newly] = t[first[newly]]
        arrived = ~waiting | (newly & (np.arange(k)[:, None] >= first))
        counted = finite & arrived & settled
        if counted.any():
            values = np.where(counted, err, 0.0)
            self._sq = _in_order(self._sq, np.einsum("ij,ij->i", values, values))
            self._count += int(counted.sum())
            self._max = max(self._max, float(err[counted].max()))
        held = finite & ~arrived & settled
        if held.any():
            squares = np.where(held, err, 0.0) ** 2
            self._held_sq = np.cumsum(np.vstack([self._held_sq, squares]), axis=0)[-1]  # in tick order
            self._held_count += held.sum(axis=0)
            self._held_max = np.maximum(self._held_max, np.where(held, err, -np.inf).max(axis=0))
        # what they were held for, before they arrived, does not count
        self._held_sq[newly], self._held_count[newly], self._held_max[newly] = 0.0, 0, -np.inf
        self._final = float(err[-1][finite[-1]].max()) if finite[-1].any() else None

        if n >= 2:
            self._separation = min(self._separation, _closest_covering(position, covering))
        if n >= 2 and block.given[0]:
            self._add_pairs(position, airborne, block.altitude[:k], block.phase[:k])
        for counts, per in ((self._airborne, airborne.sum(axis=1)), (self._cover, covering.sum(axis=1))):
            counts[0], counts[1] = min(counts[0], float(per.min())), max(counts[1], float(per.max()))
            counts[2] += float(per.sum())
        self._outside += int((covering & ~block.inside[:k]).any(axis=1).sum())
        if n == 0:  # the rest are maxima over UAVs
            return
        self._command_max = max(self._command_max, _top(block.command_speed[:k]))
        if block.given[1]:
            self._fence_ticks += int((block.fence_out[:k].max(axis=1) > 0.0).sum())
            self._fence_max = max(self._fence_max, _top(block.fence_out[:k]))
        if block.given[2]:
            self._band_ticks += int((block.band_out[:k].max(axis=1) > 0.0).sum())
            self._band_max = max(self._band_max, _top(block.band_out[:k]))
        soc = block.soc[:k]
        self._low_soc = min(self._low_soc, float(np.where(airborne & np.isfinite(soc), soc, np.inf).min()))

    def _add_pairs(
        self,
        position: NDArray[np.float64],
        airborne: NDArray[np.bool_],
        altitude: NDArray[np.float64],
        phase: NDArray[np.int64],
    ) -> None:
        """Every airborne pair within BREACH_GAP_M of each other's altitude, over (ticks, n)
        rows: its distance in the plane, kept per pair of phases (the closest approach), and the
        ticks with any a breach."""
        ticks, n = airborne.shape
        if n not in PAIR_INDEX:
            PAIR_INDEX[n] = np.triu_indices(n, 1)
        a, b = PAIR_INDEX[n]
        if self._pair_best is None:
            self._pair_best = np.full((a.size, PHASES * PHASES if n <= MAX_PHASED_UAVS else 1), np.inf)
        best, phased = self._pair_best, self._pair_best.shape[1] > 1
        step = max(1, PAIR_CHUNK // a.size)
        for lo in range(0, ticks, step):
            up, alt = airborne[lo : lo + step], altitude[lo : lo + step]
            near = up[:, a] & up[:, b] & (np.abs(alt[:, a] - alt[:, b]) < BREACH_GAP_M)
            row, pair = np.nonzero(near)
            if not row.size:
                continue
            i, j, p = a[pair], b[pair], position[lo : lo + step]
            d = np.hypot(p[row, i, 0] - p[row, j, 0], p[row, i, 1] - p[row, j, 1])
            if phased:
                codes = np.clip(phase[lo : lo + step], 0, PHASES - 1)
                combo = codes[row, i] * PHASES + codes[row, j]
            else:
                combo = np.zeros(pair.size, np.int64)
            np.minimum.at(best, (pair, combo), d)  # a NaN distance sticks, as np.minimum has it
            self._breach_ticks += np.unique(row[d < self.min_separation_m]).size

    def separation(self, ids: list[str] | None = None) -> dict[str, Any]:
        """The summary's ``separation``: the closest approach of every pair of airborne UAVs in
        every pair of phases they met in (within BREACH_GAP_M of altitude), and the ticks with a
        pair closer than ``min_separation_m``."""
        self._fold()
        out: dict[str, Any] = {
            "min_separation_m": self.min_separation_m,
            "altitude_gap_m": BREACH_GAP_M,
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
        self._fold()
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
        self._fold()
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


def _span(counts: dict[str, Any]) -> str:
    return "none (no tick)" if counts["min"] is None else f"{counts['min']}..{counts['max']}"


def format_summary(summary: dict[str, Any]) -> str:
    """The one-screen summary printed at the end of a run (and by ``gcs inspect``)."""
    te = summary["tracking_error_m"]

    def m(value: float | None, unit: str = " m") -> str:
        return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.4f}{unit}"

    air, cover, cost = summary["airborne"], summary["covering"], summary["coverage_cost"]
    speedup = summary["sim_time_s"] / max(summary["wall_time_s"], 1e-9)
    lines = [
        f"gcs run: {summary['mode']}, controller {summary['controller']}, {summary['uavs']} UAVs"
        + ("  [interrupted]" if summary.get("interrupted") else ""),
        f"  simulated {summary['sim_time_s']:.1f} s in {summary['wall_time_s']:.2f} s wall"
        f" ({speedup:.0f}x real time), {summary['ticks']} ticks",
        f"  tracking error  settled rms {m(te['settled_rms'])}   settled max {m(te['settled_max'])}"
        f"   final max {m(te['final_max'])}"
        + (f"   first arrival {te['first_arrival_s']:.1f} s" if te.get("first_arrival_s") is not None else ""),
        f"  airborne        {_span(air)}   covering {_span(cover)}"
        + (f" (mean {cover['mean']:.2f})" if cover["mean"] is not None else ""),
        f"  coverage cost   mean {m(cost['mean'], '')}   final {m(cost['final'], ' m^2')}",
        f"  min separation  {m(summary['min_separation_m'])}"
        f"   max command {m(summary['max_command_speed_mps'], ' m/s')}"
        f"   outside region {summary['time_outside_region_s']:.2f} s",
    ]
    battery = summary.get("battery") or {}
    bound = battery.get("bound")
    if bound and battery.get("policy") != "schedule" and cover["mean"] is not None:
        low = battery.get("min_soc_airborne")
        ratio = cover["mean"] / bound["covering"] if bound["covering"] else float("nan")
        lines.append(
            f"  battery         {battery['policy']}: covering mean {cover['mean']:.2f} of bound"
            f" {bound['covering']:.2f} ({100 * ratio:.0f}%)"
            f"   lowest in air {'n/a' if low is None else f'{100 * low:.0f}%'}   critical {battery['critical']}"
        )
    late, skipped = summary.get("late_ticks"), summary.get("skipped_ticks")
    if late or skipped:  # the loop did not keep its period (only over MAVLink)
        lines.append(
            f"  pacing          late ticks {'n/a' if late is None else late} (over half a period)"
            f"   skipped ticks {skipped or 0} (to end on time)"
        )
    kinds: dict[str, int] = {}
    for event in summary["events"]:
        kinds[event["kind"]] = kinds.get(event["kind"], 0) + 1
    if kinds:
        lines.append("  events          " + ", ".join(f"{k} x{v}" for k, v in kinds.items()))
    lines.append(f"  recording       {summary['rrd']}")
    return "\n".join(lines)
