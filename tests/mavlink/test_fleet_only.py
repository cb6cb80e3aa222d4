"""Only the fleet is heard and spoken to (issue: keep the fleet apart, inside, and ours): MAVLink 2
signing, a second address claiming a fleet sysid, foreign sysids, and a STATUSTEXT flood."""

from __future__ import annotations

import json
import select
import socket
import threading
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.config import ConfigError, dump_fleet, load_fleet, signing_key
from gcs.record.reader import read_run
from gcs.vehicles.mavlink.link import Link, LinkHub, signing_timestamp
from gcs.vehicles.mavlink.telemetry import STATUSTEXT_BURST
from gcs.vehicles.mavlink.vehicle import MavlinkVehicle
from sim_backend.faults import FaultEvent, Faults

from .env import SendingLink, finish, fleet_file, free_port, gcs, mock_vehicles, wait_for, wait_for_line

KEY = bytes(range(32))


def encoder(sysid: int = 1, key: bytes | None = None, timestamp: int | None = None) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = signing_timestamp() if timestamp is None else timestamp
    return mav


def heartbeat(mav: mavlink.MAVLink) -> bytes:
    return mav.heartbeat_encode(2, 3, 0, 0, 0).pack(mav)


def deliver(link: Link, datagrams: list[bytes]) -> list:
    """Send datagrams to a udpin link from one socket; what the link parsed from them."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as out:
        for data in datagrams:
            out.sendto(data, link.transport.sock.getsockname())
        got: list = []
        end = time.monotonic() + 5.0
        while time.monotonic() < end:
            ready, _, _ = select.select([link.transport.fileno()], [], [], 0.2)
            if not ready:
                break
            got += link.read()
        return got


@pytest.fixture
def signed_link():
    link = Link(f"udpin:127.0.0.1:{free_port()}", signing_key=KEY)
    yield link
    link.close()


def test_with_signing_only_messages_signed_with_the_key_are_heard(signed_link):
    mav1 = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    v1 = mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 0, 3).pack(mav1, force_mavlink1=True)
    got = deliver(
        signed_link,
        [heartbeat(encoder(key=KEY)), heartbeat(encoder()), heartbeat(encoder(key=b"\x01" * 32)), v1],
    )
    assert len(got) == 1 and got[0].get_srcSystem() == 1 and got[0]._signed
    assert signed_link.unsigned == 2  # the MAVLink 2 frame without a signature, and the MAVLink 1 one
    assert signed_link.bad_signatures == 1 and signed_link.bad_data == 0


def test_a_forged_frame_from_the_future_does_not_lock_out_the_real_stream(signed_link):
    """pymavlink stores a frame's timestamp before checking its signature: one forged frame far
    ahead made every genuine one after it look like a replay."""
    now = signing_timestamp()
    forged = heartbeat(encoder(key=b"\x02" * 32, timestamp=now + 10**12))
    genuine = [heartbeat(encoder(key=KEY, timestamp=now + k)) for k in range(1, 4)]
    got = deliver(signed_link, [genuine[0], forged, genuine[1], genuine[2]])
    assert len(got) == 3 and signed_link.bad_signatures == 1


def test_what_gcs_sends_is_signed_with_the_key(signed_link):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as vehicle:
        vehicle.sendto(heartbeat(encoder(key=KEY)), signed_link.transport.sock.getsockname())
        assert select.select([signed_link.transport.fileno()], [], [], 5.0)[0]
        for address, message in signed_link.read_from():
            assert signed_link.admit(message.get_srcSystem(), address)
        signed_link.send(signed_link.encoder.heartbeat_encode(6, 8, 0, 0, 0), 1)
        vehicle.settimeout(5.0)
        data = vehicle.recv(65536)
    parser = mavlink.MAVLink(None)
    parser.signing.secret_key = KEY
    parser.signing.allow_unsigned_callback = lambda *_: False
    message = parser.parse_char(data)
    assert message is not None and message._signed and message.get_srcSystem() == 255


def test_the_signing_key_comes_from_a_file_or_the_environment_and_is_never_dumped(tmp_path, monkeypatch):
    key_file = tmp_path / "fleet.key"
    key_file.write_text(KEY.hex() + "\n")
    path = fleet_file(tmp_path, [{"id": "uav1", "endpoint": "udpin:127.0.0.1:14550"}])
    config = load_fleet(path, ["mavlink.signing.key_file=fleet.key"])  # relative to the fleet file
    assert signing_key(config) == KEY
    assert KEY.hex() not in dump_fleet(config)
    key_file.write_text("correct horse battery staple")  # a passphrase: its SHA-256, as MAVProxy's
    import hashlib

    assert signing_key(config) == hashlib.sha256(b"correct horse battery staple").digest()
    monkeypatch.setenv("MY_FLEET_KEY", KEY.hex())
    assert signing_key(load_fleet(path, ["mavlink.signing.key_env=MY_FLEET_KEY"])) == KEY
    monkeypatch.setenv("GCS_SIGNING_KEY", "fleet passphrase")
    assert signing_key(load_fleet(path)) == hashlib.sha256(b"fleet passphrase").digest()
    monkeypatch.delenv("GCS_SIGNING_KEY")
    assert signing_key(load_fleet(path)) is None
    for bad, message in (
        (["mavlink.signing.key_file=missing.key"], "no such file"),
        (["mavlink.signing.key_env=NOT_SET_ANYWHERE"], "is not set"),
        (["mavlink.signing.key_file=fleet.key", "mavlink.signing.key_env=MY_FLEET_KEY"], "not both"),
    ):
        with pytest.raises(ConfigError, match=message):
            load_fleet(path, bad)


def test_a_foreign_sysid_is_never_sent_to_and_is_counted():
    link = Link(f"udpin:127.0.0.1:{free_port()}")
    hub = LinkHub([link])
    heard: list = []
    hub.route(link, 1, heard.append)
    try:
        own, foreign = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
        for s in (own, foreign):
            s.bind(("127.0.0.1", 0))
            s.setblocking(False)
        own.sendto(heartbeat(encoder(1)), link.transport.sock.getsockname())
        for _ in range(5):
            foreign.sendto(heartbeat(encoder(7)), link.transport.sock.getsockname())
        wait_for(lambda: _pump(hub, link) >= 6, "six messages", timeout=5.0)
        link.send(link.encoder.heartbeat_encode(6, 8, 0, 0, 0))  # to every vehicle of the link
        link.send(link.encoder.heartbeat_encode(6, 8, 0, 0, 0), 1)
        ready, _, _ = select.select([own], [], [], 5.0)
        assert ready and own.recv(65536)
        time.sleep(0.2)  # nothing may arrive: give it the time a datagram on loopback takes, and more
        with pytest.raises(BlockingIOError):
            foreign.recv(65536)
        assert len(heard) == 1 and hub.foreign == {(0, 7): 5}
        own.close()
        foreign.close()
    finally:
        link.close()


def _pump(hub: LinkHub, link: Link) -> int:
    ready, _, _ = select.select([link.transport.fileno()], [], [], 0.2)
    if ready:
        for address, message in link.read_from():
            hub._dispatch(0, link, message, address)
    return hub.messages


def test_a_statustext_flood_becomes_a_few_events_and_a_count():
    events: list = []
    now = [0.0]
    vehicle = MavlinkVehicle("uav1", SendingLink(), 1, clock=lambda: now[0], events=lambda *e: events.append(e))
    companion = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    for k in range(10_000):
        now[0] = k * 1e-4  # 10 000 in one second
        message = companion.statustext_encode(mavlink.MAV_SEVERITY_WARNING, f"fault {k}".encode())
        message.pack(companion)  # as it came: its header names the component
        vehicle._apply(message, now[0])
    said = [e for e in events if e[1] == "statustext"]
    assert STATUSTEXT_BURST <= len(said) <= STATUSTEXT_BURST + 2
    assert [e[1] for e in events].count("statustext_flood") == 1
    assert sum(vehicle.statustext_suppressed.values()) == 10_000 - len(said)
    assert not vehicle.statustext  # not the autopilot's: never a refusal's reason
    own = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    message = own.statustext_encode(mavlink.MAV_SEVERITY_WARNING, b"Arm: Need Position Estimate")
    message.pack(own)
    vehicle._apply(message, 1.0)
    assert events[-1][1:] == ("statustext", "Arm: Need Position Estimate")  # the autopilot's own bucket


# -- the whole loop over MAVLink ---------------------------------------------------------------


def two_uavs(port: int) -> list[dict]:
    return [
        {"id": "uav1", "start": [60, 60], "endpoint": f"udpin:127.0.0.1:{port}", "sysid": 1},
        {"id": "uav2", "start": [140, 140], "endpoint": f"udpin:127.0.0.1:{port}", "sysid": 2, "autopilot": "px4"},
    ]


class Spoofer(threading.Thread):
    """Another program claiming sysid 1, 5 km away, at 50 Hz; keeps what gcs sends it."""

    def __init__(self, port: int, key: bytes | None = None) -> None:
        super().__init__(daemon=True)
        self.port = port
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.mav = encoder(1, key)
        self.stop = threading.Event()
        self.sent = 0
        self.received: list[str] = []

    def run(self) -> None:
        lat, lon = int((-35.363261 + 0.045) * 1e7), int(149.165230 * 1e7)  # 5 km north of the origin
        t0 = time.monotonic()
        while not self.stop.wait(0.02):
            boot_ms = int((time.monotonic() - t0) * 1000) + 10_000_000
            for message in (
                self.mav.heartbeat_encode(2, 3, 0b10000000, 4, 4),
                self.mav.global_position_int_encode(boot_ms, lat, lon, 600_000, 20_000, 0, 0, 0, 0),
            ):
                self.sock.sendto(message.pack(self.mav), ("127.0.0.1", self.port))
                self.sent += 1
            try:
                while True:
                    data = self.sock.recv(65536)
                    parser = mavlink.MAVLink(None)
                    parser.robust_parsing = True
                    self.received += [m.get_type() for m in parser.parse_buffer(data) or []]
            except BlockingIOError:
                pass

    def close(self) -> None:
        self.stop.set()
        self.join(timeout=5.0)
        self.sock.close()


@pytest.mark.slow(seconds=17)
@pytest.mark.parametrize("signed", [False, True], ids=["another-address", "signed"])
def test_a_spoofer_neither_moves_gcs_view_nor_hears_the_fleet(tmp_path, signed):
    """Measured before: a spoofer's sysid-5 positions 5 km away were believed (settled rms 386 m)
    and it received 6003 of the fleet's setpoints. Without signing the spoofer comes from another
    address once the vehicle is bound; with signing it may come first, unsigned."""
    port = free_port()
    sections: dict = {"run": {"duration": 10.0, "settle_s": 2.0}}
    if signed:
        (tmp_path / "fleet.key").write_text("a shared fleet passphrase")
        sections["mavlink"] = {"signing": {"key_file": "fleet.key"}}
    path = fleet_file(tmp_path, two_uavs(port), **sections)
    summary_path, rrd = tmp_path / "summary.json", tmp_path / "spoofed.rrd"
    spoofer = Spoofer(port, key=b"\x09" * 32 if signed else None)
    spoofer_port = spoofer.sock.getsockname()[1]
    with mock_vehicles(path):
        proc = gcs("run", "--fleet", str(path), "--summary", str(summary_path), "--rrd", str(rrd))
        if signed:
            spoofer.start()  # from the start: signing, not the order, keeps it out
        wait_for_line(proc, "uav1: flying")  # bound to its own address by now
        if not signed:
            spoofer.start()
        code, _, err = finish(proc, timeout=90)
    spoofer.close()
    assert code == 0, err[-3000:]
    summary = json.loads(summary_path.read_text())
    assert spoofer.sent > 200
    assert spoofer.received == []  # not one setpoint, nor a heartbeat
    run = read_run(rrd)
    assert abs(run.state["y"][:, 0]).max() < 500  # never believed 5 km away
    assert summary["tracking_error_m"]["settled_rms"] < 2.0
    links = summary["links"]
    if signed:
        assert links["signing"] and links["bad_signature_dropped"] > 100
    else:
        (source,) = links["foreign_sources"]
        assert source["uav"] == "uav1" and source["messages"] > 100
        assert source["address"] == f"127.0.0.1:{spoofer_port}"
        kinds = [e["kind"] for e in summary["events"] if e["uav"] == "uav1"]
        assert kinds.count("foreign_source") == 1


@pytest.mark.slow(seconds=23)
def test_a_statustext_flood_leaves_the_loop_and_the_modes_alone(tmp_path):
    """Measured before: 9300 STATUSTEXT from a foreign component became 9304 events, a 1.17 MB
    summary and a stalled loop; every PX4 fell into its offboard-loss failsafe."""
    port = free_port()
    path = fleet_file(tmp_path, two_uavs(port), run={"duration": 16.0, "settle_s": 2.0})
    summary_path = tmp_path / "summary.json"
    # At 10 s of the vehicles' clock: after gcs has started its mission (its start-up, the warm-up
    # and the take-off took 6.2 s on a slow day), and before it ends (16 s of mission).
    flood = FaultEvent(at=10.0, fault="statustext_flood", uav="uav2", count=10_000, for_s=2.0)
    with mock_vehicles(path, Faults(events=[flood])):
        code, _, err = finish(gcs("run", "--fleet", str(path), "--summary", str(summary_path)), timeout=90)
    assert code == 0, err[-3000:]
    summary = json.loads(summary_path.read_text())
    said = [e for e in summary["events"] if e["uav"] == "uav2" and e["kind"] == "statustext"]
    assert len(said) < 40
    assert summary["links"]["statustext_suppressed"]["uav2"] + len(said) > 9_500  # a few lost in buffers at most
    flood_t = [e["t"] for e in summary["events"] if e["kind"] == "statustext_flood"]
    assert flood_t and flood_t[0] > 0  # the flood came while the fleet flew its mission
    assert not [e for e in summary["events"] if e["kind"] == "mode_lost"]
    assert summary["late_ticks"] < 10
    assert len(summary_path.read_bytes()) < 100_000
