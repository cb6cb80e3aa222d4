"""The rerun recording of a run: written tick by tick, and read back by ``gcs inspect``.

Writing: the control loop only appends each tick to a buffer; every ``flush_every`` ticks the
full buffer is handed to one writer thread (a bounded queue), which builds the columns, sends them
(``send_columns``) and flushes them to the file, so that even a ``kill -9`` leaves a recording
readable up to its last flush. A loop paced by the wall clock (MAVLink) never waits for it: when
the writer falls so far behind that the queue is full, a batch is dropped whole and counted
(``run/end`` dropped_ticks), since the vehicles come before the record. In simulated time (the
mock) the loop writes each batch itself instead, and goes on when it is written.

Per tick it holds the region polygon, the Voronoi cells, the targets, the UAVs and the USV on the
map; per-UAV tracking errors as time series; the fleet's state as plain values
(``fleet/state``, float64, what ``gcs inspect`` recomputes the summary from); and the events.

Timelines: ``sim_time`` (mission seconds) and ``tick``.
"""

from __future__ import annotations

import contextlib
import functools
import os
import queue
import subprocess
import sys
import tempfile
import threading
import time
import uuid
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

os.environ.setdefault("RERUN_ANALYTICS", "0")  # no telemetry from a flight tool

import numpy as np
import pyarrow as pa
import rerun as rr
import shapely
from numpy.typing import NDArray
from shapely.geometry.base import BaseGeometry

from gcs.battery import Phase
from gcs.coverage.voronoi import Outline, Region, as_geometry
from gcs.fleet import Event, TickRecord

APPLICATION_ID = "gcs"
PHASE_NAMES = [phase.label for phase in Phase]  # fleet/state "phase" holds indices into this
_STRIP_TYPE = rr.components.LineStrip2DBatch._ARROW_DATATYPE
_POSITION_TYPE = rr.components.Position2DBatch._ARROW_DATATYPE
_CLASS_ID_TYPE = rr.components.ClassIdBatch._ARROW_DATATYPE
_TRANSLATION_TYPE = rr.components.Translation3DBatch._ARROW_DATATYPE
# The descriptors the writer's columns carry, made once.
_STRIPS = rr.LineStrips2D.descriptor_strips()
_STRIP_CLASS_IDS = rr.LineStrips2D.descriptor_class_ids()
_POSITIONS = rr.Points2D.descriptor_positions()
_POINT_CLASS_IDS = rr.Points2D.descriptor_class_ids()
_TRANSLATION = rr.Transform3D.descriptor_translation()
_SCALARS = rr.Scalars.descriptor_scalars()


@functools.cache  # the same dozen names every batch
def _plain_value(name: str) -> Any:
    """The descriptor rr.AnyValues gives a value called ``name``."""
    return rr.ComponentDescriptor(name)


def _arrow(values: NDArray[Any], arrow_type: pa.DataType) -> pa.Array:
    """``values`` (a numpy array of ``arrow_type``'s width) as an arrow array in arrow's own
    memory: a copy. ``pa.array`` shares the numpy array's memory instead, and letting go of it
    then takes the GIL: rerun's file writer lets go of a batch's arrays once it has written them,
    and so waited for the control loop's GIL hundreds of times a run (the paper's case: the
    loop's thread gave way 329 times, now 78; its send and flush took 0.053 ms a tick, now
    0.041; docs/performance.md)."""
    flat = np.ascontiguousarray(values).reshape(-1)
    memory = pa.allocate_buffer(flat.nbytes)
    np.frombuffer(memory, dtype=flat.dtype)[:] = flat
    return pa.Array.from_buffers(arrow_type, flat.size, [None, memory])


_F32, _F64, _I32, _I64, _U16 = pa.float32(), pa.float64(), pa.int32(), pa.int64(), pa.uint16()
_NANOSECONDS = pa.duration("ns")


