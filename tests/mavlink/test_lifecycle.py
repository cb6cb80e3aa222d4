"""gcs over real UDP loopback against MAVLink mock vehicles: the whole lifecycle, per dialect.

The mock vehicles run in a thread of the test process and gcs runs as its own process (the
real command line), so the test can look at what the vehicles went through.
"""

from __future__ import annotations

import json
import signal
import socket
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_backend.plant import Law

from .env import finish, fleet_file, free_port, gcs, mock_vehicles, wait_for, wait_for_line


def three_uavs() -> list[dict]:
    """One ArduCopter on its own udpout endpoint, two PX4 sharing one udpin endpoint."""
    shared = free_port()
    return [
        {
            "id": "ardu",
            "start": [60, 60],
            "autopilot": "ardupilot",
            "endpoint": f"udpout:127.0.0.1:{free_port()}",
            "sysid": 1,
        },
        {"id": "px4a", "start": [140, 60], "autopilot": "px4", "endpoint": f"udpin:127.0.0.1:{shared}", "sysid": 2},
        {"id": "px4b", "start": [100, 140], "autopilot": "px4", "endpoint": f"udpin:127.0.0.1:{shared}", "sysid": 3},
    ]


def wait_for_mission(proc, uavs: list[str]) -> None:
    """gcs prints each UAV's preflight stage; once all fly, the mission starts."""
    pending = set(uavs)
    while pending:
        line = wait_for_line(proc, ": flying (")
        pending.discard(line.strip().split(":")[0])


def events_of(summary: dict, uav: str) -> list[str]:
    return [
        e["kind"]
        for e in summary["events"]
        if e["uav"] == uav and e["kind"] in ("leave", "landed", "charged", "launch", "rejoin")
    ]


@pytest.mark.slow(seconds=37)
def test_each_dialect_flies_the_whole_lifecycle(tmp_path):
    """An ArduCopter and a PX4 (of two on a shared endpoint) each leave, land on the boat, charge,
    are launched again and rejoin, in one mission: one at a time through the boat's column."""
    leavers = ["ardu", "px4a"]
    path = fleet_file(
        tmp_path,
        three_uavs(),
        battery={"schedule": [{"at": 2, "leave": leavers}, {"at": 8, "return": 2}]},
        run={"duration": 30.0},  # the second lands about 20 s in, and rejoins 3 s later
    )
    summary_path = tmp_path / "summary.json"
    with mock_vehicles(path) as sim:
        code, _, err = finish(
            gcs("run", "--fleet", str(path), "--summary", str(summary_path), "--rrd", str(tmp_path / "r.rrd"))
        )
        flew = {v.sysid: max(t for t, _ in v.mode_log) > 0 for v in sim.vehicles}
    assert code == 0, err
    summary = json.loads(summary_path.read_text())
    assert summary["mode"] == "mavlink" and summary["uavs"] == 3
    for leaver in leavers:
        assert events_of(summary, leaver) == ["leave", "landed", "charged", "launch", "rejoin"], summary["events"]
    assert not [e for e in summary["events"] if e["kind"] == "lost"]
    assert summary["covering"]["max"] == 3 and summary["covering"]["min"] == 1
    assert summary["tracking_error_m"]["settled_rms"] is not None
    assert all(flew.values())  # both PX4 on the shared endpoint were commanded, and the copter


@pytest.mark.slow(seconds=20)
def test_a_silent_vehicle_is_lost_then_recovered_and_rejoins(tmp_path):
    path = fleet_file(tmp_path, three_uavs(), run={"duration": 12.0}, mavlink={"link_timeout_s": 1.0})
    summary_path = tmp_path / "summary.json"
    with mock_vehicles(path) as sim:
        proc = gcs("run", "--fleet", str(path), "--summary", str(summary_path), "--rrd", str(tmp_path / "r.rrd"))
        px4a = sim.vehicle(2)
        wait_for_mission(proc, ["ardu", "px4a", "px4b"])
        sim.silence(2, 3.0)  # PX4 runs its failsafe (Hold) while gcs hears nothing
        wait_for(lambda: px4a.mode == "LOITER", "the PX4 failsafe")
        wait_for(lambda: px4a.mode == "OFFBOARD" and sim.plant.law[px4a.row] == Law.VELOCITY, "gcs taking it back")
        code, _, err = finish(proc)
    assert code == 0, err
    summary = json.loads(summary_path.read_text())
    kinds = [(e["uav"], e["kind"]) for e in summary["events"]]
    assert kinds.index(("px4a", "lost")) < kinds.index(("px4a", "recovered"))
    assert ("px4a", "mode_lost") in kinds  # it came back in Hold; gcs put it back in OFFBOARD
    assert summary["covering"]["min"] == 2 and summary["covering"]["max"] == 3
    assert not [k for u, k in kinds if u != "px4a" and k == "lost"]


