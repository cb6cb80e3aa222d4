"""``gcs run``: build the fleet from a fleet file, fly it tick by tick, record it, summarise it."""

from __future__ import annotations

import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from datetime import datetime
from pathlib import Path
from types import FrameType
from typing import Any, TextIO

import numpy as np
import shapely
from numpy.typing import NDArray

from gcs import __version__
from gcs.battery import (
    BasePlan,
    ChargeModel,
    NaiveScheduler,
    PowerModel,
    Scheduler,
    ScheduleScheduler,
    SocScheduler,
)
from gcs.config import FleetConfig, dump_fleet
from gcs.control import Controller, make_controller
from gcs.fleet import Event, FleetManager, TickRecord
from gcs.live import RunView
from gcs.recording import Recorder, RecordingWriteError
from gcs.regions import build_fence, build_region
from gcs.summary import RunMetrics
from gcs.vehicles.base import Backend, PreflightError
from gcs.warmup import compile_kernels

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


def display_available() -> bool:
    """Whether a viewer window could open here."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def default_rrd_path(config: FleetConfig, mock: bool) -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{stamp}-{'mock' if mock else 'mavlink'}-{config.controller.kind}.rrd"


def battery_base(config: FleetConfig) -> dict[str, Any]:
    """The numbers the covering bound needs (kept in the recording, for gcs inspect)."""
    b, u = config.battery, config.usv
    return {
        "policy": b.policy,
        "capacity_wh": b.capacity_wh,
        "hover_w": b.hover_w,
        "reserve": b.reserve,
        "charge_time_s": u.charge_time_s,
        "swap_time_s": u.swap_time_s,
        "pads": u.pads,
    }


def make_scheduler(config: FleetConfig) -> Scheduler:
    b, u = config.battery, config.usv
    plan = BasePlan(
        power=PowerModel(b.capacity_wh, b.hover_w, b.drag),
        charge=ChargeModel(u.charge_time_s, u.swap_time_s),
        pads=u.pads,
        reserve=b.reserve,
        margin=b.margin,
        transit_speed=config.transit.speed,
        descent_rate=config.transit.descent_rate,
    )
    if b.policy == "soc":
        return SocScheduler(plan, min_airborne=b.min_airborne, early_soc=b.early_soc, target_airborne=b.target_airborne)
    if b.policy == "naive":
        return NaiveScheduler(plan, threshold=b.naive_threshold)
    return ScheduleScheduler(b.schedule, plan)


def build_controller(config: FleetConfig, dt: float, mavlink: bool) -> Controller:
    """The fleet file's controller; model_based's vehicle models measured on the profiles' plant."""
    c = config.controller
    models = None
    if c.kind == "model_based":
        from sim_backend.response import fleet_models

        models = fleet_models(config, dt, mavlink)
        if c.latency_s > 0.0:  # what the vehicles do, seen through the links
            models = {uav: replace(m, response=m.response.delayed(c.latency_s)) for uav, m in models.items()}
    return make_controller(
        c.kind,
        c.k,
        c.basis.n,
        c.basis.period,
        mass_gain=c.mass_gain,
        basis_amplitude=c.basis.amplitude,
        dt=dt,
        models=models,
        accel=c.accel,
        memory_s=c.memory_s,
        coupling_m=min(config.density.sigma),
    )