def _values(values: NDArray[Any]) -> pa.Array:
    """A fleet/state column's values in arrow's memory: float64, int64, or bool (which arrow packs
    into bits, in memory of its own)."""
    if values.dtype == np.bool_:
        return pa.array(values)
    return _arrow(values, _F64 if values.dtype == np.float64 else _I64)


class _TimeColumn:
    """A timeline's column as ``rr.TimeColumn`` makes it (rerun's TimeColumnLike protocol), in
    arrow's memory: ``sim_time`` a duration (seconds to whole nanoseconds, as rerun truncates
    them), ``tick`` a sequence."""

    def __init__(self, timeline: str, *, duration: NDArray[np.float64] | None = None, sequence: Any = None) -> None:
        self.timeline = timeline
        if duration is not None:
            nanoseconds = (np.asarray(duration, dtype=np.float64) * 1e9).astype("timedelta64[ns]")
            self.times = _arrow(nanoseconds.view(np.int64), _NANOSECONDS)
        else:
            self.times = _arrow(np.asarray(sequence, dtype=np.int64), _I64)

    def timeline_name(self) -> str:
        return self.timeline

    def as_arrow_array(self) -> pa.Array:
        return self.times


class _ArrowBatch:
    """A component batch that is already an arrow array (rerun's ComponentBatchLike protocol)."""

    def __init__(self, array: pa.Array) -> None:
        self._array = array

    def as_arrow_array(self) -> pa.Array:
        return self._array


class _ArrowColumn(rr.ComponentColumn):
    """A component column straight from arrow arrays (skipping rerun's per-value conversion):
    its values, and the offsets of its rows (_rows, _each: shared by the batch's columns, in
    arrow's memory). rerun's own takes numpy offsets and converts them (sharing their memory:
    see _arrow) for each column."""

    def __init__(self, descriptor: Any, values: pa.Array, rows: pa.Array) -> None:  # its own state: no numpy offsets
        self.descriptor = descriptor
        self.component_batch = _ArrowBatch(values)
        self._rows = rows

    def component_descriptor(self) -> Any:
        return self.descriptor

    def as_arrow_array(self) -> pa.Array:
        return pa.ListArray.from_arrays(self._rows, self.component_batch.as_arrow_array())


def ring_strips(geometries: Sequence[BaseGeometry]) -> tuple[NDArray[np.float32], NDArray[np.int32], NDArray[np.intp]]:
    """All polygon rings of ``geometries`` as line strips: flat xy, strip offsets, owner index."""
    geoms = np.asarray(geometries, dtype=object)
    if geoms.size == 0:
        return np.zeros((0, 2), np.float32), np.zeros(1, np.int32), np.zeros(0, np.intp)
    parts, part_owner = shapely.get_parts(geoms, return_index=True)
    is_polygon = shapely.get_type_id(parts) == shapely.GeometryType.POLYGON
    parts, part_owner = parts[is_polygon], part_owner[is_polygon]
    rings, ring_part = shapely.get_rings(parts, return_index=True)
    coords, coord_ring = shapely.get_coordinates(rings, return_index=True)
    counts = np.bincount(coord_ring, minlength=rings.size)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
    return coords.astype(np.float32), offsets, part_owner[ring_part]


def _rows(lengths: NDArray[np.intp]) -> pa.Array:
    """The offsets of a batch's rows (a leading 0, then the running total of ``lengths``): made
    once and given to every column of the batch."""
    offsets = np.zeros(lengths.shape[0] + 1, dtype=np.int32)
    np.cumsum(lengths, out=offsets[1:])
    return _arrow(offsets, _I32)


@functools.lru_cache(maxsize=256)  # the same few every batch (arrow arrays do not change)
def _each(rows: int, per_row: int) -> pa.Array:
    """The offsets of ``rows`` rows of ``per_row`` values each."""
    return _arrow(np.arange(0, rows * per_row + 1, per_row, dtype=np.int32), _I32)


