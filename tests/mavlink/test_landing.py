"""Landings that finish, on vehicles that land as ArduCopter does.

ArduCopter does not declare a landing that touched down while its position controller still
asked for a lean (SITL: a copter switched to LAND while moving at 3 m/s stayed armed on the
ground for good). So gcs holds a landing UAV over the pad, at the hand-over height, until it is
within ``transit.land_radius`` and moving with the pad (0.5 m/s at most) before LAND takes over;
and a UAV that sits still on the ground in LAND for 5 s without the autopilot saying it has
landed is disarmed by gcs, with an event that says so. Here the pad is on a moving boat's deck:
the deck carries the landed copter away from where its LAND mode holds, so its land detector
never fires, and the second rule has to finish the landing.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from .env import finish, fleet_file, free_port, gcs, mock_vehicles

pytestmark = pytest.mark.slow(seconds=42)


def test_a_landing_on_a_moving_deck_hands_over_slow_and_is_finished_by_gcs(tmp_path):
    uavs = [
        {
            "id": "home",
            "start": [150, 100],
            "autopilot": "ardupilot",
            "endpoint": f"udpout:127.0.0.1:{free_port()}",
            "sysid": 1,
        },
        {
            "id": "stay",
            "start": [40, 150],
            "autopilot": "ardupilot",
            "endpoint": f"udpout:127.0.0.1:{free_port()}",
            "sysid": 2,
        },
    ]
    path = fleet_file(
        tmp_path,
        uavs,
        usv={
            "start": [100, 100],
            "velocity": [1.5, 0.0],
            "endpoint": f"udpin:127.0.0.1:{free_port()}",
            "sysid": 250,
            "swap_time_s": 2.0,
        },
        sim={"vehicle": "arducopter", "climb_rate": 4.0, "descent_rate": None},
        transit={"speed": 5.0, "land_radius": 2.0, "descent_rate": 1.5},
        battery={"schedule": [{"at": 1, "leave": ["home"]}, {"at": 27, "return": 1}]},  # landed by about 26 s
        controller={"kind": "proportional", "k": 0.8},
        run={"duration": 35.0, "rate_hz": 20.0},
    )
    summary_path = tmp_path / "s.json"
    handovers: list[tuple[float, float]] = []  # (offset from the boat, speed relative to it) at LAND
    with mock_vehicles(path) as sim:
        copter = sim.vehicle(1)
        request_mode = copter.request_mode

        def watched(name, now):
            if name == "LAND":
                plant, boat = sim.plant, sim.boat.row
                offset = np.hypot(*(plant.position[copter.row, :2] - plant.position[boat, :2]))
                relative = np.hypot(*(plant.velocity[copter.row, :2] - plant.cruise[boat, :2]))
                handovers.append((float(offset), float(relative)))
            return request_mode(name, now)

        copter.request_mode = watched
        code, _, err = finish(
            gcs("run", "--fleet", str(path), "--summary", str(summary_path), "--rrd", str(tmp_path / "r.rrd")), 120
        )
    assert code == 0, err
    assert "Traceback" not in err
    summary = json.loads(summary_path.read_text())
    kinds = [e["kind"] for e in summary["events"] if e["uav"] == "home"]
    assert [k for k in kinds if k in ("leave", "landed", "charged", "launch", "rejoin")] == [
        "leave",
        "landed",
        "charged",
        "launch",
        "rejoin",
    ]
    assert "landing_timeout" not in kinds
    assert len(handovers) == 1
    offset, relative = handovers[0]
    assert offset <= 2.0 + 0.3 and relative <= 0.5 + 0.2  # over the pad, moving with it
    disarmed = [e for e in summary["events"] if e["uav"] == "home" and e["kind"] == "disarmed"]
    assert len(disarmed) == 1 and "disarmed by gcs" in disarmed[0]["detail"]
