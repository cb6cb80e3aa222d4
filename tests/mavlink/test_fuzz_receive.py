"""Fuzzing the receive path (issue: never crash, never lie): random bytes, truncated and
corrupted frames, and well-formed messages with any field values. Nothing raises, and what the
vehicle then believes is still a state a vehicle can be in."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.vehicles.mavlink.link import Link
from gcs.vehicles.mavlink.vehicle import MavlinkVehicle

from .env import free_port

INT32 = st.integers(-(2**31), 2**31 - 1)
UINT32 = st.integers(0, 2**32 - 1)
INT16 = st.integers(-(2**15), 2**15 - 1)
UINT16 = st.integers(0, 2**16 - 1)
UINT8 = st.integers(0, 255)
INT8 = st.integers(-128, 127)


def messages() -> st.SearchStrategy:
    """Every kind of message the vehicle applies, with any value its fields can hold."""
    return st.one_of(
        st.builds(mavlink.MAVLink_heartbeat_message, UINT8, UINT8, UINT8, UINT32, UINT8, UINT8),
        st.builds(
            mavlink.MAVLink_global_position_int_message, UINT32, INT32, INT32, INT32, INT32, INT16, INT16, INT16, UINT16
        ),
        st.builds(
            mavlink.MAVLink_gps_raw_int_message,
            st.integers(0, 2**63),
            UINT8,
            INT32,
            INT32,
            INT32,
            UINT16,
            UINT16,
            UINT16,
            UINT16,
            UINT8,
        ),
        st.builds(mavlink.MAVLink_extended_sys_state_message, UINT8, UINT8),
        st.builds(
            mavlink.MAVLink_battery_status_message,
            UINT8,
            UINT8,
            UINT8,
            INT16,
            st.lists(UINT16, min_size=10, max_size=10),
            INT16,
            INT32,
            INT32,
            INT8,
        ),
        st.builds(
            mavlink.MAVLink_sys_status_message,
            UINT32,
            UINT32,
            UINT32,
            UINT16,
            UINT16,
            INT16,
            INT8,
            UINT16,
            UINT16,
            UINT16,
            UINT16,
            UINT16,
            UINT16,
        ),
        st.builds(mavlink.MAVLink_command_ack_message, UINT16, UINT8, UINT8, INT32, UINT8, UINT8),
        st.builds(mavlink.MAVLink_statustext_message, UINT8, st.binary(min_size=0, max_size=50)),
    )


def encode(message, sysid: int = 1, compid: int = 1) -> bytes:
    return message.pack(mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid))


class _UpLink:
    up = True

    def __init__(self) -> None:
        self.encoder = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)

    def send(self, message) -> None:
        """Commands the vehicle sends in answer go nowhere."""


def believable(v: MavlinkVehicle) -> None:
    assert -90.0 <= v.lat <= 90.0 and -180.0 <= v.lon <= 180.0
    assert math.isnan(v.battery) or 0.0 <= v.battery <= 1.0
    assert np.all(np.isfinite(v.velocity_ned)) and math.isfinite(v.rel_alt)
    assert math.isfinite(v.position_lead(100.0))


@pytest.mark.slow(seconds=3)
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(messages(), st.floats(0.0, 0.2)), min_size=1, max_size=40))
def test_any_message_sequence_is_applied_without_raising_and_leaves_a_believable_state(sequence):
    clock = [0.0]
    v = MavlinkVehicle("uav1", _UpLink(), sysid=1, clock=lambda: clock[0], events=lambda *e: None)
    parser = mavlink.MAVLink(None)
    for message, gap in sequence:
        clock[0] += gap
        decoded = parser.decode(bytearray(encode(message)))
        v.handle(decoded)
        v.update(clock[0])
        believable(v)
        v.telemetry()


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.one_of(messages().map(encode), st.binary(max_size=300)), min_size=1, max_size=20),
    st.data(),
)
@pytest.mark.slow(seconds=3)
def test_random_truncated_and_corrupted_datagrams_never_raise(datagrams, data):
    """Each datagram, whole, cut short, or with bytes flipped, through the parser as the link
    parses a datagram; whatever parses is a message, never an exception."""
    link = Link(f"udpin:127.0.0.1:{free_port()}")
    try:
        for datagram in datagrams:
            mangled = bytearray(datagram)
            if mangled and data.draw(st.booleans()):
                mangled = mangled[: data.draw(st.integers(0, len(mangled)))]
            for _ in range(data.draw(st.integers(0, 3))):
                if mangled:
                    mangled[data.draw(st.integers(0, len(mangled) - 1))] ^= data.draw(st.integers(1, 255))
            for message in link._parse(bytes(mangled)):
                assert message.get_type() != "BAD_DATA"
            if link._parser.buf_len() > 0:
                link._reset_parser()
    finally:
        link.close()


@pytest.mark.slow(seconds=6)
def test_a_flood_of_garbage_on_the_socket_is_read_without_raising():
    """50k datagrams of noise through the link's own read, as the reader thread reads."""
    import select
    import socket

    port = free_port()
    link = Link(f"udpin:127.0.0.1:{port}")
    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rng = np.random.default_rng(0)
    try:
        sent = 0
        for _ in range(50):
            for _ in range(1000):
                out.sendto(rng.bytes(int(rng.integers(1, 280))), ("127.0.0.1", port))
                sent += 1
            while select.select([link.transport.fileno()], [], [], 0.05)[0]:
                link.read()
    finally:
        out.close()
        link.close()
    assert sent == 50_000 and link.bad_data > 1000 and link.bytes_in > 0
