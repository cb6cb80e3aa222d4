"""gcs flying the real autopilots: ArduCopter, PX4 SIH and an ArduRover boat (issue 29).

The binaries come from ``$GCS_SITL`` or ``../shared/sitl`` (gcs.bench.sitl_processes); without
them every test here is skipped, with the reason, so that a user's ``pytest`` still passes.
Each autopilot runs in its own directory under the test's tmp_path, on its own instance and
ports, and is ended by its PID. They fly in real time, one flight at a time (one xdist group):
a flight is its mission plus 40-50 s of a fresh ArduPilot's start-up.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from gcs.bench.sitl import BoatDriver, LinkCutter, free_udp_port, launch_fleet
from gcs.bench.sitl_processes import SitlProcesses, ardupilot_port, find_sitl
from gcs.record.reader import read_maps

BINARIES, WHY = find_sitl("arducopter", "ardurover", "px4")
ROOT = Path(__file__).resolve().parents[2]
pytestmark = [pytest.mark.skipif(BINARIES is None, reason=WHY), pytest.mark.xdist_group("real-sitl")]
LIFECYCLE = ("leave", "landed", "charged", "launch", "rejoin")


def fleet(duration: float, schedule: list[dict], usv_endpoint: bool) -> dict:
    """One ArduCopter and one PX4 quad over a small flood at PX4's default home."""
    return {
        "region": {"polygon": [[40, 90], [180, 90], [180, 210], [40, 210]]},
        "density": {"sigma": [30.0, 30.0]},
        "usv": {"start": [110.0, 150.0], "velocity": [0.8, 0.4], **({"endpoint": "tcp:x:1"} if usv_endpoint else {})},
        "controller": {"kind": "model_based"},
        "battery": {"policy": "schedule", "schedule": schedule},
        "transit": {"speed": 4.0, "land_radius": 3.0},
        "run": {"duration": duration, "rate_hz": 20.0, "seed": 3, "settle_s": 15.0},
        "uav_defaults": {"max_speed": 8.0},
        "mavlink": {"telemetry_hz": 20.0, "link_timeout_s": 3.0, "ready_timeout_s": 150.0},
        "origin": {"lat": 47.397742, "lon": 8.545594, "alt": 488.0},
        "uavs": [
            {"id": "ardu", "start": [95, 150], "autopilot": "ardupilot"},
            {"id": "px4", "start": [125, 150], "autopilot": "px4"},
        ],
    }


class Flight:
    """``gcs run`` on a fleet file in its own process, its output lines kept as they come."""

    def __init__(self, path: Path, out: Path) -> None:
        self.summary = out / "summary.json"
        env = dict(os.environ, RERUN_ANALYTICS="0")
        argv = [sys.executable, "-m", "gcs.cli", "run", "--fleet", str(path), "--summary", str(self.summary)]
        self.proc = subprocess.Popen(
            [*argv, "--rrd", str(out / "run.rrd")], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env=env, cwd=ROOT,
        )  # fmt: skip
        self.lines: list[str] = []
        self.started = threading.Event()  # the mission clock started (gcs prints its first event line)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line)
            if ": flying (" in line and sum(": flying (" in k for k in self.lines) >= 2:
                self.started.set()

    def finish(self, timeout: float) -> tuple[int, dict]:
        try:
            code = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            raise AssertionError("gcs did not finish:\n" + "".join(self.lines[-40:])) from None
        self._reader.join(5.0)
        assert self.summary.exists(), "".join(self.lines[-40:])
        return code, json.loads(self.summary.read_text())


def kinds_of(summary: dict, uav: str, kinds: tuple[str, ...] = LIFECYCLE) -> list[str]:
    return [e["kind"] for e in summary["events"] if e["uav"] == uav and e["kind"] in kinds]


