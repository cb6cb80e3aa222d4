"""gcs.run.warmup: a MAVLink run first takes its numeric kernels through their first call on the mock."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gcs.config import load_fleet
from gcs.run.warmup import WARM_UP_S, mock_copy

ROOT = Path(__file__).resolve().parents[1]


def test_a_mavlink_fleet_file_is_given_starts_apart_round_the_boat():
    config = load_fleet(ROOT / "examples" / "fleet-mavlink.yaml")
    # As a fleet file for real vehicles is: no mock start positions (this one has them for gcs sim).
    config = config.model_copy(update={"uavs": [u.model_copy(update={"start": None}) for u in config.uavs]})
    copy = mock_copy(config)
    starts = np.array([u.start for u in copy.uavs])
    gaps = np.hypot(*(starts[:, None, :] - starts[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(gaps, np.inf)
    assert gaps.min() > config.safety.min_separation_m  # none shares a spot: all start in the air
    assert copy.run.duration == WARM_UP_S and [u.id for u in copy.uavs] == [u.id for u in config.uavs]
    assert config.run.duration != WARM_UP_S  # the fleet file itself is left as it was


@pytest.mark.slow(seconds=3)
def test_the_warm_up_takes_the_tick_s_kernels_through_their_first_call():
    """In a fresh process: before it, the kernels of the coverage step, the guard, the tick's
    phase moves and its outcome (the breaches among it) and FATII have no compiled version;
    after it, each has one (compiled, or loaded from numba's cache), so the mission's first tick
    compiles nothing."""
    script = f"""
import json
from pathlib import Path
from gcs.config import load_fleet
from gcs.run.runner import compile_kernels
import gcs.mission.kernels, gcs.control.fatii
import importlib
cvt = importlib.import_module("gcs.coverage.cvt")
k = gcs.mission.kernels
kernels = [cvt._small_cvt, k.guarded_commands, k.phase_moves, k.tick_outcome,
           gcs.control.fatii._fatii_update]
assert not any(k.signatures for k in kernels)
compile_kernels(load_fleet(Path({str(ROOT / "examples" / "fleet-mavlink.yaml")!r}), ["controller.kind=fatii"]))
print(json.dumps([len(k.signatures) for k in kernels]))
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert all(count >= 1 for count in json.loads(proc.stdout.strip().splitlines()[-1]))


def test_a_warm_up_stopped_by_a_signal_starts_no_mission(monkeypatch):
    """Ctrl-C (or SIGTERM) during the warm-up: the run ends there (exit 130 from the CLI), before
    any link is opened, rather than go on to fly."""
    import gcs.run.runner
    from gcs.run import RunOptions, run_fleet

    monkeypatch.setattr(gcs.run.runner, "compile_kernels", lambda config: (0.1, True))
    opened = []
    monkeypatch.setattr(gcs.run.runner, "make_backend", lambda *args: opened.append(args))
    with pytest.raises(KeyboardInterrupt):
        run_fleet(load_fleet(ROOT / "examples" / "fleet-mavlink.yaml"), RunOptions(mock=False, quiet=True))
    assert opened == []
