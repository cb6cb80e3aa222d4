"""The settled figures leave out each UAV's way to its centroid (its first arrival)."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.summary import RunArrays, first_arrivals, summarize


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
    t = np.arange(600) * 0.1
    errors = np.column_stack([np.full(600, 0.5), np.full(600, 20.0)])
    summary = summarize(run_of(errors), settle_s=5.0, dt=0.1, arrival_m=5.0)
    assert summary["tracking_error_m"]["settled_max"] == pytest.approx(20.0)
    assert summary["tracking_error_m"]["first_arrival_s"] is None
    assert np.isnan(first_arrivals(t, errors, 5.0)[1])