@functools.lru_cache(maxsize=256)
def _uav_ids(rows: int, n: int) -> pa.Array:
    """Class ids 0 .. n - 1 (the UAVs' rows), ``rows`` times over."""
    return _arrow(np.tile(np.arange(n, dtype=np.uint16), rows), _CLASS_ID_TYPE)


def _strips(coords: NDArray[np.float32], offsets: NDArray[np.int32], rows: pa.Array) -> rr.ComponentColumn:
    """A LineStrips2D column: strip k is ``coords[offsets[k]:offsets[k + 1]]``; row r holds the
    strips ``rows[r]`` to ``rows[r + 1]``."""
    values = pa.FixedSizeListArray.from_arrays(_arrow(coords, _F32), type=_STRIP_TYPE.value_type)
    strips = pa.ListArray.from_arrays(_arrow(offsets, _I32), values, type=_STRIP_TYPE)
    return _ArrowColumn(_STRIPS, strips, rows)


def points_columns(
    xy: NDArray[np.float64], class_ids: NDArray[np.intp] | pa.Array | None, rows: pa.Array
) -> list[rr.ComponentColumn]:
    """Points2D columns: positions (and class ids: numpy, or arrow as sent), row r the points
    ``rows[r]`` to ``rows[r + 1]``."""
    values = _arrow(np.asarray(xy, dtype=np.float32), _F32)
    positions = pa.FixedSizeListArray.from_arrays(values, type=_POSITION_TYPE)
    columns = [_ArrowColumn(_POSITIONS, positions, rows)]
    if class_ids is not None:
        ids = class_ids if isinstance(class_ids, pa.Array) else _arrow(np.asarray(class_ids, np.uint16), _CLASS_ID_TYPE)
        columns.append(_ArrowColumn(_POINT_CLASS_IDS, ids, rows))
    return columns


def translations_column(xy: NDArray[np.float64]) -> rr.ComponentColumn:
    """A Transform3D translation column, one (x, y, 0) per row: as ``rr.Transform3D.columns``
    makes it, in an eighth of the time."""
    xyz = np.zeros((xy.shape[0], 3), np.float32)
    xyz[:, :2] = xy
    translations = pa.FixedSizeListArray.from_arrays(_arrow(xyz, _F32), type=_TRANSLATION_TYPE)
    return _ArrowColumn(_TRANSLATION, translations, _each(xy.shape[0], 1))


def scalars_column(values: NDArray[np.float64], rows: pa.Array) -> rr.ComponentColumn:
    """A Scalars column: ``values`` flat, row r (a tick) the values ``rows[r]`` to ``rows[r + 1]``
    (one series each)."""
    return _ArrowColumn(_SCALARS, _arrow(np.asarray(values, dtype=np.float64), _F64), rows)


def segments_columns(
    starts: Sequence[NDArray[np.float64]], ends: Sequence[NDArray[np.float64]], owners: Sequence[NDArray[np.intp]]
) -> list[rr.ComponentColumn]:
    """LineStrips2D columns: for each row (tick) its segments a -> b as 2-point strips, each with
    the class id of its owner (so that a cell is drawn in its UAV's colour)."""
    counts = np.fromiter(map(len, starts), dtype=np.intp, count=len(starts))
    total = int(counts.sum())
    coords = np.empty((total, 2, 2), np.float32)  # segment k: its a, then its b
    if total:
        coords[:, 0] = np.concatenate(starts)
        coords[:, 1] = np.concatenate(ends)
    offsets = np.arange(0, 2 * total + 1, 2, dtype=np.int32)
    ids = _arrow(np.concatenate(owners).astype(np.uint16) if total else np.zeros(0, np.uint16), _CLASS_ID_TYPE)
    rows = _rows(counts)
    return [_strips(coords.reshape(-1, 2), offsets, rows), _ArrowColumn(_STRIP_CLASS_IDS, ids, rows)]


