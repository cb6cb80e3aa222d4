"""The endurance watch, shortened, over MAVLink: the soc scheduler flies mock vehicles that
drain and charge their own batteries and report them in BATTERY_STATUS and SYS_STATUS.

Batteries of 90 s, charges of 45 s, two pads on a MAVLink boat, six UAVs of both dialects (two
PX4 sharing an endpoint): in 65 s (two thirds of a battery) every UAV that leaves has to land on
the moving boat, queue for a pad, charge, launch and rejoin, with gcs knowing its charge only
from the telemetry; the fleet's spread charges have the first two leave at once (both pads full
from 18 s), two more by 40 s, and two back in the tessellation by 47 s.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from gcs.record.reader import read_run

from .env import finish, fleet_file, free_port, gcs, mock_vehicles

pytestmark = pytest.mark.slow(seconds=75)

WATCH_S = 65.0


def six_uavs() -> list[dict]:
    shared = free_port()
    uavs = []
    for i, (x, y) in enumerate([(40, 40), (160, 40), (40, 160), (160, 160), (100, 60), (100, 150)]):
        px4 = i % 2 == 1
        endpoint = f"udpin:127.0.0.1:{shared}" if i in (1, 3) else f"udpout:127.0.0.1:{free_port()}"
        uavs.append(
            {
                "id": f"u{i + 1}",
                "start": [x, y],
                "autopilot": "px4" if px4 else "ardupilot",
                "endpoint": endpoint,
                "sysid": i + 1,
                "soc": 1.0 - 0.08 * i,  # spread out, as a fleet mid-watch is
            }
        )
    return uavs


def test_a_short_watch_over_mavlink_keeps_the_reserve_and_min_airborne(tmp_path):
    path = fleet_file(
        tmp_path,
        six_uavs(),
        usv={
            "start": [100, 100],
            "velocity": [0.3, 0.2],
            "endpoint": f"udpin:127.0.0.1:{free_port()}",
            "pads": 2,
            "charge_time_s": 45.0,
        },
        # 90 s of hover per battery: 9 Wh at 360 W
        battery={"policy": "soc", "capacity_wh": 9.0, "hover_w": 360.0, "reserve": 0.2, "min_airborne": 2},
        run={"duration": WATCH_S, "rate_hz": 20.0, "settle_s": 2.0},
        mavlink={"telemetry_hz": 20.0, "link_timeout_s": 3.0, "ready_timeout_s": 40.0},
    )
    summary_path, rrd = tmp_path / "s.json", tmp_path / "r.rrd"
    with mock_vehicles(path) as sim:
        on_pads: list[int] = []  # how many the boat charges at once, every physics step
        allocate = sim.pads.allocate

        def counted(*args):
            mask = allocate(*args)
            on_pads.append(int(mask.sum()))
            return mask

        sim.pads.allocate = counted
        proc = gcs("run", "--fleet", str(path), "--quiet", "--summary", str(summary_path), "--rrd", str(rrd))
        code, _, err = finish(proc, timeout=WATCH_S + 90)
        assert code == 0, err[-3000:]
    summary = json.loads(summary_path.read_text())
    assert summary["mode"] == "mavlink" and summary["sim_time_s"] >= WATCH_S - 1
    kinds = [e["kind"] for e in summary["events"]]
    assert "lost" not in kinds and "battery_critical" not in kinds
    assert summary["battery"]["critical"] == 0
    # charges came from the telemetry (whole percent), and every UAV kept its reserve
    assert summary["battery"]["min_soc_airborne"] >= 0.2
    run = read_run(rrd)
    soc = run.state["soc"]
    assert np.isfinite(soc).all() and soc.min() < 0.5
    # whole cycles, flown and charged on the boat's pads
    for kind in ("leave", "landed", "charged", "launch", "rejoin"):
        assert kinds.count(kind) >= 2, (kind, kinds)
    first = min(e["t"] for e in summary["events"] if e["kind"] == "leave")
    covering = run.state["covering"][run.t >= first].sum(axis=1)
    assert covering.min() >= 2
    assert max(on_pads) == 2  # both pads used, never more
