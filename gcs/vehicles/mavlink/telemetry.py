"""What a MAVLink vehicle's messages say, believed or not: the telemetry side of ``MavlinkVehicle``.

Messages arrive on the reader thread (``handle``) and are applied on the control loop's thread
(``_apply``, from ``MavlinkVehicle.update``). A position no vehicle could have flown to is
rejected until the vehicle has kept reporting it (an EKF that re-anchored); a boot time that
goes back is a restart (its streams asked for again, the lifecycle started anew); STATUSTEXT is
reported at a bounded rate per component; the position is carried along its velocity to a
constant age (``position_lead``).

A mixin of ``MavlinkVehicle``: it reads and writes the vehicle's telemetry attributes (set in
``MavlinkVehicle.__init__``), and reads its timings, link and event sink.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.vehicles.mavlink.autopilots import autopilot_for
from gcs.vehicles.mavlink.px4_events import EVENT_MSG_ID, Px4Checks, decode_event
from gcs.vehicles.mavlink.stages import Stage

# Telemetry gcs asks every vehicle for (message id -> rate in Hz; None: the position rate).
STREAMS: dict[int, float | None] = {
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: None,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
}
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
# STATUSTEXT becomes an event at most this often per component (a burst of STATUSTEXT_BURST, then
# one a second); the rest are counted: no sender floods the events, the record or the loop.
STATUSTEXT_BURST = 10
STATUSTEXT_PER_S = 1.0
# MAVLink 2 splits a STATUSTEXT of over 50 characters into chunks of one id (chunk_seq 0, 1, ...),
# the last one shorter (PX4 sends every text so; ArduPilot its long ones). A text whose last chunk
# has not come this long after its first is said as far as it came.
CHUNK_WAIT_S = 1.0
CHUNK_CHARS = 50


class TelemetryReceiver:
    def handle(self, message: Any) -> None:
        """Called on the reader thread: queue the message for the control thread."""
        self.inbox.append((self.clock(), message))

    def _apply(self, m: Any, now: float, arrived: float | None = None) -> None:
        arrived = now if arrived is None else arrived
        kind = m.get_type()
        component = m.get_srcComponent()
        if kind == "STATUSTEXT":
            text = m.text if isinstance(m.text, str) else m.text.decode(errors="replace")
            text = text.rstrip("\x00")
            chunk_id = getattr(m, "id", 0)
            if chunk_id:  # one chunk of a text: said once it is whole
                whole = self._chunk(component, chunk_id, getattr(m, "chunk_seq", 0), m.severity, text, now)
                if whole is not None:
                    self._said(component, m.severity, whole, now)
                return
            self._said(component, m.severity, text.strip(), now)
            return
        if component != self.compid:
            return
        if kind == f"UNKNOWN_{EVENT_MSG_ID}":  # PX4's events (pymavlink has no EVENT): its checks
            frame = bytes(m.get_msgbuf())
            self.px4_checks.feed(decode_event(frame[10 : 10 + frame[1]]))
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
                self.alt_amsl = m.alt * 1e-3
                self.rel_alt = self._height(m.relative_alt * 1e-3)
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

    def _said(self, component: int, severity: int, text: str, now: float) -> None:
        """A whole STATUSTEXT: kept (the autopilot's own: a refusal's reason), and warnings and
        worse are events, at a bounded rate per component."""
        if component == self.compid:
            self.statustext.append((now, severity, text))
        if severity <= mavlink.MAV_SEVERITY_WARNING and self._statustext_allowed(component, now):
            said = text if component == self.compid else f"[component {component}] {text}"
            self._events(self.id, "statustext", said)

    def _chunk(self, component: int, chunk_id: int, seq: int, severity: int, text: str, now: float) -> str | None:
        """Keep a chunk of text ``chunk_id``; the whole text once its last chunk (one of under
        CHUNK_CHARS characters) has come, else None."""
        parts = self._chunks.setdefault((component, chunk_id), (now, severity, {}))[2]
        parts[seq] = text
        if len(text) >= CHUNK_CHARS:
            return None
        del self._chunks[(component, chunk_id)]
        return "".join(parts[k] for k in sorted(parts)).strip()

    def _overdue_chunks(self, now: float) -> None:
        """Texts whose last chunk did not come (lost on the way): said as far as they came."""
        for key in [k for k, (first, _, _) in self._chunks.items() if now - first > CHUNK_WAIT_S]:
            _, severity, parts = self._chunks.pop(key)
            self._said(key[0], severity, "".join(parts[k] for k in sorted(parts)).strip() + " ...", now)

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
        it is believed (an EKF that re-anchored is the vehicle's own truth), and said. A
        disarmed vehicle's moves are believed at once, unsaid: not flying, it is its estimator
        settling (PX4 SIH's EKF2 resets its height by about 2 m some 7-11 s after boot)."""
        if not self.position_seen or not self.armed:
            return True
        lat, lon = m.lat * 1e-7, m.lon * 1e-7
        north = (lat - self.lat) * METRES_PER_DEGREE
        east = (lon - self.lon) * METRES_PER_DEGREE * math.cos(math.radians(lat))
        up = m.alt * 1e-3 - self.alt_amsl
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

    def _height(self, relative_alt: float) -> float:
        """The height above the ground it took off from: its AMSL altitude less the one it last
        stood at, disarmed (found in the air, less the height it says). Not its relative_alt:
        PX4 SIH's jumped 1-2 m back and forth several times a second, from take-off on, while
        its AMSL altitude ran smooth (its home altitude re-estimated every 2 s)."""
        if not self.armed:
            self._ground_amsl = self.alt_amsl  # standing on it
        elif self._ground_amsl is None:
            self._ground_amsl = self.alt_amsl - relative_alt  # found in the air
        return self.alt_amsl - self._ground_amsl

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
        self._ground_amsl = None
        self._jump_since = None
        self._arrival_lag.clear()
        self.gps_fix = 0
        self.time_boot_ms = 0
        self._acks.clear()
        self._chunks.clear()
        self.px4_checks = Px4Checks()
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