def _start(tmp_path: Path, data: dict, procs: SitlProcesses, px4_port: int | None = None) -> tuple[Path, dict]:
    flown, started = launch_fleet(data, procs, px4_port)
    path = tmp_path / "fleet.yaml"
    path.write_text(yaml.safe_dump(flown))
    return path, started


@pytest.mark.slow(seconds=170)
def test_an_arducopter_and_a_px4_go_through_every_phase_with_a_real_boat_as_the_usv(tmp_path):
    """Take-off, covering, leave, landing on the ArduRover boat (driven at 0.9 m/s), charge,
    relaunch and rejoin, one UAV of each autopilot; the density and the pad follow the boat."""
    schedule = [{"at": 8, "leave": ["ardu", "px4"]}, {"at": 22, "return": 2}]
    data = fleet(75.0, schedule, usv_endpoint=True)
    with SitlProcesses(BINARIES, root=tmp_path / "sitl") as procs:
        path, started = _start(tmp_path, data, procs)
        boat = started["usv"]
        # Driven north, where the fleet file's boat would go east: the USV seen is the real one.
        with BoatDriver(ardupilot_port(boat.instance, 2), boat.sysid, (0.0, 1.0)):
            code, summary = Flight(path, tmp_path).finish(timeout=330)
    assert code == 0, summary["events"]
    for uav in ("ardu", "px4"):
        assert kinds_of(summary, uav) == list(LIFECYCLE), summary["events"]
    assert not [e for e in summary["events"] if e["kind"] in ("separation_breach", "usv_lost", "lost")]
    assert summary["tracking_error_m"]["settled_rms"] < 1.0
    first, last = read_maps(tmp_path / "run.rrd", [1.0, 70.0])
    east, north = last.usv - first.usv
    assert north > 20.0 and abs(east) < 10.0, (east, north)


@pytest.mark.slow(seconds=190)
def test_a_link_that_drops_and_returns_and_an_autopilot_that_restarts(tmp_path):
    """PX4's link silent for 6 s mid-mission: lost, then flown again. ArduCopter's process killed
    mid-mission and started again 5 s later: restarted, grounded, relaunched once its EKF lets
    it arm, and covering again; exit 0 throughout."""
    data = fleet(110.0, [], usv_endpoint=False)
    gcs_port, relay_port = free_udp_port(26550), None
    with SitlProcesses(BINARIES, root=tmp_path / "sitl") as procs:
        relay_port = free_udp_port(gcs_port + 1)
        path, started = _start(tmp_path, data, procs, px4_port=relay_port)
        flown = yaml.safe_load(path.read_text())
        for uav in flown["uavs"]:
            if uav["autopilot"] == "px4":
                uav["endpoint"] = f"udpin:0.0.0.0:{gcs_port}"  # through the relay
        path.write_text(yaml.safe_dump(flown))
        with LinkCutter("udp", relay_port, gcs_port) as cutter:
            flight = Flight(path, tmp_path)
            assert flight.started.wait(240), "".join(flight.lines[-40:])
            time.sleep(15.0)  # the fault schedule, in mission time (not a synchronisation)
            cutter.cut = True
            time.sleep(6.0)
            cutter.cut = False
            time.sleep(4.0)
            ardu = started["ardu"]
            ardu.stop(kill=True)
            time.sleep(5.0)
            procs.restart(ardu)
            code, summary = flight.finish(timeout=300)
    assert code == 0, summary["events"]
    px4 = [e["kind"] for e in summary["events"] if e["uav"] == "px4"]
    assert "lost" in px4 and "recovered" in px4[px4.index("lost") :], px4
    ardu = [e["kind"] for e in summary["events"] if e["uav"] == "ardu"]
    assert "restarted" in ardu and "rejoin" in ardu[ardu.index("restarted") :], ardu
    assert not [e for e in summary["events"] if e["uav"] == "px4" and e["kind"] in ("restarted", "grounded")]
    assert not [e for e in summary["events"] if e["kind"] == "separation_breach"]
