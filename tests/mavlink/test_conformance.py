"""Conformance against an implementation nobody here wrote: MAVSDK flies a PX4 mock vehicle."""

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


def test_mavsdk_connects_reads_arms_takes_off_and_flies_offboard(tmp_path):
    port = free_port()
    uavs = [{"id": "px", "start": [0, 0], "autopilot": "px4", "endpoint": f"udpin:127.0.0.1:{port}", "sysid": 1}]
    path = fleet_file(tmp_path, uavs, sim={"fast": True, "climb_rate": 5.0})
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
            wait_for(lambda: vehicle.gps_ok(time.monotonic()), "the mock's GPS")
            wait_for(lambda: telemetry.position().latitude_deg != 0.0, "a position through MAVSDK", timeout=10)
            position = telemetry.position()
            assert position.latitude_deg == pytest.approx(-35.363261, abs=1e-6)
            assert position.absolute_altitude_m == pytest.approx(584.0, abs=0.1)
            wait_for(lambda: not math.isnan(telemetry.battery().remaining_percent), "a battery report", timeout=10)
            battery = telemetry.battery()
            assert battery.remaining_percent == pytest.approx(100.0) and battery.voltage_v == pytest.approx(
                12.6, abs=0.01
            )

            action.set_takeoff_altitude(5.0)
            action.arm()
            assert vehicle.armed
            action.takeoff()
            wait_for(lambda: sim.plant.position[vehicle.row, 2] > 4.9, "the climb to 5 m", timeout=10)
            wait_for(lambda: vehicle.mode == "LOITER", "the end of the take-off", timeout=10)

            offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
            offboard.start()
            assert vehicle.mode == "OFFBOARD" and offboard.is_active()
            start = sim.plant.position[vehicle.row, :2].copy()
            offboard.set_velocity_ned(VelocityNedYaw(3.0, -2.0, 0.0, 0.0))  # north 3, west 2
            wait_for(lambda: np.linalg.norm(sim.plant.position[vehicle.row, :2] - start) > 5.0, "the offboard flight")
            moved = sim.plant.position[vehicle.row, :2] - start
            assert moved[1] > 0 and moved[0] < 0  # north is +y, west is -x in the shared ENU frame
            assert moved[1] / -moved[0] == pytest.approx(1.5, rel=0.1)
            offboard.stop()
        finally:
            system_mavsdk.destroy()