@pytest.mark.slow(seconds=12)
def test_px4_refuses_offboard_without_setpoints_and_gcs_recovers(tmp_path):
    uavs = [
        {"id": "px", "start": [100, 100], "autopilot": "px4", "endpoint": f"udpin:127.0.0.1:{free_port()}", "sysid": 4}
    ]
    # Ask for OFFBOARD without streaming first: PX4 says no; gcs keeps streaming and asks again.
    path = fleet_file(tmp_path, uavs, run={"duration": 3.0}, mavlink={"stream_before_offboard_s": 0.0})
    summary_path = tmp_path / "summary.json"
    with mock_vehicles(path) as sim:
        code, _, err = finish(
            gcs("run", "--fleet", str(path), "--summary", str(summary_path), "--rrd", str(tmp_path / "r.rrd"))
        )
        modes = [m for _, m in sim.vehicle(4).mode_log]
    assert code == 0, err
    summary = json.loads(summary_path.read_text())
    refusals = [e for e in summary["events"] if e["kind"] == "command_refused"]
    assert refusals and "Offboard is currently not available" in refusals[0]["detail"]
    assert "OFFBOARD" in modes and summary["covering"]["max"] == 1


def test_px4_mock_refuses_offboard_to_any_gcs_without_a_setpoint_stream(tmp_path):
    port = free_port()
    uavs = [{"id": "px", "start": [0, 0], "autopilot": "px4", "endpoint": f"udpin:127.0.0.1:{port}", "sysid": 7}]
    path = fleet_file(tmp_path, uavs)
    with mock_vehicles(path):
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
        try:
            assert conn.wait_heartbeat(timeout=10) is not None
            base, main, sub = mavutil.px4_map["OFFBOARD"]
            conn.mav.command_long_send(7, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, base, main, sub, 0, 0, 0, 0)
            answers = {}
            end = time.monotonic() + 5.0
            while len(answers) < 2 and time.monotonic() < end:  # the refusal's reason and its ACK
                m = conn.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=True, timeout=1)
                if m is not None:
                    answers[m.get_type()] = m
            ack, text = answers.get("COMMAND_ACK"), answers.get("STATUSTEXT")
            assert ack is not None and ack.command == mavlink.MAV_CMD_DO_SET_MODE
            assert ack.result == mavlink.MAV_RESULT_DENIED
            assert text is not None and "Offboard" in text.text
        finally:
            conn.close()


@pytest.mark.slow(seconds=8)
def test_ctrl_c_leaves_every_vehicle_holding_and_nothing_streams_after(tmp_path):
    path = fleet_file(tmp_path, three_uavs(), run={"duration": 600.0})
    with mock_vehicles(path) as sim:
        proc = gcs("run", "--fleet", str(path), "--rrd", str(tmp_path / "r.rrd"))
        wait_for_mission(proc, ["ardu", "px4a", "px4b"])
        wait_for(lambda: all(sim.plant.law[v.row] == Law.VELOCITY for v in sim.vehicles), "the mission under way")
        proc.send_signal(signal.SIGINT)
        code, _, err = finish(proc)
        stopped = time.monotonic()
        last = {v.sysid: v.last_setpoint for v in sim.vehicles}
        wait_for(lambda: time.monotonic() - stopped > 0.5, "half a second of quiet")  # the mock keeps running
        for vehicle in sim.vehicles:
            hold = "BRAKE" if vehicle.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA else "LOITER"
            assert vehicle.mode == hold, (vehicle.sysid, vehicle.mode)
            held_at = max(t for t, m in vehicle.mode_log if m == hold)
            assert vehicle.last_setpoint <= held_at  # the hold came after the last setpoint
            assert vehicle.last_setpoint == last[vehicle.sysid]  # and none since gcs stopped
    assert code == 130, err


