"""The tools that fly real SITL (gcs.bench.sitl, gcs.bench.sitl_processes), without the
autopilots: where the binaries are looked for, a SITL home in the fleet's frame, the relay that
cuts a link."""

from __future__ import annotations

import socket

import pytest

from gcs.bench.sitl import LinkCutter, free_udp_port
from gcs.bench.sitl_processes import ENV_VAR, find_sitl, home_of
from gcs.geodesy import LocalFrame


def test_absent_binaries_are_a_reason_to_skip_not_an_error(tmp_path, monkeypatch):
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "nowhere"))
    binaries, why = find_sitl("arducopter")
    assert binaries is None and "nowhere" in why and "not a directory" in why
    (tmp_path / "empty").mkdir()
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "empty"))
    binaries, why = find_sitl("arducopter", "px4")
    assert binaries is None and "arducopter" in why and "px4" in why


def test_a_sitl_home_is_the_uav_s_start_in_the_fleet_s_frame():
    frame = LocalFrame(47.397742, 8.545594, 488.0)
    lat, lon, alt = home_of(frame, 100.0, 150.0)
    east, north, up = frame.to_enu(lat, lon, alt)
    assert (float(east), float(north), float(up)) == pytest.approx((100.0, 150.0, 0.0), abs=1e-6)


def _udp(port: int = 0) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", port))
    s.settimeout(2.0)
    return s


def test_the_relay_carries_both_ways_keeps_senders_apart_and_goes_silent_when_cut():
    gcs_port = free_udp_port(27550)
    relay_port = free_udp_port(gcs_port + 1)
    gcs = _udp(gcs_port)
    tapped: list[bytes] = []
    with LinkCutter("udp", relay_port, gcs_port, tap=tapped.append) as cutter:
        one, two = _udp(), _udp()
        one.sendto(b"from one", ("127.0.0.1", relay_port))
        data, one_seen_at = gcs.recvfrom(100)
        assert data == b"from one"
        two.sendto(b"from two", ("127.0.0.1", relay_port))
        data, two_seen_at = gcs.recvfrom(100)
        assert data == b"from two" and two_seen_at != one_seen_at  # each sender its own address
        gcs.sendto(b"to one", one_seen_at)
        assert one.recvfrom(100)[0] == b"to one"
        cutter.cut = True
        one.sendto(b"lost", ("127.0.0.1", relay_port))
        gcs.settimeout(0.3)
        with pytest.raises(TimeoutError):
            gcs.recvfrom(100)
        cutter.cut = False
        one.sendto(b"back", ("127.0.0.1", relay_port))
        gcs.settimeout(2.0)
        assert gcs.recvfrom(100)[0] == b"back"
        assert tapped == [b"from one", b"from two", b"lost", b"back"]
    for s in (gcs, one, two):
        s.close()


@pytest.mark.filterwarnings("error::pytest.PytestUnhandledThreadExceptionWarning")  # the relay's thread: no error
def test_the_tcp_relay_carries_a_stream_and_drops_it_while_cut():
    """ArduPilot's SERIAL0 takes one TCP client: the relay is that client, gcs connects to it."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as server:
        server.bind(("127.0.0.1", 0))
        server.listen(1)
        autopilot_port = server.getsockname()[1]
        with socket.socket() as probe:  # a free port for the relay
            probe.bind(("127.0.0.1", 0))
            relay_port = probe.getsockname()[1]
        with LinkCutter("tcp", relay_port, autopilot_port) as cutter:
            gcs = socket.create_connection(("127.0.0.1", relay_port), timeout=2.0)
            server.settimeout(2.0)
            autopilot, _ = server.accept()
            autopilot.settimeout(2.0)
            autopilot.sendall(b"heartbeat")
            assert gcs.recv(100) == b"heartbeat"
            gcs.sendall(b"setpoint")
            assert autopilot.recv(100) == b"setpoint"
            cutter.cut = True
            autopilot.sendall(b"lost")
            gcs.settimeout(0.3)
            with pytest.raises(TimeoutError):
                gcs.recv(100)
            cutter.cut = False
            autopilot.sendall(b"back")
            gcs.settimeout(2.0)
            assert gcs.recv(100) == b"back"
            gcs.close()
            autopilot.close()
