"""gcs's own UDP transport (issue: never crash, never lie): new senders while sending, senders
forgotten, a truncated datagram that must not destroy the next, and one program per port."""

from __future__ import annotations

import select
import socket
import threading

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.config import ConfigError, load_fleet
from gcs.run.serve import sim_spec
from gcs.vehicles.mavlink.backend import MavlinkBackend
from gcs.vehicles.mavlink.link import Link, UdpTransport
from sim_backend.server import SimFleet

from .env import fleet_file, free_port


def frame(sysid: int = 1, seq: int = 0) -> bytes:
    encoder = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    encoder.seq = seq
    return mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 0, 3).pack(encoder)


def received(link: Link, expected: int, timeout: float = 5.0) -> list:
    """Read the link until ``expected`` messages came (bounded by select's timeout)."""
    return [message for _, message in _read_from(link, expected, timeout)]


def test_new_senders_while_the_control_thread_sends_never_raise():
    """pymavlink's udpin grew its set of senders on the reader thread while the control thread
    iterated it: 'Set changed size during iteration' (1-4 % per new address). Now the first
    address a system id is heard from is the one it is bound to, and the rest are counted."""
    port = free_port()
    link = Link(f"udpin:127.0.0.1:{port}")
    senders = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(200)]
    for s in senders:
        s.bind(("127.0.0.1", 0))
    first = senders[0].getsockname()
    errors: list[BaseException] = []
    done = threading.Event()

    def send_forever() -> None:
        message = link.encoder.heartbeat_encode(6, 8, 0, 0, 0)
        try:
            while not done.is_set():
                link.send(message)
                link.send(message, 1)
        except BaseException as exc:  # what the test looks for
            errors.append(exc)

    sender = threading.Thread(target=send_forever)
    sender.start()
    admitted = 0
    try:
        for s in senders:
            s.sendto(frame(), ("127.0.0.1", port))
            for address, message in _read_from(link, 1):
                admitted += link.admit(message.get_srcSystem(), address)
    finally:
        done.set()
        sender.join(timeout=10.0)
        for s in senders:
            s.close()
        link.close()
    assert not errors
    assert admitted == 1 and link.bound_address(1) == first
    assert link.foreign_source_total == 199 and len(link.foreign_sources) == 199
    assert [kind for _, kind, _ in link.notices] == ["foreign_source"] * 199  # each said once


def test_a_bound_address_silent_for_long_may_be_replaced():
    """A vehicle restarted on a new port is heard again once its old address has been silent
    for the rebinding time; until then the new address is not believed."""
    now = [0.0]
    link = Link(f"udpin:127.0.0.1:{free_port()}", rebind_after_s=3.0, clock=lambda: now[0])
    try:
        a, b = ("127.0.0.1", 40001), ("127.0.0.1", 40002)
        assert link.admit(1, a)
        now[0] = 2.0
        assert not link.admit(1, b) and link.admit(1, a)  # a is still there: b is not believed
        now[0] = 5.5
        assert link.admit(1, b) and link.bound_address(1) == b  # a silent 3.5 s: b takes it
        assert not link.admit(1, a)
        assert [kind for _, kind, _ in link.notices] == ["foreign_source", "rebound", "foreign_source"]
    finally:
        link.close()


def test_a_udpout_link_believes_only_the_address_it_sends_to():
    port = free_port()
    link = Link(f"udpout:127.0.0.1:{port}")
    try:
        assert not link.admit(1, ("127.0.0.1", port + 1))
        assert link.admit(1, ("127.0.0.1", port))
        assert link.foreign_source_total == 1
    finally:
        link.close()


def _read_from(link: Link, expected: int, timeout: float = 5.0) -> list:
    """(sender, message) pairs, until ``expected`` came (bounded by select's timeout)."""
    fd = link.transport.fileno()
    out: list = []
    while len(out) < expected:
        ready, _, _ = select.select([fd], [], [], timeout)
        if not ready:
            break
        out += link.read_from()
    return out


def _wait_read(transport: UdpTransport, count: int) -> None:
    got = 0
    while got < count:
        ready, _, _ = select.select([transport.fileno()], [], [], 5.0)
        assert ready, "no datagram within 5 s"
        got += len(transport.read_datagrams())


def test_a_truncated_datagram_does_not_destroy_the_next_good_one():
    """The parser kept its state across datagrams: the half frame's length swallowed the start
    of the next datagram (1000 of 1000 lost)."""
    port = free_port()
    link = Link(f"udpin:127.0.0.1:{port}")
    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    messages: list = []
    try:
        for batch in range(10):  # in batches, so that the socket's buffer drops none
            for seq in range(20 * batch, 20 * batch + 20):
                good = frame(seq=seq)
                out.sendto(good[: len(good) // 2], ("127.0.0.1", port))  # truncated on the way
                out.sendto(good, ("127.0.0.1", port))
            messages += received(link, 20)
    finally:
        out.close()
        link.close()
    assert len(messages) == 200 and [m.get_seq() for m in messages] == list(range(200))
    assert link.bad_data == 200


def test_a_second_gcs_cannot_take_a_port_in_use(tmp_path):
    port = free_port()
    path = fleet_file(tmp_path, [{"id": "uav1", "endpoint": f"udpin:127.0.0.1:{port}", "start": [10, 10]}])
    config = load_fleet(path)
    first = MavlinkBackend(config)
    try:
        with pytest.raises(ConfigError, match="in use"):
            MavlinkBackend(config)
    finally:
        first.close()
    MavlinkBackend(config).close()  # free again once the first has gone


def test_two_sims_cannot_serve_one_fleet_file(tmp_path):
    """A leftover `gcs sim` flew a second set of vehicles into gcs's port (5.1 m instead of 0.071)."""
    ports = free_port(), free_port()
    uavs = [
        {"id": "uav1", "endpoint": f"udpin:127.0.0.1:{ports[0]}", "start": [10, 10]},
        {"id": "uav2", "endpoint": f"udpout:127.0.0.1:{ports[1]}", "start": [20, 10]},
    ]
    for only in (uavs[:1], uavs[1:]):
        config = load_fleet(fleet_file(tmp_path, only))
        first = SimFleet(sim_spec(config))
        try:
            with pytest.raises(OSError):
                SimFleet(sim_spec(config))
        finally:
            first.close()
        SimFleet(sim_spec(config)).close()


def test_the_transport_is_bound_without_address_reuse():
    transport = UdpTransport(f"udpin:127.0.0.1:{free_port()}")
    try:
        assert transport.sock.getsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR) == 0
    finally:
        transport.close()
