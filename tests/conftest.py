"""Shared test setup: no rerun analytics, seeded hypothesis, the repository's fleet file, and the
tiers: every test not marked ``slow`` is marked ``fast`` (``pytest -m fast``), and the slow ones
run first, the longest first, so that the workers finish together."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import settings

os.environ["RERUN_ANALYTICS"] = "0"

# Seeded like everything else: the same examples on every run and every machine.
settings.register_profile("seeded", derandomize=True)
settings.load_profile("seeded")

ROOT = Path(__file__).resolve().parents[1]


SLOW_S = 5.0  # a slow test's expected seconds, where its marker gives none
# Fixtures that fly whole runs once for many tests: the tests that use one go to one worker
# (``--dist loadgroup``), which flies them once.
SHARED_RUNS = ("paper_runs", "watches", "short_run", "report")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    fast = pytest.mark.fast
    expected: dict[str, float] = {}
    for item in items:
        shared = [name for name in SHARED_RUNS if name in getattr(item, "fixturenames", ())]
        if shared:
            item.add_marker(pytest.mark.xdist_group(shared[0]))
        marker = item.get_closest_marker("slow")
        if marker is None:
            item.add_marker(fast)
            expected[item.nodeid] = 0.0
        else:
            expected[item.nodeid] = float(marker.kwargs.get("seconds", SLOW_S))
    items.sort(key=lambda item: -expected[item.nodeid])  # stable: collection order among equals


@pytest.fixture
def fleet_file() -> Path:
    return ROOT / "fleet.yaml"


@pytest.fixture(scope="session")
def paper_runs(tmp_path_factory):
    """The paper's case (fleet.yaml) flown once per controller for the whole session."""
    from gcs.config import load_fleet
    from gcs.run import RunOptions, run_fleet

    out = tmp_path_factory.mktemp("paper")
    runs = {}
    # "paper": the paper's law as published, with no separation kept (the paper has none).
    for kind in ("fatii", "proportional", "model_based", "paper"):
        overrides = ["controller.kind=fatii", "safety.min_separation_m=0"] if kind == "paper" else []
        config = load_fleet(ROOT / "fleet.yaml", overrides or [f"controller.kind={kind}"])
        rrd, summary_path = out / f"{kind}.rrd", out / f"{kind}.json"
        summary, status = run_fleet(
            config, RunOptions(mock=True, rrd=rrd, summary=summary_path, quiet=True), out=io.StringIO()
        )
        assert status == 0
        runs[kind] = (summary, rrd, summary_path)
    return runs


@pytest.fixture(scope="session", autouse=True)
def every_recording_verifies(tmp_path_factory):
    """After the session: ``rerun rrd verify`` accepts every recording the tests wrote.

    Left out: the files tests damage on purpose (named ``broken-*.rrd``: a run killed with -9, a
    file cut mid-message, one that is not a recording), to check that gcs reads or rejects them.
    """
    yield
    base = tmp_path_factory.getbasetemp()
    recordings = sorted(p for p in base.rglob("*.rrd") if not p.name.startswith("broken-"))
    if not recordings:
        return
    env = dict(os.environ, RERUN_ANALYTICS="0")
    cmd = [sys.executable, "-m", "rerun", "rrd", "verify", *map(str, recordings)]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600, check=False)
    assert proc.returncode == 0, f"rerun rrd verify rejected a recording:\n{proc.stdout[-3000:]}{proc.stderr[-3000:]}"
