"""The vehicle faults gcs sim injects, each applied at its time (no sockets waited on)."""

from __future__ import annotations

import socket

import pytest
import yaml

from gcs.config import load_fleet
from gcs.run.serve import sim_spec
from sim_backend.faults import FaultEvent, Faults, load_faults
from sim_backend.plant import Law
from sim_backend.server import SimFleet


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def fleet(tmp_path, faults: Faults) -> SimFleet:
    uavs = [{"id": f"u{i}", "start": [10 * i, 0], "endpoint": f"udpout:127.0.0.1:{free_port()}"} for i in range(2)]
    data = {
        "region": {"polygon": [[0, 0], [200, 0], [200, 200], [0, 200]]},
        "usv": {"start": [100, 100], "velocity": [0.5, 0.2], "endpoint": f"udpout:127.0.0.1:{free_port()}"},
        "sim": {"fast": True},
        "uavs": uavs,
    }
    path = tmp_path / "fleet.yaml"
    path.write_text(yaml.safe_dump(data))
    return SimFleet(sim_spec(load_fleet(path)), faults=faults, clock=lambda: 0.0)


def test_each_fault_comes_at_its_time(tmp_path):
    events = [
        FaultEvent(at=1.0, fault="gps_glitch", uav="u0", offset_m=[50.0, 0.0], for_s=2.0),
        FaultEvent(at=1.0, fault="refuse_mode", uav="u1", for_s=3.0),
        FaultEvent(at=2.0, fault="battery", uav="u1", soc=0.25),
        FaultEvent(at=2.0, fault="boat_stop"),
        FaultEvent(at=3.0, fault="kill", uav="u0"),
        FaultEvent(at=4.0, fault="restart", uav="u0"),
    ]
    sim = fleet(tmp_path, Faults(events=events))
    try:
        u0, u1 = sim.by_uav["u0"], sim.by_uav["u1"]
        sim._apply_faults(0.5)
        assert not sim.faults_done
        sim._apply_faults(1.0)
        assert u0.gps_glitch == (3.0, 50.0, 0.0) and u1.refuse_modes_until == 4.0
        assert u1.request_mode("GUIDED", 1.5)[0] != 0  # refused while the fault lasts
        sim._apply_faults(2.0)
        assert u1.battery.soc == 0.25 and not sim.plant.cruise[sim.boat.row].any()
        u0.armed = True
        sim.plant.set_law(u0.row, Law.VELOCITY)
        sim.plant.position[u0.row, 2] = 10.0
        sim._apply_faults(3.0)
        assert u0.killed and not u0.alive(3.5) and sim.plant.position[u0.row, 2] == 0.0 and not u0.armed
        sim._apply_faults(4.0)
        assert not u0.killed and u0.started == 4.0 and u0.mode == u0.initial_mode()
        assert [e.fault for _, e in sim.faults_done] == [e.fault for e in events]
    finally:
        sim.close()


def test_faults_that_name_what_the_fleet_file_has_not_are_refused(tmp_path):
    with pytest.raises(ValueError, match="uav 'nobody'"):
        fleet(tmp_path, Faults(events=[FaultEvent(at=1.0, fault="kill", uav="nobody")])).close()


def test_a_faults_file_with_a_mistake_says_where(tmp_path):
    bad = tmp_path / "faults.yaml"
    bad.write_text("links: [{loss: 1.5}]\n")
    with pytest.raises(ValueError, match=r"links.0.loss"):
        load_faults(bad)
