"""The px4 profile held to a whole coverage loop flown on real PX4 SIH (issue 29).

``sim_backend/data/px4-sitl/coverage-loop-px4-x4.csv``: four PX4 SIH quads flying
``examples/fleet-px4-sitl.yaml`` (model_based; leave at 30 s, return at 60 s), recorded by
``gcs bench sitl --flight "px4 x4"`` on 25 December 2026 (its README): the largest tracking error
of the covering UAVs, 10 Hz. The same file on ``--mock`` (no fleet-file wind: real SITL gets
none) must predict the loop: its steady error with four covering within 2x of the real one, and
its settled rms within 2x of the real 0.70 m. Not yet held: with two covering (45-60 s) the real
steady error is 1.01 m and the mock's 0.44 m (2.3x): SIH's quad wanders under velocity setpoints
(2-3 m in 20 s of zero velocity, its README), which the profile does not model (docs/sitl.md).
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest

from gcs.config import load_fleet
from gcs.run import RunOptions, run_fleet

ROOT = Path(__file__).resolve().parents[2]
LOOP = ROOT / "sim_backend" / "data" / "px4-sitl" / "coverage-loop-px4-x4.csv"
REAL_SETTLED_RMS_M = 0.7028  # the real flight's summary
WINDOWS = ((18.0, 30.0, 4),)  # (from, to, covering): settled, before the next change


def _steady(t, largest, covering, lo, hi, n):
    pick = (t >= lo) & (t < hi) & (covering == n) & np.isfinite(largest)
    assert pick.sum() > 0.5 * (hi - lo) * 10, f"too few samples with {n} covering in [{lo}, {hi})"
    return float(np.median(largest[pick]))


@pytest.mark.slow(seconds=12)
def test_the_mock_predicts_the_real_px4_coverage_loop(tmp_path):
    data = np.genfromtxt(LOOP, delimiter=",", names=True)
    config = load_fleet(ROOT / "examples" / "fleet-px4-sitl.yaml", ["disturbance.amplitude=0"])
    summary_path = tmp_path / "summary.json"
    _, code = run_fleet(
        config,
        RunOptions(mock=True, summary=summary_path, quiet=True, record=True, rrd=tmp_path / "r.rrd"),
        io.StringIO(),
    )
    assert code == 0
    from gcs.record.reader import read_run

    run = read_run(tmp_path / "r.rrd")
    error = np.where(run.state["covering"].astype(bool), run.state["error"], np.nan)
    mock_largest = np.nanmax(np.where(np.isfinite(error), error, -np.inf), axis=1)
    mock_largest[~np.isfinite(mock_largest)] = np.nan
    mock_covering = run.state["covering"].astype(bool).sum(axis=1)
    for lo, hi, n in WINDOWS:
        real = _steady(data["t_s"], data["largest_error_m"], data["covering"], lo, hi, n)
        mock = _steady(run.t, mock_largest, mock_covering, lo, hi, n)
        assert 0.5 <= mock / real <= 2.0, f"{n} covering, {lo}-{hi} s: mock {mock:.2f} m, real {real:.2f} m"
    settled = json.loads(summary_path.read_text())["tracking_error_m"]["settled_rms"]
    assert 0.5 <= settled / REAL_SETTLED_RMS_M <= 2.0, f"settled rms: mock {settled:.2f} m, real {REAL_SETTLED_RMS_M} m"