def test_pymavlink_reads_the_ardupilot_mock_modes(tmp_path):
    port = free_port()
    uavs = [{"id": "a", "start": [0, 0], "autopilot": "ardupilot", "endpoint": f"udpout:127.0.0.1:{port}", "sysid": 9}]
    path = fleet_file(tmp_path, uavs)
    with mock_vehicles(path) as sim:
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
        try:
            conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            assert conn.wait_heartbeat(timeout=10) is not None
            assert conn.flightmode == "STABILIZE"
            assert "GUIDED" in conn.mode_mapping() and conn.mode_mapping()["GUIDED"] == 4
            wait_for(lambda: sim.vehicle(9).gps_ok(time.monotonic()), "the mock's GPS")
            conn.set_mode("GUIDED")  # pymavlink's own mode mapping and command
            wait_for(lambda: sim.vehicle(9).mode == "GUIDED", "GUIDED on the vehicle")
            heartbeat = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
            while heartbeat is not None and conn.flightmode != "GUIDED":
                heartbeat = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
            assert conn.flightmode == "GUIDED"
        finally:
            conn.close()


@pytest.mark.slow(seconds=6)
def test_a_fleet_that_never_becomes_ready_is_reported(tmp_path):
    # Nobody serves this endpoint: gcs waits (bounded) and names the silent vehicle.
    uavs = [{"id": "ghost", "start": [0, 0], "endpoint": f"udpin:127.0.0.1:{free_port()}", "sysid": 3}]
    path = fleet_file(tmp_path, uavs, mavlink={"ready_timeout_s": 2.0})
    code, _, err = finish(gcs("run", "--fleet", str(path), "--rrd", str(tmp_path / "r.rrd")))
    assert code == 1
    assert "ghost: no heartbeat from sysid 3" in err and "Traceback" not in err


@pytest.mark.slow(seconds=10)
def test_a_run_reports_what_the_preflight_is_doing(tmp_path):
    path = fleet_file(tmp_path, three_uavs(), run={"duration": 2.0})
    with mock_vehicles(path):
        proc = gcs("run", "--fleet", str(path), "--rrd", str(tmp_path / "r.rrd"))
        wait_for_line(proc, "px4b: flying (OFFBOARD)")
        code, _, err = finish(proc)
    assert code == 0, err


@pytest.mark.slow(seconds=4)
def test_a_mavlink_boat_is_the_usv_and_a_tcp_endpoint_works(tmp_path):
    from gcs.config import load_fleet
    from gcs.vehicles.mavlink.backend import MavlinkBackend

    uavs = [
        {
            "id": "t",
            "start": [90, 90],
            "autopilot": "ardupilot",
            "endpoint": f"tcp:127.0.0.1:{free_port(socket.SOCK_STREAM)}",
            "sysid": 1,
        }
    ]
    path = fleet_file(
        tmp_path,
        uavs,
        usv={"start": [100, 100], "velocity": [1.0, -0.5], "endpoint": f"udpin:127.0.0.1:{free_port()}", "sysid": 250},
    )
    with mock_vehicles(path) as sim:
        backend = MavlinkBackend(load_fleet(path))
        try:
            backend.preflight({"t": 4.0}, 30.0, lambda line: None, lambda: False)
            assert backend.vehicles["t"].stage.value == "flying"  # over TCP
            wait_for(lambda: backend.boat is not None and backend.boat.position_seen, "the boat's position")
            boat_row = sim.boat.row
            wait_for(
                lambda: (backend._update(), abs(backend.usv().position[0] - sim.plant.position[boat_row, 0]) < 0.2)[1],
                "gcs to see the boat where it is",
            )
            usv = backend.usv()
            assert usv.position[0] > 100.0  # it has moved east at 1 m/s from its start
            assert usv.velocity == pytest.approx([1.0, -0.5], abs=0.05)
            assert usv.fresh
            sim.boat.kill(time.monotonic())  # silent: the USV is where it was, not fresh, never the file's
            wait_for(lambda: (backend._update(), not backend.usv().fresh)[1], "the boat to go stale", timeout=10.0)
            stale = backend.usv()
            assert stale.position[0] == pytest.approx(usv.position[0], abs=5.0) and stale.velocity.tolist() == [0, 0]
            assert stale.age_s >= backend.config.mavlink.link_timeout_s
        finally:
            backend.hold_all_and_wait()
            backend.close()


