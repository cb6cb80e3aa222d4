"""A MAVLink UAV behind the ``Vehicle`` interface: its state, the interface, its setpoints.

Messages arrive on the reader thread and wait in ``inbox``; ``update(now)``, called by the
backend on the control loop's thread every tick, applies them (gcs.vehicles.mavlink.telemetry),
asks for its telemetry streams again when they stop or slow, and moves the vehicle's current
task on (gcs.vehicles.mavlink.lifecycle: take-off, landing, holding).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.vehicles.base import Flight, UavTelemetry, Vehicle
from gcs.vehicles.mavlink.autopilots import Autopilot
from gcs.vehicles.mavlink.lifecycle import Lifecycle
from gcs.vehicles.mavlink.link import Link
from gcs.vehicles.mavlink.px4_events import Px4Checks
from gcs.vehicles.mavlink.stages import FLIGHT, EventSink, MavlinkTimings, Stage, Task, step
from gcs.vehicles.mavlink.telemetry import (
    IMPLAUSIBLE_SPEEDS,
    LAG_SAMPLES,
    MAX_RATE_SAMPLES,
    MAX_SLOW_AGAIN_S,
    MIN_IMPLAUSIBLE_SPEED_MPS,
    SLOW_STREAM_SHARE,
    STREAMS_AGAIN_S,
    TelemetryReceiver,
)


class MavlinkVehicle(TelemetryReceiver, Lifecycle, Vehicle):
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
        self.rel_alt = 0.0  # m above the ground it took off from (telemetry's _height)
        self._ground_amsl: float | None = None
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
        self._chunks: dict[tuple[int, int], tuple[float, int, dict[int, str]]] = {}  # STATUSTEXT in pieces
        self.px4_checks = Px4Checks()  # what PX4's events last said fails, and for which modes

    def update(self, now: float) -> None:
        """Apply what arrived, then move the current task on (control thread)."""
        while self.inbox:
            arrived, message = self.inbox.popleft()
            self._apply(message, now, arrived)
        if self._chunks:
            self._overdue_chunks(now)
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
            self._streams = step(self._streams)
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
        self._streams = step(self._streams)
        self._task = step(self._task)
        if self._hold_stream and now - self._setpoint_sent_at > 0.04:
            self._send_setpoint(np.zeros(2), vz_down=self._altitude_hold_vz())

    @property
    def flight(self) -> Flight:
        return FLIGHT[self.stage]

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