def region_column(regions: Sequence[Region]) -> rr.ComponentColumn:
    """The map/region column: each tick's rings. Outlines given by the vertices of their one
    ring (a moving flood's, gcs.coverage.region) give them straight, closed as their polygon's
    ring is, without building the polygon (which cost the writer a fifth of its time)."""
    rings = [r.vertices if isinstance(r, Outline) else None for r in regions]
    if not rings or any(ring is None for ring in rings) or len({ring.shape for ring in rings}) != 1:
        return strips_column([[as_geometry(r)] for r in regions])
    vertices = rings[0].shape[0]
    closed = np.empty((len(rings), vertices + 1, 2), np.float32)
    closed[:, :vertices] = np.concatenate(rings).reshape(len(rings), vertices, 2)
    closed[:, vertices] = closed[:, 0]
    return _strips(closed.reshape(-1, 2), _each(len(rings), vertices + 1), _each(len(rings), 1))


def strips_column(rows: Sequence[Sequence[BaseGeometry]]) -> rr.ComponentColumn:
    """A LineStrips2D column with, for each row (tick), every ring of that row's geometries."""
    flat: list[BaseGeometry] = []
    row_of_geom: list[int] = []
    for row, geoms in enumerate(rows):
        flat.extend(geoms)
        row_of_geom.extend([row] * len(geoms))
    coords, offsets, owner = ring_strips(flat)
    row_of_strip = np.asarray(row_of_geom, dtype=np.intp)[owner] if owner.size else owner
    return _strips(coords, offsets, _rows(np.bincount(row_of_strip, minlength=len(rows))))


TRAIL_S = 10.0  # seconds of each UAV's past positions the map shows
TRAIL_EVERY = 5  # ticks between two trail points (and two moves of the density's ellipses)


def run_blueprint() -> Any:
    """The layout every recording opens with: the map on the left (region, cells, density,
    UAVs with their trails, centroids, USV), and on the right the tracking errors, how many
    UAVs cover, their states of charge, and the events."""
    import rerun.blueprint as rrb

    trail = rrb.VisibleTimeRange(
        "sim_time",
        start=rrb.TimeRangeBoundary.cursor_relative(seconds=-TRAIL_S),
        end=rrb.TimeRangeBoundary.cursor_relative(),
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(
                origin="map", name="Map (m, ENU)", overrides={"map/trails": [rrb.VisibleTimeRanges(trail)]}
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="fleet/tracking_error", name="Tracking error |p - c| (m)"),
                rrb.TimeSeriesView(
                    origin="fleet", contents=["fleet/covering", "fleet/airborne"], name="UAVs covering, airborne"
                ),
                rrb.TimeSeriesView(origin="fleet/battery", name="State of charge"),
                rrb.TextLogView(origin="events", name="Events"),
                row_shares=[3, 1.5, 2, 2],
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="sim_time"),
        collapse_panels=True,
    )


# Colours: UAVs black, centroids red, the USV blue, the region blue (the paper's Fig. 3).
UAV_COLOR = (20, 20, 20)
CENTROID_COLOR = (220, 30, 30)
USV_COLOR = (30, 90, 220)
REGION_COLOR = (40, 110, 230)
DENSITY_COLOR = (120, 160, 230)
CELL_PALETTE = [  # one colour per UAV's cell (tab10)
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
]


