"""The personalities of the MAVLink mock vehicles: ArduCopter (GUIDED, BRAKE after its guided
timeout), PX4 (OFFBOARD only once setpoints stream, Hold when they stop) and an ArduRover boat,
each a ``SimAutopilot`` (sim_backend.autopilots) with its own modes, parameters and refusals."""

from __future__ import annotations

import math
from typing import Any, ClassVar

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_backend.autopilots import ACCEPTED, DENIED, FAILED, TEMPORARILY_REJECTED, UNSUPPORTED, SimAutopilot
from sim_backend.plant import Law
from sim_backend.px4_events import check_report

# PX4's flight-mode group bits (navigation_mode_group_t) its checks name.
OFFBOARD_MODES = 1 << 14
POSITION_MODES = (1 << 2) | (1 << 3) | (1 << 4) | (1 << 5) | (1 << 14) | (1 << 17) | (1 << 18)


class ArduCopterSim(SimAutopilot):
    """ArduCopter as SITL was seen to behave (MAVLINK.md): GUIDED, BRAKE after the guided timeout."""

    autopilot = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    mav_type = mavlink.MAV_TYPE_QUADROTOR
    # What it sends unasked. ArduCopter was seen to send only HEARTBEAT and EXTENDED_SYS_STATE on a
    # link nobody had asked anything of (MAVLINK.md), and gcs asks for what it reads; SYS_STATUS
    # and EKF_STATUS_REPORT come too, once a second, because standard clients judge readiness
    # from them alone and do not ask for them (MAVSDK 4.1 asks only for AUTOPILOT_VERSION and
    # HOME_POSITION), and MAVSDK was seen to find real SITL ready.
    default_streams: ClassVar[dict[int, float]] = {
        mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
        mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
        mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
        mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 1.0,
    }
    sends_ekf_status = True
    home_needs_position = True
    prearm_present = mavlink.MAV_SYS_STATUS_PREARM_CHECK
    armable = ("STABILIZE", "ALT_HOLD", "LOITER", "GUIDED", "POSHOLD")

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.modes = mavutil.mode_mapping_byname(self.mav_type)
        self.names = {number: name for name, number in self.modes.items()}
        super().__init__(*args, **kwargs)
        self._braking_since: float | None = None

    def initial_params(self) -> dict[str, float]:
        return {
            "MAV_SYSID": float(self.sysid),
            "SYSID_THISMAV": float(self.sysid),
            "GUID_TIMEOUT": self.guided_timeout_s,
        }

    def custom_mode(self) -> int:
        return self.modes[self.mode]

    def base_mode(self) -> int:
        guided = mavlink.MAV_MODE_FLAG_GUIDED_ENABLED if self.mode == "GUIDED" else 0
        return super().base_mode() | guided

    def mode_of(self, custom_mode: int) -> str:
        return self.names.get(custom_mode, "")

    def mode_from_params(self, params: list[float]) -> str:
        return self.names.get(round(params[1]), "")

    def takes_setpoints(self) -> bool:
        return self.mode == "GUIDED" and self.airborne and self.plant.law[self.row] != Law.CLIMB

    def on_mode(self, mode: str, now: float) -> tuple[int, str]:
        if mode not in self.modes:
            return UNSUPPORTED, ""
        if mode in ("GUIDED", "LOITER", "BRAKE", "POSHOLD", "AUTO", "RTL") and not self.gps_ok(now):
            return FAILED, f"Mode change to {mode} failed: requires position"
        self.mode = mode
        if not self.airborne:
            return ACCEPTED, ""
        if mode in ("BRAKE", "LOITER", "POSHOLD"):
            self.set_law(Law.HOLD)
            self.plant.target_altitude[self.row] = self.plant.position[self.row, 2]
        elif mode == "LAND":
            self.set_law(Law.DESCEND)
        elif mode == "GUIDED" and self.plant.law[self.row] != Law.CLIMB:
            self.set_law(Law.HOLD)  # until the first setpoint
            self.plant.target_altitude[self.row] = self.plant.position[self.row, 2]
        return ACCEPTED, ""

    def arming_refusal(self, now: float) -> str:
        if self.mode not in self.armable:
            return f"Arm: {self.mode} mode not armable"
        return super().arming_refusal(now)

    def on_takeoff(self, params: list[float], now: float) -> tuple[int, str]:
        if self.mode != "GUIDED" or not self.armed:
            return FAILED, "" if self.armed else "Takeoff: not armed"
        if self.airborne:
            return FAILED, "Takeoff: already flying"
        self.plant.target_altitude[self.row] = params[6]
        self.set_law(Law.CLIMB)
        self.last_setpoint = now
        return ACCEPTED, ""

    def tick(self, now: float) -> None:
        p, row = self.plant, self.row
        if p.law[row] == Law.CLIMB and p.position[row, 2] >= p.target_altitude[row] - 0.05:
            self.set_law(Law.HOLD)
            self.last_setpoint = now
        # GUIDED: no setpoint for GUID_TIMEOUT, the last one is kept, then the copter brakes.
        if self.mode == "GUIDED" and p.law[row] == Law.VELOCITY and now - self.last_setpoint > self.guided_timeout_s:
            self.set_law(Law.HOLD)
            p.target_altitude[row] = p.position[row, 2]


