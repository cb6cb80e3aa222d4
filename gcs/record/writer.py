"""The rerun recording of a run, written tick by tick (``Recorder``).

The control loop only appends each tick to a buffer; every ``flush_every`` ticks the full buffer
is handed to one writer thread (a bounded queue), which builds the columns (gcs.record.columns),
sends them (``send_columns``) and flushes them to the file, so that even a ``kill -9`` leaves a
recording readable up to its last flush. A loop paced by the wall clock (MAVLink) never waits for
it: when the writer falls so far behind that the queue is full, a batch is dropped whole and
counted (``run/end`` dropped_ticks), since the vehicles come before the record. In simulated time
(the mock) the loop writes each batch itself instead, and goes on when it is written.

Per tick it holds the region polygon, the Voronoi cells, the targets, the UAVs and the USV on the
map; per-UAV tracking errors as time series; the fleet's state as plain values
(``fleet/state``, float64, what ``gcs inspect`` recomputes the summary from); and the events.

Timelines: ``sim_time`` (mission seconds) and ``tick``.
"""

from __future__ import annotations

import contextlib
import queue
import threading
import time
import uuid
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from gcs.mission import Event, TickRecord
from gcs.record.columns import (
    ArrowColumn,
    TimeColumn,
    each_row,
    plain_value,
    points_columns,
    region_column,
    row_offsets,
    scalars_column,
    segments_columns,
    state_values,
    translations_column,
    uav_class_ids,
)
from gcs.record.layout import (
    APPLICATION_ID,
    CELL_PALETTE,
    CENTROID_COLOR,
    DENSITY_COLOR,
    PHASE_NAMES,
    REGION_COLOR,
    TRAIL_EVERY,
    UAV_COLOR,
    USV_COLOR,
    WARN_EVENTS,
    run_blueprint,
)
from gcs.record.reader import add_footer


@dataclass
class _Buffer:
    t: list[float] = field(default_factory=list)
    tick: list[int] = field(default_factory=list)
    records: list[TickRecord] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)  # events of no tick, logged before its ticks
    written: threading.Event | None = None  # set by the writer when done with it, if someone waits


class RecordingWriteError(Exception):
    """The writer thread failed, or did not finish: the recording lacks what it had not written."""


QUEUE_BATCHES = 4  # full buffers waiting for the writer (4 x 2 to 30 s of mission) before one is dropped
CLOSE_TIMEOUT_S = 120.0  # how long close() waits for the writer to write what is queued


FLUSH_GROWTH = 1.0 / 60.0  # a batch of at most this share of the mission so far (up to max_flush_s)


