"""gcs plot: the paper's Fig. 3 and the error curves, from the recording alone."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.image import imread

from gcs.record.plot import DPI, MAP_SIZE, key_moments, plot_errors, plot_map
from gcs.record.reader import read_run

pytestmark = pytest.mark.slow(seconds=12)


def assert_not_blank(png) -> np.ndarray:
    image = imread(png)[..., :3]
    assert (image < 0.9).any(axis=2).mean() > 0.03  # more than a few per cent is drawn on
    assert image.std() > 0.05
    return image


def test_the_paper_case_figure_shows_what_fig_3_shows(paper_runs, tmp_path):
    _, rrd, _ = paper_runs["fatii"]
    out = tmp_path / "fig3.png"
    panels = plot_map(rrd, out)
    image = assert_not_blank(out)
    assert image.shape[:2] == (int(MAP_SIZE[1] * DPI), int(MAP_SIZE[0] * DPI))
    run = read_run(rrd)
    # six panels at the key moments: start, the leave at 30 s and just after, the rejoin and just after, the end
    assert [p.t for p in panels] == pytest.approx(key_moments(run))
    assert [p.covering for p in panels] == [8, 6, 6, 8, 8, 8]
    assert [p.reconfigured for p in panels] == [False, True, True, True, True, False]
    assert panels[1].t == pytest.approx(30.0) and panels[1].away == 2
    assert 60.0 < panels[3].t < 65.0  # the second rejoin, when all eight cover again
    # the counts come from the recording's own state
    for panel in panels:
        tick = int(np.argmin(np.abs(run.t - panel.t)))
        assert panel.covering == int(run.state["covering"][tick].sum())


def test_panels_at_chosen_times(paper_runs, tmp_path):
    _, rrd, _ = paper_runs["fatii"]
    panels = plot_map(rrd, tmp_path / "at.png", at=[0, 30, 31, 60, 61, 100])
    assert [p.covering for p in panels] == [8, 6, 6, 6, 6, 8]  # the first rejoin is at 61.6 s
    assert panels[-1].t == pytest.approx(99.98)  # the last recorded tick


def test_error_curves_fatii_against_proportional(paper_runs, tmp_path):
    out = tmp_path / "errors.png"
    rms = plot_errors(paper_runs["fatii"][1], out, vs=paper_runs["proportional"][1])
    assert_not_blank(out)
    fatii, proportional = rms.values()
    assert fatii == pytest.approx(paper_runs["fatii"][0]["tracking_error_m"]["settled_rms"])
    assert proportional == pytest.approx(paper_runs["proportional"][0]["tracking_error_m"]["settled_rms"])
    assert fatii < 0.5 * proportional


def test_the_command_line(paper_runs, tmp_path):
    _, rrd, _ = paper_runs["fatii"]
    out = tmp_path / "cli.png"
    done = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "plot", str(rrd), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert out.is_file() and "6 covering, 2 away" in done.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "plot", str(tmp_path / "none.rrd")],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert bad.returncode == 2 and "no such file" in bad.stderr


def test_every_recording_opens_on_its_layout(paper_runs):
    """The blueprint travels in the .rrd: a map and the time series and the event log."""
    _, rrd, _ = paper_runs["fatii"]
    printed = subprocess.run(
        [sys.executable, "-m", "rerun", "rrd", "print", "-vvv", str(rrd)],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
        env={**os.environ, "RERUN_ANALYTICS": "0"},
    ).stdout
    views = {
        (kind, origin)
        for kind, origin in (
            ("[2D]", "[map]"),
            ("[TimeSeries]", "[fleet/tracking_error]"),
            ("[TimeSeries]", "[fleet]"),
            ("[TimeSeries]", "[fleet/battery]"),
            ("[TextLog]", "[events]"),
        )
        if any(kind in line and origin in line for line in printed.splitlines())
    }
    assert len(views) == 5, views