WARN_EVENTS = (
    "region_repaired",
    "lost",
    "late_ticks",
    "recording_dropped",
    "latency",
    "restarted",
    "grounded",
    "telemetry_rejected",
)  # shown as warnings in the log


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
        # Ticks arrive as whole columns every flush, so the batcher has nothing to gather: it only
        # woke up every few milliseconds and took CPU from the control loop.
        self.rec = rr.RecordingStream(
            APPLICATION_ID, recording_id=str(uuid.uuid4()), batcher_config=rr.ChunkBatcherConfig.NEVER()
        )
        if viewer:  # the file and a live viewer, both
            rr.spawn(connect=False, default_blueprint=run_blueprint(), recording=self.rec)
            sink = rr.FileSink(str(self.path), write_footer=inline_footer)
            self.rec.set_sinks(sink, rr.GrpcSink(), default_blueprint=run_blueprint())
        else:
            self.rec.save(self.path, default_blueprint=run_blueprint(), write_footer=inline_footer)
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
        # Blocking: all of this thread's data is in the file before the writer thread starts.
        self.rec.flush()
        self._writer: threading.Thread | None = None
        if not wait_for_writer:
            self._writer = threading.Thread(target=self._write_loop, name="gcs-recorder", daemon=True)
            self._writer.start()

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
        rec, records = self.rec, buf.records
        times = [
            _TimeColumn("sim_time", duration=np.array(buf.t)),
            _TimeColumn("tick", sequence=buf.tick),
        ]
        n = len(self.ids)
        rows = len(records)
        each_uav = _each(rows, n)  # the rows' offsets, given to every column of n values a tick
        each_tick = _each(rows, 1)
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

        rec.send_columns("map/region", indexes=times, columns=[region_column([r.region for r in records])])
        rec.send_columns(
            "map/cells",
            indexes=times,
            columns=segments_columns(
                [r.cell_a for r in records], [r.cell_b for r in records], [r.cell_owner for r in records]
            ),
        )
        uavs = points_columns(positions, _uav_ids(rows, n), each_uav)
        rec.send_columns("map/uavs", indexes=times, columns=uavs)
        controlled = np.isfinite(target[:, 0])  # a target: covering, or in transit
        rec.send_columns(
            "map/targets",
            indexes=times,
            columns=points_columns(
                target[controlled],
                np.flatnonzero(controlled) % n,
                _rows(np.count_nonzero(controlled.reshape(rows, n), axis=1)),
            ),
        )
        rec.send_columns("map/usv", indexes=times, columns=points_columns(usv, None, each_tick))
        # The density's ellipses and the trails need no more than a few updates a second.
        few = np.flatnonzero(np.asarray(buf.tick) % TRAIL_EVERY == 0)
        if few.size:
            few_times = [
                _TimeColumn("sim_time", duration=np.asarray(buf.t)[few]),
                _TimeColumn("tick", sequence=np.asarray(buf.tick)[few]),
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
                columns=points_columns(trail, _uav_ids(few.size, n), _each(few.size, n)),
            )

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
        state_columns = [_ArrowColumn(_plain_value(name), _values(value), each_uav) for name, value in state.items()]
        rec.send_columns("fleet/state", indexes=times, columns=state_columns)
        cost = np.array([r.coverage_cost for r in records])
        rec.send_columns("fleet/coverage_cost", indexes=times, columns=[scalars_column(cost, each_tick)])
        covering_count = np.count_nonzero(covering.reshape(rows, n), axis=1).astype(float)
        rec.send_columns("fleet/covering", indexes=times, columns=[scalars_column(covering_count, each_tick)])
        airborne_count = np.count_nonzero(airborne.reshape(rows, n), axis=1).astype(float)
        rec.send_columns("fleet/airborne", indexes=times, columns=[scalars_column(airborne_count, each_tick)])
        rec.send_columns("fleet/battery", indexes=times, columns=[scalars_column(soc, each_uav)])
        timing = np.array([[r.tick_s, r.cvt_s] for r in records]) * 1e3
        rec.send_columns("fleet/compute_ms", indexes=times, columns=[scalars_column(timing, _each(rows, 2))])
        # One series per UAV on one plot; NaN (a gap) while a UAV is not covering.
        rec.send_columns("fleet/tracking_error", indexes=times, columns=[scalars_column(error, each_uav)])
        for row, record in enumerate(records):
            for event in record.events:
                self._log_event(event, buf.tick[row], buf.t[row])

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


