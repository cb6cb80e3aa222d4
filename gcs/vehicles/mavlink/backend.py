"""The MAVLink backend: PX4 and ArduPilot vehicles over UDP or TCP, flown in real time.

Links are opened once per distinct endpoint; vehicles sharing an endpoint are told apart by
their system id. Positions come from GLOBAL_POSITION_INT and are converted, for the whole fleet
at once, to the shared ENU frame around the fleet file's ``origin``. The USV is a MAVLink boat
(``usv.endpoint``) or, without one, the fleet file's constant-velocity USV in mission time.
Time is the wall clock: ``advance_to(t)`` sleeps until the tick's deadline, scheduled from the
mission's start so that the loop does not drift, and records how late each tick woke up; a loop
more than a period behind skips to the next deadline ahead (``next_tick``), so that a mission
ends on time, and a rate the loop cannot keep is said once (a ``late_ticks`` event).
"""

from __future__ import annotations

import errno
import math
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.config import ConfigError, FleetConfig, signing_key
from gcs.control import PAPER_GAIN
from gcs.control.latency import latency_warning
from gcs.geodesy import LocalFrame
from gcs.safety.takeoff import clear_to_climb, hold_spot_velocity, move_out_velocity, spot_group, way_out
from gcs.vehicles.base import Backend, FleetTelemetry, PreflightError, UsvTelemetry
from gcs.vehicles.mavlink.link import Link, LinkHub
from gcs.vehicles.mavlink.repeats import Repeats
from gcs.vehicles.mavlink.vehicle import MavlinkTimings, MavlinkVehicle, Stage


