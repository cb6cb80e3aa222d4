"""Telemetry that cannot be true is dropped and said once, never believed (issue: never crash,
never lie). Messages are encoded and decoded as they would be on the wire."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.vehicles.mavlink.vehicle import MavlinkVehicle


class _UpLink:
    up = True


def wire(message, sysid: int = 1, compid: int = 1):
    encoder = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    return mavlink.MAVLink(None).decode(bytearray(message.pack(encoder)))


def vehicle():
    events = []
    v = MavlinkVehicle("uav1", _UpLink(), sysid=1, clock=lambda: 0.0, events=lambda *e: events.append(e))
    return v, events


def heartbeat(autopilot: int):
    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, autopilot, 0, 0, 0, 3)


def test_a_heartbeat_from_an_autopilot_gcs_cannot_fly_is_reported_not_raised():
    v, events = vehicle()
    for _ in range(3):
        v._apply(wire(heartbeat(mavlink.MAV_AUTOPILOT_GENERIC)), now=1.0)
    assert v.autopilot is None and not v.link_ok(1.0)  # not heard: not a live vehicle
    assert [e[1] for e in events] == ["telemetry_rejected"] and v.rejected["heartbeat"] == 3
    v._apply(wire(heartbeat(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)), now=2.0)
    assert v.autopilot is not None and v.link_ok(2.0)


def test_a_position_out_of_range_is_dropped():
    v, events = vehicle()
    v._apply(wire(heartbeat(mavlink.MAV_AUTOPILOT_PX4)), now=0.0)
    bad = mavlink.MAVLink_global_position_int_message(1000, 950_000_000, 1_491_652_300, 584_000, 10_000, 0, 0, 0, 0)
    v._apply(wire(bad), now=0.5)
    assert not v.position_seen and v.lat == 0.0 and v.rejected["position"] == 1
    assert events[-1][1] == "telemetry_rejected" and "latitude 95" in events[-1][2]
    good = mavlink.MAVLink_global_position_int_message(1000, -353_632_610, 1_491_652_300, 584_000, 10_000, 0, 0, 0, 0)
    v._apply(wire(good), now=0.6)
    assert v.position_seen and math.isclose(v.lat, -35.363261)


def test_a_battery_above_a_full_charge_is_no_reading():
    v, _ = vehicle()
    status = mavlink.MAVLink_battery_status_message(0, 0, 0, 2500, [0] * 10, -1, -1, -1, 126)
    v._apply(wire(status), now=0.0)
    assert math.isnan(v.battery) and v.rejected["battery"] == 1
    v._apply(wire(mavlink.MAVLink_battery_status_message(0, 0, 0, 2500, [0] * 10, -1, -1, -1, 80)), now=0.1)
    assert v.battery == 0.8