# ---------------------------------------------------------------------------------------------
# Reading back


class RecordingError(Exception):
    """The file is not a gcs recording, or cannot be read at all."""


@dataclass
class RecordedRun:
    info: dict[str, Any]
    end: dict[str, Any]
    t: NDArray[np.float64]  # (ticks,)
    state: dict[str, NDArray[Any]]  # each (ticks, n)
    coverage_cost: NDArray[np.float64]  # (ticks,)
    events: list[Event]
    wall_span_s: float  # wall-clock span of the log, for runs that never wrote their end
    config: str = ""  # the effective fleet file (run/config), YAML


def _first(values: pa.Array) -> Any:
    item = values[0].as_py()
    if isinstance(item, list) and len(item) == 1:
        return item[0]
    return item


def _durations_s(column: pa.Array) -> NDArray[np.float64]:
    return column.cast(pa.int64()).to_numpy(zero_copy_only=False) / 1e9


def _stream_chunks(path: Path) -> Iterator[Any]:
    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no footer" is expected of an interrupted recording
        try:
            stream = RrdReader(path).stream()
        except (RuntimeError, ValueError) as first_error:
            stream = None
            repaired = _repair_copy(path, first_error)
        if stream is not None:
            yield from stream
            return
        try:
            yield from RrdReader(repaired).stream()
        except (RuntimeError, ValueError) as error:
            raise RecordingError(f"{path}: not a readable rerun recording ({error})") from None
        finally:
            repaired.unlink(missing_ok=True)


def _rerun_cli(args: Sequence[str], timeout_s: float) -> subprocess.CompletedProcess[str]:
    """rerun's own command line (the binary of the ``rerun-cli`` package, without importing rerun)."""
    cmd = [sys.executable, "-m", "rerun_cli", *args]
    env = dict(os.environ, RERUN_ANALYTICS="0", RUST_LOG="error")
    return subprocess.run(
        cmd, capture_output=True, text=True, env=env, timeout=timeout_s, check=False, stdin=subprocess.DEVNULL
    )


def add_footer(path: Path) -> str | None:
    """Give a recording written without a footer its footer (the manifest of its chunks, for
    random access): ``rerun rrd merge`` into a copy, which replaces the file. None when done,
    else why not (the file is left as it was: whole, readable, without a footer).

    Why afterwards: rerun's file sink keeps every chunk's manifest entry in memory until the file
    is closed, so a recording written with its footer grows the process by a few KB per chunk
    for as long as the run lasts (docs/reliability.md, the soak); this takes them in a child
    process, for the few seconds it lasts, at the end.
    """
    tmp = path.with_name(f".{path.name}.footer.rrd")
    timeout_s = 60.0 + path.stat().st_size / 2**20  # about 25 MB/s measured; generous
    try:
        proc = _rerun_cli(["rrd", "merge", "-o", str(tmp), str(path)], timeout_s)
        if proc.returncode != 0 or not tmp.is_file() or tmp.stat().st_size == 0:
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or [f"exit {proc.returncode}"]
            return f"rerun rrd merge failed: {tail[0]}"
        os.replace(tmp, path)
        return None
    except (OSError, subprocess.SubprocessError) as exc:
        return f"{type(exc).__name__}: {exc}"
    finally:
        tmp.unlink(missing_ok=True)


def _repair_copy(path: Path, error: Exception) -> Path:
    """A readable copy of a recording whose tail was cut mid-message (the writer was killed).

    rerun's own ``rrd merge --continue-on-error`` keeps every complete message.
    """
    fd, name = tempfile.mkstemp(suffix=".rrd")
    os.close(fd)
    out = Path(name)
    proc = _rerun_cli(["rrd", "merge", "--continue-on-error", "-o", str(out), str(path)], 600.0)
    if proc.returncode != 0 or out.stat().st_size == 0:
        out.unlink(missing_ok=True)
        raise RecordingError(f"{path}: not a readable rerun recording ({error})")
    return out


