"""``gcs run``: build the fleet from a fleet file, fly it tick by tick, record it, summarise it.

``run_fleet`` in four steps: build (gcs.run.build: backend, flood, controller, scheduler, fence,
fleet manager, recorder), get ready (the backend's preflight: take-off, for MAVLink), fly (the
loop: one ``FleetManager.tick`` per period, its record to the recording, the metrics and the
live view) and wind down (every vehicle told to hold, the recording and the summary written
whole, whatever ended the run).
"""

from __future__ import annotations

import io
import json
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any, TextIO

import numpy as np
import shapely

from gcs.config import FleetConfig, dump_fleet
from gcs.config.regions import build_fence, build_region
from gcs.mission import Event, FleetManager, TickRecord
from gcs.record.live import RunView
from gcs.record.summary import RunMetrics
from gcs.record.writer import Recorder, RecordingWriteError
from gcs.run.build import (
    battery_base,
    build_controller,
    default_rrd_path,
    display_available,
    make_backend,
    make_scheduler,
    run_info,
    stopping_of,
)
from gcs.run.warmup import INTERRUPTED, mock_copy
from gcs.safety.fence import Fence
from gcs.vehicles.base import Backend, PreflightError

# The recording is pushed to disk this often (simulated or flown seconds): what a kill -9 can lose,
# for the first two minutes; then a sixtieth of the mission so far, up to MAX_FLUSH_S.
FLUSH_EVERY_S = 2.0
MAX_FLUSH_S = 30.0  # ... growing to this in a long run (rerun's memory per batch written: docs/recording.md)
MAX_BATCH_TICKS = 3000  # and never more ticks than this in one batch (its memory)
INLINE_FOOTER_MAX_S = 1800.0  # mock runs up to this long: rerun writes the footer as the file closes


@dataclass(frozen=True)
class RunOptions:
    mock: bool = True
    duration: float | None = None
    rrd: Path | None = None
    summary: Path | None = None
    quiet: bool = False
    source: str = "fleet file"
    live: bool | None = None  # the live table: None on a terminal only
    viewer: bool = False  # also stream to a rerun viewer, where there is a display
    record: bool = True  # write the recording (a sweep's runs: only on request)


class _NoRecording:
    """What the loop records to when nothing is written (a sweep's runs): the summary is the record."""

    dropped_event = None
    footer_warning = None

    def add_tick(self, record: TickRecord) -> None:
        pass

    def add_events(self, events: Sequence[Event]) -> None:
        pass

    def drain(self) -> None:
        pass

    def close(self, end: dict[str, Any]) -> None:
        pass


class _Stop:
    """Set by SIGINT/SIGTERM; the loop finishes its tick, then writes everything and exits 130."""

    def __init__(self) -> None:
        self.requested = False

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self.requested = True


@contextmanager
def _signals_to(handler: _Stop) -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():  # a sweep's worker: its pool's signals
        yield
        return
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        for sig in previous:
            signal.signal(sig, handler)
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def compile_kernels(config: FleetConfig) -> tuple[float, bool]:
    """Fly ``mock_copy(config)`` once, quietly, unrecorded (gcs.run.warmup): the seconds it took
    (most of them compiling where numba's cache is empty; a fraction of a second where it is
    full), and whether SIGINT or SIGTERM stopped it (the run it precedes must not start then)."""
    started = time.perf_counter()
    _, status = run_fleet(mock_copy(config), RunOptions(mock=True, quiet=True, record=False), out=io.StringIO())
    return time.perf_counter() - started, status == INTERRUPTED


def _compile_first(config: FleetConfig, out: TextIO, quiet: bool) -> None:
    """gcs.run.warmup: the numeric kernels through their first call on the mock, before a real
    fleet depends on the loop's timing. A warm-up that fails is said and skipped, never the run's
    end; one stopped by a signal ends the run before anything is connected (exit 130)."""
    try:
        took, interrupted = compile_kernels(config)
    except Exception as exc:
        print(
            f"gcs: warning: the warm-up on the mock failed ({exc}); kernels compile as they are first used",
            file=sys.stderr,
        )
        return
    if interrupted:  # Ctrl-C or SIGTERM while it ran: no mission, as if it had come a moment later
        raise KeyboardInterrupt
    if took > 2.0 and not quiet:
        print(
            f"gcs: compiled the numeric kernels in {took:.0f} s (the first run on this machine; later runs load them)",
            file=out,
        )


def _warn(text: str) -> None:
    print(f"gcs: warning: {text}", file=sys.stderr)


