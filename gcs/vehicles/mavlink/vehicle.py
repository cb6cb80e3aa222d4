"""A MAVLink UAV behind the ``Vehicle`` interface: its telemetry, commands and lifecycle.

Messages arrive on the reader thread and wait in ``inbox``; ``update(now)``, called by the
backend on the control loop's thread every tick, applies them and moves the vehicle's current
task on. Tasks are generators that yield while they wait (for a position, an acknowledgement,
an altitude): take-off (wait for a position, GUIDED, arm, take off, enter velocity control),
landing, holding. Every COMMAND_LONG waits for its COMMAND_ACK, is retried with backoff on
timeout, and a refusal is reported with the autopilot's last STATUSTEXT.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Callable, Generator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.vehicles.base import Flight, UavTelemetry, Vehicle
from gcs.vehicles.mavlink.autopilots import COMMAND_NAMES, RESULT_NAMES, Autopilot, autopilot_for
from gcs.vehicles.mavlink.link import Link

# A task yields nothing: it is resumed on every update until it returns.
Task = Generator[None, None, None]
EventSink = Callable[[str, str, str], None]  # (uav id, kind, detail)


class Stage(enum.Enum):
    CONNECTING = "connecting"  # no HEARTBEAT yet
    GROUND = "ground"
    TAKEOFF = "takeoff"
    FLYING = "flying"  # airborne in the velocity-control mode, taking setpoints
    LANDING = "landing"
    HOLDING = "holding"  # told to hold (on exit): no more setpoints


_FLIGHT = {
    Stage.CONNECTING: Flight.LANDED,
    Stage.GROUND: Flight.LANDED,
    Stage.TAKEOFF: Flight.TAKING_OFF,
    Stage.FLYING: Flight.FLYING,
    Stage.LANDING: Flight.LANDING,
    Stage.HOLDING: Flight.FLYING,
}

# Telemetry gcs asks every vehicle for (message id -> rate in Hz; None: the position rate).
STREAMS: dict[int, float | None] = {
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: None,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
}


PAD_PATIENCE_S = 5.0  # over the pad this long, never still against it: LAND takes over anyway
HANDOVER_SPEED_MPS = 0.5  # at most this fast relative to the pad when LAND takes over (and "still")
GROUND_ALT_M = 0.3  # relative altitude under which a landing UAV is on the ground
STILL_ON_GROUND_S = 5.0  # still on the ground in LAND this long, not declared landed: gcs disarms it
IMPLAUSIBLE_SPEEDS = 3.0  # a move faster than this many times the UAV's speed cap is a jump, not flight
MIN_IMPLAUSIBLE_SPEED_MPS = 30.0  # ... and than this (a vehicle without a cap, gusts on top of it)
JUMP_MIN_DT_S = 0.05  # ... measured over at least this long (the vehicle's boot time has ms steps)
JUMP_ACCEPT_S = 1.0  # a jumped position reported this long is believed (the EKF re-anchored)
METRES_PER_DEGREE = 111_320.0  # of latitude; enough for a plausibility bound
LAG_SAMPLES = 255  # positions over which the typical latency is the median
LAG_EVERY = 16  # ... recomputed every this many
MAX_RATE_SAMPLES = 4096  # position arrivals kept to measure the stream's rate (over STREAMS_AGAIN_S)
MAX_LEAD_S = 0.5  # a position is carried along its velocity at most this far (a burst of loss: no further)
RESTART_BACKSTEP_MS = 2000  # boot time this far back is a restart; less is a late (reordered) message
STREAMS_AGAIN_S = 3.0  # heard, but no position for this long: ask for the streams again
# ... or positions at under this share of the rate asked for, over STREAMS_AGAIN_S: the request
# (or its acknowledgement) was lost and the vehicle streams at its default rate (a few Hz), too
# old for a loop planned at the rate asked; 20 % loss still delivers 0.8 of it.
SLOW_STREAM_SHARE = 0.25
MAX_SLOW_AGAIN_S = 60.0  # a stream that stays slow is asked for again at most this seldom
STREAM_RETRIES = 1  # resends of a stream request (then, if it stays slow or does not come, asked again)
# STATUSTEXT becomes an event at most this often per component (a burst of STATUSTEXT_BURST, then
# one a second); the rest are counted: no sender floods the events, the record or the loop.
STATUSTEXT_BURST = 10
STATUSTEXT_PER_S = 1.0
FORCE_DISARM = 21196.0  # param2 of MAV_CMD_COMPONENT_ARM_DISARM: the autopilot thinks it still flies


class CommandFailed(Exception):
    """A command the autopilot refused, or never acknowledged."""


@dataclass
class MavlinkTimings:
    command_timeout_s: float = 1.0  # wait this long for a COMMAND_ACK, then resend
    command_retries: int = 3  # resends after the first try (each waiting twice as long)
    retry_after_s: float = 2.0  # a refused step of a lifecycle is tried again after this
    link_timeout_s: float = 3.0  # silent this long: the link is lost
    stream_before_offboard_s: float = 1.0  # PX4: setpoints streamed before asking for OFFBOARD
    final_descent_m: float = 1.5  # below this a landing UAV switches to the autopilot's LAND
    descent_speed: float = 1.5  # m/s while descending onto the USV under gcs's control (transit.descent_rate)
    land_radius: float = 1.0  # m: LAND takes over only this close over the pad (transit.land_radius)
    altitude_gain: float = 1.0  # 1/s: vertical speed per metre of altitude error


class MavlinkVehicle(Vehicle):
    """One UAV (sysid, compid) on a ``Link``."""

    def __init__(
        self,
        uav_id: str,
        link: Link,
        sysid: int,
        compid: int = 1,
        telemetry_hz: float = 20.0,
        timings: MavlinkTimings | None = None,
        clock: Callable[[], float] | None = None,
        events: EventSink | None = None,
        commanded: bool = True,
        max_speed: float = 15.0,
    ) -> None:
        import time

        self.id = uav_id
        self.commanded = commanded  # False: only listened to (the boat, which follows its own mission)
        self.plausible_speed = max(MIN_IMPLAUSIBLE_SPEED_MPS, IMPLAUSIBLE_SPEEDS * max_speed)  # m/s
        self.link = link
        self.sysid, self.compid = sysid, compid
        self.telemetry_hz = telemetry_hz
        self.timings = timings or MavlinkTimings()
        self.clock = clock or time.monotonic
        self._events = events or (lambda uav, kind, detail: None)
        self.inbox: deque[tuple[float, Any]] = deque()  # (arrival time, message)
        self.autopilot: Autopilot | None = None
        self.stage = Stage.CONNECTING
        # Latest telemetry, as the autopilot reported it.
        self.last_heard = -math.inf
        self.armed = False
        self.mode = ""
        self.landed_state = mavlink.MAV_LANDED_STATE_UNDEFINED
        self.lat = self.lon = 0.0
        self.alt_amsl = 0.0
        self.rel_alt = 0.0
        self.velocity_ned = np.zeros(3)
        self.position_seen = False
        self.position_heard = -math.inf  # when the last position was accepted: liveness counts this
        self.gps_fix = 0
        self.battery = math.nan
        self.statustext: deque[tuple[float, int, str]] = deque(maxlen=8)
        self.target_altitude = 10.0
        self.doing = ""  # the lifecycle step under way, in words (what the vehicle waits for)
        self._pad = (math.inf, math.inf, -math.inf)  # (offset m, relative speed m/s, when) from track_pad
        self._handed_over = False  # the landing's last metres are the autopilot's
        self._acks: dict[int, int] = {}  # command -> last result
        self._task: Task | None = None  # the lifecycle step under way (take-off, landing, hold)
        self._streams: Task | None = None  # asking for telemetry, alongside
        self._streams_requested = False
        self._link_was_ok = False
        self._setpoint_sent_at = -math.inf
        self._hold_stream = False  # PX4: stream zero setpoints while waiting to enter OFFBOARD
        self.time_boot_ms = 0
        self.rejected: dict[str, int] = {}  # telemetry dropped as impossible, by kind
        self.stale = 0  # positions older than the latest (reordered on the way): dropped
        self._jump_since: float | None = None
        self.round_trips: deque[float] = deque(maxlen=32)  # s from a COMMAND_LONG to its ACK
        self._ack_arrived: dict[int, float] = {}
        self._position_boot_s = 0.0  # the vehicle's own time of the position held
        self._arrival_lag: deque[float] = deque(maxlen=LAG_SAMPLES)  # arrival - vehicle time, s
        self._typical_lag = 0.0  # their median: the clocks' offset plus the typical latency
        self.restarts = 0
        self._streams_asked_at = -math.inf
        self._position_stream_at = -math.inf  # the last GLOBAL_POSITION_INT, with a fix or not
        self._position_times: deque[float] = deque(maxlen=MAX_RATE_SAMPLES)  # their arrivals
        self._stream_seen: dict[int, float] = {}  # message id -> when one last came
        self._rate_checked_at = -math.inf
        self._slow_again_s = STREAMS_AGAIN_S
        self.stream_requests = 0  # how often the streams were asked for (a slow one: again)
        self._takeoff_pending: float | None = None  # asked to take off before it was found
        self._statustext_tokens: dict[int, tuple[float, float]] = {}  # component -> (tokens, when)
        self.statustext_suppressed: dict[int, int] = {}  # component -> STATUSTEXT not reported

    # -- telemetry ------------------------------------------------------------------------

    def handle(self, message: Any) -> None:
        """Called on the reader thread: queue the message for the control thread."""
        self.inbox.append((self.clock(), message))

    def _apply(self, m: Any, now: float, arrived: float | None = None) -> None:
        arrived = now if arrived is None else arrived
        kind = m.get_type()
        component = m.get_srcComponent()
        if kind == "STATUSTEXT":
            text = m.text if isinstance(m.text, str) else m.text.decode(errors="replace")
            text = text.rstrip("\x00").strip()
            if component == self.compid:  # a refusal's reason is the autopilot's own
                self.statustext.append((now, m.severity, text))
            if m.severity <= mavlink.MAV_SEVERITY_WARNING and self._statustext_allowed(component, now):
                said = text if component == self.compid else f"[component {component}] {text}"
                self._events(self.id, "statustext", said)
            return
        if component != self.compid:
            return
        self._stream_seen[m.get_msgId()] = now  # a stream asked for has come (believed or not)
        if kind == "HEARTBEAT":
            if m.type == mavlink.MAV_TYPE_GCS:
                return
            if self.autopilot is None:
                try:
                    self.autopilot = autopilot_for(m.autopilot, m.type)
                except ValueError as exc:  # not a vehicle gcs can fly: not heard, and said once
                    self._reject("heartbeat", str(exc))
                    return
            armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            if self.stage is Stage.FLYING and self.armed and not armed:
                # Disarmed while gcs flew it: a restart, a crash or a pilot. Not flying, whatever
                # its last position said.
                self._restarted(now, "disarmed while flying")
            self.armed = armed
            self.mode = self.autopilot.mode_name(m)
        elif kind == "GLOBAL_POSITION_INT":
            if abs(m.lat) > 900_000_000 or abs(m.lon) > 1_800_000_000:
                self._reject("position", f"latitude {m.lat * 1e-7:g}, longitude {m.lon * 1e-7:g} out of range")
                return
            self._position_times.append(now)  # the stream's rate: every one that came, in order or not
            if m.time_boot_ms + RESTART_BACKSTEP_MS < self.time_boot_ms:
                back = f"boot time back from {self.time_boot_ms / 1e3:.1f} s to {m.time_boot_ms / 1e3:.1f} s"
                self._restarted(now, back)
            elif m.time_boot_ms < self.time_boot_ms:
                self.stale += 1  # overtaken by a newer one on the way: not the vehicle's state now
                return
            if (m.lat != 0 or m.lon != 0) and not self._plausible_move(m, now):
                return
            self.time_boot_ms = m.time_boot_ms
            self._position_stream_at = now
            if m.lat != 0 or m.lon != 0:
                self.lat, self.lon = m.lat * 1e-7, m.lon * 1e-7
                self.alt_amsl, self.rel_alt = m.alt * 1e-3, m.relative_alt * 1e-3
                self.velocity_ned = np.array([m.vx, m.vy, m.vz], dtype=float) * 1e-2
                self.position_seen = True
                self.position_heard = now
                self._position_boot_s = m.time_boot_ms * 1e-3
                self._arrival_lag.append(arrived - self._position_boot_s)
                if len(self._arrival_lag) % LAG_EVERY == 1 or len(self._arrival_lag) < LAG_EVERY:
                    self._typical_lag = float(np.median(self._arrival_lag))
        elif kind == "GPS_RAW_INT":
            self.gps_fix = m.fix_type
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = m.landed_state
        elif kind in ("BATTERY_STATUS", "SYS_STATUS"):
            if m.battery_remaining > 100:  # -1 is "unknown"; above 100 % is no reading at all
                self._reject("battery", f"{m.battery_remaining} % remaining")
                return
            if m.battery_remaining >= 0 and (kind == "BATTERY_STATUS" or math.isnan(self.battery)):
                self.battery = m.battery_remaining / 100.0
        elif kind == "COMMAND_ACK":
            self._acks[m.command] = m.result
            self._ack_arrived[m.command] = arrived
        self.last_heard = now  # only what was accepted keeps the link alive

    def _statustext_allowed(self, component: int, now: float) -> bool:
        """A token bucket per component: STATUSTEXT_BURST at once, then STATUSTEXT_PER_S."""
        tokens, at = self._statustext_tokens.get(component, (float(STATUSTEXT_BURST), now))
        tokens = min(float(STATUSTEXT_BURST), tokens + (now - at) * STATUSTEXT_PER_S)
        if tokens >= 1.0:
            self._statustext_tokens[component] = (tokens - 1.0, now)
            return True
        self._statustext_tokens[component] = (tokens, now)
        suppressed = self.statustext_suppressed.get(component, 0) + 1
        self.statustext_suppressed[component] = suppressed
        if suppressed == 1:
            self._events(
                self.id,
                "statustext_flood",
                f"component {component} sends more than {STATUSTEXT_PER_S:g} STATUSTEXT a second:"
                " the rest are counted, not reported",
            )
        return False

    def _plausible_move(self, m: Any, now: float) -> bool:
        """A position no vehicle could have flown to since the last one (a GPS glitch, a bad
        EKF reset) is rejected; if the vehicle keeps reporting the new place for JUMP_ACCEPT_S
        it is believed (an EKF that re-anchored is the vehicle's own truth), and said."""
        if not self.position_seen:
            return True
        lat, lon = m.lat * 1e-7, m.lon * 1e-7
        north = (lat - self.lat) * METRES_PER_DEGREE
        east = (lon - self.lon) * METRES_PER_DEGREE * math.cos(math.radians(lat))
        up = m.relative_alt * 1e-3 - self.rel_alt
        elapsed = max(JUMP_MIN_DT_S, (m.time_boot_ms - self.time_boot_ms) * 1e-3)  # the vehicle's own clock
        jump = math.sqrt(north * north + east * east + up * up)
        if jump <= self.plausible_speed * elapsed:
            self._jump_since = None
            return True
        if self._jump_since is None:
            self._jump_since = now
        if now - self._jump_since < JUMP_ACCEPT_S:
            self._reject("jump", f"{jump:.0f} m in {elapsed:.2f} s")
            return False
        self._jump_since = None
        self._events(self.id, "position_jump", f"the position moved {jump:.0f} m and stayed there: believed")
        return True

    def _restarted(self, now: float, why: str) -> None:
        """The autopilot restarted (or stopped flying under gcs): forget what it was, ask for its
        streams again, and let the lifecycle find it anew (on the ground, or in the air)."""
        self.restarts += 1
        self._events(self.id, "restarted", why)
        self.stage = Stage.CONNECTING
        self._task = None
        self._hold_stream = False
        self._handed_over = False
        self.doing = ""
        self.armed = False
        self.mode = ""
        self.landed_state = mavlink.MAV_LANDED_STATE_UNDEFINED
        self.position_seen = False
        self._jump_since = None
        self._arrival_lag.clear()
        self.gps_fix = 0
        self.time_boot_ms = 0
        self._acks.clear()
        self._streams_requested = False

    def _reject(self, what: str, why: str) -> None:
        """Telemetry that cannot be true: dropped, counted, and said once per kind."""
        self.rejected[what] = self.rejected.get(what, 0) + 1
        if self.rejected[what] == 1:
            self._events(self.id, "telemetry_rejected", f"{what}: {why}")

    def position_lead(self, now: float) -> float:
        """How far ahead (s) to carry the position held, along its velocity, so that it is as
        old as a position that came with the typical latency: a link's jitter (and gcs's own
        tick) then ages every position alike, and the loop sees a constant delay, which a
        model can plan with, instead of a random one, which it cannot. From the vehicle's own
        time stamps (time_boot_ms): no clock needs to agree with gcs's.

        Not further, to the present: along a velocity that is the last command (a vehicle with
        no inertia) that amplifies the commands' noise into the positions; the typical delay
        itself is the model's to plan with (``controller.latency_s``, model_based's Smith
        prediction)."""
        if not self._arrival_lag:
            return 0.0
        lead = now - self._typical_lag - self._position_boot_s
        return min(MAX_LEAD_S, max(-MAX_LEAD_S, lead))

    @property
    def position_ok(self) -> bool:
        """A real position solution: GLOBAL_POSITION_INT with a fix (3D GPS or better)."""
        return self.position_seen and self.gps_fix >= 3

    def heard(self, now: float) -> bool:
        """Something accepted within the link timeout, on a link that is up."""
        return self.link.up and now - self.last_heard <= self.timings.link_timeout_s

    def link_ok(self, now: float) -> bool:
        """Live: heard, and, once it has had a position, a position within the link timeout. A
        vehicle that only sends HEARTBEATs (restarted, its streams forgotten) is not flown on a
        position that is no longer true (a closed TCP link: at once)."""
        if not self.heard(now):
            return False
        return self.stage is Stage.CONNECTING or now - self.position_heard <= self.timings.link_timeout_s

    @property
    def on_ground(self) -> bool:
        if self.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND:
            return True
        if self.landed_state == mavlink.MAV_LANDED_STATE_UNDEFINED:
            return not self.armed and self.rel_alt < 0.5
        return False

    def update(self, now: float) -> None:
        """Apply what arrived, then move the current task on (control thread)."""
        while self.inbox:
            arrived, message = self.inbox.popleft()
            self._apply(message, now, arrived)
        if self.autopilot is None:
            return
        ok = self.heard(now)
        if ok and not self._link_was_ok and self._streams_requested:
            # Heard again after a loss (a reconnected link, a restarted autopilot): what it was
            # asked for may be forgotten, so ask again.
            self._streams_requested = False
        quiet_s = now - max(self._position_stream_at, self._streams_asked_at)
        if ok and self._streams is None and quiet_s > STREAMS_AGAIN_S:
            self._streams_requested = False  # heard, but its position stream has stopped: ask again
        elif ok and self._streams is None and now - max(self._streams_asked_at, self._rate_checked_at) > 1.0:
            self._rate_checked_at = now  # once a second is enough for a rate over 3 s
            slow = self.position_rate(now, STREAMS_AGAIN_S) < SLOW_STREAM_SHARE * self.telemetry_hz
            slow |= bool(self._missing_streams(now))
            if not slow:
                self._slow_again_s = STREAMS_AGAIN_S
            elif now - self._streams_asked_at > self._slow_again_s:
                self._streams_requested = False  # streaming, but not at the rate asked: ask again
                # ... less and less often, should it be all the link or the vehicle can carry.
                self._slow_again_s = min(MAX_SLOW_AGAIN_S, 2.0 * self._slow_again_s)
        self._link_was_ok = ok
        if not self._streams_requested and ok:
            self._streams_requested = True
            self.stream_requests += 1
            self._streams_asked_at = now
            self._streams = self._request_streams_task()
        if not self.commanded:
            self._streams = _step(self._streams)
            return
        if self.stage is Stage.CONNECTING and self.position_seen:
            self.stage = Stage.GROUND if self.on_ground else Stage.TAKEOFF
            if self.stage is Stage.TAKEOFF:  # found in the air (gcs restarted): take it over
                self._takeoff_pending = None
                self.target_altitude = max(self.rel_alt, 2.0)
                self._task = self._enter_velocity_mode()
            elif self._takeoff_pending is not None:
                self.takeoff(self._takeoff_pending)
        elif self.stage is Stage.FLYING and self._task is None and self.mode != self.autopilot.velocity_mode:
            # Out of velocity control (a failsafe, a pilot): say so, and take it back.
            self._events(self.id, "mode_lost", f"in {self.mode}, not {self.autopilot.velocity_mode}")
            self._task = self._enter_velocity_mode()
        self._streams = _step(self._streams)
        self._task = _step(self._task)
        if self._hold_stream and now - self._setpoint_sent_at > 0.04:
            self._send_setpoint(np.zeros(2), vz_down=self._altitude_hold_vz())

    @property
    def flight(self) -> Flight:
        return _FLIGHT[self.stage]

    def waiting_for(self, now: float, said: bool = True) -> str:
        """What this vehicle waits for before it can cover (shown while the fleet gets ready),
        with what its autopilot said last (``said``)."""
        if self.stage is Stage.FLYING:
            return ""
        if not self.link.up:
            return f"the link: {self.link.transport.reason}, retrying"
        if self.autopilot is None:
            return f"a heartbeat from sysid {self.sysid}"
        if not self.link_ok(now):
            return "the link: silent"
        doing = self.doing or ("a position fix (GPS and EKF)" if not self.position_ok else self.stage.value)
        text = self._recent_statustext(now - 5.0) if said else ""
        return doing + (f" ({text})" if text else "")

    def telemetry(self) -> UavTelemetry:
        return UavTelemetry(
            id=self.id,
            position=np.zeros(2),  # the backend converts lat/lon for the whole fleet at once
            velocity=np.array([self.velocity_ned[1], self.velocity_ned[0]]),
            altitude=self.rel_alt,
            flight=self.flight,
            battery=self.battery,
            link_ok=self.link_ok(self.clock()),
            mode=self.mode,
        )

    # -- the Vehicle interface ---------------------------------------------------------------

    def send_velocity(self, velocity: NDArray[np.float64]) -> None:
        if self.stage is Stage.FLYING:
            self._send_setpoint(velocity, vz_down=self._altitude_hold_vz())
        elif self.stage is Stage.LANDING and not self._handed_over:  # gcs still steers it onto the pad
            self._send_setpoint(velocity, vz_down=self._descent_vz())

    def track_pad(self, offset: NDArray[np.float64], relative_velocity: NDArray[np.float64]) -> None:
        """Where the pad is, as seen from this UAV: landing waits until it is over it and still."""
        self._pad = (float(np.hypot(*offset)), float(np.hypot(*relative_velocity)), self.clock())

    def takeoff(self, altitude: float) -> None:
        if self.stage is Stage.CONNECTING:  # not found yet (restarted): once it is, on the ground
            self._takeoff_pending = altitude
        elif self.stage is Stage.GROUND:
            self._takeoff_pending = None
            self.target_altitude = altitude
            self.stage = Stage.TAKEOFF
            self._start(self._takeoff_task(altitude))

    def land(self) -> None:
        if self.stage in (Stage.FLYING, Stage.TAKEOFF):
            self.stage = Stage.LANDING
            self._start(self._land_task())

    def hold_altitude(self, altitude: float) -> None:
        """The altitude the velocity setpoints' vertical part holds from now on (a transit layer)."""
        self.target_altitude = altitude

    def land_here(self) -> None:
        if self.stage in (Stage.FLYING, Stage.TAKEOFF, Stage.LANDING) and self.autopilot is not None:
            self.stage = Stage.LANDING
            self._start(self._land_here_task())

    def hold(self) -> None:
        """Stop in the air (BRAKE, or PX4's Hold): nothing streams after this."""
        self._hold_stream = False
        if self.autopilot is None:
            return
        if self.armed and self._standing():  # armed on the ground (a take-off cut short): disarmed
            self.stage = Stage.HOLDING
            self._start(self._disarm_task())
        elif self.stage in (Stage.FLYING, Stage.TAKEOFF, Stage.LANDING):
            self.stage = Stage.HOLDING
            self._start(self._mode_task(self.autopilot.hold_mode, tries=1))

    def _standing(self) -> bool:
        """On the ground, by the land detector or, without one, by its altitude."""
        if self.landed_state == mavlink.MAV_LANDED_STATE_UNDEFINED:
            return self.rel_alt < GROUND_ALT_M
        return self.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND

    def _disarm_task(self) -> Task:
        try:
            yield from self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, done=lambda: not self.armed)
        except CommandFailed:
            return  # refused (it thinks it flies): left to the operator, as said in the events
        self.stage = Stage.GROUND

    # -- sending ------------------------------------------------------------------------------

    def _altitude_hold_vz(self) -> float:
        """Vertical speed (down positive) back to the target altitude, at most 2 m/s."""
        vz = self.timings.altitude_gain * (self.rel_alt - self.target_altitude)
        return min(2.0, max(-2.0, vz))  # plain floats: this runs for every setpoint

    def _send_setpoint(self, velocity_enu: NDArray[np.float64], vz_down: float) -> None:
        assert self.autopilot is not None
        # NED: north = ENU y, east = ENU x, down = -up.
        message = self.link.encoder.set_position_target_local_ned_encode(
            self.time_boot_ms,
            self.sysid,
            self.compid,
            mavlink.MAV_FRAME_LOCAL_NED,
            self.autopilot.velocity_type_mask,
            0.0,
            0.0,
            0.0,
            float(velocity_enu[1]),
            float(velocity_enu[0]),
            vz_down,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        )
        self.link.send(message, self.sysid)
        self._setpoint_sent_at = self.clock()

    def _send_command(self, command: int, *params: float) -> None:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self.link.send(self.link.encoder.command_long_encode(self.sysid, self.compid, command, 0, *p), self.sysid)

    # -- tasks --------------------------------------------------------------------------------

    def _start(self, task: Task) -> None:
        """Make ``task`` the lifecycle step under way (it replaces whatever was)."""
        self._task = task

    def _wait_until(self, condition: Callable[[], bool], timeout: float = math.inf) -> Generator[None, None, bool]:
        start = self.clock()
        while not condition():
            if self.clock() - start > timeout:
                return False
            yield
        return True

    def _sleep(self, seconds: float) -> Task:
        end = self.clock() + seconds
        while self.clock() < end:
            yield

    def _command(
        self,
        command: int,
        *params: float,
        done: Callable[[], bool] | None = None,
        retries: int | None = None,
        what: str | None = None,
    ) -> Task:
        """Send a COMMAND_LONG and wait for its ACK; retry with backoff; raise if refused.

        ``done``: what the command's effect looks like in telemetry. Seen, it is as good as the
        acknowledgement: on a lossy link the ACK is often what is lost, and a resend whose first
        try was carried out is refused ("Takeoff: already flying"). ``retries``: resends (default
        the timings'). ``what``: its name in events (default the command's)."""
        timeout = self.timings.command_timeout_s
        name = what or COMMAND_NAMES.get(command, f"command {command}")
        retries = self.timings.command_retries if retries is None else retries
        for attempt in range(retries + 1):
            self._acks.pop(command, None)
            sent = self.clock()
            self._send_command(command, *params)
            while command not in self._acks or self._acks[command] == mavlink.MAV_RESULT_IN_PROGRESS:
                if self.clock() - sent > timeout:
                    break
                if done is not None and done():
                    return
                yield
            result = self._acks.get(command)
            if result is not None and attempt == 0:  # one send, one answer: the link's round trip
                self.round_trips.append(self._ack_arrived.get(command, self.clock()) - sent)
            if result == mavlink.MAV_RESULT_ACCEPTED:
                return
            if result is not None and result != mavlink.MAV_RESULT_IN_PROGRESS:
                if done is not None and done():
                    return
                reason = self._recent_statustext(sent)
                detail = f"{name} {RESULT_NAMES.get(result, result)}" + (f": {reason}" if reason else "")
                self._events(self.id, "command_refused", detail)
                raise CommandFailed(detail)
            timeout *= 2.0  # no answer: resend, waiting longer
            if attempt < retries:
                self._events(self.id, "command_retry", f"{name}: no acknowledgement, retrying")
        if done is not None and done():
            return
        self._events(self.id, "command_timeout", f"{name}: never acknowledged")
        raise CommandFailed(f"{name}: never acknowledged")

    def _recent_statustext(self, since: float) -> str:
        texts = [text for t, _, text in self.statustext if t >= since - 0.5]
        return texts[-1] if texts else ""

    def _set_mode(self, mode: str) -> Task:
        assert self.autopilot is not None
        mode_command = self.autopilot.set_mode(mode)
        yield from self._command(
            mavlink.MAV_CMD_DO_SET_MODE,
            mode_command.param1,
            mode_command.param2,
            mode_command.param3,
            done=lambda: self.mode == mode,
        )
        yield from self._wait_until(lambda: self.mode == mode, timeout=3.0)

    def _mode_task(self, mode: str, tries: int) -> Task:
        for _ in range(tries):
            try:
                yield from self._set_mode(mode)
                return
            except CommandFailed:
                yield from self._sleep(self.timings.retry_after_s)

    def _until_done(self, step: Callable[[], Task]) -> Task:
        """Run a lifecycle step until it succeeds: a refusal ("not ready yet") is retried later."""
        while True:
            try:
                yield from step()
                return
            except CommandFailed:
                yield from self._sleep(self.timings.retry_after_s)

    def _missing_streams(self, now: float) -> list[int]:
        """The streams asked for that have not come for three of their periods (and 3 s): their
        request, and its answers, were lost (GPS_RAW_INT: no fix, so no take-off, ever)."""
        missing = []
        for message_id, rate in STREAMS.items():
            hz = self.telemetry_hz if rate is None else rate
            since = max(self._stream_seen.get(message_id, -math.inf), self._streams_asked_at)
            if now - since > max(STREAMS_AGAIN_S, 3.0 / hz):
                missing.append(message_id)
        return missing

    def position_rate(self, now: float, window_s: float) -> float:
        """GLOBAL_POSITION_INT arrivals per second over the last ``window_s`` (Hz)."""
        since = now - window_s
        return sum(1 for t in self._position_times if t > since) / window_s

    def _request_streams_task(self) -> Task:
        """Ask for each stream once, with one resend: a request whose answers are all lost is asked
        again by ``update`` (the position stream not at the rate asked, or a stream that does not
        come), sooner than a command's full backoff would (15 s). A request's effect is its stream
        arriving (the positions: at half their rate): seen, it is done, acknowledged or not."""

        def positions_streaming() -> bool:  # half the rate asked, over the last second
            return self.position_rate(self.clock(), 1.0) >= 2.0 * SLOW_STREAM_SHARE * self.telemetry_hz

        position_failed = False
        for message_id, rate in STREAMS.items():
            hz = self.telemetry_hz if rate is None else rate
            asked = self.clock()

            def came(message_id: int = message_id, asked: float = asked) -> bool:  # its effect: it streams
                return self._stream_seen.get(message_id, -math.inf) > asked

            done = positions_streaming if message_id == mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT else came
            try:
                yield from self._command(
                    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                    float(message_id),
                    1e6 / hz,
                    done=done,
                    retries=STREAM_RETRIES,
                    what=f"set message interval ({mavlink.mavlink_map[message_id].msgname})",
                )
            except CommandFailed:
                position_failed |= message_id == mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
        if position_failed and not positions_streaming():
            # Older firmware: the legacy request, which has one rate for every stream, so the
            # position's. Never a slower stream's: REQUEST_DATA_STREAM ALL at 1 Hz (SYS_STATUS's)
            # also slowed the positions to 1 Hz when only that stream's acknowledgement was lost.
            self.link.send(
                self.link.encoder.request_data_stream_encode(
                    self.sysid, self.compid, mavlink.MAV_DATA_STREAM_ALL, max(1, round(self.telemetry_hz)), 1
                ),
                self.sysid,
            )

    def _takeoff_task(self, altitude: float) -> Task:
        assert self.autopilot is not None
        ap = self.autopilot
        self.doing = "a position fix (GPS and EKF)"
        yield from self._wait_until(lambda: self.position_ok)
        if ap.takeoff_mode is not None:  # ArduPilot: GUIDED first (arming from BRAKE or LAND is refused)
            self.doing = f"{ap.takeoff_mode} mode"
            yield from self._until_done(lambda: self._set_mode(ap.takeoff_mode))
        self.doing = "arming"
        yield from self._until_done(lambda: self._arm())
        home_amsl = self.alt_amsl - self.rel_alt
        lat, lon = ap.takeoff_latlon_params()
        param7 = ap.takeoff_altitude_param(altitude, home_amsl)
        self.doing = "take-off"
        yield from self._until_done(
            lambda: self._command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, lat, lon, param7, done=self._climbing)
        )
        self.doing = f"the climb to {altitude:.0f} m"
        yield from self._wait_until(lambda: self.rel_alt >= altitude - 0.5)
        yield from self._enter_velocity_mode()

    def _enter_velocity_mode(self) -> Task:
        assert self.autopilot is not None
        ap = self.autopilot
        if ap.setpoints_before_velocity_mode:  # PX4 refuses OFFBOARD without a setpoint stream
            self._hold_stream = True
            self.doing = f"setpoints streaming before {ap.velocity_mode}"
            yield from self._sleep(self.timings.stream_before_offboard_s)
        self.doing = f"{ap.velocity_mode} mode"
        yield from self._until_done(lambda: self._set_mode(ap.velocity_mode))
        self._hold_stream = False
        self.doing = ""
        self.stage = Stage.FLYING

    def _climbing(self) -> bool:
        """Armed and leaving the ground: a take-off under way."""
        rising = self.landed_state in (mavlink.MAV_LANDED_STATE_TAKEOFF, mavlink.MAV_LANDED_STATE_IN_AIR)
        return self.armed and (rising or self.rel_alt > 0.5)

    def _arm(self) -> Task:
        yield from self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, done=lambda: self.armed)
        yield from self._wait_until(lambda: self.armed, timeout=3.0)

    def _descent_vz(self) -> float:
        """Down at the descent speed to the hand-over height, then held there (down positive)."""
        gap = self.rel_alt - self.timings.final_descent_m
        return min(self.timings.descent_speed, max(-1.0, self.timings.altitude_gain * gap))

    def _over_pad_and_still(self) -> bool:
        """Within land_radius of the pad and moving with it (at most HANDOVER_SPEED_MPS apart)."""
        offset, relative_speed, at = self._pad
        if self.clock() - at > 1.0:  # nobody says where the pad is: by its own velocity alone
            return float(np.hypot(*self.velocity_ned[:2])) <= HANDOVER_SPEED_MPS
        return offset <= self.timings.land_radius and relative_speed <= HANDOVER_SPEED_MPS

    def _land_here_task(self) -> Task:
        assert self.autopilot is not None
        ap = self.autopilot
        self.doing = f"{ap.land_mode} mode"
        yield from self._until_done(lambda: self._set_mode(ap.land_mode))
        yield from self._until_landed()

    def _land_task(self) -> Task:
        assert self.autopilot is not None
        ap = self.autopilot
        # Descend under gcs's control, tracking the USV, to the hand-over height; hold there until
        # over the pad and moving with it: ArduCopter does not declare a landing that touched down
        # while its position controller still asked for a lean (the brake of a moving copter).
        # A UAV that stays over the pad for PAD_PATIENCE_S without ever being still against it (a
        # wind it does not cancel turns it about the pad; a late link's velocity carries its
        # jitter) is handed over anyway: waiting longer does not make it still, and gcs's own
        # land detector below disarms it once it sits on the deck.
        self._handed_over = False
        self.doing = "the descent onto the pad"
        over_since: float | None = None
        while True:
            low = self.rel_alt <= self.timings.final_descent_m + 0.3
            if low and self._over_pad_and_still():
                break
            over = low and self.clock() - self._pad[2] <= 1.0 and self._pad[0] <= self.timings.land_radius
            over_since = (over_since if over_since is not None else self.clock()) if over else None
            if over_since is not None and self.clock() - over_since >= PAD_PATIENCE_S:
                self._events(self.id, "handed_over_moving", f"over the pad {PAD_PATIENCE_S:.0f} s, never still on it")
                break
            if self.clock() - self._setpoint_sent_at > 0.1:  # nobody is steering: hold, or straight down
                self._send_setpoint(np.zeros(2), vz_down=self._descent_vz())
            yield
        self._handed_over = True
        self.doing = f"{ap.land_mode} mode"
        yield from self._until_done(lambda: self._set_mode(ap.land_mode))
        yield from self._until_landed()

    def _until_landed(self) -> Task:
        """Wait for the autopilot to say it is on the ground; if it sits there, still, in its land
        mode for STILL_ON_GROUND_S without saying so (its land detector never fires), disarm it."""
        self.doing = "the land detector"
        still_since: float | None = None
        while not self.on_ground:
            now = self.clock()
            # Still: at rest on the ground, or riding with the pad (a boat's deck moves).
            speed = float(np.hypot(*self.velocity_ned[:2]))
            if now - self._pad[2] <= 1.0:
                speed = min(speed, self._pad[1])
            still = self.rel_alt < GROUND_ALT_M and speed <= HANDOVER_SPEED_MPS and abs(self.velocity_ned[2]) < 0.3
            still_since = (still_since if still_since is not None else now) if still else None
            if still_since is not None and now - still_since >= STILL_ON_GROUND_S:
                mode = self.mode
                try:
                    yield from self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, FORCE_DISARM)
                    disarmed = yield from self._wait_until(lambda: not self.armed, timeout=3.0)
                except CommandFailed:
                    disarmed = False
                if disarmed:
                    why = f"on the ground for {STILL_ON_GROUND_S:.0f} s in {mode} without the autopilot declaring it"
                    self._events(self.id, "disarmed", f"disarmed by gcs: {why}")
                    break
                still_since = None  # refused, or still armed: keep watching, try again later
                continue
            yield
        self.doing = ""
        self.stage = Stage.GROUND


def _step(task: Task | None) -> Task | None:
    """Resume a task once; None when it has finished."""
    if task is None:
        return None
    try:
        next(task)
    except StopIteration:
        return None
    return task
