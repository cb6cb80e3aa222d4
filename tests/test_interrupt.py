"""Stopping a run: SIGINT/SIGTERM write everything and exit 130; kill -9 leaves a readable recording."""

from __future__ import annotations

import json
import os
import selectors
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.record.inspect import inspect_recording
from gcs.record.reader import read_run

TIMEOUT_S = 120


def start_long_run(fleet_file: Path, tmp_path: Path, name: str = "run.rrd") -> tuple[subprocess.Popen[str], Path, Path]:
    rrd, summary = tmp_path / name, tmp_path / "summary.json"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gcs.cli",
            "run",
            "--fleet",
            str(fleet_file),
            "--mock",
            "--duration",
            "5000",
            "--rrd",
            str(rrd),
            "--summary",
            str(summary),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ, RERUN_ANALYTICS="0"),
    )
    return proc, rrd, summary


def wait_for_line(proc: subprocess.Popen[str], needle: str) -> str:
    """Block until the run prints a line containing needle (its events go to stdout)."""
    selector = selectors.DefaultSelector()
    selector.register(proc.stdout, selectors.EVENT_READ)
    while True:
        if not selector.select(timeout=TIMEOUT_S):
            proc.kill()
            pytest.fail(f"no {needle!r} from the run within {TIMEOUT_S} s")
        line = proc.stdout.readline()
        if not line:
            pytest.fail(f"the run ended before printing {needle!r}: {proc.stderr.read()}")
        if needle in line:
            return line


@pytest.mark.slow(seconds=5)
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_writes_the_summary_and_the_recording_whole_and_exits_130(fleet_file, tmp_path, sig):
    proc, rrd, summary = start_long_run(fleet_file, tmp_path)
    wait_for_line(proc, "leave")  # t = 30 s of the mission has been flown
    proc.send_signal(sig)
    assert proc.wait(timeout=TIMEOUT_S) == 130
    data = json.loads(summary.read_text())
    assert data["interrupted"] is True and data["ticks"] >= 1500
    # The file is complete: rerun reads it without any repair, and verifies it.
    verify = subprocess.run(
        [sys.executable, "-m", "rerun", "rrd", "verify", str(rrd)],
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        env=dict(os.environ, RERUN_ANALYTICS="0"),
    )
    assert verify.returncode == 0, verify.stderr
    again = inspect_recording(rrd)
    assert again["ticks"] == data["ticks"]
    assert again["tracking_error_m"] == data["tracking_error_m"]


@pytest.mark.slow(seconds=3)
def test_after_kill_9_the_recording_is_readable_up_to_its_last_flush(fleet_file, tmp_path):
    proc, rrd, summary = start_long_run(fleet_file, tmp_path, "broken-killed.rrd")  # cut: left out of rrd verify
    wait_for_line(proc, "leave")
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=TIMEOUT_S)
    assert not summary.exists()
    run = read_run(rrd)
    # Flushed once per simulated second: the 30 s before the event are all there.
    assert run.t.size >= 1450 and run.t[0] == 0.0
    again = inspect_recording(rrd)
    assert again["interrupted"] is True
    assert again["tracking_error_m"]["settled_rms"] is not None