class MavlinkBackend(Backend):
    mode = "mavlink"

    def __init__(
        self, config: FleetConfig, source: str = "fleet file", clock: Callable[[], float] = time.monotonic
    ) -> None:
        m = config.mavlink
        self.config = config
        self.clock = clock
        self.frame = LocalFrame(config.origin.lat, config.origin.lon, config.origin.alt)
        self.timings = MavlinkTimings(
            command_timeout_s=m.command_timeout_s,
            command_retries=m.command_retries,
            link_timeout_s=m.link_timeout_s,
            stream_before_offboard_s=m.stream_before_offboard_s,
            descent_speed=config.transit.descent_rate,
            land_radius=config.transit.land_radius,
        )
        self._pending_events: list[tuple[str, str, str]] = []
        self._repeats = Repeats()  # the mission's repeated events, counted
        self.links: dict[str, Link] = {}
        self._signing_key = signing_key(config, source)  # kept here only: never written anywhere
        self.vehicles: dict[str, MavlinkVehicle] = {}  # type: ignore[assignment]
        seen: dict[tuple[str, int], str] = {}
        for index, uav in enumerate(config.uavs):
            if not uav.endpoint:
                raise ConfigError(
                    source,
                    f"uavs.{index}.endpoint",
                    f"{uav.id!r} needs an endpoint to fly over MAVLink (or use --mock)",
                )
            sysid = config.uav_sysid(index)
            key = (uav.endpoint, sysid)
            if key in seen:
                raise ConfigError(
                    source, f"uavs.{index}.sysid", f"{uav.id!r} and {seen[key]!r} share endpoint and sysid {sysid}"
                )
            seen[key] = uav.id
            link = self._link(uav.endpoint, source, f"uavs.{index}.endpoint")
            self.vehicles[uav.id] = MavlinkVehicle(
                uav.id,
                link,
                sysid,
                telemetry_hz=m.telemetry_hz,
                timings=self.timings,
                clock=clock,
                events=self._event,
                max_speed=config.uav_max_speed(index),
            )
        self.boat: MavlinkVehicle | None = None
        if config.usv.endpoint:
            link = self._link(config.usv.endpoint, source, "usv.endpoint")
            self.boat = MavlinkVehicle(
                "usv",
                link,
                config.usv.sysid,
                telemetry_hz=m.telemetry_hz,
                timings=self.timings,
                clock=clock,
                events=self._event,
                commanded=False,  # gcs reads the boat; its own mission steers it
            )
        self._usv_start = np.array(config.usv.start, dtype=float)
        self._usv_velocity = np.array(config.usv.velocity, dtype=float)
        # A real boat's last known position and when it was heard (until then: its start, never).
        self._usv_last: tuple[NDArray[np.float64], float] = (self._usv_start.copy(), -math.inf)
        self._owner = {(v.link.url, v.sysid): v.id for v in self._all()}  # (url, sysid) -> vehicle id
        self._foreign_said: set[tuple[int, int]] = set()
        self.hub = LinkHub(list(self.links.values()))
        for vehicle in self._all():
            self.hub.route(vehicle.link, vehicle.sysid, vehicle.handle)
        self.hub.start()
        self._t0: float | None = None
        self._heartbeat_sent = -math.inf
        self.lateness: list[float] = []  # s each tick woke after its deadline
        self._preflight_events: list[tuple[float, str, str, str]] = []
        self.late_ticks = 0  # ticks that started more than half a period after their deadline
        self.sleep: Callable[[float], None] = time.sleep  # the pacing's wait (a test's, with its clock)
        self._period = 1.0 / config.run.rate_hz
        self._tick_started: float | None = None  # when the running tick began (None: tick 0)
        self._costs: list[float] = []  # s from start to end of each tick since the last rate check
        self._next_rate_check = 1.0  # mission s: the rate is judged once a second, from 1 s on
        self._rate_said = False

    def _link(self, url: str, source: str, key: str) -> Link:
        if url not in self.links:
            try:
                self.links[url] = Link(
                    url, signing_key=self._signing_key, rebind_after_s=self.config.mavlink.link_timeout_s
                )
            except ValueError as exc:  # not a connection string gcs knows
                raise ConfigError(source, key, str(exc)) from None
            except OSError as exc:  # a UDP port gcs cannot bind (a TCP peer not there yet is retried)
                why = str(exc)
                if exc.errno == errno.EADDRINUSE:
                    why = "the port is in use: another gcs, MAVProxy or QGroundControl listens on it"
                raise ConfigError(source, key, f"cannot open {url!r}: {why}") from None
        return self.links[url]

    def _all(self) -> list[MavlinkVehicle]:
        return [*self.vehicles.values(), *([self.boat] if self.boat is not None else [])]

    def _event(self, uav: str, kind: str, detail: str) -> None:
        self._pending_events.append((uav, kind, detail))

    def drain_preflight_events(self) -> list[tuple[float, str, str, str]]:
        events, self._preflight_events = self._preflight_events, []
        return events

    def _take_events(self) -> list[tuple[str, str, str]]:
        events, self._pending_events = self._pending_events, []
        return events

    def drain_events(self) -> list[tuple[str, str, str]]:
        """What the vehicles said since the last call; a repeat of what was just said is counted,
        and said with its count once it has gone on for a while (gcs.vehicles.mavlink.repeats)."""
        return self._repeats.filter(self._take_events(), self.clock())

    def drain_final_events(self) -> list[tuple[str, str, str]]:
        return self._repeats.filter(self._take_events(), self.clock()) + self._repeats.flush(self.clock())

    # -- telemetry ----------------------------------------------------------------------------

    def _update(self) -> float:
        now = self.clock()
        if now - self._heartbeat_sent >= 1.0:
            # A GCS says it is there once a second: how a vehicle on a udpout link learns where
            # gcs is, and what tells an autopilot its ground station is alive.
            self._heartbeat_sent = now
            for link in self.links.values():
                link.send(
                    link.encoder.heartbeat_encode(
                        mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE
                    )
                )
        for url, link in self.links.items():
            events = link.transport.events
            while events:
                state, why = events.popleft()
                self._event("", "link_up" if state == "up" else "link_down", f"{url}: {why}")
            notices = link.notices
            while notices:  # each (sysid, address) once: a spoofer, or a vehicle that moved port
                sysid, kind, detail = notices.popleft()
                self._event(self._owner.get((url, sysid), ""), kind, f"{url}: {detail}")
        for key, count in list(self.hub.foreign.items()) if len(self.hub.foreign) > len(self._foreign_said) else []:
            if key not in self._foreign_said:
                self._foreign_said.add(key)
                url = self.hub.links[key[0]].url
                self._event("", "foreign_sysid", f"{url}: sysid {key[1]} is not in the fleet: ignored ({count} so far)")
        for vehicle in self._all():
            vehicle.update(now)
        return now

    def telemetry(self) -> FleetTelemetry:
        now = self._update()
        vehicles = list(self.vehicles.values())
        lat = np.array([v.lat for v in vehicles])
        lon = np.array([v.lon for v in vehicles])
        alt = np.array([v.alt_amsl for v in vehicles])
        east, north, _ = self.frame.to_enu(lat, lon, alt)
        velocity = np.array([[v.velocity_ned[1], v.velocity_ned[0]] for v in vehicles]).reshape(-1, 2)
        lead = np.array([v.position_lead(now) for v in vehicles])  # every position as old as the typical
        return FleetTelemetry(
            position=np.stack([east, north], axis=1) + velocity * lead[:, None],
            velocity=velocity,
            altitude=np.array([v.rel_alt for v in vehicles]),
            flight=np.array([int(v.flight) for v in vehicles]),
            battery=np.array([v.battery for v in vehicles]),
            link_ok=np.array([v.link_ok(now) for v in vehicles]),
            modes=tuple(v.mode for v in vehicles),
        )

    def usv(self) -> UsvTelemetry:
        """The boat: a real one as last heard (not fresh once older than the link timeout: where
        it was, standing still), or, with no ``usv.endpoint``, the fleet file's, moving on."""
        if self.boat is None:
            t = self.mission_time()
            return UsvTelemetry(self._usv_start + self._usv_velocity * t, self._usv_velocity.copy())
        boat, now = self.boat, self.clock()
        if boat.position_seen:
            east, north, _ = self.frame.to_enu(boat.lat, boat.lon, boat.alt_amsl)
            self._usv_last = (np.array([float(east), float(north)]), boat.position_heard)
        position, heard = self._usv_last
        age = now - heard
        if boat.position_seen and boat.link_ok(now):
            v = boat.velocity_ned
            return UsvTelemetry(position.copy(), np.array([v[1], v[0]]), fresh=True, age_s=age)
        return UsvTelemetry(position.copy(), np.zeros(2), fresh=False, age_s=age)

    # -- time ---------------------------------------------------------------------------------

    def mission_time(self) -> float:
        return 0.0 if self._t0 is None else self.clock() - self._t0

    def round_trip_s(self) -> float | None:
        """The median time from a command to its acknowledgement, over every vehicle (None: none yet)."""
        samples = [rtt for v in self._all() for rtt in v.round_trips]
        return float(np.median(samples)) if samples else None

    def start_mission(self) -> None:
        self._t0 = self.clock()
        c = self.config.controller
        k = c.k if c.k is not None or c.kind == "model_based" else PAPER_GAIN
        warning = latency_warning(c.kind, k, c.latency_s, self.round_trip_s(), 1.0 / self.config.run.rate_hz)
        if warning is not None:
            self._event("", "latency", warning)

    def advance_to(self, t: float) -> None:
        if self._t0 is None:
            self.start_mission()
        assert self._t0 is not None
        deadline = self._t0 + t
        delay = deadline - self.clock()
        if delay > 0:
            self.sleep(delay)
        woke = self.clock()
        late = max(0.0, woke - deadline)
        self.lateness.append(late)
        if late > 0.5 * self._period:
            self.late_ticks += 1
        self._tick_started = woke

    def next_tick(self, k: int) -> int:
        """The tick to run once tick k - 1 has ended: k, or, when the loop is more than a period
        behind k's deadline, the first tick whose deadline is still ahead. The ticks between are
        skipped, so that the mission ends on time: setpoints that pile up late are worth less
        than fewer on time, and an autopilot that waits for them falls into its failsafe."""
        if self._t0 is None:
            self.start_mission()
        assert self._t0 is not None
        now = self.clock()
        if self._tick_started is not None:  # tick 0's cost is left out: it warms up caches
            self._note_tick_cost(now - self._tick_started, now - self._t0)
        behind = now - self._t0 - k * self._period
        if behind <= self._period:
            return k
        return max(k + 1, math.ceil((now - self._t0) / self._period))

    def _note_tick_cost(self, cost: float, mission_s: float) -> None:
        """Once a second of mission: a median tick that costs more than the period means the rate
        cannot be kept; say so once (an event, which gcs run also prints as a warning)."""
        if self._rate_said:
            return
        self._costs.append(cost)
        if mission_s < self._next_rate_check or len(self._costs) < 2:
            return
        median = float(np.median(self._costs))
        self._costs = []
        self._next_rate_check = mission_s + 1.0
        if median <= self._period:
            return
        self._rate_said = True
        self._event(
            "",
            "late_ticks",
            f"run.rate_hz {1.0 / self._period:g} cannot be kept: a tick takes {median * 1e3:.3g} ms"
            f" (median), more than the {self._period * 1e3:.3g} ms period; about {1.0 / median:.3g} Hz"
            " can be; ticks are skipped to keep the mission on time",
        )

    # -- before the mission, and after it ----------------------------------------------------

    def preflight(
        self,
        altitudes: dict[str, float],
        timeout_s: float,
        report: Callable[[str], None],
        stop: Callable[[], bool],
        show: Callable[[dict[str, str]], None] | None = None,
    ) -> None:
        """Connect, take every vehicle off to its altitude and into velocity control.

        ``report`` gets a line per step of each vehicle and per distinct thing an autopilot says
        (refusals and STATUSTEXT repeat for as long as a fresh autopilot is not ready: each is
        said once; the run's events get it once, with its count, at the mission's start);
        ``show`` gets what each vehicle waits for.
        """
        start = self.clock()
        told: set[str] = set()
        moving_out: dict[str, tuple[np.ndarray, np.ndarray, float]] = {}  # uav -> (spot, way, how far)
        spots: dict[str, np.ndarray] = {}  # uav -> where it holds until the mission starts
        self._spot_groups: list[list[int]] = []
        shown: dict[str, str] = {}
        said: dict[tuple[str, str, str], int] = {}
        first_said: dict[tuple[str, str, str], float] = {}
        try:
            while True:
                now = self._update()
                for uav, vehicle in self.vehicles.items():
                    if vehicle.stage is Stage.GROUND and uav not in told and self._clear_to_climb(uav, told, altitudes):
                        vehicle.takeoff(altitudes[uav])
                        told.add(uav)
                        spots[uav] = self.telemetry().position[list(self.vehicles).index(uav)]
                        way = self._way_out(uav, altitudes)
                        if way is not None:
                            moving_out[uav] = way
                    elif vehicle.stage is Stage.FLYING:
                        # Hold where it is until the mission starts; one that shares its spot and its
                        # layer with others first makes room for the next (docs/safety.md).
                        here = self.telemetry().position[list(self.vehicles).index(uav)]
                        velocity, done = move_out_velocity(here, moving_out.get(uav))
                        if done:
                            if moving_out.pop(uav, None) is not None or uav not in spots:
                                spots[uav] = here  # where it moved out to (or was found in the air)
                            velocity = hold_spot_velocity(here, spots[uav])
                        vehicle.send_velocity(velocity)
                    waiting = vehicle.waiting_for(now, said=False)  # what it says is reported below
                    line = f"{vehicle.stage.value}" + (f", waiting for {waiting}" if waiting else "")
                    if shown.get(uav) != line:
                        shown[uav] = line
                        report(f"{uav}: {line}" + (f" ({vehicle.mode})" if vehicle.mode else ""))
                for uav, kind, detail in self._take_events():
                    key = (uav, kind, detail)
                    said[key] = said.get(key, 0) + 1
                    first_said.setdefault(key, now)
                    if said[key] == 1:
                        report(f"{uav or 'link'}: {kind.replace('_', ' ')}: {detail}")
                boat_waits = self._boat_waiting(now)
                if show is not None:
                    waits = {uav: v.waiting_for(now) or "ready" for uav, v in self.vehicles.items()}
                    show(waits if self.boat is None else {**waits, "usv": boat_waits or "ready"})
                if (all(v.stage is Stage.FLYING for v in self.vehicles.values()) and not boat_waits) or stop():
                    return
                if self.clock() - start > timeout_s:
                    raise PreflightError(self._not_ready())
                time.sleep(0.02)
        finally:
            # What was said while waiting, once each, with its count, for the run's events, at
            # when it was first said: seconds before the end of the preflight (the mission's start).
            for uav, kind, detail in self._take_events():  # what came after the last look
                key = (uav, kind, detail)
                said[key] = said.get(key, 0) + 1
                first_said.setdefault(key, self.clock())
            end = self.clock()
            self._preflight_events += [
                (first_said[key] - end, key[0], key[1], f"{key[2]} (x{n} while getting ready)" if n > 1 else key[2])
                for key, n in said.items()
            ]

    def _boat_waiting(self, now: float) -> str:
        """What a real boat waits for before the mission ("": ready, or no boat configured): it
        is the density's centre and the pad, so the mission does not start without it."""
        boat = self.boat
        if boat is None:
            return ""
        if not boat.link.up:
            return f"the link: {boat.link.transport.reason}, retrying"
        if boat.autopilot is None:
            return f"a heartbeat from sysid {boat.sysid}"
        if not boat.position_seen or not boat.link_ok(now):
            return "its position"
        return ""

    def _takeoff_state(
        self, altitudes: dict[str, float]
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64]]:
        """Positions, which were seen, and bound altitudes, in the vehicles' order."""
        seen = np.array([v.position_seen for v in self.vehicles.values()])
        bound = np.array([altitudes[uav] for uav in self.vehicles])
        return self.telemetry().position, seen, bound

    def _way_out(self, uav: str, altitudes: dict[str, float]) -> tuple[np.ndarray, np.ndarray, float] | None:
        """Where a vehicle that shares its spot and layer with others goes once up (gcs.safety.takeoff):
        from its spot, a direction and how far; None if it need not move."""
        separation = self.config.safety.min_separation_m
        if separation <= 0.0 or not self.vehicles[uav].position_seen:
            return None
        position, seen, bound = self._takeoff_state(altitudes)
        i = list(self.vehicles).index(uav)
        # The group as it was when its first took off (those gone since are still in it).
        group = next((g for g in self._spot_groups if i in g), None)
        if group is None:
            group = spot_group(i, position, seen, bound, separation)
            self._spot_groups.append(group)
        way = way_out(i, group, separation)
        return None if way is None else (position[i].copy(), way[0], way[1])

    def _clear_to_climb(self, uav: str, told: set[str], altitudes: dict[str, float]) -> bool:
        """Vehicles on one spot (SITL's copters share a home) take off in turns (gcs.safety.takeoff)."""
        position, seen, bound = self._takeoff_state(altitudes)
        vehicles = list(self.vehicles.values())
        return clear_to_climb(
            list(self.vehicles).index(uav),
            position,
            seen,
            bound,
            told=np.array([other in told for other in self.vehicles]),
            flying=np.array([v.stage is Stage.FLYING for v in vehicles]),
            grounded=np.array([v.stage is Stage.GROUND for v in vehicles]),
            altitude=np.array([v.rel_alt for v in vehicles]),
            separation=self.config.safety.min_separation_m,
        )

    def _not_ready(self) -> str:
        parts = []
        now = self.clock()
        for uav, v in self.vehicles.items():
            if v.stage is Stage.FLYING:
                continue
            if v.autopilot is None:
                why = f"no heartbeat from sysid {v.sysid} on {v.link.url}"
                if not v.link.up:
                    why += f" (the link: {v.link.transport.reason}, retried until now)"
            elif not v.position_ok:
                why = "no position fix yet"
            else:
                why = f"stuck in {v.stage.value} ({v.mode})"
            last = v.statustext[-1][2] if v.statustext else ""
            parts.append(
                f"{uav}: {why}"
                + (f"; last message: {last!r}" if last else "")
                + ("" if v.link_ok(now) else "; link lost")
            )
        boat_waits = self._boat_waiting(now)
        if boat_waits:
            parts.append(f"usv ({self.boat.link.url if self.boat else ''}): waiting for {boat_waits}")
        unknown = ", ".join(f"sysid {s} on {url}" for url, s, _ in self.hub.unknown)
        return "; ".join(parts) + (f" (also heard: {unknown})" if unknown else "")

    def hold_all_and_wait(self, timeout_s: float = 1.5) -> None:
        """Every vehicle holds; give their acknowledgements a moment to arrive."""
        for vehicle in self.vehicles.values():
            vehicle.hold()
        end = self.clock() + timeout_s
        while self.clock() < end and any(v._task is not None for v in self.vehicles.values()):
            self._update()
            time.sleep(0.01)

    def link_report(self) -> dict[str, object]:
        """What was heard and not believed, per link and per vehicle (the summary's ``links``)."""
        foreign = [
            {"endpoint": self.hub.links[index].url, "sysid": sysid, "messages": count}
            for (index, sysid), count in sorted(list(self.hub.foreign.items()))
        ]
        sources = [
            {
                "endpoint": link.url,
                "uav": self._owner.get((link.url, sysid), ""),
                "address": f"{address[0]}:{address[1]}",
                "messages": count,
            }
            for link in self.links.values()
            for (sysid, address), count in sorted(list(link.foreign_sources.items()))
        ]
        statustext = {v.id: sum(v.statustext_suppressed.values()) for v in self._all() if v.statustext_suppressed}
        return {
            "signing": self._signing_key is not None,
            "unsigned_dropped": sum(link.unsigned for link in self.links.values()),
            "bad_signature_dropped": sum(link.bad_signatures for link in self.links.values()),
            "foreign_sysids": foreign,
            "foreign_sources": sources,
            "foreign_source_messages": sum(link.foreign_source_total for link in self.links.values()),
            "statustext_suppressed": statustext,
            "bad_frames": sum(link.bad_data for link in self.links.values()),
        }

    def close(self) -> None:
        self.hub.stop()
        for link in self.links.values():
            link.close()

    def tick_lateness_p99(self) -> float:
        return float(np.percentile(self.lateness, 99)) if self.lateness else math.nan
