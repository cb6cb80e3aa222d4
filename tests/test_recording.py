"""The recording holds the run, and is read back with rerun's own reader."""

from __future__ import annotations

import io

import numpy as np
import pytest

from gcs.config import load_fleet
from gcs.recording import RecordingError, read_run
from gcs.runner import RunOptions, run_fleet


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    rrd = tmp_path_factory.mktemp("rec") / "short.rrd"
    config = load_fleet(root / "fleet.yaml")
    summary, _ = run_fleet(config, RunOptions(mock=True, duration=6.0, rrd=rrd, quiet=True), out=io.StringIO())
    return rrd, summary


def test_every_tick_has_its_state_in_the_recording(short_run):
    rrd, summary = short_run
    run = read_run(rrd)
    assert run.info["mode"] == "mock" and run.info["controller"] == "fatii"
    assert run.t.size == summary["ticks"] == 300
    np.testing.assert_allclose(run.t, np.arange(300) * 0.02)
    assert run.state["x"].shape == (300, 8)
    assert np.all(run.state["covering"]) and np.all(np.isfinite(run.state["error"]))
    assert run.end["ticks"] == 300 and not run.end["interrupted"]


def test_a_recording_cut_mid_message_is_read_up_to_the_cut(short_run, tmp_path):
    rrd, _ = short_run
    data = rrd.read_bytes()
    cut = tmp_path / "broken-cut.rrd"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    run = read_run(cut)
    assert 0 < run.t.size < 300
    assert run.end == {}  # the end of the run never made it into the file


def test_a_file_that_is_not_a_recording_is_refused(tmp_path):
    junk = tmp_path / "broken-junk.rrd"
    junk.write_bytes(b"not a recording at all")
    with pytest.raises(RecordingError):
        read_run(junk)
    with pytest.raises(RecordingError, match="no such file"):
        read_run(tmp_path / "missing.rrd")


def test_a_run_stopped_before_its_first_tick_still_has_a_summary():
    from gcs.summary import RunMetrics

    summary = RunMetrics(settle_s=5.0, dt=0.02).summary(mode="mavlink", controller="fatii", uavs=3, interrupted=True)
    assert summary["ticks"] == 0 and summary["interrupted"] is True
    assert summary["tracking_error_m"] == {
        "final_max": None,
        "settled_max": None,
        "settled_rms": None,
        "first_arrival_s": None,
    }
    assert summary["airborne"] == {"min": None, "max": None, "mean": None}  # not known: not zero
