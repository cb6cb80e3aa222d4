"""MAVLink mock vehicles: what every mock autopilot says and accepts (``SimAutopilot``); the rules
of ArduCopter, PX4 and an ArduRover boat are their personalities' (sim_backend.personalities).

Each ``SimAutopilot`` is one vehicle's protocol side: its HEARTBEAT with the autopilot's real
mode encoding, the telemetry streams a GCS asks for, COMMAND_LONG handling with COMMAND_ACK and
STATUSTEXT, the rules of each autopilot (ArduPilot: GUIDED needs a position, take-off only in
GUIDED and armed, brake after 3 s without setpoints; PX4: OFFBOARD only once setpoints stream,
a failsafe to Hold when they stop), and the waits of a fresh start (heartbeat, arming, GPS).
It moves by setting its row of the shared ``VehiclePlant``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.geodesy import LocalFrame
from sim_backend.battery import Battery
from sim_backend.plant import Law, VehiclePlant

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
FAILED = mavlink.MAV_RESULT_FAILED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED

SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS
)
GPS = mavlink.MAV_SYS_STATUS_SENSOR_GPS
EKF_READY = 0x33F  # EKF_STATUS_REPORT flags of ArduPilot's EKF3 using GPS (no terrain)
EKF_NO_POSITION = 0xA5  # attitude, vertical velocity and position, constant-position mode

CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
)


@dataclass
class Readiness:
    """Seconds after start: first HEARTBEAT, arming allowed, a GPS position (EKF ready)."""

    heartbeat_s: float = 1.0
    arming_s: float = 20.0
    gps_s: float = 39.0


class SimAutopilot:
    """One mock vehicle on a shared plant row. Subclasses: the autopilot personalities."""

    autopilot = mavlink.MAV_AUTOPILOT_GENERIC
    mav_type = mavlink.MAV_TYPE_QUADROTOR
    default_streams: ClassVar[dict[int, float]] = {}  # message id -> interval s, sent unasked
    sends_ekf_status = False  # EKF_STATUS_REPORT (ArduPilot's; MAVSDK then reads position health there)
    home_needs_position = False  # no HOME_POSITION before a position fix (ArduPilot)
    prearm_present = 0  # PREARM_CHECK in SYS_STATUS's present and enabled bits too (ArduPilot)
    refusal_result = mavlink.MAV_RESULT_FAILED  # what a refused arming is acknowledged with
    text_ids_always = False  # every STATUSTEXT has a chunk id, short ones too (PX4); else long ones only
    disarm_after_landing_s = 0.0  # armed on the ground this long after its land detector fired

    def __init__(
        self,
        sysid: int,
        row: int,
        plant: VehiclePlant,
        frame: LocalFrame,
        battery: Battery,
        readiness: Readiness,
        started: float,
        guided_timeout_s: float = 3.0,
        offboard_loss_s: float = 1.0,
    ) -> None:
        self.sysid = sysid
        self.row = row
        self._disarm_due: float | None = None  # when it disarms after a landing
        self.plant = plant
        self.frame = frame
        self.battery = battery
        self.on_pad = False  # on one of the USV's charging pads (the boat says, each step)
        self.readiness = readiness
        self.started = started
        self.guided_timeout_s = guided_timeout_s
        self.offboard_loss_s = offboard_loss_s
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.armed = False
        self.mode = self.initial_mode()
        self.streams: dict[int, float] = dict(self.default_streams)  # id -> interval s
        self._next_due: dict[int, float] = {}
        self.outbox: deque[bytes] = deque()
        self.last_setpoint = -math.inf
        self.setpoints: deque[float] = deque(maxlen=8)  # arrival times, for PX4's stream check
        self.home_amsl = frame.alt
        self.params: dict[str, float] = self.initial_params()
        self.silent_until = -math.inf  # a radio outage: nothing in, nothing out until then
        self.mode_log: list[tuple[float, str]] = [(started, self.mode)]
        self.killed = False  # its process stopped: nothing in, nothing out, until restarted
        self.refuse_modes_until = -math.inf  # a fault: every mode change refused until then
        self.gps_glitch = (-math.inf, 0.0, 0.0)  # a fault: (until, east m, north m) the position is off by
        self._text_id = 0  # the last STATUSTEXT's chunk id

    # -- what subclasses say -----------------------------------------------------------------

    def initial_mode(self) -> str:
        return "STABILIZE"

    def initial_params(self) -> dict[str, float]:
        return {}

    def custom_mode(self) -> int:
        return 0

    def base_mode(self) -> int:
        mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        return mode | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)

    def on_mode(self, mode: str, now: float) -> tuple[int, str]:
        """(MAV_RESULT, STATUSTEXT or '') for a request to enter ``mode``."""
        return UNSUPPORTED, ""

    def on_takeoff(self, params: list[float], now: float) -> tuple[int, str]:
        return UNSUPPORTED, ""

    def tick(self, now: float) -> None:
        """Mode logic run every physics step (timeouts, end of a climb)."""

    # -- state ---------------------------------------------------------------------------------

    def age(self, now: float) -> float:
        return now - self.started

    def alive(self, now: float) -> bool:
        """Booted, and its radio link up."""
        return not self.killed and self.age(now) >= self.readiness.heartbeat_s and now >= self.silent_until

    def kill(self, now: float) -> None:
        """Its process stops: silent and deaf; in the air, it comes down where it is."""
        self.killed = True
        self.outbox.clear()
        self.armed = False
        if self.airborne:
            self.plant.position[self.row, 2] = 0.0
            self.set_law(Law.GROUND)

    def restart(self, now: float) -> None:
        """Booted again, as SITL restarted: on the ground, disarmed, in its first mode, boot time
        from zero, its stream rates the defaults (what a GCS asked for is forgotten)."""
        if self.airborne:
            self.kill(now)
        self.killed = False
        self.started = now
        self.armed = False
        self.mode = self.initial_mode()
        self.mode_log.append((now, self.mode))
        self.streams = dict(self.default_streams)
        self._next_due.clear()
        self.outbox.clear()
        self.last_setpoint = -math.inf

    def gps_ok(self, now: float) -> bool:
        return self.age(now) >= self.readiness.gps_s

    @property
    def airborne(self) -> bool:
        return self.plant.law[self.row] != Law.GROUND

    def landed_state(self) -> int:
        law = self.plant.law[self.row]
        if law == Law.GROUND:
            return mavlink.MAV_LANDED_STATE_ON_GROUND
        if law == Law.CLIMB:
            return mavlink.MAV_LANDED_STATE_TAKEOFF
        if law == Law.DESCEND:
            # Down but not declared landed (the land detector still waits): SITL said IN_AIR.
            return (
                mavlink.MAV_LANDED_STATE_IN_AIR if self.plant.on_ground[self.row] else mavlink.MAV_LANDED_STATE_LANDING
            )
        return mavlink.MAV_LANDED_STATE_IN_AIR

    def set_law(self, law: Law) -> None:
        self.plant.set_law(self.row, law)

    # -- sending -------------------------------------------------------------------------------

    def send(self, message: Any) -> None:
        buf = message.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.outbox.append(buf)

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_WARNING) -> None:
        """A text, in MAVLink 2's chunks of 50 characters (one id, chunk_seq 0, 1, ...; the last
        shorter, so that its NUL ends the text: an empty one after a multiple of 50)."""
        raw = text.encode()
        if len(raw) <= 50 and not self.text_ids_always:
            self.send(self.mav.statustext_encode(severity, raw))
            return
        self._text_id = self._text_id % 65535 + 1
        chunks = [raw[i : i + 50] for i in range(0, len(raw), 50)]
        if len(raw) % 50 == 0:
            chunks.append(b"")
        for seq, chunk in enumerate(chunks):
            self.send(self.mav.statustext_encode(severity, chunk, self._text_id, seq))

    def ack(self, command: int, result: int, to: tuple[int, int]) -> None:
        self.send(self.mav.command_ack_encode(command, result, 0, 0, to[0], to[1]))

    def heartbeat(self, now: float) -> Any:
        status = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        return self.mav.heartbeat_encode(self.mav_type, self.autopilot, self.base_mode(), self.custom_mode(), status)

    def time_boot_ms(self, now: float) -> int:
        return int(self.age(now) * 1000) & 0xFFFFFFFF

    def message(self, message_id: int, now: float) -> Any | None:
        """Build one telemetry message by id (None: not one this vehicle sends)."""
        build = _MESSAGES.get(message_id)
        return None if build is None else build(self, now)

    def _fix(self, now: float) -> tuple[float, float, float, float, float, float, bool]:
        """Where the vehicle says it is (a GPS glitch under way moves it), its ground velocity
        (east, north, up), and whether it has a position."""
        p = self.plant
        x, y, z = p.position[self.row]
        if now < self.gps_glitch[0]:
            x, y = x + self.gps_glitch[1], y + self.gps_glitch[2]
        ve, vn, vu = p.ground_velocity[self.row]
        return x, y, z, ve, vn, vu, self.gps_ok(now)

    def _global_position_int(self, now: float) -> Any:
        x, y, z, ve, vn, vu, ok = self._fix(now)
        if not ok:  # no EKF origin yet: zeros, as ArduPilot sends
            return self.mav.global_position_int_encode(self.time_boot_ms(now), 0, 0, 0, 0, 0, 0, 0, 65535)
        lat, lon, alt = self.frame.to_geodetic(x, y, z)
        heading = int(math.degrees(math.atan2(ve, vn)) % 360 * 100) if math.hypot(ve, vn) > 0.5 else 65535
        return self.mav.global_position_int_encode(
            self.time_boot_ms(now),
            round(float(lat) * 1e7),
            round(float(lon) * 1e7),
            round(float(alt) * 1e3),
            round((z + self.relative_alt_error(now)) * 1e3),
            round(vn * 100),
            round(ve * 100),
            round(-vu * 100),
            heading,
        )

    def relative_alt_error(self, now: float) -> float:
        """What its relative_alt is off by (PX4's jumps about; ArduPilot's is its height)."""
        return 0.0

    def _gps_raw_int(self, now: float) -> Any:
        x, y, z, ve, vn, _, ok = self._fix(now)
        lat, lon, alt = self.frame.to_geodetic(x, y, z)
        fix = 3 if ok else 0
        return self.mav.gps_raw_int_encode(
            int(self.age(now) * 1e6),
            fix,
            round(float(lat) * 1e7) if ok else 0,
            round(float(lon) * 1e7) if ok else 0,
            round(float(alt) * 1e3) if ok else 0,
            80,
            120,
            round(math.hypot(ve, vn) * 100),
            65535,
            12 if ok else 0,
        )

    def _extended_sys_state(self, now: float) -> Any:
        return self.mav.extended_sys_state_encode(0, self.landed_state())

    def _sys_status(self, now: float) -> Any:
        b = self.battery
        present, health = self.sensor_bits(now)
        return self.mav.sys_status_encode(
            present,
            present,
            health,
            100,
            round(b.voltage * 1000),
            round(b.current(self.airborne) * 100),
            round(b.remaining * 100),
            0,
            0,
            0,
            0,
            0,
            0,
        )

    def _battery_status(self, now: float) -> Any:
        b = self.battery
        consumed_mah = round((b.capacity_wh - b.energy_wh) / b.voltage * 1000)
        voltages = [round(b.voltage * 1000)] + [65535] * 9  # the whole pack in the first cell
        return self.mav.battery_status_encode(
            0,
            mavlink.MAV_BATTERY_FUNCTION_ALL,
            mavlink.MAV_BATTERY_TYPE_LIPO,
            32767,
            voltages,
            round(b.current(self.airborne) * 100),
            consumed_mah,
            -1,
            round(b.remaining * 100),
        )

    def _ekf_status_report(self, now: float) -> Any | None:
        if not self.sends_ekf_status:
            return None
        # ArduPilot's EKF: attitude, velocities, positions (relative, absolute, predicted) once it
        # uses GPS (0x33F); before, constant-position mode with attitude and height (0xA5).
        flags = EKF_READY if self.gps_ok(now) else EKF_NO_POSITION
        return self.mav.ekf_status_report_encode(flags, 0.1, 0.1, 0.1, 0.05, 0.0, 0.0)

    def _home_position(self, now: float) -> Any | None:
        if not self.gps_ok(now) and self.home_needs_position:
            return None  # no home before the EKF has an origin, as ArduPilot
        lat, lon, alt = self.frame.to_geodetic(0.0, 0.0, self.home_amsl - self.frame.alt)
        return self.mav.home_position_encode(
            round(float(lat) * 1e7),
            round(float(lon) * 1e7),
            round(float(alt) * 1e3),
            0,
            0,
            0,
            [1, 0, 0, 0],
            0,
            0,
            0,
        )

    def _autopilot_version(self, now: float) -> Any:
        return self.mav.autopilot_version_encode(
            CAPABILITIES, 0x01000000, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, self.sysid
        )

    def _attitude(self, now: float) -> Any:
        _, _, _, ve, vn, _, _ = self._fix(now)
        yaw = math.atan2(ve, vn) if math.hypot(ve, vn) > 0.5 else 0.0
        return self.mav.attitude_encode(self.time_boot_ms(now), 0.0, 0.0, yaw, 0.0, 0.0, 0.0)

    def sensor_bits(self, now: float) -> tuple[int, int]:
        """SYS_STATUS's sensors present (and enabled) and healthy, as MAVSDK and QGroundControl read
        them: gyro, accelerometer, compass always; GPS once it has a fix; the pre-arm checks pass
        when arming would be accepted (health only, as PX4; ArduPilot also says it has them)."""
        present = SENSORS | self.prearm_present
        health = SENSORS | (GPS if self.gps_ok(now) else 0)
        if self.armed or not self.arming_refusal(now):
            health |= mavlink.MAV_SYS_STATUS_PREARM_CHECK
        return present, health

    def due(self, now: float) -> None:
        """Queue every stream that is due (and the once-a-second HEARTBEAT)."""
        if not self.alive(now):
            return
        for message_id, interval in self.streams.items():
            if interval <= 0:
                continue
            if now >= self._next_due.get(message_id, 0.0):
                self._next_due[message_id] = now + interval
                message = self.message(message_id, now)
                if message is not None:
                    self.send(message)

    # -- receiving -----------------------------------------------------------------------------

    def receive(self, m: Any, now: float) -> None:
        if not self.alive(now):
            return
        kind = m.get_type()
        sender = (m.get_srcSystem(), m.get_srcComponent())
        if kind == "COMMAND_LONG":
            self.command(m.command, [m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7], sender, now)
        elif kind == "SET_MODE":  # the legacy message some tools still send
            name = self.mode_of(m.custom_mode)
            if name:
                self.request_mode(name, now)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            self.setpoint(m, now)
        elif kind == "REQUEST_DATA_STREAM":
            rate = m.req_message_rate if m.start_stop else 0
            for message_id in (
                mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                mavlink.MAVLINK_MSG_ID_SYS_STATUS,
                mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
                mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                mavlink.MAVLINK_MSG_ID_BATTERY_STATUS,
            ):
                self.streams[message_id] = 1.0 / rate if rate > 0 else 0.0
        elif kind == "PARAM_REQUEST_LIST":
            for index, name in enumerate(self.params):
                self.param_value(name, index)
        elif kind == "PARAM_REQUEST_READ":
            name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
            name = name.rstrip("\x00")
            if m.param_index >= 0 and not name:
                names = list(self.params)
                if m.param_index < len(names):
                    self.param_value(names[m.param_index], m.param_index)
            elif name in self.params:
                self.param_value(name, list(self.params).index(name))
        elif kind == "PARAM_SET":
            name = (m.param_id if isinstance(m.param_id, str) else m.param_id.decode()).rstrip("\x00")
            self.params[name] = float(m.param_value)
            self.param_value(name, list(self.params).index(name))

    def param_value(self, name: str, index: int) -> None:
        self.send(
            self.mav.param_value_encode(
                name.encode(), self.params[name], mavlink.MAV_PARAM_TYPE_REAL32, len(self.params), index
            )
        )

    def mode_of(self, custom_mode: int) -> str:
        return ""

    def setpoint(self, m: Any, now: float) -> None:
        """A velocity setpoint (NED) for this vehicle, if its mode takes them."""
        self.last_setpoint = now
        self.setpoints.append(now)
        if m.coordinate_frame not in (
            mavlink.MAV_FRAME_LOCAL_NED,
            mavlink.MAV_FRAME_LOCAL_OFFSET_NED,
            mavlink.MAV_FRAME_BODY_NED,
        ):
            return
        if self.takes_setpoints():
            self.plant.command_velocity(self.row, np.array([m.vy, m.vx, -m.vz]), now)
            if self.plant.law[self.row] == Law.HOLD:
                self.set_law(Law.VELOCITY)

    def takes_setpoints(self) -> bool:
        return False

    def request_mode(self, name: str, now: float) -> tuple[int, str]:
        if now < self.refuse_modes_until and name != self.mode:
            self.statustext(f"Mode change to {name} failed: fault injected")
            return DENIED, ""
        result, text = self.on_mode(name, now)
        if text:
            self.statustext(text)
        if result == ACCEPTED:
            self.mode_log.append((now, self.mode))
        return result, text

    def command(self, command: int, params: list[float], sender: tuple[int, int], now: float) -> None:
        result = ACCEPTED
        if command == mavlink.MAV_CMD_DO_SET_MODE:
            name = self.mode_from_params(params)
            result = self.request_mode(name, now)[0] if name else UNSUPPORTED
        elif command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            result = self.arm(params[0] >= 0.5, now, force=abs(params[1] - 21196) < 0.5)
        elif command == mavlink.MAV_CMD_NAV_TAKEOFF:
            result, text = self.on_takeoff(params, now)
            if text:
                self.statustext(text)
        elif command == mavlink.MAV_CMD_NAV_LAND:
            result = self.request_mode("LAND", now)[0]
        elif command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            message_id, interval_us = int(params[0]), params[1]
            if interval_us < 0:
                self.streams[message_id] = 0.0
            elif interval_us == 0:
                self.streams[message_id] = self.default_streams.get(message_id, 0.0)
            else:
                self.streams[message_id] = interval_us / 1e6
            self._next_due.pop(message_id, None)
        elif command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            message = self.message(int(params[0]), now)
            result = ACCEPTED if message is not None else UNSUPPORTED
            self.ack(command, result, sender)
            if message is not None:
                self.send(message)
            return
        elif command == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.ack(command, ACCEPTED, sender)
            self.send(self.message(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, now))
            return
        else:
            result = UNSUPPORTED
        self.ack(command, result, sender)

    def mode_from_params(self, params: list[float]) -> str:
        return ""

    def arm(self, arm: bool, now: float, force: bool = False) -> int:
        if not arm:
            if self.airborne and not force:
                self.statustext("Disarm refused: flying")
                return DENIED
            self.armed = False
            if self.airborne:  # forced: the motors stop (gcs does this only on the ground)
                self.plant.position[self.row, 2] = 0.0
                self.set_law(Law.GROUND)
                self.on_touchdown(now)
            return ACCEPTED
        if self.armed:
            return ACCEPTED
        if not force:
            reason = self.arming_refusal(now)
            if reason:
                self.statustext(reason)
                return self.refusal_result
        self.armed = True
        return ACCEPTED

    def arming_refusal(self, now: float) -> str:
        if self.age(now) < self.readiness.arming_s:
            return "PreArm: Waiting for sensors to settle"
        return ""

    def step(self, now: float, dt: float) -> None:
        """After the plant moved: touch-downs disarm; the battery drains or charges."""
        row = self.row
        if self.plant.landed[row]:  # the land detector has declared the landing: disarm (soon)
            self._disarm_due = now + self.disarm_after_landing_s
        if self._disarm_due is not None and now >= self._disarm_due:
            self._disarm_due = None
            if not self.airborne:  # (taken off again meanwhile: flying, not disarmed)
                self.armed = False
                self.on_touchdown(now)
        speed = float(np.hypot(*self.plant.velocity[row, :2]))
        self.battery.step(dt, self.airborne, speed, charging=self.on_pad)
        self.tick(now)

    def on_touchdown(self, now: float) -> None:
        """The vehicle has just landed (and disarmed)."""


# The telemetry a mock vehicle builds, by message id (HEARTBEAT: ``SimAutopilot.heartbeat``).
_MESSAGES: dict[int, Any] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: lambda v, now: v.heartbeat(now),
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: SimAutopilot._global_position_int,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: SimAutopilot._gps_raw_int,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: SimAutopilot._extended_sys_state,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: SimAutopilot._sys_status,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: SimAutopilot._battery_status,
    mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT: SimAutopilot._ekf_status_report,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: SimAutopilot._home_position,
    mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION: SimAutopilot._autopilot_version,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: SimAutopilot._attitude,
}
