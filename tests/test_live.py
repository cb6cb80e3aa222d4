"""The live view: a table on a terminal (checked in a real one, under tmux), plain lines elsewhere."""

from __future__ import annotations

import io
import shutil
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from gcs.config import load_fleet
from gcs.record.live import RunView
from gcs.run import RunOptions, run_fleet

ROOT = Path(__file__).resolve().parents[1]
WAIT_S = 120.0


def test_plain_lines_when_not_a_terminal(tmp_path):
    out = io.StringIO()
    config = load_fleet(ROOT / "fleet.yaml")
    run_fleet(config, RunOptions(mock=True, duration=35.0, rrd=tmp_path / "r.rrd"), out=out)
    text = out.getvalue()
    assert "\x1b[" not in text  # no cursor movement or colour in a log
    lines = [line for line in text.splitlines() if "leave" in line]
    assert len(lines) == 2 and all(line.startswith("  t=  30.00s") for line in lines)


def test_a_forced_live_view_renders_the_table(tmp_path):
    out = io.StringIO()
    config = load_fleet(ROOT / "fleet.yaml")
    run_fleet(config, RunOptions(mock=True, duration=2.0, rrd=tmp_path / "r.rrd", live=True), out=out)
    text = out.getvalue()
    assert "UAV" in text and "battery" in text and "uav8" in text and "100.0%" in text


def test_the_live_view_says_what_each_vehicle_waits_for_before_the_mission():
    out = io.StringIO()
    view = RunView(out, total_ticks=10, duration_s=1.0, mode="mavlink", enabled=True, live=True)
    view.waiting({"uav1": "a position fix (GPS and EKF)", "uav2": "arming (PreArm: Waiting for sensors to settle)"})
    view.done()
    text = out.getvalue()
    assert "getting ready" in text and "waiting for" in text
    assert "uav1" in text and "a position fix" in text and "uav2" in text and "arming" in text


@pytest.mark.slow(seconds=3)
@pytest.mark.skipif(shutil.which("tmux") is None, reason="needs tmux")
def test_the_table_is_there_in_a_real_terminal(tmp_path):
    session = f"gcs-test-{uuid.uuid4().hex[:8]}"
    done = tmp_path / "done"
    command = (
        f"cd {ROOT} && RERUN_ANALYTICS=0 {sys.executable} -m gcs.cli run --fleet fleet.yaml --mock"
        f" --duration 40 --rrd {tmp_path / 'tmux.rrd'}; touch {done}; sleep 600"
    )
    subprocess.run(
        ["tmux", "new-session", "-d", "-s", session, "-x", "150", "-y", "60", command], check=True, timeout=30
    )
    try:
        end = time.monotonic() + WAIT_S
        while not done.exists():  # bounded: the run takes a few seconds
            assert time.monotonic() < end, "the run in tmux did not finish"
            time.sleep(0.1)
        pane = subprocess.run(
            ["tmux", "capture-pane", "-p", "-t", session], capture_output=True, text=True, check=True, timeout=30
        ).stdout
    finally:
        subprocess.run(["tmux", "kill-session", "-t", session], check=False, timeout=30)
    assert "gcs run (mock)" in pane and "100.0%" in pane
    header = next(line for line in pane.splitlines() if line.startswith("UAV"))
    assert all(name in header for name in ("phase", "in air", "battery", "error m"))
    rows = [line.split() for line in pane.splitlines() if line.startswith("uav")]
    assert len(rows) == 8  # one row per UAV; at 40 s two are on the boat
    assert sorted(row[1] for row in rows) == ["charging"] * 2 + ["covering"] * 6
    assert "t=  30.00s  uav" in pane  # the events, printed above the table
    assert "gcs run: mock, controller fatii, 8 UAVs" in pane  # then the summary
