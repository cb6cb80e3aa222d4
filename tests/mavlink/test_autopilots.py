"""Each autopilot's modes, mode commands and take-off conventions (MAVLINK.md)."""

from __future__ import annotations

import math

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.vehicles.mavlink.autopilots import ArduPilot, Px4, autopilot_for


def heartbeat(autopilot: int, mav_type: int, custom_mode: int, base_mode: int = 1):
    return mavlink.MAVLink_heartbeat_message(mav_type, autopilot, base_mode, custom_mode, 3, 3)


def test_the_heartbeat_picks_the_strategy():
    assert isinstance(autopilot_for(mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_TYPE_QUADROTOR), Px4)
    assert isinstance(autopilot_for(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_TYPE_QUADROTOR), ArduPilot)
    with pytest.raises(ValueError, match="unsupported autopilot"):
        autopilot_for(mavlink.MAV_AUTOPILOT_GENERIC, mavlink.MAV_TYPE_QUADROTOR)


def test_ardupilot_guided_depends_on_the_vehicle_type():
    copter = ArduPilot(mavlink.MAV_TYPE_QUADROTOR)
    boat = ArduPilot(mavlink.MAV_TYPE_SURFACE_BOAT)
    assert copter.set_mode("GUIDED").param2 == 4 and boat.set_mode("GUIDED").param2 == 15
    assert copter.set_mode("BRAKE").param2 == 17 and copter.set_mode("LAND").param2 == 9
    assert copter.set_mode("GUIDED").param1 == mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert copter.hold_mode == "BRAKE" and boat.hold_mode == "HOLD"
    assert copter.mode_name(heartbeat(3, mavlink.MAV_TYPE_QUADROTOR, 4)) == "GUIDED"
    assert boat.mode_name(heartbeat(3, mavlink.MAV_TYPE_SURFACE_BOAT, 15)) == "GUIDED"
    assert copter.velocity_type_mask == 0x0DC7 and boat.velocity_type_mask == 0x0DE7
    # Take-off: altitude above home, lat/lon 0 (NaN crashes ArduCopter SITL).
    assert copter.takeoff_altitude_param(10.0, home_amsl=584.0) == 10.0
    assert copter.takeoff_latlon_params() == (0.0, 0.0)


def test_px4_modes_live_in_the_custom_mode_bits():
    px4 = Px4(mavlink.MAV_TYPE_QUADROTOR)
    offboard = px4.set_mode("OFFBOARD")
    assert (offboard.param2, offboard.param3) == (6, 0)
    hold = px4.set_mode(px4.hold_mode)
    assert (hold.param2, hold.param3) == (4, 3)  # AUTO, sub mode LOITER: PX4's Hold
    assert px4.mode_name(heartbeat(12, 2, 6 << 16)) == "OFFBOARD"
    assert px4.mode_name(heartbeat(12, 2, (4 << 16) | (3 << 24))) == "LOITER"
    # Take-off: altitude above mean sea level, lat/lon NaN.
    assert px4.takeoff_altitude_param(10.0, home_amsl=488.0) == 498.0
    assert all(math.isnan(v) for v in px4.takeoff_latlon_params())
    assert px4.setpoints_before_velocity_mode


def test_pymavlink_names_agree_with_ours():
    # The strategy uses pymavlink's own reading of a HEARTBEAT; check it is the same table.
    for mode, number in mavutil.mode_mapping_byname(mavlink.MAV_TYPE_QUADROTOR).items():
        assert ArduPilot(mavlink.MAV_TYPE_QUADROTOR).mode_name(heartbeat(3, 2, number)) == mode
