"""What PX4 says, read whole: its STATUSTEXT in MAVLink 2 chunks, its events (which check fails,
for which modes), and a refusal's reason named; repeated events counted, not said again.

The frames marked "real" were recorded from PX4 SIH (the build in ../shared/sitl) refusing to arm
a quad that had landed from OFFBOARD: it sat in OFFBOARD, and "Arming denied: Resolve system
health failures first" came as two chunks ("...failures firs", "t").
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.vehicles.mavlink.link import _with_header
from gcs.vehicles.mavlink.px4_events import CHECKS, Px4Checks, decode_event, event_id
from gcs.vehicles.mavlink.repeats import Repeats
from gcs.vehicles.mavlink.telemetry import CHUNK_WAIT_S
from gcs.vehicles.mavlink.vehicle import MavlinkVehicle
from sim_backend.px4_events import check_report

# Real PX4 SIH's report after the landing: the summary, "no valid mission" (a note), "no offboard
# signal" (an error, blocking OFFBOARD), "no manual control input" (a warning), the health summary.
REAL_REPORT = [
    "fd1e0000e901019a0100e093a8014c7904008200000088000000100080000000b03a7f80b03a7f801a7c",
    "fd120000ea01019a0100d9c205014c79040083000000660800000014ccff",
    "fd120000eb01019a0100c71d2f014c790400840000003300400000143480",
    "fd120000ec01019a010029ed06014c7904008500000044ffffffff07fa86",
    "fd120000ed01019a010027371d014c7904008600000088000a180238ffa2",
]


class _UpLink:
    up = True


class _Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def px4(clock: _Clock | None = None) -> tuple[MavlinkVehicle, list[tuple[str, str, str]]]:
    events: list[tuple[str, str, str]] = []
    v = MavlinkVehicle("px", _UpLink(), sysid=1, clock=clock or _Clock(), events=lambda *e: events.append(e))
    return v, events


def wire(message, sysid: int = 1, compid: int = 1):
    """``message`` packed and parsed as a Link parses it (PX4's EVENT given its sender)."""
    encoder = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    return _with_header(parser.parse_buffer(bytearray(message.pack(encoder)))[0])


def statustext(text: str, chunk_id: int = 0, seq: int = 0, severity: int = mavlink.MAV_SEVERITY_WARNING):
    return mavlink.MAVLink_statustext_message(severity, text.encode(), chunk_id, seq)


def test_an_events_id_is_the_hash_of_its_name_as_real_px4_sends_it():
    # check_modes_offboard_signal's id in the real frame above: 0x012f1dc7 (component 1).
    assert event_id("check_modes_offboard_signal") == 0x012F1DC7
    assert len({event_id(name) for name in CHECKS}) == len(CHECKS)


def test_real_px4s_report_reads_as_offboard_blocked_by_its_signal_only():
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    checks = Px4Checks()
    for frame in REAL_REPORT:
        (message,) = parser.parse_buffer(bytearray(bytes.fromhex(frame)))
        message = _with_header(message)
        assert message.get_type() == "UNKNOWN_410" and (message.get_srcSystem(), message.get_srcComponent()) == (1, 1)
        raw = bytes(message.get_msgbuf())
        checks.feed(decode_event(raw[10 : 10 + raw[1]]))
    assert checks.blocking("OFFBOARD") == [CHECKS["check_modes_offboard_signal"]]
    assert checks.blocking("LOITER") == []  # Hold can be armed in: the warning and the note block nothing


def test_the_mocks_events_are_real_px4s_frames():
    """The PX4 mock's EVENT (sim_backend.px4_events) as real PX4 packs it: the same bytes for the
    same values (the check event of the real report: id, boot time, sequence, levels, modes)."""
    from sim_backend.px4_events import EventMessage

    real = bytes.fromhex(REAL_REPORT[2])
    message = EventMessage(event_id("check_modes_offboard_signal"), 0x4794C, 0x84, 3, bytes([0, 0x40, 0, 0, 0x14]))
    encoder = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    encoder.seq = real[4]
    assert message.pack(encoder) == real


def test_a_report_says_which_checks_block_which_modes_errors_only():
    checks = Px4Checks()
    report = check_report(
        {"check_modes_offboard_signal": 1 << 14, "check_modes_global_pos": (1 << 4) | (1 << 14)}, 1000, 7
    )
    for message in report:
        frame = message.pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=1))
        checks.feed(decode_event(frame[10 : 10 + frame[1]]))
    assert checks.blocking("OFFBOARD") == [CHECKS["check_modes_offboard_signal"], CHECKS["check_modes_global_pos"]]
    assert checks.blocking("LOITER") == [CHECKS["check_modes_global_pos"]]
    assert checks.blocking("LAND") == []
    # the next report replaces it: the position is back
    for message in check_report({"check_modes_offboard_signal": 1 << 14}, 2000, 20):
        frame = message.pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=1))
        checks.feed(decode_event(frame[10 : 10 + frame[1]]))
    assert checks.blocking("LOITER") == [] and checks.blocking("OFFBOARD") == [CHECKS["check_modes_offboard_signal"]]


