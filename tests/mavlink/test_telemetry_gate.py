"""Telemetry that cannot be true is dropped and said once, never believed (issue: never crash,
never lie). Messages are encoded and decoded as they would be on the wire."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.vehicles.mavlink.vehicle import MavlinkVehicle

from .env import SendingLink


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


def position(t_ms: int, lat: float = -35.363261, lon: float = 149.165230, rel_alt_m: float = 10.0):
    return mavlink.MAVLink_global_position_int_message(
        t_ms, round(lat * 1e7), round(lon * 1e7), round((584 + rel_alt_m) * 1e3), round(rel_alt_m * 1e3), 0, 0, 0, 0
    )


class _Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def flying_vehicle():
    """A vehicle gcs flies (stage FLYING), with a position, heard at t = 0."""
    from gcs.vehicles.mavlink.vehicle import Stage

    clock, events = _Clock(), []
    v = MavlinkVehicle("uav1", _UpLink(), sysid=1, clock=clock, events=lambda *e: events.append(e))
    armed = mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    v._apply(wire(mavlink.MAVLink_heartbeat_message(2, 3, armed, 4, 4, 3)), now=0.0)
    v._apply(wire(position(50_000)), now=0.0)
    v.stage = Stage.FLYING
    return v, events, clock


def test_a_vehicle_that_only_sends_heartbeats_is_not_live():
    """Any message counted as a live link: a restarted vehicle's HEARTBEATs kept gcs flying a
    position 19 m up that was no longer true."""
    v, _, _ = flying_vehicle()
    assert v.link_ok(1.0)
    beat = wire(mavlink.MAVLink_heartbeat_message(2, 3, mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 4, 4, 3))
    for t in (1.0, 2.0, 3.0, 3.5):
        v._apply(beat, now=t)
    assert v.heard(3.5) and not v.link_ok(3.5)  # heard, but its position is 3.5 s old


def test_boot_time_going_back_is_a_restart():
    from gcs.vehicles.mavlink.vehicle import Stage

    v, events, _ = flying_vehicle()
    v._apply(wire(position(1_500, rel_alt_m=0.0)), now=5.0)  # booted 1.5 s ago, on the ground
    assert ("uav1", "restarted", "boot time back from 50.0 s to 1.5 s") in events
    assert v.stage is Stage.CONNECTING and v.restarts == 1 and not v.armed
    assert v.position_seen and v.rel_alt == 0.0  # the restarted vehicle's own position is believed
    assert not v._streams_requested  # what it was asked to stream, it has forgotten: asked again


def test_a_late_position_overtaken_on_the_way_is_dropped():
    v, events, _ = flying_vehicle()
    v._apply(wire(position(50_200, lat=-35.363200)), now=0.2)
    v._apply(wire(position(50_100, lat=-35.363300)), now=0.25)  # sent before the last: reordered
    assert v.stale == 1 and math.isclose(v.lat, -35.3632) and v.restarts == 0 and not events


def test_disarmed_while_flying_is_not_flying():
    from gcs.vehicles.base import Flight

    v, events, _ = flying_vehicle()
    v._apply(wire(mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 3, 3)), now=1.0)
    assert events[-1][1] == "restarted" and v.flight is Flight.LANDED


def test_a_position_jump_no_vehicle_can_make_is_rejected_then_believed_if_it_stays():
    v, events, _ = flying_vehicle()
    jumped = -35.363261 + 500 / 111_320  # 500 m north, 0.1 s later
    v._apply(wire(position(50_100, lat=jumped)), now=0.1)
    assert math.isclose(v.lat, -35.363261) and v.rejected["jump"] == 1
    assert events[-1][1] == "telemetry_rejected" and "500 m in 0.10 s" in events[-1][2]
    v._apply(wire(position(50_600, lat=jumped)), now=0.6)
    assert math.isclose(v.lat, -35.363261)  # still rejected: not yet there for JUMP_ACCEPT_S
    v._apply(wire(position(51_200, lat=jumped)), now=1.2)
    assert math.isclose(v.lat, jumped, abs_tol=1e-6) and events[-1][1] == "position_jump"
    v._apply(wire(position(51_300, lat=jumped + 2 / 111_320)), now=1.3)  # 2 m in 0.1 s: flight
    assert math.isclose(v.lat, jumped + 2 / 111_320, abs_tol=1e-6)


def test_a_take_off_whose_acknowledgement_was_lost_is_not_retried_for_ever():
    """The resend of NAV_TAKEOFF is refused ("Takeoff: already flying"): the climb under way is
    its acknowledgement (with 30 % loss gcs retried until the ready timeout, then exit 1)."""
    v, events, clock = flying_vehicle()
    v.link = SendingLink()
    v.rel_alt = 0.0
    v.landed_state = mavlink.MAV_LANDED_STATE_ON_GROUND
    task = v._command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10, done=v._climbing)
    next(task)  # sent; its acknowledgement is lost
    clock.now = 1.5
    next(task)  # timed out: resent
    assert len(v.link.sent) == 2
    v.landed_state = mavlink.MAV_LANDED_STATE_TAKEOFF  # the first one was carried out: it climbs
    ack = mavlink.MAVLink_command_ack_message(mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_RESULT_FAILED, 0, 0, 255, 190)
    v._apply(wire(ack), now=1.6)
    with pytest.raises(StopIteration):
        next(task)  # the refusal of the resend, with the climb under way, is the acknowledgement
    assert not [e for e in events if e[1] == "command_refused"]


def test_a_command_whose_effect_is_seen_needs_no_acknowledgement():
    v, _, clock = flying_vehicle()
    v.link = SendingLink()
    seen = {"armed": False}
    task = v._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, done=lambda: seen["armed"])
    next(task)
    seen["armed"] = True  # the HEARTBEAT says armed; the ACK is lost
    clock.now = 0.2
    with pytest.raises(StopIteration):
        next(task)
    assert len(v.link.sent) == 1


def other_streams():
    """One of each stream gcs asks for besides the positions."""
    return [
        wire(mavlink.MAVLink_sys_status_message(0, 0, 0, 500, 12000, -1, 80, 0, 0, 0, 0, 0, 0)),
        wire(mavlink.MAVLink_battery_status_message(0, 0, 0, 2500, [0] * 10, -1, -1, -1, 80)),
        wire(mavlink.MAVLink_gps_raw_int_message(0, 3, 0, 0, 0, 0, 0, 0, 0, 10)),
        wire(mavlink.MAVLink_extended_sys_state_message(0, mavlink.MAV_LANDED_STATE_IN_AIR)),
    ]


def test_a_stream_that_never_comes_is_asked_for_again():
    """30 % loss: GPS_RAW_INT's request and its resends were lost, and with no fix gcs waited for
    one until the ready timeout (the legacy fallback used to cover it, at 2 Hz for every stream)."""
    clock = _Clock()
    v = MavlinkVehicle("uav1", SendingLink(), sysid=1, clock=clock, events=lambda *e: None, telemetry_hz=100.0)
    v._apply(wire(mavlink.MAVLink_heartbeat_message(2, 3, 0, 4, 4, 3)), now=0.0)
    v._streams_requested, v._streams_asked_at, v.stream_requests, v._link_was_ok = True, 0.0, 1, True
    gps_raw = mavlink.MAVLINK_MSG_ID_GPS_RAW_INT
    for tick in range(1, 501):  # 5 s: positions and every stream but GPS_RAW_INT
        clock.now = tick * 0.01
        v.inbox.append((clock.now, wire(position(50_000 + tick * 10))))
        if tick % 25 == 0:
            v.inbox.extend((clock.now, m) for m in other_streams() if m.get_msgId() != gps_raw)
        v.update(clock.now)
        v._streams = None  # answered by nobody
    assert v.stream_requests == 2 and v.gps_fix == 0


def test_a_position_stream_slower_than_asked_is_asked_for_again():
    """Under 20 % loss a SET_MESSAGE_INTERVAL and its retries were all lost: the vehicle kept
    its default rate (a few Hz), and a loop planned for 100 Hz positions through 0.2 s of
    latency went unstable on it (6.4 m settled rms). A stream that does not come at the rate
    asked is asked for again; one that does is left alone."""
    clock, events = _Clock(), []
    v = MavlinkVehicle(
        "uav1", SendingLink(), sysid=1, clock=clock, events=lambda *e: events.append(e), telemetry_hz=100.0
    )
    beat = wire(mavlink.MAVLink_heartbeat_message(2, 3, 0, 4, 4, 3))
    v._apply(beat, now=0.0)
    v._streams_requested, v._streams_asked_at, v.stream_requests = True, 0.0, 1  # asked, ack lost
    v._link_was_ok = True
    for tick in range(1, 1001):  # 10 s: positions at 4 Hz, the vehicle's default
        clock.now = tick * 0.01
        if tick % 25 == 0:
            v.inbox.append((clock.now, wire(position(50_000 + tick * 10))))
            v.inbox.append((clock.now, beat))
        v.update(clock.now)
        v._streams = None  # what was asked was never answered (the link loses it)
    assert v.stream_requests >= 3  # asked again after 3 s, then 6 s, ... while the stream stays slow
    intervals = [m for m in v.link.sent if m.get_type() == "COMMAND_LONG" and m.command == 511]
    assert intervals and intervals[-1].param1 == mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    assert intervals[-1].param2 == pytest.approx(1e4)  # 100 Hz

    fast = MavlinkVehicle("uav2", SendingLink(), sysid=1, clock=clock, events=lambda *e: None, telemetry_hz=100.0)
    fast._apply(beat, now=0.0)
    fast._streams_requested, fast._streams_asked_at, fast.stream_requests = True, 0.0, 1
    fast._link_was_ok = True
    for tick in range(1, 1001):  # at 80 Hz: 100 Hz through 20 % loss, and jitter that reorders pairs
        clock.now = tick * 0.01
        if tick % 5 != 0:
            fast.inbox.append((clock.now, wire(position(50_000 + (tick ^ 1) * 10))))
        if tick % 25 == 0:  # and the other streams, at 4 Hz
            fast.inbox.extend((clock.now, message) for message in other_streams())
        fast.update(clock.now)
    assert fast.stale > 100  # overtaken positions are not believed, but they are the stream's rate
    assert fast.stream_requests == 1 and fast.position_rate(clock.now, 3.0) == pytest.approx(80.0, rel=0.05)


def _run_stream_request(positions: bool):
    """The stream request task against a vehicle that acknowledges nothing (every ACK lost),
    streaming positions at 100 Hz or not at all; what gcs sent."""
    clock, link = _Clock(), SendingLink()
    v = MavlinkVehicle("uav1", link, sysid=1, clock=clock, events=lambda *e: None, telemetry_hz=100.0)
    v._apply(wire(mavlink.MAVLink_heartbeat_message(2, 3, 0, 4, 4, 3)), now=0.0)
    task = v._request_streams_task()
    for tick in range(1, 10_000):
        clock.now = tick * 0.01
        if positions:
            v._apply(wire(position(50_000 + tick * 10)), now=clock.now)
        try:
            next(task)
        except StopIteration:
            break
    return [m for m in link.sent if m.get_type() == "REQUEST_DATA_STREAM"]


def test_a_lost_acknowledgement_of_a_slow_stream_does_not_slow_the_positions():
    """The legacy fallback (REQUEST_DATA_STREAM, one rate for every stream) was sent at SYS_STATUS's
    1 Hz when that request's acknowledgements were lost, and took the positions to 1 Hz with it."""
    assert _run_stream_request(positions=True) == []  # positions at the rate asked: nothing legacy
    legacy = _run_stream_request(positions=False)  # no position stream: older firmware, perhaps
    assert len(legacy) == 1 and legacy[0].req_message_rate == 100 and legacy[0].start_stop == 1


