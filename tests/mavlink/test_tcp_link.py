"""TCP links as ArduPilot SITL's behave: not listening yet, closed mid-run, open again.

SITL's TCP port is not listening until its instance has started, and closes when the instance
stops or restarts. gcs must retry a refused connection until ``mavlink.ready_timeout_s``, and
treat a closed one as a lost link: its vehicles lost, a reconnection in the background, the
streams asked for again and the vehicles taken back when it is up, and no traceback anywhere.
"""

from __future__ import annotations

import json
import socket

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .env import finish, fleet_file, free_port, gcs, mock_vehicles, wait_for, wait_for_line


def tcp_uavs() -> list[dict]:
    return [
        {
            "id": "near",
            "start": [60, 60],
            "autopilot": "ardupilot",
            "endpoint": f"tcp:127.0.0.1:{free_port(socket.SOCK_STREAM)}",
            "sysid": 1,
        },
        {
            "id": "far",
            "start": [140, 120],
            "autopilot": "ardupilot",
            "endpoint": f"tcp:127.0.0.1:{free_port(socket.SOCK_STREAM)}",
            "sysid": 2,
        },
    ]


def kinds(summary: dict, uav: str) -> list[str]:
    return [e["kind"] for e in summary["events"] if e["uav"] == uav]


@pytest.mark.slow(seconds=12)
def test_a_vehicle_not_listening_yet_is_waited_for(tmp_path):
    """gcs starts first; the vehicles' TCP ports open 3 s later: it connects and flies."""
    path = fleet_file(tmp_path, tcp_uavs(), run={"duration": 4.0})
    proc = gcs("run", "--fleet", str(path), "--summary", str(tmp_path / "s.json"), "--rrd", str(tmp_path / "r.rrd"))
    wait_for_line(proc, "connection refused")  # it says why it waits...
    with mock_vehicles(path) as sim:  # ...and the vehicles come up
        code, _, err = finish(proc)
    assert code == 0, err
    assert "Traceback" not in err
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["covering"]["min"] == 2
    assert all(endpoint.connections == 1 for endpoint in sim.endpoints.values())


@pytest.mark.slow(seconds=26)
def test_a_link_that_closes_mid_run_is_lost_then_taken_back(tmp_path):
    """One vehicle's TCP port closes 3 s into the mission and opens again 10 s later."""
    path = fleet_file(tmp_path, tcp_uavs(), run={"duration": 18.0}, mavlink={"link_timeout_s": 1.5})
    summary_path = tmp_path / "s.json"
    with mock_vehicles(path) as sim:
        proc = gcs("run", "--fleet", str(path), "--summary", str(summary_path), "--rrd", str(tmp_path / "r.rrd"))
        wait_for_line(proc, "far: flying")  # in the air, in GUIDED: the mission begins
        far = sim.vehicle(2)
        url = next(u for u, e in sim.endpoints.items() if 2 in e.vehicles)
        wait_for(lambda: far.streams.get(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 0) > 0, "gcs's stream request")
        sim.close_port(url, 10.0)
        wait_for(lambda: sim.endpoints[url].closed_until is None, "the port to open again", timeout=15)
        # Asked again for its telemetry on the new connection: the vehicle had forgotten it.
        wait_for(
            lambda: far.streams.get(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 0) > 0,
            "streams asked again",
            timeout=15,
        )
        code, out, err = finish(proc)
        connections = sim.endpoints[url].connections
    assert code == 0, err
    assert "Traceback" not in err and "Traceback" not in out
    summary = json.loads(summary_path.read_text())
    assert kinds(summary, "far").count("lost") == 1 and kinds(summary, "far").count("recovered") == 1
    assert "lost" not in kinds(summary, "near")
    link_events = [e["kind"] for e in summary["events"] if e["kind"] in ("link_down", "link_up")]
    assert link_events.count("link_down") >= 1 and link_events[-1] == "link_up"
    assert connections == 2
    assert summary["covering"]["min"] == 1 and summary["covering"]["max"] == 2
    lost = next(e["t"] for e in summary["events"] if e["uav"] == "far" and e["kind"] == "lost")
    back = next(e["t"] for e in summary["events"] if e["uav"] == "far" and e["kind"] == "recovered")
    assert 9.0 <= back - lost <= 14.0  # closed for 10 s, then a reconnection within the backoff


@pytest.mark.slow(seconds=3)
def test_a_malformed_tcp_endpoint_is_bad_input(tmp_path):
    path = fleet_file(tmp_path, [{"id": "a", "start": [0, 0], "endpoint": "tcp:127.0.0.1", "sysid": 1}])
    code, _, err = finish(gcs("run", "--fleet", str(path)))
    assert code == 2
    assert "uavs.0.endpoint" in err and "HOST:PORT" in err and "Traceback" not in err
