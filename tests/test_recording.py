"""The recording holds the run, and is read back with rerun's own reader."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

from gcs.config import load_fleet
from gcs.record.reader import RecordingError, _rerun_cli, add_footer, read_maps, read_run
from gcs.run import RunOptions, run_fleet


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
    from gcs.record.summary import RunMetrics

    summary = RunMetrics(settle_s=5.0, dt=0.02).summary(mode="mavlink", controller="fatii", uavs=3, interrupted=True)
    assert summary["ticks"] == 0 and summary["interrupted"] is True
    assert summary["tracking_error_m"] == {
        "final_max": None,
        "settled_max": None,
        "settled_rms": None,
        "first_arrival_s": None,
    }
    assert summary["airborne"] == {"min": None, "max": None, "mean": None}  # not known: not zero


def test_a_closed_recording_has_its_footer_and_an_open_one_has_none(tmp_path):
    """Written without rerun's footer (whose manifest grows in memory with every chunk: the soak),
    then given it at close."""
    from rerun_bindings import check_for_rrd_footer

    rrd = tmp_path / "open.rrd"
    seen_open: list[bool] = []

    def on_tick(record) -> None:  # the mock waits for each batch: the file is what it holds now
        if record.t > 3.0 and not seen_open:
            seen_open.append(check_for_rrd_footer(str(rrd)))
            seen_open.append(read_run(rrd).t.size > 0)

    config = load_fleet(Path(__file__).resolve().parents[1] / "fleet.yaml")
    run_fleet(config, RunOptions(mock=True, duration=4.0, rrd=rrd, quiet=True), out=io.StringIO(), on_tick=on_tick)
    assert seen_open == [False, True]  # mid-run: no footer, readable up to the last batch
    assert check_for_rrd_footer(str(rrd))
    assert read_run(rrd).t.size == 200
    assert not list(tmp_path.glob(".*"))  # the footer's copy replaced the file


def test_a_footer_that_cannot_be_added_leaves_the_file_whole(short_run, tmp_path, monkeypatch):
    rrd, _ = short_run
    copy = tmp_path / "broken-nofooter.rrd"  # "broken-": the suite's verify is not for it
    copy.write_bytes(rrd.read_bytes())
    before = copy.read_bytes()
    monkeypatch.setenv("RERUN_CLI_PATH", "/bin/false")  # rerun's CLI fails
    reason = add_footer(copy)
    assert reason is not None and "rerun rrd merge failed" in reason
    assert copy.read_bytes() == before and not list(tmp_path.glob(".*"))


def test_a_recording_optimised_by_rerun_reads_the_same(short_run, tmp_path):
    """``rerun rrd optimize`` regroups an entity's components into other chunks; gcs reads each
    component by its own ticks."""
    rrd, _ = short_run
    optimised = tmp_path / "optimised.rrd"
    proc = _rerun_cli(["rrd", "optimize", "--max-size", "4KiB", "-o", str(optimised), str(rrd)], 120.0)
    assert proc.returncode == 0, proc.stderr
    from rerun.chunk import RrdReader

    state_chunks = [c for c in RrdReader(optimised).stream() if c.entity_path == "/fleet/state"]
    assert {"x", "airborne"} - set(state_chunks[0].to_record_batch().schema.names)  # split, as said
    a, b = read_run(rrd), read_run(optimised)
    np.testing.assert_array_equal(a.t, b.t)
    assert a.state.keys() == b.state.keys()
    for name in a.state:
        np.testing.assert_array_equal(a.state[name], b.state[name])
    np.testing.assert_array_equal(a.coverage_cost, b.coverage_cost)
    assert a.events == b.events and a.end == b.end
    (fa,), (fb,) = read_maps(rrd, [5.0], a), read_maps(optimised, [5.0], b)
    for name in ("cells", "cell_owner", "uavs", "targets", "target_owner", "usv"):
        np.testing.assert_array_equal(getattr(fa, name), getattr(fb, name))
    assert len(fa.region) == len(fb.region) > 0


def test_the_hand_built_columns_are_the_ones_rerun_and_geos_would_give():
    """The writer's shortcuts write the same arrow arrays: the density's translations as
    ``rr.Transform3D.columns`` makes them; points, scalars and plain values in rows of several
    as rerun's columns partitioned by the rows' lengths; and a moving flood's outlines (either
    way round) as the rings of the polygons built from them."""
    import pyarrow as pa
    import rerun as rr

    from gcs.coverage.region import MovingPolygon
    from gcs.coverage.voronoi import as_geometry
    from gcs.record.columns import (
        ArrowColumn,
        each_row,
        plain_value,
        points_columns,
        region_column,
        row_offsets,
        scalars_column,
        strips_column,
        translations_column,
    )

    rng = np.random.default_rng(5)
    xy = rng.uniform(-500.0, 500.0, (37, 2))
    (expected,) = rr.Transform3D.columns(translation=np.c_[xy, np.zeros(37)])
    assert translations_column(xy).as_arrow_array().equals(expected.as_arrow_array())
    # Rows of several values each, the rows' offsets given once for the batch's columns.
    lengths = np.array([3, 0, 5, 8, 8, 1, 12])
    rows = row_offsets(lengths)
    ids = rng.integers(0, 8, 37)
    built = points_columns(xy, ids, rows)
    expected = rr.Points2D.columns(positions=xy.astype(np.float32), class_ids=ids.astype(np.uint16)).partition(lengths)
    for mine, theirs in zip(built, expected, strict=True):
        assert mine.component_descriptor() == theirs.component_descriptor()
        assert mine.as_arrow_array().equals(theirs.as_arrow_array())
    (expected,) = rr.Scalars.columns(scalars=xy[:, 0]).partition(lengths)
    assert scalars_column(xy[:, 0], rows).as_arrow_array().equals(expected.as_arrow_array())
    (expected,) = rr.AnyValues.columns(speed=pa.array(xy[:, 1])).partition(lengths)
    mine = ArrowColumn(plain_value("speed"), pa.array(xy[:, 1]), rows)
    assert mine.component_descriptor() == expected.component_descriptor()
    assert mine.as_arrow_array().equals(expected.as_arrow_array())
    assert each_row(4, 8).tolist() == row_offsets(np.full(4, 8)).tolist() == [0, 8, 16, 24, 32]
    ring = np.array([[0, 60], [150, 20], [300, 70], [430, 140], [470, 300], [330, 520], [90, 430]], dtype=float)
    for vertices in (ring, ring[::-1].copy()):
        flood = MovingPolygon.random(vertices, seed=2)
        regions = [flood.outline_at(0.5 * k)[0] for k in range(40)]
        built = strips_column([[as_geometry(region)] for region in regions])
        assert region_column(regions).as_arrow_array().equals(built.as_arrow_array())
