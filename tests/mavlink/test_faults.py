"""Faults injected by the mock vehicles (sim_backend.faults), and what gcs does with them: a
vehicle killed and restarted, a lossy link from the start (issue: never crash, never lie)."""

from __future__ import annotations

import itertools
import json

import pytest

from sim_backend.faults import FaultEvent, Faults, FaultyLink, LinkFaults

from .env import finish, fleet_file, free_port, gcs, mock_vehicles


def test_a_faulty_link_loses_delays_duplicates_and_reorders_as_asked():
    link = FaultyLink(LinkFaults(loss=0.2, latency_s=0.1, jitter_s=0.05, duplicate=0.1, reorder=0.1), False, seed=3)
    for i in range(10_000):
        link.put(i.to_bytes(4, "big"), now=i * 0.001)
    arrived = [int.from_bytes(d, "big") for d in link.due(100.0)]
    assert 0.17 < link.lost / 10_000 < 0.23
    assert 0.08 < link.duplicated / 8_000 < 0.12 and 0.08 < link.reordered / 8_000 < 0.12
    assert len(arrived) == 10_000 - link.lost + link.duplicated
    late = sum(1 for a, b in itertools.pairwise(arrived) if b < a)
    assert late > 0.05 * len(arrived)  # out of order, as a jittery link delivers


def test_a_tcp_link_only_delays():
    link = FaultyLink(LinkFaults(loss=0.5, latency_s=0.1, jitter_s=0.05, reorder=0.5), True, seed=0)
    for i in range(100):
        link.put(bytes([i]), now=i * 0.001)
    assert link.due(0.0999) == []
    assert [d[0] for d in link.due(1.0)] == list(range(100))


def three_uavs() -> list[dict]:
    shared = free_port()
    return [
        {"id": "ardu", "start": [60, 60], "autopilot": "ardupilot", "endpoint": f"udpout:127.0.0.1:{free_port()}"},
        {"id": "px4a", "start": [140, 60], "autopilot": "px4", "endpoint": f"udpin:127.0.0.1:{shared}", "sysid": 2},
        {"id": "px4b", "start": [100, 140], "autopilot": "px4", "endpoint": f"udpin:127.0.0.1:{shared}", "sysid": 3},
    ]


@pytest.mark.slow(seconds=40)
def test_a_vehicle_killed_and_restarted_is_lost_then_taken_off_again_and_rejoins(tmp_path):
    """Killed, its last position was believed for good (counted covering and airborne, "airborne
    8..8" with it on the ground) and it was never taken off again. And the schedule, told to
    send it home while it was lost, sent it (it stayed "returning" for good)."""
    path = fleet_file(
        tmp_path,
        three_uavs(),
        run={"duration": 32.0, "settle_s": 2.0},  # back in the tessellation about 22 s in
        battery={"schedule": [{"at": 15.0, "leave": ["ardu"]}]},  # mission time: while it is lost
    )
    summary_path = tmp_path / "summary.json"
    kill, restart = FaultEvent(at=16.0, fault="kill", uav="ardu"), FaultEvent(at=24.0, fault="restart", uav="ardu")
    faults = Faults(events=[kill, restart])
    with mock_vehicles(path, faults) as sim:
        code, _, err = finish(
            gcs("run", "--fleet", str(path), "--summary", str(summary_path), "--rrd", str(tmp_path / "r.rrd")),
            timeout=120,
        )
        killed_at = next(t for t, e in sim.faults_done if e.fault == "kill") - sim.started
    assert code == 0, err[-3000:]
    summary = json.loads(summary_path.read_text())
    kinds = [(e["kind"], e["t"]) for e in summary["events"] if e["uav"] == "ardu"]
    names = [k for k, _ in kinds if k in ("lost", "recovered", "restarted", "grounded", "launch", "rejoin")]
    assert names[:1] == ["lost"] and "restarted" in names and names[-2:] == ["launch", "rejoin"], kinds
    lost_t = next(t for k, t in kinds if k == "lost")
    assert lost_t > 0, "killed before the mission began: the test's timing is off"
    assert killed_at > 0
    assert summary["airborne"]["min"] == 2 and summary["airborne"]["max"] == 3  # never counted while down
    assert summary["covering"]["min"] == 2
    leave_t = 15.0
    restart_t = next(t for k, t in kinds if k == "restarted")
    assert lost_t < leave_t < restart_t, "the leave did not fall while it was lost: the test's timing is off"
    assert "leave" not in [k for k, _ in kinds]  # not heard: nobody's to send home
    assert [k for k, _ in kinds if k == "grounded"] == ["grounded"]


@pytest.mark.slow(seconds=25)
def test_take_off_completes_with_a_lossy_link_from_the_start(tmp_path):
    """30 % loss: the resent NAV_TAKEOFF was refused ("already flying") and gcs retried it until
    the ready timeout, then exit 1 (every time)."""
    copters = [  # ArduCopter is the one that refuses a second NAV_TAKEOFF
        {"id": f"c{i}", "start": [40 + 30 * i, 60], "autopilot": "ardupilot", "endpoint": endpoint}
        for i, endpoint in enumerate(f"udpout:127.0.0.1:{free_port()}" for _ in range(4))
    ]
    path = fleet_file(
        tmp_path, copters, run={"duration": 4.0}, mavlink={"link_timeout_s": 3.0, "ready_timeout_s": 150.0}
    )
    faults = Faults(seed=1, links=[LinkFaults(loss=0.3)])
    with mock_vehicles(path, faults):
        run = gcs("run", "--fleet", str(path), "--quiet", "--rrd", str(tmp_path / "r.rrd"))
        code, _, err = finish(run, timeout=120)
    assert code == 0, err[-3000:]