class Recorder:
    """Writes a run to ``path`` as a rerun recording, from a writer thread of its own.

    ``add_tick`` (the control loop) only appends to a buffer and hands it to the writer every
    ``flush_every`` ticks (or ``flush_interval`` of mission time, whichever comes first).
    A buffer that finds the queue full is dropped whole and counted (``dropped_ticks``): a loop
    paced by the wall clock must not wait. ``wait_for_writer``: no thread; the loop writes each
    buffer itself, as where time is simulated: waiting costs only wall time there, nothing is
    dropped, and a ``kill -9`` loses no more than the buffer. (On this machine's two cores a
    writer thread cost more than the writing, whether the loop waited for it or ran beside it:
    measured in docs/performance.md.)
    After ``__init__`` only the writer (the thread, or the loop's own) uses the stream, until
    ``close``: rerun orders what one thread sends, not what two threads send."""

    def __init__(
        self,
        path: str | Path,
        info: dict[str, Any],
        config_yaml: str,
        flush_every: int = 25,
        sigma: Sequence[float] = (30.0, 30.0),
        viewer: bool = False,
        wait_for_writer: bool = False,
        queue_batches: int = QUEUE_BATCHES,
        flush_every_s: float | None = None,
        max_flush_s: float | None = None,
        inline_footer: bool = False,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.ids: list[str] = list(info["uavs"])
        self.flush_every = max(1, flush_every)
        # Also by mission time: a loop that skips ticks (over MAVLink) fills a buffer more slowly.
        self.flush_every_s = flush_every_s
        # Growing to this as the run goes on: fewer, larger chunks in a long run's file, which
        # reads faster and takes a smaller footer (docs/recording.md).
        self.max_flush_s = max_flush_s
        self._flushed_t = -float(info.get("dt", 0.0))  # mission time of the last tick handed over
        self.wait_for_writer = wait_for_writer
        # A run known to be short (a mock run of minutes) lets rerun write the footer as the file
        # closes: its manifest's memory is a few KB per chunk, and no copy is made at the end.
        self.inline_footer = inline_footer
        self._buffer = _Buffer()
        self._tick = 0
        self._closed = False
        self._drained = False
        self.dropped_ticks = 0  # ticks of whole batches dropped because the writer was behind
        self.dropped_batches = 0
        self.dropped_event: Event | None = None  # what close() logged about them, if any
        self.footer_warning: str | None = None  # why close() could not add the file's footer, if so
        self._last_t = 0.0
        self._queue: queue.Queue[_Buffer | None] = queue.Queue(maxsize=max(1, queue_batches))
        self._error: BaseException | None = None  # the writer's first failure, raised by close()
        self._unwritten = 0  # ticks the writer could not write (at its failure and after it)
        self.rec = self._open_stream(viewer, inline_footer)
        self._log_static(info, config_yaml, sigma)
        # Blocking: all of this thread's data is in the file before the writer thread starts.
        self.rec.flush()
        self._writer: threading.Thread | None = None
        if not wait_for_writer:
            self._writer = threading.Thread(target=self._write_loop, name="gcs-recorder", daemon=True)
            self._writer.start()

    def _open_stream(self, viewer: bool, inline_footer: bool) -> rr.RecordingStream:
        """The stream to the file (and to a live viewer with ``viewer``)."""
        # Ticks arrive as whole columns every flush, so the batcher has nothing to gather: it only
        # woke up every few milliseconds and took CPU from the control loop.
        rec = rr.RecordingStream(
            APPLICATION_ID, recording_id=str(uuid.uuid4()), batcher_config=rr.ChunkBatcherConfig.NEVER()
        )
        if viewer:  # the file and a live viewer, both
            rr.spawn(connect=False, default_blueprint=run_blueprint(), recording=rec)
            sink = rr.FileSink(str(self.path), write_footer=inline_footer)
            rec.set_sinks(sink, rr.GrpcSink(), default_blueprint=run_blueprint())
        else:
            rec.save(self.path, default_blueprint=run_blueprint(), write_footer=inline_footer)
        return rec

    def _log_static(self, info: dict[str, Any], config_yaml: str, sigma: Sequence[float]) -> None:
        """What does not change in a run: its info and fleet file, each entity's style, the
        UAVs' labels and colours, the density's ellipses."""
        self.rec.log("run/info", rr.AnyValues(**info, phases=PHASE_NAMES), static=True)
        self.rec.log("run/config", rr.TextDocument(config_yaml, media_type="text/markdown"), static=True)
        # Class id = a UAV's row: its label, and its colour for its cell.
        palette = [CELL_PALETTE[i % len(CELL_PALETTE)] for i in range(len(self.ids))]
        self.rec.log(
            "map",
            rr.AnnotationContext([rr.AnnotationInfo(i, uav, palette[i]) for i, uav in enumerate(self.ids)]),
            static=True,
        )
        self.rec.log("map/region", rr.LineStrips2D.from_fields(colors=[REGION_COLOR], radii=[0.8]), static=True)
        self.rec.log("map/cells", rr.LineStrips2D.from_fields(radii=[0.4]), static=True)
        self.rec.log(
            "map/uavs", rr.Points2D.from_fields(colors=[UAV_COLOR], radii=[2.5], show_labels=True), static=True
        )
        self.rec.log("map/targets", rr.Points2D.from_fields(colors=[CENTROID_COLOR], radii=[2.0]), static=True)
        self.rec.log("map/usv", rr.Points2D.from_fields(colors=[USV_COLOR], radii=[4.0], labels=["USV"]), static=True)
        # The density: its 1, 2 and 3 sigma ellipses, carried by the USV (a translation per tick).
        angle = np.linspace(0.0, 2.0 * np.pi, 73)
        ellipses = [np.stack([k * sigma[0] * np.cos(angle), k * sigma[-1] * np.sin(angle)], axis=1) for k in (1, 2, 3)]
        self.rec.log("map/density", rr.LineStrips2D(ellipses, colors=[DENSITY_COLOR], radii=[0.3]), static=True)
        self.rec.log("map/trails", rr.Points2D.from_fields(radii=[0.6]), static=True)
        self.rec.log("fleet/tracking_error", rr.SeriesLines(names=self.ids), static=True)
        self.rec.log("fleet/compute_ms", rr.SeriesLines(names=["tick", "coverage step"]), static=True)
        self.rec.log("fleet/battery", rr.SeriesLines(names=self.ids), static=True)
        self.rec.log("fleet/covering", rr.SeriesLines(names=["covering"]), static=True)
        self.rec.log("fleet/airborne", rr.SeriesLines(names=["airborne"]), static=True)

    def add_tick(self, record: TickRecord) -> None:
        """Called by the control loop: appends, and hands a full buffer over; never writes."""
        self._buffer.t.append(record.t)
        self._buffer.tick.append(self._tick)
        self._buffer.records.append(record)
        self._tick += 1
        self._last_t = record.t
        buf = self._buffer
        if len(buf.records) >= self.flush_every or (
            self.flush_every_s is not None and record.t - self._flushed_t >= self.flush_interval(record.t) - 1e-9
        ):
            self.flush()

    def flush_interval(self, t: float) -> float:
        """Mission seconds per batch at mission time ``t``: ``flush_every_s``, then a sixtieth of
        the mission so far, up to ``max_flush_s`` (a 2-hour run: about 400 batches, not 3600)."""
        assert self.flush_every_s is not None
        if self.max_flush_s is None:
            return self.flush_every_s
        return min(self.max_flush_s, max(self.flush_every_s, t * FLUSH_GROWTH))

    def add_events(self, events: Sequence[Event]) -> None:
        """Events that belong to no tick (what was said while the fleet got ready), written with
        the next batch of ticks, or at close."""
        self._buffer.events.extend(events)

    def flush(self) -> None:
        """Hand the buffered ticks to the writer thread (which sends them and flushes the file)."""
        self._flushed_t = self._last_t  # a batch spans from the last one's end: 100 ticks of 0.02 s are 2 s
        self._hand_over(self.wait_for_writer)

    def _hand_over(self, wait: bool, deadline: float | None = None) -> None:
        """Queue the buffer for the writer. ``wait``: for room, and until it is written (until
        ``deadline``, time.monotonic(), or ``CLOSE_TIMEOUT_S``); else a buffer that finds no room
        is dropped, and counted."""
        buf = self._buffer
        if not buf.records and not buf.events:
            return
        self._buffer = _Buffer()
        if self._writer is None:  # no thread: written here, now
            self._write(buf, catch=Exception)
            return
        if deadline is None:
            deadline = time.monotonic() + CLOSE_TIMEOUT_S
        if wait:
            buf.written = threading.Event()
        try:
            if wait:
                self._queue.put(buf, timeout=max(0.0, deadline - time.monotonic()))
            else:
                self._queue.put_nowait(buf)
        except queue.Full:
            self.dropped_batches += 1
            self.dropped_ticks += len(buf.records)
            return
        if buf.written is not None:  # a writer stuck that long: close() says so
            buf.written.wait(timeout=max(0.0, deadline - time.monotonic()))

    def _write_loop(self) -> None:
        """The writer thread: each queued buffer to columns, to the stream, to the file."""
        while True:
            buf = self._queue.get()
            if buf is None:  # close(): everything before it has been written
                return
            self._write(buf, catch=BaseException)

    def _write(self, buf: _Buffer, catch: type[BaseException]) -> None:
        """One buffer to columns, to the stream, to the file. A failure (of the kinds ``catch``)
        is kept for close(): the loop must not die of it, and later buffers count as unwritten."""
        try:
            if self._error is not None:  # failed once: keep draining, so the loop never blocks
                self._unwritten += len(buf.records)
                return
            self._send(buf)
            self.rec.flush()
        except catch as exc:
            self._error = exc
            self._unwritten += len(buf.records)
        finally:
            if buf.written is not None:
                buf.written.set()

    def _send(self, buf: _Buffer) -> None:
        for event in buf.events:  # said outside a tick (while getting ready)
            self._log_event(event, buf.tick[0] if buf.tick else self._tick)
        if not buf.records:
            return
        records = buf.records
        times = [
            TimeColumn("sim_time", duration=np.array(buf.t)),
            TimeColumn("tick", sequence=buf.tick),
        ]
        rows = len(records)
        # Whole batches at once, not record by record, and concatenated rather than stacked (a
        # quarter of the time): each numpy call on one tick's few rows costs about as much as
        # on a hundred ticks'.
        positions = np.concatenate([r.position for r in records])  # (rows * n, 2)
        target = np.concatenate([r.target for r in records])
        covering = np.concatenate([r.covering for r in records])
        airborne = np.concatenate([r.airborne for r in records])
        command = np.concatenate([r.command for r in records])
        usv = np.concatenate([r.usv for r in records]).reshape(rows, 2)
        error = np.concatenate([r.error for r in records])
        soc = np.concatenate([r.soc for r in records])

        self._send_map(buf, times, positions, target, usv)
        self._send_fleet(records, times, positions, covering, airborne, command, error, soc)
        for row, record in enumerate(records):
            for event in record.events:
                self._log_event(event, buf.tick[row], buf.t[row])

    def _send_map(self, buf: _Buffer, times: list[TimeColumn], positions: Any, target: Any, usv: Any) -> None:
        """The map's entities of a batch: the flood, the cells, the UAVs, their targets, the USV,
        and a few times a second the density and the trails. ``positions`` and ``target``: (rows
        * n, 2), ``usv``: (rows, 2)."""
        rec, records = self.rec, buf.records
        n, rows = len(self.ids), len(records)
        # The rows' offsets, given to every column of n values (or one) a tick: made once.
        each_uav, each_tick = each_row(rows, n), each_row(rows, 1)
        rec.send_columns("map/region", indexes=times, columns=[region_column([r.region for r in records])])
        rec.send_columns(
            "map/cells",
            indexes=times,
            columns=segments_columns(
                [r.cell_a for r in records], [r.cell_b for r in records], [r.cell_owner for r in records]
            ),
        )
        uavs = points_columns(positions, uav_class_ids(rows, n), each_uav)
        rec.send_columns("map/uavs", indexes=times, columns=uavs)
        controlled = np.isfinite(target[:, 0])  # a target: covering, or in transit
        rec.send_columns(
            "map/targets",
            indexes=times,
            columns=points_columns(
                target[controlled],
                np.flatnonzero(controlled) % n,
                row_offsets(np.count_nonzero(controlled.reshape(rows, n), axis=1)),
            ),
        )
        rec.send_columns("map/usv", indexes=times, columns=points_columns(usv, None, each_tick))
        # The density's ellipses and the trails need no more than a few updates a second.
        few = np.flatnonzero(np.asarray(buf.tick) % TRAIL_EVERY == 0)
        if few.size:
            few_times = [
                TimeColumn("sim_time", duration=np.asarray(buf.t)[few]),
                TimeColumn("tick", sequence=np.asarray(buf.tick)[few]),
            ]
            rec.send_columns(
                "map/density",
                indexes=few_times,
                columns=[translations_column(usv[few])],
            )
            # The UAVs' positions again, drawn over the last seconds (the layout's time range): trails.
            trail = positions.reshape(rows, n, 2)[few].reshape(-1, 2)
            rec.send_columns(
                "map/trails",
                indexes=few_times,
                columns=points_columns(trail, uav_class_ids(few.size, n), each_row(few.size, n)),
            )

    def _send_fleet(
        self,
        records: list[TickRecord],
        times: list[TimeColumn],
        positions: Any,
        covering: Any,
        airborne: Any,
        command: Any,
        error: Any,
        soc: Any,
    ) -> None:
        """The fleet's state (plain values, what ``gcs inspect`` reads) and its time series."""
        rec = self.rec
        n, rows = len(self.ids), len(records)
        # The rows' offsets, given to every column of n values (or one) a tick: made once.
        each_uav, each_tick = each_row(rows, n), each_row(rows, 1)
        state = {
            "x": positions[:, 0],
            "y": positions[:, 1],
            "altitude": np.concatenate([r.altitude for r in records]),
            "error": error,
            "covering": covering,
            "airborne": airborne,
            "inside": np.concatenate([r.inside for r in records]),
            "command_speed": np.hypot(command[:, 0], command[:, 1]),
            "mass": np.concatenate([r.mass for r in records]),
            "soc": soc,
            "phase": np.concatenate([r.phase for r in records]).astype(np.int64),
        }
        if records[0].fence_out is not None:  # a fence: how far outside it each UAV is
            state["fence_out"] = np.concatenate([r.fence_out for r in records])
            state["band_out"] = np.concatenate([r.band_out for r in records])
        # Plain values (rr.AnyValues' columns: a descriptor of the name alone), n a tick.
        state_columns = [ArrowColumn(plain_value(name), state_values(value), each_uav) for name, value in state.items()]
        rec.send_columns("fleet/state", indexes=times, columns=state_columns)
        cost = np.array([r.coverage_cost for r in records])
        rec.send_columns("fleet/coverage_cost", indexes=times, columns=[scalars_column(cost, each_tick)])
        covering_count = np.count_nonzero(covering.reshape(rows, n), axis=1).astype(float)
        rec.send_columns("fleet/covering", indexes=times, columns=[scalars_column(covering_count, each_tick)])
        airborne_count = np.count_nonzero(airborne.reshape(rows, n), axis=1).astype(float)
        rec.send_columns("fleet/airborne", indexes=times, columns=[scalars_column(airborne_count, each_tick)])
        rec.send_columns("fleet/battery", indexes=times, columns=[scalars_column(soc, each_uav)])
        timing = np.array([[r.tick_s, r.cvt_s] for r in records]) * 1e3
        rec.send_columns("fleet/compute_ms", indexes=times, columns=[scalars_column(timing, each_row(rows, 2))])
        # One series per UAV on one plot; NaN (a gap) while a UAV is not covering.
        rec.send_columns("fleet/tracking_error", indexes=times, columns=[scalars_column(error, each_uav)])

    def _log_event(self, event: Event, tick: int, t: float | None = None) -> None:
        # rerun's time context is per thread: set here, by whichever thread logs the event.
        rec = self.rec
        rec.set_time("sim_time", duration=event.t if t is None else t)
        rec.set_time("tick", sequence=max(0, tick))
        text = f"t={event.t:.2f}s {event.uav or 'fleet'}: {event.kind}" + (f" ({event.detail})" if event.detail else "")
        level = rr.TextLogLevel.WARN if event.kind in WARN_EVENTS else rr.TextLogLevel.INFO
        rec.log(
            "events",
            rr.TextLog(text, level=level),
            rr.AnyValues(event_t=event.t, event_uav=event.uav, event_kind=event.kind, event_detail=event.detail),
        )

    def drain(self) -> None:
        """Have the writer write what is buffered and queued, and wait for it (at most
        ``CLOSE_TIMEOUT_S``); no more ticks after this. Its failures are for ``close`` to raise."""
        if self._drained:
            return
        self._drained = True
        deadline = time.monotonic() + CLOSE_TIMEOUT_S
        self._hand_over(True, deadline)  # the loop is over: the last buffer waits, it is not dropped
        if self._writer is None:
            return
        with contextlib.suppress(queue.Full):  # a writer stuck for that long: close() says so
            self._queue.put(None, timeout=max(0.0, deadline - time.monotonic()))
        self._writer.join(timeout=max(0.0, deadline - time.monotonic()))

    def close(self, end: dict[str, Any]) -> None:
        """Write what is buffered and queued (``drain``), the end-of-run values (with
        ``dropped_ticks``) and the file's footer. Raises ``RecordingWriteError`` if the writer
        failed (or did not finish), after writing the end where it still can."""
        if self._closed:
            return
        self._closed = True
        self.drain()
        if self._writer is not None and self._writer.is_alive():  # still the writer's: leave the file as it is
            raise RecordingWriteError(
                f"{self.path}: the recording's writer did not finish within {CLOSE_TIMEOUT_S:.0f} s;"
                " the file ends at its last flush, without run/end"
            )
        # The writer has flushed (blocking) all it sent: what this thread sends now comes after it.
        try:
            if self.dropped_ticks:
                self.dropped_event = Event(
                    self._last_t,
                    "",
                    "recording_dropped",
                    f"{self.dropped_ticks} ticks in {self.dropped_batches} batches not recorded:"
                    " the writer fell behind, and the control loop does not wait for it",
                )
                self._log_event(self.dropped_event, self._tick - 1)
            self.rec.log("run/end", rr.AnyValues(**end, dropped_ticks=self.dropped_ticks), static=True)
            self.rec.flush()
            self.rec.disconnect()
        except Exception as exc:
            if self._error is None:
                raise RecordingWriteError(f"{self.path}: could not finish the recording: {exc}") from exc
        else:
            if not self.inline_footer:
                self.footer_warning = add_footer(self.path)
        if self._error is not None:
            raise RecordingWriteError(
                f"{self.path}: the recording's writer failed ({type(self._error).__name__}: {self._error});"
                f" {self._unwritten} ticks not written"
            ) from self._error