def test_a_disarmed_vehicle_s_position_settling_is_believed_unsaid():
    """PX4 SIH's EKF2 moved its height by 2.1 m in 0.05 s some 7 s after boot, on the ground
    (issue 29): every UAV reported "jump" before the mission. Disarmed, nothing flies."""
    v, events, _ = flying_vehicle()
    v._apply(wire(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)), now=0.05)  # disarmed
    v._apply(wire(position(50_100, rel_alt_m=0.0)), now=0.1)  # found again, on the ground
    said = len(events)
    v._apply(wire(position(50_150, rel_alt_m=4.0)), now=0.15)  # 80 m/s, were it flying
    assert v.position_seen and not v.armed and v.alt_amsl == 588.0
    assert v.rel_alt == 0.0  # on the ground: height 0, whatever the estimate's reset
    assert "jump" not in v.rejected and not [e for e in events[said:] if "jump" in e[2]]


def test_the_height_is_the_amsl_altitude_above_the_ground_it_took_off_from():
    """PX4 SIH's relative_alt jumped 1-2 m back and forth from take-off on (its home altitude
    re-estimated every 2 s) while its AMSL altitude ran smooth: gcs measures the height itself."""
    v, _, _ = flying_vehicle()  # found in the air at 10 m: its own relative_alt, once
    assert v.rel_alt == 10.0
    for k, jitter in enumerate((1.5, -0.2, 0.9, -0.4)):
        said = mavlink.MAVLink_global_position_int_message(
            50_050 + 50 * k, round(-35.363261 * 1e7), round(149.165230 * 1e7), 594_000,
            round((10.0 + jitter) * 1e3), 0, 0, 0, 0,
        )  # fmt: skip
        v._apply(wire(said), now=0.05 * (k + 1))
        assert v.rel_alt == 10.0 and "jump" not in v.rejected