def _event_field(batch: pa.RecordBatch, name: str) -> list[Any]:
    if name not in batch.schema.names:
        return [""] * batch.num_rows
    return [value[0] if value else "" for value in batch.column(name).to_pylist()]


def read_run(path: str | Path) -> RecordedRun:
    """Everything ``gcs inspect`` needs, from the recording alone, with rerun's reader."""
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"{path}: no such file")
    info: dict[str, Any] = {}
    end: dict[str, Any] = {}
    state_parts: dict[str, list[tuple[NDArray[np.int64], Any]]] = {}
    cost_t: list[NDArray[np.float64]] = []
    cost_v: list[NDArray[np.float64]] = []
    state_t: dict[int, float] = {}  # tick -> sim_time
    events: list[tuple[float, Event]] = []
    log_times: list[int] = []
    config = ""
    for chunk in _stream_chunks(path):
        entity = chunk.entity_path
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "log_time" in names:
            lt = batch.column("log_time").cast(pa.int64()).to_numpy(zero_copy_only=False)
            if lt.size:
                log_times += [int(lt.min()), int(lt.max())]
        if entity == "/run/info":
            info = {name: _first(batch.column(name)) for name in names if not name.startswith("rerun.")}
        elif entity == "/run/config":
            text = batch.column("TextDocument:text")[0].as_py()
            config = text[0] if isinstance(text, list) else str(text)
        elif entity == "/run/end":
            end = {name: _first(batch.column(name)) for name in names if not name.startswith("rerun.")}
        elif entity == "/fleet/state":
            # Each component with its chunk's ticks: rerun's tools may split them across chunks.
            ticks = batch.column("tick").cast(pa.int64()).to_numpy(zero_copy_only=False)
            sim_t = _durations_s(batch.column("sim_time"))
            for tick, x in zip(ticks.tolist(), sim_t.tolist(), strict=True):
                state_t[tick] = x
            for name in names:
                if name.startswith("rerun.") or name in ("sim_time", "tick", "log_time"):
                    continue
                state_parts.setdefault(name, []).append((ticks, batch.column(name)))
        elif entity == "/fleet/coverage_cost":
            cost_t.append(_durations_s(batch.column("sim_time")))
            cost_v.append(batch.column("Scalars:scalars").flatten().to_numpy(zero_copy_only=False))
        elif entity == "/events":
            # Each value is a one-item list; rerun leaves out a component that was an empty string.
            fields = {
                name: _event_field(batch, name) for name in ("event_t", "event_uav", "event_kind", "event_detail")
            }
            for row in range(batch.num_rows):
                ev = Event(
                    float(fields["event_t"][row]),
                    *(str(fields[k][row]) for k in ("event_uav", "event_kind", "event_detail")),
                )
                events.append((ev.t, ev))
    if not info:
        raise RecordingError(f"{path}: not a gcs run recording (no run/info)")

    n = len(info["uavs"])
    # The ticks every component has (all of them, unless a kill cut a batch), in order.
    common = set(state_t)
    for parts in state_parts.values():
        common &= set(np.concatenate([ticks for ticks, _ in parts]).tolist())
    tick_order = np.array(sorted(common), dtype=np.int64)
    t_sorted = np.array([state_t[k] for k in tick_order.tolist()], dtype=float)
    state: dict[str, NDArray[Any]] = {}
    for name, parts in state_parts.items():
        ticks = np.concatenate([ticks for ticks, _ in parts])
        rows = np.concatenate([c.flatten().to_numpy(zero_copy_only=False) for _, c in parts]).reshape(-1, n)
        last = {tick: i for i, tick in enumerate(ticks.tolist())}  # a tick written twice: its last row
        state[name] = rows[np.array([last[k] for k in tick_order.tolist()], dtype=np.intp)]
    if not state_t:  # stopped before the mission's first tick: a run of no tick, its events kept
        names = ("x", "y", "altitude", "error", "covering", "airborne", "inside", "command_speed", "mass", "soc")
        state = {name: np.zeros((0, n)) for name in (*names, "phase")}
    ct = np.concatenate(cost_t) if cost_t else np.zeros(0)
    cv = np.concatenate(cost_v) if cost_v else np.zeros(0)
    cost = np.zeros(t_sorted.size)
    if ct.size:
        lookup = dict(zip(ct.tolist(), cv.tolist(), strict=True))
        cost = np.array([lookup.get(x, 0.0) for x in t_sorted.tolist()])
    span = (max(log_times) - min(log_times)) / 1e9 if log_times else 0.0
    return RecordedRun(
        info=info,
        end=end,
        t=t_sorted,
        state=state,
        coverage_cost=cost,
        events=[ev for _, ev in sorted(events, key=lambda item: item[0])],
        wall_span_s=span,
        config=config,
    )