@pytest.mark.slow(seconds=8)
def test_a_configured_boat_not_there_keeps_the_mission_from_starting(tmp_path):
    """The ArduRover boat closed its link at once, and gcs flew the whole mission on the fleet
    file's kinematic USV (issue 29): a configured usv.endpoint is waited for, like a UAV."""
    from gcs.config import load_fleet
    from gcs.vehicles.base import PreflightError
    from gcs.vehicles.mavlink.backend import MavlinkBackend

    uavs = three_uavs()[:1]
    served = fleet_file(tmp_path, uavs)
    boat = {"start": [100, 100], "velocity": [1.0, 0.0], "endpoint": f"udpin:127.0.0.1:{free_port()}", "sysid": 250}
    (tmp_path / "with-boat").mkdir()
    path = fleet_file(tmp_path / "with-boat", uavs, usv=boat)
    with mock_vehicles(served):  # serves the UAV, not the boat
        backend = MavlinkBackend(load_fleet(path))
        shown: list[dict[str, str]] = []
        try:
            with pytest.raises(PreflightError, match="usv"):
                backend.preflight({"ardu": 4.0}, 6.0, lambda line: None, lambda: False, show=shown.append)
            assert backend.vehicles["ardu"].stage.value == "flying"  # the UAV was ready; the boat was not
            assert shown[-1]["usv"] == "a heartbeat from sysid 250"
        finally:
            backend.hold_all_and_wait()
            backend.close()


@pytest.mark.slow(seconds=19)
def test_the_preflight_says_each_refusal_once_with_its_count(tmp_path):
    """A fresh autopilot refuses to arm until it is ready, and says why each time it is asked:
    gcs reports each text once per vehicle, with how often it came, and what each waits for."""
    uavs = three_uavs()[:2]
    # Arming refused for 12 s of the vehicles' clock, which starts before gcs's (its start-up, a few
    # seconds on a loaded machine): enough for several refusals, whatever gcs's start took.
    sim = {"fast": False, "heartbeat_after_s": 0.1, "gps_after_s": 0.5, "arming_after_s": 12.0}
    path = fleet_file(tmp_path, uavs, run={"duration": 2.0}, sim=sim)
    with mock_vehicles(path):
        proc = gcs("run", "--fleet", str(path), "--rrd", str(tmp_path / "r.rrd"), "--summary", str(tmp_path / "s.json"))
        code, out, err = finish(proc)
    assert code == 0, err
    text = "PreArm: Waiting for sensors to settle"
    for uav in ("ardu", "px4a"):
        said = [line for line in out.splitlines() if text in line and f" {uav} " in f" {line.replace(':', ' ')} "]
        assert 1 <= len(said) <= 4, said  # as a STATUSTEXT and as the refusal: once each, then counted
        assert any("while getting ready)" in line for line in said), said
        assert f"{uav}: takeoff, waiting for arming" in out
    summary = json.loads((tmp_path / "s.json").read_text())
    texts = [e for e in summary["events"] if e["kind"] == "statustext" and text in e.get("detail", "")]
    assert len(texts) == 2 and all("while getting ready" in e["detail"] for e in texts)


@pytest.mark.slow(seconds=35)
def test_a_px4_relaunched_the_moment_it_lands_flies_again(tmp_path):
    """PX4 stays armed on the ground 2 s after "Landing detected" (COM_DISARM_LAND), and a
    take-off begun then is disarmed under it: on real PX4 SIH a UAV relaunched the tick it landed
    stood on the ground to the end of the run. Landed is now disarmed."""
    uavs = three_uavs()[1:]
    path = fleet_file(
        tmp_path,
        uavs,
        battery={"schedule": [{"at": 2, "leave": ["px4a"]}, {"at": 3, "return": 1}]},  # charged before it lands
        run={"duration": 22.0},
    )
    summary_path = tmp_path / "summary.json"
    with mock_vehicles(path):
        code, _, err = finish(
            gcs("run", "--fleet", str(path), "--summary", str(summary_path), "--rrd", str(tmp_path / "r.rrd"))
        )
    assert code == 0, err
    summary = json.loads(summary_path.read_text())
    assert events_of(summary, "px4a") == ["leave", "landed", "charged", "launch", "rejoin"], summary["events"]
    times = {e["kind"]: e["t"] for e in summary["events"] if e["uav"] == "px4a"}
    assert times["launch"] - times["landed"] < 0.5  # relaunched at once