class _Run:
    """One run of ``run_fleet``: what it is built of, and what it has done so far."""

    def __init__(self, config: FleetConfig, options: RunOptions, out: TextIO) -> None:
        self.config, self.options = config, options
        self.duration = options.duration if options.duration is not None else config.run.duration
        self.dt = 1.0 / config.run.rate_hz
        self.ticks = max(1, round(self.duration * config.run.rate_hz))
        self.backend: Backend = make_backend(config, options.mock, options.source)
        mavlink = not options.mock
        region = build_region(config, self.duration)
        controller = build_controller(config, self.dt, mavlink=mavlink)
        scheduler = make_scheduler(config)
        for warning in scheduler.warnings:
            _warn(warning)
        self.fence = build_fence(config)
        self._check_boat(self.fence)
        stopping = stopping_of(config, self.dt, mavlink)
        self.fleet = FleetManager(config, self.backend, controller, scheduler, region, stopping, fence=self.fence)
        self.rrd = options.rrd or default_rrd_path(config, options.mock)
        self.ids = [u.id for u in config.uavs]
        info = run_info(config, self.backend.mode, self.dt, self.fence, controller, mavlink)
        self.recorder = self._recorder(info)
        self.metrics = RunMetrics(
            settle_s=config.run.settle_s,
            dt=self.dt,
            arrival_m=config.run.arrival_m,
            min_separation_m=config.safety.min_separation_m,
        )
        self.events: list[Event] = []
        self.stop = _Stop()
        self.interrupted = False
        self.skipped = 0  # ticks the loop skipped to stay on time (MAVLink; never the mock)
        self.not_ready: str | None = None  # why the fleet never got ready (the preflight gave up)
        self.recording_error: RecordingWriteError | None = None
        self.progress = RunView(
            out, self.ticks, self.duration, self.backend.mode, enabled=not options.quiet, live=options.live
        )
        self.started = time.perf_counter()
        self.last_t = 0.0  # the last tick's mission time
        self.wall = 0.0
        self.late = 0
        self.links: dict[str, Any] | None = None

    def _check_boat(self, fence: Fence | None) -> None:
        if fence is not None and fence.fixed is not None:
            boat = self.config.usv.start
            if not shapely.contains_xy(fence.fixed, boat[0], boat[1]):
                _warn(
                    f"the boat starts outside the fence (safety.fence.geojson) at {boat}: UAVs sent"
                    " to it hold at the fence"
                )

    def _recorder(self, info: dict[str, Any]) -> Recorder | _NoRecording:
        options, dt, rrd = self.options, self.dt, self.rrd
        viewer = options.viewer and display_available()
        if options.viewer and not viewer:
            print(
                f"gcs: --viewer: no display here (DISPLAY and WAYLAND_DISPLAY are unset), so no live viewer;"
                f" the recording is still written: open it with `rerun {rrd}` where there is one",
                file=sys.stderr,
            )
        if not options.record:
            return _NoRecording()
        return Recorder(
            rrd,
            info,
            dump_fleet(self.config),
            flush_every=min(MAX_BATCH_TICKS, max(1, round(MAX_FLUSH_S / dt))),
            flush_every_s=FLUSH_EVERY_S,
            max_flush_s=MAX_FLUSH_S,
            sigma=self.config.density.sigma,
            viewer=viewer,
            # Simulated time can wait for the writer (and a kill -9 then loses only the buffer); real
            # time cannot: there a batch the writer has no room for is dropped, and counted.
            wait_for_writer=options.mock,
            # The footer's manifest in memory is nothing for a mock run of minutes; a long or a
            # live run gets it afterwards (add_footer), so that its memory stays flat.
            inline_footer=options.mock and self.duration <= INLINE_FOOTER_MAX_S,
        )

    def get_ready(self) -> None:
        """The backend's preflight (take-off over MAVLink), and what was said while it ran."""
        config, progress, stop = self.config, self.progress, self.stop
        altitudes = {uav: config.uav_altitude(i) for i, uav in enumerate(self.ids)}
        try:
            self.backend.preflight(
                altitudes,
                config.mavlink.ready_timeout_s,
                progress.note,
                stop=lambda: stop.requested,
                show=progress.waiting,
            )
        except PreflightError as exc:  # the run ends here, with its records: not a traceback
            self.not_ready = f"the fleet did not become ready: {exc}"
        # What was said while getting ready, at when it was said (before the mission: t < 0).
        said = [Event(round(t, 3), uav, kind, detail) for t, uav, kind, detail in self.backend.drain_preflight_events()]
        self.events += said
        self.recorder.add_events(said)
        for event in said:
            progress.event(event)
        if self.not_ready is None and not stop.requested:
            self.backend.start_mission()

    def fly(self, on_tick: Callable[[TickRecord], None] | None) -> None:
        """The loop: a tick per period until the mission's end, an interrupt or a preflight that
        gave up."""
        backend, dt, ticks = self.backend, self.dt, self.ticks
        self.started = time.perf_counter()
        k, last = 0, -1
        while self.not_ready is None and k < ticks:
            if self.stop.requested:
                self.interrupted = True
                break
            t = k * dt
            # After skipped ticks, this one spans all the time since the last (waypoints,
            # c_dot and the controllers' integration are per second, not per tick).
            record = self.fleet.tick(t, dt if k == last + 1 else (k - last) * dt)
            last, self.last_t = k, t
            self._take(record, k, on_tick)
            # A loop more than a period behind goes on with the next deadline ahead, so that
            # the mission ends on time (only a wall-clock backend ever skips).
            following = backend.next_tick(k + 1)
            if following == k + 1:
                backend.advance_to(t + dt)
            else:
                self.skipped += min(following, ticks) - (k + 1)
                backend.advance_to(min(following, ticks) * dt)
            k = following
        self.interrupted = self.interrupted or (self.stop.requested and self.not_ready is None)

    def _take(self, record: TickRecord, k: int, on_tick: Callable[[TickRecord], None] | None) -> None:
        """A tick's record to the recording, the metrics, the events and the live view."""
        self.recorder.add_tick(record)
        self.metrics.add(
            record.t,
            record.covering,
            record.airborne,
            record.error,
            record.position,
            np.hypot(record.command[:, 0], record.command[:, 1]),
            record.inside,
            record.coverage_cost,
            record.soc,
            record.altitude,
            record.phase,
            record.fence_out,
            record.band_out,
        )
        for event in record.events:
            self.events.append(event)
            self.progress.event(event)
            if event.kind in ("late_ticks", "latency"):  # a rate or a link the loop cannot take
                _warn(event.detail)
        if on_tick is not None:
            on_tick(record)
        self.progress.update(k + 1, record)

    def wind_down(self) -> None:
        """Every vehicle told to hold, the recording written whole and closed, the backend closed."""
        self.fleet.hold_all()
        self.backend.hold_all_and_wait()
        # What the vehicles still had to say (repeats counted, not yet said), at the last tick's time.
        final = [Event(self.last_t, uav, kind, detail) for uav, kind, detail in self.backend.drain_final_events()]
        self.events += final
        self.recorder.add_events(final)
        for event in final:
            self.progress.event(event)
        self.recorder.drain()  # what is queued is written: the wall time includes the recording
        self.wall = time.perf_counter() - self.started
        self.late = int(self.backend.late_ticks)
        self.links = self.backend.link_report()  # what the links dropped (MAVLink; None on the mock)
        end: dict[str, Any] = {
            "wall_time_s": self.wall,
            "ticks": self.metrics.ticks,
            "interrupted": self.interrupted,
            "late_ticks": self.late,
            "skipped_ticks": self.skipped,
        }
        if self.links is not None:
            end["links"] = json.dumps(self.links)
        try:
            self.recorder.close(end)
        except RecordingWriteError as exc:  # the vehicles and the summary first; said below
            self.recording_error = exc
        self.backend.close()
        self.progress.done()

    def conclude(self) -> tuple[dict[str, Any], int]:
        """The summary (written where asked) and the exit status."""
        recorder, options = self.recorder, self.options
        if recorder.dropped_event is not None:
            self.events.append(recorder.dropped_event)
            _warn(f"the recording: {recorder.dropped_event.detail}")
        if recorder.footer_warning is not None:  # the file is whole; a viewer opens it more slowly
            _warn(
                f"the recording has no footer ({recorder.footer_warning});"
                f" `rerun rrd optimize {self.rrd} -o OUT.rrd` adds one"
            )
        summary = self.metrics.summary(
            ids=self.ids,
            mode=self.backend.mode,
            controller=self.config.controller.kind,
            uavs=len(self.ids),
            events=[e.as_dict() for e in self.events],
            wall_time_s=self.wall,
            rrd=str(self.rrd) if options.record else None,
            interrupted=self.interrupted,
            battery_base=battery_base(self.config),
            late_ticks=self.late,
            skipped_ticks=self.skipped,
            fence=self.fence.describe() if self.fence is not None else None,
        )
        if self.links is not None:
            summary["links"] = self.links
        if self.not_ready is not None:
            summary["error"] = self.not_ready
        if options.summary is not None:
            options.summary.parent.mkdir(parents=True, exist_ok=True)
            options.summary.write_text(json.dumps(summary, indent=2) + "\n")
        if self.not_ready is not None:
            print(f"gcs: error: {self.not_ready}", file=sys.stderr)
            return summary, 1
        if self.recording_error is not None:  # the run itself went on; its record is not whole: status 1
            print(f"gcs: error: {self.recording_error}", file=sys.stderr)
            return summary, 1
        return summary, (INTERRUPTED if self.interrupted else 0)


def run_fleet(
    config: FleetConfig,
    options: RunOptions,
    out: TextIO = sys.stdout,
    on_tick: Callable[[TickRecord], None] | None = None,
) -> tuple[dict[str, Any], int]:
    """Fly ``config`` to the end (or to an interrupt); returns the summary and the exit status."""
    if not options.mock:  # before any link is up: a kernel compiled mid-mission holds the loop
        _compile_first(config, out, options.quiet)
    run = _Run(config, options, out)
    try:
        with _signals_to(run.stop):
            run.get_ready()
            run.fly(on_tick)
    finally:
        run.wind_down()
    return run.conclude()
