"""A landing that does not finish in time is an event, and the UAV is counted out, not landing for ever."""

from __future__ import annotations

import io

from gcs.config import load_fleet
from gcs.runner import RunOptions, run_fleet


def test_a_landing_not_done_in_time_makes_the_uav_unavailable(fleet_file, tmp_path):
    """fleet.yaml with a landing that takes far longer than the timeout (a slow descent)."""
    config = load_fleet(fleet_file, ["sim.descent_rate=0.3", "transit.landing_timeout_s=8", "run.duration=75"])
    summary, status = run_fleet(config, RunOptions(mock=True, rrd=tmp_path / "r.rrd", quiet=True), out=io.StringIO())
    assert status == 0
    events = summary["events"]
    leavers = [e["uav"] for e in events if e["kind"] == "leave"]
    assert len(leavers) == 2
    for uav in leavers:
        kinds = [e["kind"] for e in events if e["uav"] == uav]
        assert kinds == ["leave", "landing_timeout"], kinds  # never landed, charged or relaunched
        timeout = next(e for e in events if e["uav"] == uav and e["kind"] == "landing_timeout")
        assert "unavailable" in timeout["detail"]
    assert summary["covering"]["min"] == 6 and summary["covering"]["max"] == 8  # only six after 30 s
    assert not [e for e in events if e["kind"] == "launch"]  # the schedule's return finds nobody to launch
