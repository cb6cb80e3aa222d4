"""RunMetrics buffers ticks in blocks and folds a block at once: the figures are still those of
its tick-by-tick rules, whichever tick a block ends at."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from gcs.battery import Phase
from gcs.record.summary import BLOCK_TICKS, BREACH_GAP_M, PHASES, RunMetrics

DT = 0.1


def feed(ticks: list[tuple[Any, ...]], read_at: frozenset[int] = frozenset(), **kw: Any) -> dict[str, Any]:
    metrics = RunMetrics(**kw)
    for k, tick in enumerate(ticks):
        metrics.add(*tick)
        if k in read_at:
            metrics.summary()  # a read folds the block so far
    return metrics.summary(fence={}, ids=[f"u{i}" for i in range(len(ticks[0][1]))])


def test_a_settle_window_restarts_in_the_middle_of_a_block():
    """Two UAVs at 1 m and 3 m; the second stops covering in the first block and covers again in
    the second: each change opens a new 1 s (10 tick) window."""
    off, on = BLOCK_TICKS // 2, BLOCK_TICKS + BLOCK_TICKS // 4  # both inside a block
    total = 2 * BLOCK_TICKS + 100
    ticks = []
    for k in range(total):
        covering = np.array([True, not off <= k < on])
        error = np.where(covering, [1.0, 3.0], np.nan)
        up = np.ones(2, bool)
        ticks.append((k * DT, covering, up, error, np.array([[0.0, 0.0], [50.0, 0.0]]), np.ones(2), up, 0.0, up * 1.0))
    te = feed(ticks, settle_s=1.0, dt=DT)["tracking_error_m"]
    both = (off - 10) + (total - on - 10)  # ticks with both counted
    alone = on - off - 10  # ticks with the first alone
    assert te["settled_rms"] == pytest.approx(math.sqrt((both * 10.0 + alone * 1.0) / (2 * both + alone)), rel=1e-12)
    assert te["settled_max"] == 3.0
    assert te["final_max"] == 3.0


def random_run(seed: int = 7, n: int = 5, ticks: int = 3 * BLOCK_TICKS + 132) -> list[tuple[Any, ...]]:
    """Covering changes inside blocks, late and never arrivals, NaN errors and charges, altitudes
    at, inside and beyond the gap, phases out of range, skipped ticks, and a fence that comes
    on in the middle of a block."""
    rng = np.random.default_rng(seed)
    toggles = {37: 4, 130: 1, 300: 1, 301: 0, BLOCK_TICKS * 2 + 77: 0, 700: 3}  # tick: the UAV that joins or leaves
    covering = np.ones(n, bool)
    covering[4] = False
    arrive = np.array([0.0, 40.0, math.inf, 60.0, 0.0])  # s; the third never comes within 5 m
    position = rng.uniform(0, 20, (n, 2))
    phase = rng.integers(-1, PHASES + 1, n)
    out, t = [], 0.0
    for k in range(ticks):
        t += DT * (3 if k in (90, 400) else 1)  # two ticks skipped, twice
        if k in toggles:
            covering = covering.copy()
            covering[toggles[k]] ^= True
        if rng.random() < 0.02:
            phase = phase.copy()
            phase[rng.integers(n)] = rng.integers(-1, PHASES + 1)
        position = position + rng.normal(0, 0.3, (n, 2))
        error = np.where(t < arrive, 30.0 - 0.2 * np.minimum(t, 100.0), 0.0) + rng.uniform(0, 2, n)
        error[2] = rng.uniform(6, 12)
        error = np.where(covering & (rng.random(n) > 0.02), error, np.nan)
        airborne = covering | (rng.random(n) < 0.5)
        altitude = 10.0 + 0.5 * rng.integers(0, 10, n)  # some pairs exactly BREACH_GAP_M apart
        soc = rng.uniform(0.2, 1.0, n)
        soc[rng.random(n) < 0.1] = np.nan
        fence = np.where(rng.random(n) < 0.05, rng.uniform(0, 3, n), 0.0) if k >= 450 else None
        band = np.where(rng.random(n) < 0.03, rng.uniform(0, 1, n), 0.0)
        speed, inside = rng.uniform(0, 5, n), rng.random(n) < 0.97
        tick = (t, covering.copy(), airborne, error, position, speed, inside, rng.normal(5, 1), soc)
        out.append((*tick, altitude, phase.copy(), fence, band))
    return out


def per_tick(ticks: list[tuple[Any, ...]], settle_s: float, arrival_m: float, min_separation_m: float) -> dict:
    """The figures by the rules of RunMetrics, one tick and one UAV at a time."""
    n = len(ticks[0][1])
    arrival: list[float | None] = [None] * n
    held = [[0.0, 0, -math.inf] for _ in range(n)]  # sum of squares, count, max
    sq, count, largest = 0.0, 0, -math.inf
    last_covering, since = None, 0.0
    closest, pairs, breaches, gaps = math.inf, {}, 0, 0
    fence_ticks = band_ticks = outside = 0
    fence_max = band_max = 0.0
    command_max, low_soc, covering_counts = -math.inf, math.inf, []
    labels = [p.label for p in Phase]
    for k, (t, cov, air, err, pos, speed, inside, _, soc, alt, phase, fence, band) in enumerate(ticks):
        if k:
            gaps += max(0, round((t - ticks[k - 1][0]) / DT) - 1)
        if last_covering is None or list(cov) != last_covering:
            since = t
        last_covering = list(cov)
        settled = t - since >= settle_s - 1e-9
        for i in range(n):
            e = float(err[i]) if cov[i] else math.nan
            if arrival[i] is None and e <= arrival_m:
                arrival[i], held[i] = t, [0.0, 0, -math.inf]
            if settled and math.isfinite(e):
                if arrival[i] is not None:
                    sq, count, largest = sq + e * e, count + 1, max(largest, e)
                else:
                    held[i] = [held[i][0] + e * e, held[i][1] + 1, max(held[i][2], e)]
        final = max((float(err[i]) for i in range(n) if cov[i] and math.isfinite(err[i])), default=None)
        breach = False
        for i in range(n):
            for j in range(i + 1, n):
                d = math.hypot(pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1])
                if cov[i] and cov[j]:
                    closest = min(closest, d)
                if air[i] and air[j] and abs(alt[i] - alt[j]) < BREACH_GAP_M:
                    a, b = (labels[min(max(int(p), 0), PHASES - 1)] for p in (phase[i], phase[j]))
                    key = (f"u{i}-u{j}", f"{a}/{b}")
                    pairs[key] = min(pairs.get(key, math.inf), d)
                    breach = breach or d < min_separation_m
        breaches += breach
        if fence is not None:
            fence_ticks, fence_max = fence_ticks + (max(fence) > 0.0), max(fence_max, max(fence))
        band_ticks, band_max = band_ticks + (max(band) > 0.0), max(band_max, max(band))
        outside += any(cov & ~inside)
        command_max = max(command_max, max(speed))
        low_soc = min([low_soc] + [s for s, up in zip(soc, air, strict=True) if up and math.isfinite(s)])
        covering_counts.append(int(cov.sum()))
    for i in range(n):
        if arrival[i] is None and held[i][1]:
            sq, count, largest = sq + held[i][0], count + held[i][1], max(largest, held[i][2])
    return {
        "settled_rms": math.sqrt(sq / count),
        "settled_max": largest,
        "final_max": final,
        "first_arrival_s": None if None in arrival else max(arrival),
        "closest": closest,
        "pairs": pairs,
        "breach_ticks": breaches,
        "gaps": gaps,
        "fence": (fence_ticks, fence_max, band_ticks, band_max),
        "outside": outside,
        "command_max": command_max,
        "low_soc": low_soc,
        "covering": (min(covering_counts), max(covering_counts), sum(covering_counts) / len(ticks)),
    }


def test_the_blocks_agree_with_a_tick_by_tick_evaluation():
    ticks = random_run()
    kw = {"settle_s": 2.0, "dt": DT, "arrival_m": 5.0, "min_separation_m": 8.0}
    got, want = feed(ticks, **kw), per_tick(ticks, 2.0, 5.0, 8.0)
    te = got["tracking_error_m"]
    assert te["settled_rms"] == pytest.approx(want["settled_rms"], rel=1e-12)
    assert te["settled_max"] == want["settled_max"]
    assert te["final_max"] == want["final_max"] is not None
    assert want["first_arrival_s"] is None and te["first_arrival_s"] is None  # the third never arrives
    assert got["min_separation_m"] == pytest.approx(want["closest"], rel=1e-12)
    separation = got["separation"]
    assert separation["breach_ticks"] == want["breach_ticks"] > 0
    flat = {(pair, phases): d for pair, by in separation["pairs"].items() for phases, d in by.items()}
    assert flat == {key: round(d, 3) for key, d in want["pairs"].items()}
    assert got["skipped_ticks"] == want["gaps"] == 4
    fence = got["fence"]
    fence_ticks, fence_max, band_ticks, band_max = want["fence"]
    assert fence["time_outside_s"] == round(fence_ticks * DT, 6) and fence_ticks > 0
    assert fence["max_outside_m"] == round(fence_max, 3)
    assert fence["time_outside_altitude_s"] == round(band_ticks * DT, 6) and band_ticks > 0
    assert fence["max_outside_altitude_m"] == round(band_max, 3)
    assert got["time_outside_region_s"] == round(want["outside"] * DT, 6)
    assert got["max_command_speed_mps"] == want["command_max"]
    assert got["battery"]["min_soc_airborne"] == want["low_soc"]
    low, high, mean = want["covering"]
    assert got["covering"] == {"min": low, "max": high, "mean": round(mean, 4)}


def test_where_a_block_ends_changes_no_figure():
    """Reads in the middle of blocks fold early; every figure is the same to the last bit."""
    ticks, kw = random_run(seed=3), {"settle_s": 1.0, "dt": DT, "min_separation_m": 3.0}
    assert feed(ticks, frozenset({0, 1, 57, BLOCK_TICKS, BLOCK_TICKS + 200, 701}), **kw) == feed(ticks, **kw)


def test_a_callers_arrays_are_copied_in():
    """A caller that reuses its arrays after ``add`` does not change what was added."""
    ticks = random_run(seed=5, ticks=BLOCK_TICKS + 40)
    kw = {"settle_s": 1.0, "dt": DT}
    want = feed(ticks, **kw)
    metrics = RunMetrics(**kw)
    for tick in ticks:
        arrays = [np.array(x, copy=True) if isinstance(x, np.ndarray) else x for x in tick]
        metrics.add(*arrays)
        for x in arrays:
            if isinstance(x, np.ndarray):
                x[...] = ~x if x.dtype == bool else 99
    assert metrics.summary(fence={}, ids=[f"u{i}" for i in range(5)]) == want