class Px4Sim(SimAutopilot):
    """PX4 multicopter: OFFBOARD once setpoints stream, Hold on their loss, take-off in AMSL.

    As real PX4 SIH was seen to: it goes back to the mode its user last chose (not LAND, TAKEOFF
    or RTL, which end) when it disarms after a landing, so that one landed from OFFBOARD sits in
    OFFBOARD; it refuses to arm there without an offboard signal ("Arming denied: Resolve system
    health failures first", temporarily rejected), and says which check fails only through its
    events (sim_backend.px4_events), each time the checks' result changes.
    """

    autopilot = mavlink.MAV_AUTOPILOT_PX4
    mav_type = mavlink.MAV_TYPE_QUADROTOR
    refusal_result = TEMPORARILY_REJECTED
    text_ids_always = True
    disarm_after_landing_s = 2.0  # COM_DISARM_LAND: SIH said "Disarmed by landing" 2 s after "Landing detected"
    # PX4's GCS link streams by itself (MAVLINK.md: many messages at high rates); a lighter set.
    default_streams: ClassVar[dict[int, float]] = {
        mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
        mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.1,
        mavlink.MAVLINK_MSG_ID_ATTITUDE: 0.1,
        mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
        mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
        mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 0.5,
        mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 0.5,
        mavlink.MAVLINK_MSG_ID_HOME_POSITION: 2.0,
    }

    def initial_mode(self) -> str:
        """Hold, at boot (at a restart too: which also forgets its user's mode and the checks it
        reported)."""
        self.user_mode = "LOITER"  # the mode it returns to after a landing
        self._checks_said: dict[str, int] | None = None  # the failing checks last reported
        self._event_seq = 0
        return "LOITER"

    def relative_alt_error(self, now: float) -> float:
        """PX4 SIH's relative_alt, from its take-off on, jumped 1-2 m back and forth several times
        a second (its home altitude re-estimated), its AMSL altitude smooth: a square wave of
        1.5 m, its half-period 0.3-0.93 s, fixed by the system id."""
        if not self.armed:
            return 0.0
        period = 0.3 + 0.07 * (self.sysid % 10)
        return 1.5 if int(now / period) % 2 else 0.0

    def initial_params(self) -> dict[str, float]:
        return {"MAV_SYS_ID": float(self.sysid), "MIS_TAKEOFF_ALT": 2.5, "COM_OF_LOSS_T": self.offboard_loss_s}

    def _failing_checks(self, now: float) -> dict[str, int]:
        """The arming checks that fail now, by event name, with the modes each blocks."""
        failing = {}
        if now - self.last_setpoint > self.offboard_loss_s:
            failing["check_modes_offboard_signal"] = OFFBOARD_MODES
        if not self.gps_ok(now):
            failing["check_modes_global_pos"] = POSITION_MODES
        return failing

    def _report_checks(self, now: float) -> None:
        """PX4's report of its checks, when their result has changed (and while nobody is armed)."""
        failing = self._failing_checks(now)
        if failing == self._checks_said or not self.alive(now):
            return
        self._checks_said = failing
        for message in check_report(failing, self.time_boot_ms(now), self._event_seq):
            self.send(message)
            self._event_seq = (self._event_seq + 1) % 65536

    def custom_mode(self) -> int:
        _, main, sub = mavutil.px4_map[self.mode]
        return (main << 16) | (sub << 24)

    def base_mode(self) -> int:
        base = mavutil.px4_map[self.mode][0]
        return base | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)

    def mode_of(self, custom_mode: int) -> str:
        return mavutil.interpret_px4_mode(0, custom_mode)

    def mode_from_params(self, params: list[float]) -> str:
        main, sub = round(params[1]), round(params[2])
        for name, (_, m, s) in mavutil.px4_map.items():
            if m == main and (s == sub or m != 4):
                return name
        return ""

    def takes_setpoints(self) -> bool:
        return self.mode == "OFFBOARD" and self.airborne

    def on_mode(self, mode: str, now: float) -> tuple[int, str]:
        if mode not in mavutil.px4_map:
            return UNSUPPORTED, ""
        if mode == "OFFBOARD" and now - self.last_setpoint > self.offboard_loss_s:
            # No offboard signal (no setpoint within COM_OF_LOSS_T): PX4 refuses the switch.
            return DENIED, "Switching to Offboard is currently not available"
        if mode in ("LOITER", "OFFBOARD", "TAKEOFF", "MISSION") and not self.gps_ok(now):
            return DENIED, f"Switching to {mode.title()} is currently not available"
        self.mode = mode
        if mode not in ("LAND", "TAKEOFF", "RTL"):  # modes that end are nobody's intention
            self.user_mode = mode
        if not self.airborne:
            return ACCEPTED, ""
        if mode == "LOITER":
            self.set_law(Law.HOLD)
            self.plant.target_altitude[self.row] = self.plant.position[self.row, 2]
        elif mode == "LAND":
            self.set_law(Law.DESCEND)
        elif mode == "OFFBOARD":
            self.set_law(Law.HOLD)
            self.plant.target_altitude[self.row] = self.plant.position[self.row, 2]
        return ACCEPTED, ""

    def arming_refusal(self, now: float) -> str:
        if not self.gps_ok(now):
            return "Arming denied: no valid global position"
        if self.mode == "OFFBOARD" and now - self.last_setpoint > self.offboard_loss_s:
            return "Arming denied: Resolve system health failures first"
        return super().arming_refusal(now)

    def on_takeoff(self, params: list[float], now: float) -> tuple[int, str]:
        if not self.armed:
            return DENIED, "Takeoff denied: disarmed"
        altitude = params[6] - self.home_amsl if math.isfinite(params[6]) else self.params["MIS_TAKEOFF_ALT"]
        self.mode = "TAKEOFF"
        if self._disarm_due is not None:
            # Just landed, still armed: accepted, but its take-off ramp (MPC_TKO_RAMP_T 3 s)
            # keeps it "landed" until COM_DISARM_LAND disarms it, on the ground (real SITL).
            return ACCEPTED, ""
        self.plant.target_altitude[self.row] = max(altitude, 1.0)
        self.set_law(Law.CLIMB)
        return ACCEPTED, ""

    def tick(self, now: float) -> None:
        p, row = self.plant, self.row
        if not self.armed:
            self._report_checks(now)
        if p.law[row] == Law.CLIMB and p.position[row, 2] >= p.target_altitude[row] - 0.05:
            self.mode = "LOITER"
            self.set_law(Law.HOLD)
        if self.mode == "OFFBOARD" and self.armed and now - self.last_setpoint > self.offboard_loss_s:
            # (disarmed on the ground it just sits in OFFBOARD, refusing to arm there)
            self.mode = "LOITER"
            self.set_law(Law.HOLD)
            p.target_altitude[row] = p.position[row, 2]
            self.statustext("Failsafe activated: offboard signal lost", mavlink.MAV_SEVERITY_CRITICAL)

    def on_touchdown(self, now: float) -> None:
        self.mode = self.user_mode  # PX4 lands, disarms and goes back to its user's mode


class ArduBoatSim(ArduCopterSim):
    """ArduRover's motorboat as the USV: on its mission (AUTO) at a constant velocity."""

    mav_type = mavlink.MAV_TYPE_SURFACE_BOAT
    armable = ("MANUAL", "HOLD", "GUIDED", "AUTO", "LOITER", "STEERING", "ACRO")

    def initial_mode(self) -> str:
        return "AUTO"

    def on_mode(self, mode: str, now: float) -> tuple[int, str]:
        if mode not in self.modes:
            return UNSUPPORTED, ""
        self.mode = mode
        self.set_law(Law.CRUISE if mode == "AUTO" else Law.GROUND)
        return ACCEPTED, ""

    def takes_setpoints(self) -> bool:
        return False

    def tick(self, now: float) -> None:
        if self.mode == "AUTO" and self.gps_ok(now) and self.plant.law[self.row] != Law.CRUISE:
            self.plant.set_law(self.row, Law.CRUISE)
