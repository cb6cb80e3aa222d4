"""A landing that does not finish in time is an event, and the UAV is counted out, not landing for ever."""

from __future__ import annotations

import io

import pytest

from gcs.config import load_fleet
from gcs.run import RunOptions, run_fleet


def run_slow_landings(fleet_file, tmp_path, *extra: str) -> dict:
    """fleet.yaml with landings that take far longer than the timeout (a slow descent)."""
    overrides = ["sim.descent_rate=0.3", "transit.landing_timeout_s=8", "run.duration=75", *extra]
    config = load_fleet(fleet_file, overrides)
    summary, status = run_fleet(config, RunOptions(mock=True, rrd=tmp_path / "r.rrd", quiet=True), out=io.StringIO())
    assert status == 0
    events = summary["events"]
    assert len([e for e in events if e["kind"] == "leave"]) == 2
    assert summary["covering"]["min"] == 6 and summary["covering"]["max"] == 8  # only six after 30 s
    assert not [e for e in events if e["kind"] == "launch"]  # the schedule's return finds nobody to launch
    return summary


def test_a_landing_not_done_in_time_makes_the_uav_unavailable(fleet_file, tmp_path):
    """Without separation both land at once, and each is counted out when its time is up."""
    events = run_slow_landings(fleet_file, tmp_path, "safety.min_separation_m=0")["events"]
    for uav in [e["uav"] for e in events if e["kind"] == "leave"]:
        kinds = [e["kind"] for e in events if e["uav"] == uav]
        assert kinds == ["leave", "landing_timeout"], kinds  # never landed, charged or relaunched
        timeout = next(e for e in events if e["uav"] == uav and e["kind"] == "landing_timeout")
        assert "unavailable" in timeout["detail"]


@pytest.mark.slow(seconds=2)
def test_a_uav_that_did_not_land_blocks_the_column_for_the_next(fleet_file, tmp_path):
    """With separation (the default) one lands at a time, the lowest first: it is counted out
    where it holds, over the boat, and the other keeps holding above it (docs/safety.md) rather
    than descend through it."""
    summary = run_slow_landings(fleet_file, tmp_path)
    events = summary["events"]
    kinds = {uav: [e["kind"] for e in events if e["uav"] == uav] for uav in ("uav3", "uav7")}
    assert kinds == {"uav3": ["leave", "landing_timeout"], "uav7": ["leave"]}, kinds
    assert summary["separation"]["breach_ticks"] == 0
