"""Conformance against an implementation nobody here wrote: MAVSDK flies the mock vehicles.

As a new user would: connect, wait for ``telemetry.health()`` to say the vehicle is armable with
its global and local position (and home) OK, arm, take off, fly north, land. MAVSDK judges
readiness only by what the autopilot sends (SYS_STATUS's sensor and pre-arm bits, ArduPilot's
EKF_STATUS_REPORT, HOME_POSITION), so this holds the mocks to sending what real ones do.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from .env import fleet_file, free_port, mock_vehicles, wait_for

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.offboard import Offboard, VelocityNedYaw  # noqa: E402
from mavsdk.plugins.telemetry import Telemetry  # noqa: E402

READY = (
    "is_gyrometer_calibration_ok",
    "is_accelerometer_calibration_ok",
    "is_magnetometer_calibration_ok",
    "is_local_position_ok",
    "is_global_position_ok",
    "is_home_position_ok",
    "is_armable",
)


def ready(health) -> bool:
    return all(bool(getattr(health, name)) for name in READY)


@pytest.mark.slow(seconds=8)
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_mavsdk_waits_for_health_arms_takes_off_flies_north_and_lands(tmp_path, autopilot):
    port = free_port()
    uavs = [{"id": "v", "start": [0, 0], "autopilot": autopilot, "endpoint": f"udpin:127.0.0.1:{port}", "sysid": 1}]
    # A fresh autopilot: heartbeats at once, arming and a GPS fix only after 3 s.
    waits = {"fast": False, "heartbeat_after_s": 0.1, "arming_after_s": 0.5, "gps_after_s": 3.0}
    path = fleet_file(tmp_path, uavs, sim={**waits, "climb_rate": 5.0})
    with mock_vehicles(path) as sim:
        vehicle = sim.vehicle(1)
        system_mavsdk = mavsdk.Mavsdk(
            mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
        )
        try:
            assert system_mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}") == mavsdk.ConnectionResult.SUCCESS
            system = system_mavsdk.first_autopilot(10.0)
            assert system is not None
            telemetry, action, offboard = Telemetry(system), Action(system), Offboard(system)
            # Not ready before the mock's GPS has a fix: the wait means something.
            assert not vehicle.gps_ok(time.monotonic()) and not ready(telemetry.health())
            wait_for(lambda: ready(telemetry.health()), "MAVSDK's health to say ready", timeout=20)
            assert vehicle.gps_ok(time.monotonic())
            telemetry.set_rate_position(10.0)  # ArduPilot sends positions when asked, as the real one
            wait_for(lambda: not math.isnan(telemetry.position().latitude_deg), "a position", timeout=10)
            position = telemetry.position()
            assert position.latitude_deg == pytest.approx(-35.363261, abs=1e-6)
            assert position.absolute_altitude_m == pytest.approx(584.0, abs=0.1)
            wait_for(lambda: not math.isnan(telemetry.battery().remaining_percent), "a battery report", timeout=10)
            assert telemetry.battery().remaining_percent == pytest.approx(100.0)

            action.set_takeoff_altitude(5.0)
            action.arm()
            assert vehicle.armed
            action.takeoff()
            wait_for(lambda: sim.plant.position[vehicle.row, 2] > 4.9, "the climb to 5 m", timeout=10)
            wait_for(lambda: telemetry.in_air(), "MAVSDK to see it in the air", timeout=10)
            assert ready(telemetry.health())  # still ready, armed and flying

            offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
            offboard.start()
            start = sim.plant.position[vehicle.row, :2].copy()
            offboard.set_velocity_ned(VelocityNedYaw(3.0, 0.0, 0.0, 0.0))  # north at 3 m/s
            wait_for(lambda: sim.plant.position[vehicle.row, 1] - start[1] > 5.0, "the flight north")
            moved = sim.plant.position[vehicle.row, :2] - start
            assert moved[1] > 5.0 and abs(moved[0]) < 0.1 * moved[1]  # north is +y in the shared ENU frame
            assert np.hypot(*moved) > 0
            offboard.stop()

            action.land()
            wait_for(lambda: not vehicle.airborne and not vehicle.armed, "the landing", timeout=20)
            wait_for(lambda: not telemetry.in_air(), "MAVSDK to see it landed", timeout=10)
        finally:
            system_mavsdk.destroy()