@dataclass
class MapFrame:
    """What the map showed at one tick: region rings, cell segments (with owner rows), UAV
    positions, targets (with their UAV rows) and the USV."""

    t: float
    region: list[NDArray[np.float64]] = field(default_factory=list)
    cells: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2, 2)))
    cell_owner: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, np.intp))
    uavs: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    targets: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    target_owner: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, np.intp))
    usv: NDArray[np.float64] = field(default_factory=lambda: np.full(2, np.nan))


def read_maps(path: str | Path, times: Sequence[float], run: RecordedRun | None = None) -> list[MapFrame]:
    """The map at the recorded ticks nearest to each of ``times`` (one frame each, in order);
    ``run``: the same file's ``read_run``, if already read."""
    run_t = (run or read_run(path)).t
    picked = [float(run_t[np.argmin(np.abs(run_t - t))]) for t in times]
    wanted = {round(t, 6): MapFrame(t) for t in picked}
    for chunk in _stream_chunks(Path(path)):
        entity = chunk.entity_path
        if not entity.startswith("/map/"):
            continue
        batch = chunk.to_record_batch()
        if "sim_time" not in batch.schema.names:
            continue
        t = _durations_s(batch.column("sim_time"))
        rows = [(r, wanted[round(float(x), 6)]) for r, x in enumerate(t) if round(float(x), 6) in wanted]
        if not rows:
            continue
        columns = {name.split(":")[-1]: batch.column(name) for name in batch.schema.names if ":" in name}
        # A component at a time: rerun's own tools (``rrd optimize``) may put one entity's
        # components in different chunks.
        strips, class_ids, positions = (columns.get(k) for k in ("strips", "class_ids", "positions"))
        for row, frame in rows:
            if entity == "/map/region" and strips is not None:
                frame.region = [np.asarray(s, dtype=float) for s in strips[row].as_py() or []]
            elif entity == "/map/cells":
                if strips is not None:
                    frame.cells = np.asarray(strips[row].as_py() or [], dtype=float).reshape(-1, 2, 2)
                if class_ids is not None:
                    frame.cell_owner = np.asarray(class_ids[row].as_py() or [], dtype=np.intp)
            elif entity in ("/map/uavs", "/map/targets", "/map/usv"):
                if entity == "/map/targets" and class_ids is not None:
                    frame.target_owner = np.asarray(class_ids[row].as_py() or [], dtype=np.intp)
                if positions is None:
                    continue
                xy = np.asarray(positions[row].as_py() or [], dtype=float).reshape(-1, 2)
                if entity == "/map/uavs":
                    frame.uavs = xy
                elif entity == "/map/targets":
                    frame.targets = xy
                else:
                    frame.usv = xy[0] if xy.size else frame.usv
    return [wanted[round(t, 6)] for t in picked]
