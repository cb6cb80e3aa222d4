"""What a MAVLink vehicle is told to do, step by step: the lifecycle side of ``MavlinkVehicle``.

Tasks are generators that yield while they wait (for a position, an acknowledgement, an
altitude): take-off (wait for a position, GUIDED, arm, take off, enter velocity control),
landing (down under gcs's control onto the moving pad, then the autopilot's LAND, and a disarm
if its land detector never fires), holding. Every COMMAND_LONG waits for its COMMAND_ACK, is
retried with backoff on timeout, and a refusal is reported with the autopilot's last STATUSTEXT.
Dialect differences (GUIDED or OFFBOARD, take-off conventions) are the ``Autopilot``'s
(gcs.vehicles.mavlink.autopilots).

A mixin of ``MavlinkVehicle``: it reads the vehicle's telemetry attributes and writes its stage,
its task and what it is doing.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Generator

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.vehicles.mavlink.autopilots import COMMAND_NAMES, RESULT_NAMES
from gcs.vehicles.mavlink.stages import CommandFailed, Stage, Task
from gcs.vehicles.mavlink.telemetry import SLOW_STREAM_SHARE, STREAMS

PAD_PATIENCE_S = 5.0  # over the pad this long, never still against it: LAND takes over anyway
HANDOVER_SPEED_MPS = 0.5  # at most this fast relative to the pad when LAND takes over (and "still")
GROUND_ALT_M = 0.3  # relative altitude under which a landing UAV is on the ground
STILL_ON_GROUND_S = 5.0  # still on the ground in LAND this long, not declared landed: gcs disarms it
DISARM_AFTER_LANDING_S = 5.0  # landed and still armed this long (PX4: 2 s): gcs disarms it
STREAM_RETRIES = 1  # resends of a stream request (then, if it stays slow or does not come, asked again)
FORCE_DISARM = 21196.0  # param2 of MAV_CMD_COMPONENT_ARM_DISARM: the autopilot thinks it still flies


class Lifecycle:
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
                checks = self.px4_checks.blocking(self.mode) if command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM else []
                if checks:  # what PX4's events say blocks arming in this mode
                    detail += f" (failing in {self.mode}: {'; '.join(checks)})"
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
        # Landed is disarmed: PX4 stays armed on the ground for COM_DISARM_LAND (2 s) after
        # "Landing detected", and a take-off begun then was disarmed under it on real SITL (PX4
        # SIH: a UAV relaunched the tick it landed stood on the ground to the end of the run).
        self.doing = "the disarm after landing"
        if not (yield from self._wait_until(lambda: not self.armed, timeout=DISARM_AFTER_LANDING_S)):
            with contextlib.suppress(CommandFailed):  # its own disarm did not come: gcs's
                yield from self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, done=lambda: not self.armed)
        self.doing = ""
        self.stage = Stage.GROUND
