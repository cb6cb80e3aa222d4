"""Test helpers: free ports, fleet files on them, mock vehicles in a thread, gcs in a process."""

from __future__ import annotations

import contextlib
import os
import queue
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import yaml

from gcs.config import FleetConfig, load_fleet
from gcs.run.serve import sim_spec
from sim_backend.faults import Faults
from sim_backend.server import SimFleet

ROOT = Path(__file__).resolve().parents[2]
WAIT_S = 60.0  # every wait on a socket or a process is bounded by this


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


SMALL = {
    "region": {"polygon": [[0, 0], [200, 0], [200, 200], [0, 200]], "vertex_speed": [0.0, 0.3]},
    "density": {"sigma": [40, 40]},
    "usv": {"start": [100, 100], "velocity": [0.5, 0.2]},
    "controller": {"kind": "proportional", "k": 1.5},
    "battery": {"schedule": []},
    "transit": {"speed": 10.0, "land_radius": 2.0},
    "run": {"duration": 12.0, "rate_hz": 50.0, "settle_s": 2.0},
    # PX4 asks for a setpoint stream before OFFBOARD; the mock only for a recent setpoint (a second
    # by default: a second of each test's take-off).
    "mavlink": {"telemetry_hz": 50.0, "link_timeout_s": 1.5, "ready_timeout_s": 40.0, "stream_before_offboard_s": 0.2},
    "sim": {
        "vehicle": "ideal",
        "fast": True,
        "climb_rate": 8.0,
        "descent_rate": 8.0,
        "max_speed": 20.0,
        "physics_hz": 200.0,
    },
    "uav_defaults": {"max_speed": 10.0, "altitude": 4.0},
}


def fleet_file(tmp_path: Path, uavs: list[dict], **sections: dict) -> Path:
    """A small fleet file (a square flood, gentle gains) for these UAVs; sections override."""
    data = {k: dict(v) if isinstance(v, dict) else v for k, v in SMALL.items()}
    for key, value in sections.items():
        data[key] = {**data.get(key, {}), **value} if isinstance(value, dict) else value
    data["uavs"] = uavs
    path = tmp_path / "fleet.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@contextlib.contextmanager
def mock_vehicles(path: Path, faults: Faults | None = None) -> Iterator[SimFleet]:
    """The MAVLink mock vehicles of a fleet file, served from a thread of this process."""
    fleet = SimFleet(sim_spec(load_fleet(path)), faults=faults)
    stop = threading.Event()
    thread = threading.Thread(target=fleet.run, args=(stop.is_set,), daemon=True)
    thread.start()
    try:
        yield fleet
    finally:
        stop.set()
        thread.join(timeout=5.0)
        fleet.close()


class Gcs(subprocess.Popen):
    """``gcs ARGS`` in its own process; its stdout lines are read by a thread into a queue."""

    def __init__(self, *args: str) -> None:
        env = dict(os.environ, RERUN_ANALYTICS="0")
        super().__init__(
            [sys.executable, "-m", "gcs.cli", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            cwd=ROOT,
        )
        self.lines: queue.Queue[str | None] = queue.Queue()
        self.out: list[str] = []
        self.err: list[str] = []
        self._readers = [
            threading.Thread(target=self._read, daemon=True),
            threading.Thread(target=lambda: self.err.extend(self.stderr), daemon=True),
        ]
        for reader in self._readers:
            reader.start()

    def _read(self) -> None:
        for line in self.stdout:
            self.out.append(line)
            self.lines.put(line)
        self.lines.put(None)

    def join_output(self) -> None:
        for reader in self._readers:
            reader.join(timeout=10.0)


def gcs(*args: str) -> Gcs:
    return Gcs(*args)


def wait_for(condition: Callable[[], bool], what: str, timeout: float = WAIT_S) -> None:
    """Poll a condition on state this process owns (the mock vehicles), up to timeout."""
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.01)


def wait_for_line(proc: Gcs, needle: str, timeout: float = WAIT_S) -> str:
    """Block until the process prints a line containing needle on stdout."""
    end = time.monotonic() + timeout
    while True:
        try:
            line = proc.lines.get(timeout=max(0.0, end - time.monotonic()))
        except queue.Empty:
            proc.kill()
            pytest.fail(f"no {needle!r} within {timeout} s")
        if line is None:
            proc.wait(timeout=timeout)
            proc.join_output()
            pytest.fail(f"gcs ended before {needle!r}: {''.join(proc.err)}")
        if needle in line:
            return line


def finish(proc: Gcs, timeout: float = WAIT_S) -> tuple[int, str, str]:
    """Wait for gcs to end (bounded); its exit status, stdout and stderr."""
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=10.0)
        proc.join_output()
        pytest.fail(f"gcs did not finish within {timeout} s: {''.join(proc.err)[-2000:]}")
    proc.join_output()
    return proc.returncode, "".join(proc.out), "".join(proc.err)


def config_of(path: Path) -> FleetConfig:
    return load_fleet(path)


class SendingLink:
    """A link that keeps what a vehicle sends (unit tests of a MavlinkVehicle, no socket)."""

    up = True

    def __init__(self) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

        self.sent: list = []
        self.encoder = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)

    def send(self, message, sysid: int | None = None) -> None:
        self.sent.append(message)
