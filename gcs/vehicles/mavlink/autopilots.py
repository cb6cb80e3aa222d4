"""What differs between ArduPilot and PX4: modes, how to set them, take-off, setpoint masks.

One small strategy class per autopilot, chosen by what the vehicle's own HEARTBEAT says
(autopilot and MAV_TYPE). The mode tables are pymavlink's (``mavutil.mode_mapping_byname``,
``mavutil.px4_map``); nothing else in gcs knows a mode number.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

# Velocity-only SET_POSITION_TARGET_LOCAL_NED: ignore position, acceleration, yaw and yaw rate.
VELOCITY_ONLY_COPTER = 0x0DC7  # 3527, as ArduCopter documents it; PX4 accepts the same bits
VELOCITY_ONLY_ROVER = 0x0DE7  # 3559 (also ignores vz)

ROVER_TYPES = (mavlink.MAV_TYPE_GROUND_ROVER, mavlink.MAV_TYPE_SURFACE_BOAT)


@dataclass(frozen=True)
class ModeCommand:
    """MAV_CMD_DO_SET_MODE with its first three parameters."""

    param1: float
    param2: float
    param3: float = 0.0


class Autopilot(ABC):
    """The base: what every dialect answers. Subclasses fill in their own tables."""

    name = "generic"
    velocity_mode = "GUIDED"
    hold_mode = "BRAKE"
    land_mode = "LAND"
    takeoff_mode: str | None = None  # the mode take-off must start in, if any
    setpoints_before_velocity_mode = False  # PX4: stream setpoints before asking for OFFBOARD

    def __init__(self, mav_type: int) -> None:
        self.mav_type = mav_type

    @property
    def is_rover(self) -> bool:
        return self.mav_type in ROVER_TYPES

    @property
    def velocity_type_mask(self) -> int:
        return VELOCITY_ONLY_ROVER if self.is_rover else VELOCITY_ONLY_COPTER

    def mode_name(self, heartbeat: object) -> str:
        """The mode a HEARTBEAT reports, by name (pymavlink's own reading of it)."""
        return str(mavutil.mode_string_v10(heartbeat))

    @abstractmethod
    def set_mode(self, mode: str) -> ModeCommand:
        """MAV_CMD_DO_SET_MODE parameters that select ``mode`` (a pymavlink mode name)."""

    def takeoff_altitude_param(self, altitude: float, home_amsl: float) -> float:
        """param7 of MAV_CMD_NAV_TAKEOFF for a climb to ``altitude`` m above home."""
        return altitude

    def takeoff_latlon_params(self) -> tuple[float, float]:
        """param5, param6 of MAV_CMD_NAV_TAKEOFF."""
        return 0.0, 0.0


class ArduPilot(Autopilot):
    """ArduCopter (and ArduRover for the USV): GUIDED for velocity control.

    Mode numbers depend on the vehicle type (a copter's GUIDED is 4, a rover's or boat's 15), so
    the table is chosen from the HEARTBEAT's MAV_TYPE. Take-off: GUIDED, then arm, then
    MAV_CMD_NAV_TAKEOFF with param7 the altitude above home and lat/lon 0 (NaN crashes SITL).
    """

    name = "ardupilot"
    velocity_mode = "GUIDED"
    takeoff_mode = "GUIDED"

    def __init__(self, mav_type: int) -> None:
        super().__init__(mav_type)
        self.modes: dict[str, int] = dict(mavutil.mode_mapping_byname(mav_type) or {})
        if self.is_rover:
            self.hold_mode, self.land_mode = "HOLD", "HOLD"
        else:
            self.hold_mode, self.land_mode = "BRAKE", "LAND"

    def set_mode(self, mode: str) -> ModeCommand:
        if mode not in self.modes:
            raise KeyError(f"ArduPilot type {self.mav_type} has no mode {mode!r}")
        return ModeCommand(float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(self.modes[mode]))


class Px4(Autopilot):
    """PX4: OFFBOARD for velocity control, entered only while setpoints are already streaming.

    custom_mode carries the main mode in bits 16-23 and the sub mode in bits 24-31 (OFFBOARD is
    main mode 6; HOLD is AUTO, sub mode LOITER). Take-off: Hold, arm, then MAV_CMD_NAV_TAKEOFF with
    param7 the altitude above mean sea level and lat/lon NaN (stay where you are). Hold first:
    a PX4 that landed in LAND from OFFBOARD goes back to OFFBOARD as it disarms (its user's
    intended mode), and OFFBOARD cannot be armed in without an offboard signal (PX4 SIH: "Arming
    denied: Resolve system health failures first", its check "No offboard signal").
    """

    name = "px4"
    velocity_mode = "OFFBOARD"
    hold_mode = "LOITER"  # pymavlink's name for AUTO.LOITER, PX4's "Hold"
    land_mode = "LAND"
    takeoff_mode = "LOITER"
    setpoints_before_velocity_mode = True

    def set_mode(self, mode: str) -> ModeCommand:
        if mode not in mavutil.px4_map:
            raise KeyError(f"PX4 has no mode {mode!r}")
        base, main, sub = mavutil.px4_map[mode]
        return ModeCommand(float(base), float(main), float(sub))

    def takeoff_altitude_param(self, altitude: float, home_amsl: float) -> float:
        return home_amsl + altitude

    def takeoff_latlon_params(self) -> tuple[float, float]:
        return math.nan, math.nan


def autopilot_for(heartbeat_autopilot: int, mav_type: int) -> Autopilot:
    """The strategy for a vehicle, from its HEARTBEAT's autopilot and type fields."""
    if heartbeat_autopilot == mavlink.MAV_AUTOPILOT_PX4:
        return Px4(mav_type)
    if heartbeat_autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        ardupilot = ArduPilot(mav_type)
        needed = {ardupilot.velocity_mode, ardupilot.hold_mode, ardupilot.land_mode}
        if not needed <= set(ardupilot.modes):  # a type without GUIDED (a tracker, a camera, ...)
            raise ValueError(f"ArduPilot vehicle type {mav_type} has no {', '.join(sorted(needed))} modes to fly")
        return ardupilot
    raise ValueError(f"unsupported autopilot {heartbeat_autopilot} (only ArduPilot and PX4 are flown)")


COMMAND_NAMES = {
    mavlink.MAV_CMD_DO_SET_MODE: "set mode",
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: "arm/disarm",
    mavlink.MAV_CMD_NAV_TAKEOFF: "take-off",
    mavlink.MAV_CMD_NAV_LAND: "land",
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: "set message interval",
    mavlink.MAV_CMD_REQUEST_MESSAGE: "request message",
}

RESULT_NAMES = {
    mavlink.MAV_RESULT_ACCEPTED: "accepted",
    mavlink.MAV_RESULT_TEMPORARILY_REJECTED: "temporarily rejected",
    mavlink.MAV_RESULT_DENIED: "denied",
    mavlink.MAV_RESULT_UNSUPPORTED: "unsupported",
    mavlink.MAV_RESULT_FAILED: "failed",
    mavlink.MAV_RESULT_IN_PROGRESS: "in progress",
}