def stopping_of(
    config: FleetConfig, dt: float, mavlink: bool
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Each UAV's response tail (n, L - 1: the share of a setpoint still to come m ticks on),
    acceleration limit (n,) and top speed (n,), for separation (gcs.separation) and the commands'
    cap: from the vehicle model of its profile (what model_based plans with), delayed by
    ``controller.latency_s`` (the positions' age) as model_based's is."""
    from sim_backend.response import fleet_models

    models = fleet_models(config, dt, mavlink)
    latency = config.controller.latency_s
    tails = [
        (models[u.id].response.delayed(latency) if latency > 0.0 else models[u.id].response).tail for u in config.uavs
    ]
    tail = np.zeros((len(tails), max(1, max(t.size for t in tails))))
    for row, t in enumerate(tails):
        tail[row, : t.size] = t
    accel = np.array([models[u.id].accel for u in config.uavs], dtype=float)
    return tail, accel, np.array([models[u.id].top_speed for u in config.uavs], dtype=float)


def model_based_gains(config: FleetConfig, controller: Any, mavlink: bool) -> dict[str, dict[str, Any]]:
    """Per UAV: the vehicle model model_based plans with, its gain k (1/s) and its command's
    acceleration limit (m/s^2; None: none)."""
    out: dict[str, dict[str, Any]] = {}
    for i, uav in enumerate(config.uavs):
        accel = controller.command_accel(uav.id)
        out[uav.id] = {
            "model": config.uav_model(i, mavlink),
            "k": round(controller.gain(uav.id), 6),
            "accel": round(accel, 6) if math.isfinite(accel) else None,
        }
    return out


def make_backend(config: FleetConfig, options: RunOptions) -> Backend:
    if options.mock:
        from gcs.vehicles.mock import MockBackend

        return MockBackend(config, options.source)
    from gcs.vehicles.mavlink.backend import MavlinkBackend

    return MavlinkBackend(config, options.source)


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


def _compile_first(config: FleetConfig, out: TextIO, quiet: bool) -> None:
    """gcs.warmup: the numeric kernels through their first call on the mock, before a real fleet
    depends on the loop's timing. A warm-up that fails is said and skipped, never the run's end;
    one stopped by a signal ends the run before anything is connected (exit 130)."""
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


def run_fleet(
    config: FleetConfig,
    options: RunOptions,
    out: TextIO = sys.stdout,
    on_tick: Callable[[TickRecord], None] | None = None,
) -> tuple[dict[str, Any], int]:
    """Fly ``config`` to the end (or to an interrupt); returns the summary and the exit status."""
    if not options.mock:  # before any link is up: a kernel compiled mid-mission holds the loop
        _compile_first(config, out, options.quiet)
    duration = options.duration if options.duration is not None else config.run.duration
    dt = 1.0 / config.run.rate_hz
    ticks = max(1, round(duration * config.run.rate_hz))
    backend = make_backend(config, options)
    region = build_region(config, duration)
    c = config.controller
    controller = build_controller(config, dt, mavlink=not options.mock)
    scheduler = make_scheduler(config)
    for warning in scheduler.warnings:
        print(f"gcs: warning: {warning}", file=sys.stderr)
    fence = build_fence(config)
    if fence is not None and fence.fixed is not None:
        boat = config.usv.start
        if not shapely.contains_xy(fence.fixed, boat[0], boat[1]):
            print(
                f"gcs: warning: the boat starts outside the fence (safety.fence.geojson) at {boat}: UAVs sent"
                " to it hold at the fence",
                file=sys.stderr,
            )
    fleet = FleetManager(
        config, backend, controller, scheduler, region, stopping_of(config, dt, not options.mock), fence=fence
    )
    rrd = options.rrd or default_rrd_path(config, options.mock)
    ids = [u.id for u in config.uavs]
    info = {
        "mode": backend.mode,
        "controller": c.kind,
        "uavs": ids,
        "dt": dt,
        "settle_s": config.run.settle_s,
        "arrival_m": config.run.arrival_m,
        "rate_hz": config.run.rate_hz,
        "seed": config.run.seed,
        "gcs_version": __version__,
        "battery_base": json.dumps(battery_base(config)),
        "min_separation_m": config.safety.min_separation_m,
    }
    if fence is not None:
        info["fence"] = json.dumps(fence.describe())
    if c.kind == "model_based":  # the gains its models chose: the fleet file may give none
        info["model_based"] = json.dumps(model_based_gains(config, controller, mavlink=not options.mock))
    viewer = options.viewer and display_available()
    if options.viewer and not viewer:
        print(
            f"gcs: --viewer: no display here (DISPLAY and WAYLAND_DISPLAY are unset), so no live viewer;"
            f" the recording is still written: open it with `rerun {rrd}` where there is one",
            file=sys.stderr,
        )
    recorder: Recorder | _NoRecording = _NoRecording()
    if options.record:
        recorder = Recorder(
            rrd,
            info,
            dump_fleet(config),
            flush_every=min(MAX_BATCH_TICKS, max(1, round(MAX_FLUSH_S / dt))),
            flush_every_s=FLUSH_EVERY_S,
            max_flush_s=MAX_FLUSH_S,
            sigma=config.density.sigma,
            viewer=viewer,
            # Simulated time can wait for the writer (and a kill -9 then loses only the buffer); real
            # time cannot: there a batch the writer has no room for is dropped, and counted.
            wait_for_writer=options.mock,
            # The footer's manifest in memory is nothing for a mock run of minutes; a long or a
            # live run gets it afterwards (add_footer), so that its memory stays flat.
            inline_footer=options.mock and duration <= INLINE_FOOTER_MAX_S,
        )
    metrics = RunMetrics(
        settle_s=config.run.settle_s,
        dt=dt,
        arrival_m=config.run.arrival_m,
        min_separation_m=config.safety.min_separation_m,
    )
    events: list[Event] = []
    stop = _Stop()
    interrupted = False
    skipped = 0  # ticks the loop skipped to stay on time (MAVLink; never the mock)
    not_ready: str | None = None  # why the fleet never got ready (the preflight gave up)
    recording_error: RecordingWriteError | None = None
    progress = RunView(out, ticks, duration, backend.mode, enabled=not options.quiet, live=options.live)
    started = time.perf_counter()
    try:
        with _signals_to(stop):
            altitudes = {uav: config.uav_altitude(i) for i, uav in enumerate(ids)}
            try:
                backend.preflight(
                    altitudes,
                    config.mavlink.ready_timeout_s,
                    progress.note,
                    stop=lambda: stop.requested,
                    show=progress.waiting,
                )
            except PreflightError as exc:  # the run ends here, with its records: not a traceback
                not_ready = f"the fleet did not become ready: {exc}"
            # What was said while getting ready, at when it was said (before the mission: t < 0).
            said = [Event(round(t, 3), uav, kind, detail) for t, uav, kind, detail in backend.drain_preflight_events()]
            events += said
            recorder.add_events(said)
            for event in said:
                progress.event(event)
            if not_ready is None and not stop.requested:
                backend.start_mission()
            started = time.perf_counter()
            k, last = 0, -1
            while not_ready is None and k < ticks:
                if stop.requested:
                    interrupted = True
                    break
                t = k * dt
                # After skipped ticks, this one spans all the time since the last (waypoints,
                # c_dot and the controllers' integration are per second, not per tick).
                record = fleet.tick(t, dt if k == last + 1 else (k - last) * dt)
                last = k
                recorder.add_tick(record)
                metrics.add(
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
                    events.append(event)
                    progress.event(event)
                    if event.kind in ("late_ticks", "latency"):  # a rate or a link the loop cannot take
                        print(f"gcs: warning: {event.detail}", file=sys.stderr)
                if on_tick is not None:
                    on_tick(record)
                progress.update(k + 1, record)
                # A loop more than a period behind goes on with the next deadline ahead, so that
                # the mission ends on time (only a wall-clock backend ever skips).
                following = backend.next_tick(k + 1)
                if following == k + 1:
                    backend.advance_to(t + dt)
                else:
                    skipped += min(following, ticks) - (k + 1)
                    backend.advance_to(min(following, ticks) * dt)
                k = following
            interrupted = interrupted or (stop.requested and not_ready is None)
    finally:
        fleet.hold_all()
        backend.hold_all_and_wait()
        recorder.drain()  # what is queued is written: the wall time includes the recording
        wall = time.perf_counter() - started
        late = int(backend.late_ticks)
        links = backend.link_report()  # what the links dropped (MAVLink; None on the mock)
        end: dict[str, Any] = {
            "wall_time_s": wall,
            "ticks": metrics.ticks,
            "interrupted": interrupted,
            "late_ticks": late,
            "skipped_ticks": skipped,
        }
        if links is not None:
            end["links"] = json.dumps(links)
        try:
            recorder.close(end)
        except RecordingWriteError as exc:  # the vehicles and the summary first; said below
            recording_error = exc
        backend.close()
        progress.done()
    if recorder.dropped_event is not None:
        events.append(recorder.dropped_event)
        print(f"gcs: warning: the recording: {recorder.dropped_event.detail}", file=sys.stderr)
    if recorder.footer_warning is not None:  # the file is whole; a viewer opens it more slowly
        print(
            f"gcs: warning: the recording has no footer ({recorder.footer_warning});"
            f" `rerun rrd optimize {rrd} -o OUT.rrd` adds one",
            file=sys.stderr,
        )
    summary = metrics.summary(
        ids=ids,
        mode=backend.mode,
        controller=c.kind,
        uavs=len(ids),
        events=[e.as_dict() for e in events],
        wall_time_s=wall,
        rrd=str(rrd) if options.record else None,
        interrupted=interrupted,
        battery_base=battery_base(config),
        late_ticks=late,
        skipped_ticks=skipped,
        fence=fence.describe() if fence is not None else None,
    )
    if links is not None:
        summary["links"] = links
    if not_ready is not None:
        summary["error"] = not_ready
    if options.summary is not None:
        options.summary.parent.mkdir(parents=True, exist_ok=True)
        options.summary.write_text(json.dumps(summary, indent=2) + "\n")
    if not_ready is not None:
        print(f"gcs: error: {not_ready}", file=sys.stderr)
        return summary, 1
    if recording_error is not None:  # the run itself went on; its record is not whole: status 1
        print(f"gcs: error: {recording_error}", file=sys.stderr)
        return summary, 1
    return summary, (130 if interrupted else 0)


def _span(counts: dict[str, Any]) -> str:
    return "none (no tick)" if counts["min"] is None else f"{counts['min']}..{counts['max']}"


def format_summary(summary: dict[str, Any]) -> str:
    """The one-screen summary printed at the end of a run (and by ``gcs inspect``)."""
    te = summary["tracking_error_m"]

    def m(value: float | None, unit: str = " m") -> str:
        return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.4f}{unit}"

    air, cover, cost = summary["airborne"], summary["covering"], summary["coverage_cost"]
    speedup = summary["sim_time_s"] / max(summary["wall_time_s"], 1e-9)
    lines = [
        f"gcs run: {summary['mode']}, controller {summary['controller']}, {summary['uavs']} UAVs"
        + ("  [interrupted]" if summary.get("interrupted") else ""),
        f"  simulated {summary['sim_time_s']:.1f} s in {summary['wall_time_s']:.2f} s wall"
        f" ({speedup:.0f}x real time), {summary['ticks']} ticks",
        f"  tracking error  settled rms {m(te['settled_rms'])}   settled max {m(te['settled_max'])}"
        f"   final max {m(te['final_max'])}"
        + (f"   first arrival {te['first_arrival_s']:.1f} s" if te.get("first_arrival_s") is not None else ""),
        f"  airborne        {_span(air)}   covering {_span(cover)}"
        + (f" (mean {cover['mean']:.2f})" if cover["mean"] is not None else ""),
        f"  coverage cost   mean {m(cost['mean'], '')}   final {m(cost['final'], ' m^2')}",
        f"  min separation  {m(summary['min_separation_m'])}"
        f"   max command {m(summary['max_command_speed_mps'], ' m/s')}"
        f"   outside region {summary['time_outside_region_s']:.2f} s",
    ]
    battery = summary.get("battery") or {}
    bound = battery.get("bound")
    if bound and battery.get("policy") != "schedule" and cover["mean"] is not None:
        low = battery.get("min_soc_airborne")
        ratio = cover["mean"] / bound["covering"] if bound["covering"] else float("nan")
        lines.append(
            f"  battery         {battery['policy']}: covering mean {cover['mean']:.2f} of bound"
            f" {bound['covering']:.2f} ({100 * ratio:.0f}%)"
            f"   lowest in air {'n/a' if low is None else f'{100 * low:.0f}%'}   critical {battery['critical']}"
        )
    late, skipped = summary.get("late_ticks"), summary.get("skipped_ticks")
    if late or skipped:  # the loop did not keep its period (only over MAVLink)
        lines.append(
            f"  pacing          late ticks {'n/a' if late is None else late} (over half a period)"
            f"   skipped ticks {skipped or 0} (to end on time)"
        )
    kinds: dict[str, int] = {}
    for event in summary["events"]:
        kinds[event["kind"]] = kinds.get(event["kind"], 0) + 1
    if kinds:
        lines.append("  events          " + ", ".join(f"{k} x{v}" for k, v in kinds.items()))
    lines.append(f"  recording       {summary['rrd']}")
    return "\n".join(lines)
