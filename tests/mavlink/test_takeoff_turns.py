"""Vehicles that share a spot take off one after the other (issue: keep the fleet apart): SITL's
copters share a home, and climbing together they flew 0.0 m apart."""

from __future__ import annotations

import json

import pytest

from gcs.config import load_fleet
from gcs.vehicles.mavlink.backend import MavlinkBackend
from gcs.vehicles.mavlink.vehicle import Stage

from .env import finish, fleet_file, free_port, gcs, mock_vehicles


def test_vehicles_on_one_spot_climb_highest_first_each_a_layer_after_the_last(tmp_path):
    port = free_port()
    uavs = [
        {"id": f"uav{k}", "endpoint": f"udpin:127.0.0.1:{port}", "sysid": k, "altitude": 10.0 + 3.0 * k}
        for k in (1, 2, 3)
    ]
    uavs.append({"id": "far", "endpoint": f"udpin:127.0.0.1:{port}", "sysid": 4, "altitude": 40.0})
    backend = MavlinkBackend(load_fleet(fleet_file(tmp_path, uavs)))
    try:
        origin = backend.config.origin
        for uav, vehicle in backend.vehicles.items():
            vehicle.position_seen = True
            vehicle.lat, vehicle.lon = origin.lat + (0.001 if uav == "far" else 0.0), origin.lon
            vehicle.alt_amsl, vehicle.rel_alt = origin.alt, 0.0
            vehicle.stage = Stage.GROUND
        altitudes = {u["id"]: u["altitude"] for u in uavs}
        told: set[str] = set()
        clear = {uav: backend._clear_to_climb(uav, told, altitudes) for uav in backend.vehicles}
        assert clear == {"uav1": False, "uav2": False, "uav3": True, "far": True}  # highest first; 110 m away
        told |= {"uav3", "far"}
        backend.vehicles["uav3"].stage = Stage.TAKEOFF
        backend.vehicles["uav3"].rel_alt = 2.0
        assert not backend._clear_to_climb("uav2", told, altitudes)  # uav3 is still low
        backend.vehicles["uav3"].rel_alt = 4.5
        assert backend._clear_to_climb("uav2", told, altitudes)  # a layer up: the next goes
        assert not backend._clear_to_climb("uav1", told, altitudes)  # but not two at once
    finally:
        backend.close()


def test_with_no_separation_asked_all_climb_at_once(tmp_path):
    port = free_port()
    uavs = [{"id": f"uav{k}", "endpoint": f"udpin:127.0.0.1:{port}", "sysid": k} for k in (1, 2)]
    backend = MavlinkBackend(load_fleet(fleet_file(tmp_path, uavs), ["safety.min_separation_m=0"]))
    try:
        for vehicle in backend.vehicles.values():
            vehicle.position_seen, vehicle.stage = True, Stage.GROUND
        assert all(backend._clear_to_climb(uav, set(), {"uav1": 10.0, "uav2": 13.0}) for uav in backend.vehicles)
    finally:
        backend.close()


@pytest.mark.slow(seconds=31)
def test_vehicles_on_one_spot_bound_to_one_layer_make_room_for_each_other(tmp_path):
    """Four vehicles on one home, all bound to 4 m: each moves off the spot once up, along a
    direction of its own, before the next climbs into its layer; the mission starts with them
    apart and keeps them apart (over UDP, gcs in its own process)."""
    port = free_port()
    uavs = [
        {"id": f"uav{k}", "start": [60.0, 60.0], "endpoint": f"udpin:127.0.0.1:{port}", "sysid": k}
        for k in (1, 2, 3, 4)
    ]
    path = fleet_file(tmp_path, uavs, run={"duration": 8.0})
    summary = tmp_path / "summary.json"
    with mock_vehicles(path):
        proc = gcs("run", "--fleet", str(path), "--summary", str(summary), "--rrd", str(tmp_path / "run.rrd"))
        status, _, err = finish(proc)
    assert status == 0, err[-2000:]
    separation = json.loads(summary.read_text())["separation"]
    assert separation["breach_ticks"] == 0
    assert separation["closest_m"] >= 5.0


@pytest.mark.slow(seconds=18)
def test_a_uav_leaving_one_layer_flies_home_a_layer_above_it(tmp_path):
    """Three vehicles bound to one altitude (4 m), one sent home at 1 s with another 8 m from it:
    over MAVLink it climbs to a transit layer of its own (4 m above the highest bound altitude)
    before it heads for the boat (gcs in its own process, the vehicles over UDP)."""
    import numpy as np

    from gcs.record.reader import read_run

    port = free_port()
    starts = {"uav1": [40.0, 40.0], "uav2": [48.0, 40.0], "uav3": [100.0, 160.0]}
    uavs = [
        {"id": uav, "start": start, "endpoint": f"udpin:127.0.0.1:{port}", "sysid": k}
        for k, (uav, start) in enumerate(starts.items(), start=1)
    ]
    path = fleet_file(tmp_path, uavs, run={"duration": 9.0}, battery={"schedule": [{"at": 1, "leave": ["uav1"]}]})
    summary_path, rrd = tmp_path / "summary.json", tmp_path / "run.rrd"
    with mock_vehicles(path):
        proc = gcs("run", "--fleet", str(path), "--summary", str(summary_path), "--rrd", str(rrd))
        status, _, err = finish(proc)
    assert status == 0, err[-2000:]
    summary = json.loads(summary_path.read_text())
    leave = [e for e in summary["events"] if e["kind"] == "leave"]
    assert len(leave) == 1 and leave[0]["detail"].endswith("home at 8 m")
    assert summary["separation"]["breach_ticks"] == 0
    run = read_run(rrd)
    altitude, x = run.state["altitude"][:, 0].astype(float), run.state["x"][:, 0].astype(float)
    assert altitude.max() > 7.5  # up in its layer, 4 m above the others
    gone = int(np.argmax(run.t > 1.0))  # when it was told to leave
    climbed = gone + int(np.argmax(altitude[gone:] >= 7.0))  # a layer (3 m) above the others
    assert climbed > gone and abs(x[climbed] - x[gone]) < 1.0  # it held where it left until then
    assert abs(x[-1] - x[gone]) > 10.0  # and then went home
    assert np.all(run.state["altitude"][:, 1:].astype(float) < 5.0)  # the others kept theirs
