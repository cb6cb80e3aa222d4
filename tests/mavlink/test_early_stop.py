"""A run that stops before the mission keeps its records (issue: never crash, never lie):
interrupted while getting ready, or given up on, it writes a summary that says "nothing known"
rather than zeros, events at when they were said, and a recording gcs inspect reads."""

from __future__ import annotations

import json
import signal

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.record.inspect import inspect_recording
from gcs.vehicles.mavlink.vehicle import MavlinkVehicle, Stage
from sim_backend.faults import FaultEvent, Faults

from .env import SendingLink, finish, fleet_file, free_port, gcs, mock_vehicles, wait_for_line


def two_uavs() -> list[dict]:
    return [
        {"id": "ardu", "start": [60, 60], "autopilot": "ardupilot", "endpoint": f"udpout:127.0.0.1:{free_port()}"},
        {"id": "px4", "start": [140, 60], "autopilot": "px4", "endpoint": f"udpin:127.0.0.1:{free_port()}"},
    ]


SLOW_GPS = {"fast": False, "heartbeat_after_s": 0.2, "arming_after_s": 0.5, "gps_after_s": 60.0}


@pytest.mark.slow(seconds=10)
def test_interrupted_while_getting_ready(tmp_path):
    path = fleet_file(tmp_path, two_uavs())
    summary_path, rrd = tmp_path / "summary.json", tmp_path / "r.rrd"
    refused = Faults(events=[FaultEvent(at=0.0, fault="refuse_mode", uav="ardu", for_s=600.0)])
    with mock_vehicles(path, refused):
        run = gcs("run", "--fleet", str(path), "--summary", str(summary_path), "--rrd", str(rrd))
        wait_for_line(run, "command refused")
        wait_for_line(run, "px4: flying")
        run.send_signal(signal.SIGINT)
        code, _, err = finish(run)
    assert code == 130, err[-2000:]
    summary = json.loads(summary_path.read_text())
    assert summary["interrupted"] and summary["ticks"] == 0
    assert summary["airborne"]["min"] is None and summary["tracking_error_m"]["final_max"] is None
    said = [e for e in summary["events"] if e["uav"] == "ardu" and e["kind"] == "command_refused"]
    assert said and "fault injected" in said[0]["detail"], summary["events"]
    assert all(e["t"] <= 0.0 for e in summary["events"])
    assert said[0]["t"] < -0.5  # when it was said, before the end: not stamped t = 0
    again = inspect_recording(rrd)
    assert again["ticks"] == 0 and {e["kind"] for e in again["events"]} == {e["kind"] for e in summary["events"]}


@pytest.mark.slow(seconds=7)
def test_a_fleet_that_never_gets_ready_writes_its_summary(tmp_path):
    path = fleet_file(tmp_path, two_uavs(), sim=SLOW_GPS, mavlink={"ready_timeout_s": 3.0})
    summary_path, rrd = tmp_path / "summary.json", tmp_path / "r.rrd"
    with mock_vehicles(path):
        code, out, err = finish(gcs("run", "--fleet", str(path), "--summary", str(summary_path), "--rrd", str(rrd)))
    assert code == 1
    assert "the fleet did not become ready" in err and "Traceback" not in err
    summary = json.loads(summary_path.read_text())
    assert "did not become ready" in summary["error"] and "no position fix" in summary["error"]
    assert "gcs run: mavlink" in out  # the summary is printed, as after any run
    assert inspect_recording(rrd)["ticks"] == 0


def test_a_vehicle_armed_on_the_ground_is_disarmed_on_exit_not_left_armed():
    """PX4s were left armed on the ground when a run stopped during take-off."""
    link = SendingLink()
    v = MavlinkVehicle("px4", link, sysid=2, clock=lambda: 0.0)
    beat = mavlink.MAVLink_heartbeat_message(2, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 3, 3)
    v._apply(mavlink.MAVLink(None).decode(bytearray(beat.pack(mavlink.MAVLink(None, 2, 1)))), now=0.0)
    v.armed, v.stage, v.landed_state = True, Stage.TAKEOFF, mavlink.MAV_LANDED_STATE_ON_GROUND
    v.hold()
    v.update(0.0)
    commands = [(m.command, m.param1) for m in link.sent if m.get_type() == "COMMAND_LONG"]
    assert (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0) in commands
