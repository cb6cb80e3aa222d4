"""The settled figures leave out each UAV's way to its centroid (its first arrival)."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.record.summary import RunArrays, RunMetrics, summarize


def run_of(error: np.ndarray, dt: float = 0.1) -> RunArrays:
    ticks, n = error.shape
    return RunArrays(
        t=np.arange(ticks) * dt,
        covering=np.ones((ticks, n), dtype=bool),
        airborne=np.ones((ticks, n), dtype=bool),
        error=error,
        position=np.zeros((ticks, n, 2)),
        command_speed=np.zeros((ticks, n)),
        inside=np.ones((ticks, n), dtype=bool),
        coverage_cost=np.zeros(ticks),
        soc=np.ones((ticks, n)),
    )


def test_a_long_transit_from_a_far_home_is_not_counted_as_settled():
    """One UAV is there at once; the other flies 150 m for 30 s first (SITL homes), then tracks."""
    t = np.arange(600) * 0.1
    near = np.full(600, 0.5)
    far = np.where(t < 30.0, 150.0 - 4.9 * t, 0.5)  # 3 m away at its last tick in transit
    summary = summarize(run_of(np.column_stack([near, far])), settle_s=5.0, dt=0.1, arrival_m=5.0)
    te = summary["tracking_error_m"]
    assert te["settled_max"] == pytest.approx(5.0, abs=0.5)  # from 5 m on: the transit is left out
    assert te["first_arrival_s"] == pytest.approx(29.6, abs=0.11)
    counting_transit = np.sqrt(np.mean(np.concatenate([near[50:], far[50:]]) ** 2))
    assert te["settled_rms"] < 0.1 * counting_transit


def test_a_uav_that_never_arrives_counts_whole():
    """Nothing to leave out: its errors after settle_s all count (and no arrival time is given)."""
    errors = np.column_stack([np.full(600, 0.5), np.full(600, 20.0)])
    summary = summarize(run_of(errors), settle_s=5.0, dt=0.1, arrival_m=5.0)
    assert summary["tracking_error_m"]["settled_max"] == pytest.approx(20.0)
    assert summary["tracking_error_m"]["first_arrival_s"] is None
    # 550 settled ticks each (from 5 s on): 0.5 m and 20 m
    assert summary["tracking_error_m"]["settled_rms"] == pytest.approx(np.sqrt((0.25 + 400.0) / 2))


def test_the_summary_keeps_no_sample_of_the_ticks():
    """A watch of hours: the figures are running ones, whatever the run's length (its memory,
    measured over 2 h, is in docs/reliability.md)."""
    import pickle

    metrics = RunMetrics(settle_s=1.0, dt=0.1)
    sizes = []
    n, rng = 8, np.random.default_rng(0)
    for k in range(2000):
        up, half = np.ones(n, bool), np.full(n, 0.3)
        metrics.add(k * 0.1, up, up, half, rng.random((n, 2)), np.ones(n), up, 1.0, np.ones(n))
        if k in (100, 1999):
            sizes.append(len(pickle.dumps(metrics)))
    assert sizes[1] <= sizes[0] + 64  # (counters pickle a byte or two longer as they grow)
    assert metrics.summary()["tracking_error_m"]["settled_rms"] == pytest.approx(0.3)