def test_chunks_of_one_text_are_said_once_whole():
    v, events = px4()
    v._apply(wire(statustext("Arming denied: Resolve system health failures firs", 9, 0)), now=1.0)
    assert events == []  # 50 characters: more to come
    v._apply(wire(statustext("t", 9, 1)), now=1.01)
    assert events == [("px", "statustext", "Arming denied: Resolve system health failures first")]
    assert v.statustext[-1][2] == "Arming denied: Resolve system health failures first"
    v._apply(wire(statustext("Takeoff detected", 10, 0, mavlink.MAV_SEVERITY_INFO)), now=2.0)
    assert v.statustext[-1][2] == "Takeoff detected" and len(events) == 1  # (info: kept, not an event)


def test_a_text_whose_last_chunk_is_lost_is_said_as_far_as_it_came():
    clock = _Clock()
    v, events = px4(clock)
    v._apply(wire(statustext("x" * 50, 3, 0)), now=0.0)
    clock.now = CHUNK_WAIT_S / 2
    v.update(clock.now)
    assert events == []
    clock.now = CHUNK_WAIT_S + 0.1
    v.update(clock.now)
    assert events == [("px", "statustext", "x" * 50 + " ...")]


def test_a_refused_arming_names_the_check_that_blocks_the_mode_it_is_in():
    clock = _Clock()
    v, events = px4(clock)
    offboard = 6 << 16  # PX4's custom mode: main mode 6
    heartbeat = mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, offboard, 0, 3
    )
    v._apply(wire(heartbeat), now=0.0)
    assert v.mode == "OFFBOARD"
    for message in check_report({"check_modes_offboard_signal": 1 << 14}, 1000, 1):
        v._apply(wire(message), now=0.0)
    sent = []
    v.link = type(
        "L", (), {"up": True, "encoder": mavlink.MAVLink(None, 255, 190), "send": lambda *a: sent.append(a)}
    )()
    task = v._arm()
    next(task)  # the command goes out
    v._apply(wire(statustext("Arming denied: Resolve system health failures firs", 4, 0)), now=0.05)
    v._apply(wire(statustext("t", 4, 1)), now=0.05)
    ack = mavlink.MAVLink_command_ack_message(
        mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_RESULT_TEMPORARILY_REJECTED, 0, 0, 255, 190
    )
    v._apply(wire(ack), now=0.06)
    clock.now = 0.06
    try:
        next(task)
    except Exception as exc:  # CommandFailed: the step is tried again later
        refusal = str(exc)
    assert refusal == (
        "arm/disarm temporarily rejected: Arming denied: Resolve system health failures first"
        f" (failing in OFFBOARD: {CHECKS['check_modes_offboard_signal']})"
    )
    assert events[-1] == ("px", "command_refused", refusal)


def test_repeats_are_counted_and_said_with_their_count():
    repeats = Repeats(window_s=10.0)
    refused = ("px", "command_refused", "arm/disarm temporarily rejected")
    said = []
    for k in range(13):  # every 2 s for 24 s, as PX4 refused
        said += repeats.filter([refused], now=2.0 * k)
    said += repeats.flush(now=24.0)
    assert said == [
        refused,
        ("px", "command_refused", "arm/disarm temporarily rejected (x5 in the last 10 s)"),
        ("px", "command_refused", "arm/disarm temporarily rejected (x5 in the last 10 s)"),
        ("px", "command_refused", "arm/disarm temporarily rejected (x2 in the last 4 s)"),
    ]
    assert repeats.filter([("px", "lost", "")], now=30.0) == [("px", "lost", "")]  # another event: said
