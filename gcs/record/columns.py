"""Arrow columns for rerun's ``send_columns``, built straight in arrow's own memory.

A batch of ticks is sent as whole columns: positions, line strips, scalars, plain values, with
the offsets of their rows made once per batch and shared. Built here rather than by rerun's own
archetype helpers, which convert value by value and share numpy's memory (see ``arrow_copy``).
Pure data plumbing: arrays in, arrow arrays out; nothing is written here.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import numpy as np
import pyarrow as pa
import rerun as rr
import shapely
from numpy.typing import NDArray
from shapely.geometry.base import BaseGeometry

from gcs.coverage.voronoi import Outline, Region, as_geometry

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
def plain_value(name: str) -> Any:
    """The descriptor rr.AnyValues gives a value called ``name``."""
    return rr.ComponentDescriptor(name)


def arrow_copy(values: NDArray[Any], arrow_type: pa.DataType) -> pa.Array:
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


def state_values(values: NDArray[Any]) -> pa.Array:
    """A fleet/state column's values in arrow's memory: float64, int64, or bool (which arrow packs
    into bits, in memory of its own)."""
    if values.dtype == np.bool_:
        return pa.array(values)
    return arrow_copy(values, _F64 if values.dtype == np.float64 else _I64)


class TimeColumn:
    """A timeline's column as ``rr.TimeColumn`` makes it (rerun's TimeColumnLike protocol), in
    arrow's memory: ``sim_time`` a duration (seconds to whole nanoseconds, as rerun truncates
    them), ``tick`` a sequence."""

    def __init__(self, timeline: str, *, duration: NDArray[np.float64] | None = None, sequence: Any = None) -> None:
        self.timeline = timeline
        if duration is not None:
            nanoseconds = (np.asarray(duration, dtype=np.float64) * 1e9).astype("timedelta64[ns]")
            self.times = arrow_copy(nanoseconds.view(np.int64), _NANOSECONDS)
        else:
            self.times = arrow_copy(np.asarray(sequence, dtype=np.int64), _I64)

    def timeline_name(self) -> str:
        return self.timeline

    def as_arrow_array(self) -> pa.Array:
        return self.times


class ArrowBatch:
    """A component batch that is already an arrow array (rerun's ComponentBatchLike protocol)."""

    def __init__(self, array: pa.Array) -> None:
        self._array = array

    def as_arrow_array(self) -> pa.Array:
        return self._array


class ArrowColumn(rr.ComponentColumn):
    """A component column straight from arrow arrays (skipping rerun's per-value conversion):
    its values, and the offsets of its rows (row_offsets, each_row: shared by the batch's columns, in
    arrow's memory). rerun's own takes numpy offsets and converts them (sharing their memory:
    see arrow_copy) for each column."""

    def __init__(self, descriptor: Any, values: pa.Array, rows: pa.Array) -> None:  # its own state: no numpy offsets
        self.descriptor = descriptor
        self.component_batch = ArrowBatch(values)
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


def row_offsets(lengths: NDArray[np.intp]) -> pa.Array:
    """The offsets of a batch's rows (a leading 0, then the running total of ``lengths``): made
    once and given to every column of the batch."""
    offsets = np.zeros(lengths.shape[0] + 1, dtype=np.int32)
    np.cumsum(lengths, out=offsets[1:])
    return arrow_copy(offsets, _I32)


@functools.lru_cache(maxsize=256)  # the same few every batch (arrow arrays do not change)
def each_row(rows: int, per_row: int) -> pa.Array:
    """The offsets of ``rows`` rows of ``per_row`` values each."""
    return arrow_copy(np.arange(0, rows * per_row + 1, per_row, dtype=np.int32), _I32)


@functools.lru_cache(maxsize=256)
def uav_class_ids(rows: int, n: int) -> pa.Array:
    """Class ids 0 .. n - 1 (the UAVs' rows), ``rows`` times over."""
    return arrow_copy(np.tile(np.arange(n, dtype=np.uint16), rows), _CLASS_ID_TYPE)


def line_strips(coords: NDArray[np.float32], offsets: NDArray[np.int32], rows: pa.Array) -> rr.ComponentColumn:
    """A LineStrips2D column: strip k is ``coords[offsets[k]:offsets[k + 1]]``; row r holds the
    strips ``rows[r]`` to ``rows[r + 1]``."""
    values = pa.FixedSizeListArray.from_arrays(arrow_copy(coords, _F32), type=_STRIP_TYPE.value_type)
    strips = pa.ListArray.from_arrays(arrow_copy(offsets, _I32), values, type=_STRIP_TYPE)
    return ArrowColumn(_STRIPS, strips, rows)


def points_columns(
    xy: NDArray[np.float64], class_ids: NDArray[np.intp] | pa.Array | None, rows: pa.Array
) -> list[rr.ComponentColumn]:
    """Points2D columns: positions (and class ids: numpy, or arrow as sent), row r the points
    ``rows[r]`` to ``rows[r + 1]``."""
    values = arrow_copy(np.asarray(xy, dtype=np.float32), _F32)
    positions = pa.FixedSizeListArray.from_arrays(values, type=_POSITION_TYPE)
    columns = [ArrowColumn(_POSITIONS, positions, rows)]
    if class_ids is not None:
        ids = (
            class_ids
            if isinstance(class_ids, pa.Array)
            else arrow_copy(np.asarray(class_ids, np.uint16), _CLASS_ID_TYPE)
        )
        columns.append(ArrowColumn(_POINT_CLASS_IDS, ids, rows))
    return columns


def translations_column(xy: NDArray[np.float64]) -> rr.ComponentColumn:
    """A Transform3D translation column, one (x, y, 0) per row: as ``rr.Transform3D.columns``
    makes it, in an eighth of the time."""
    xyz = np.zeros((xy.shape[0], 3), np.float32)
    xyz[:, :2] = xy
    translations = pa.FixedSizeListArray.from_arrays(arrow_copy(xyz, _F32), type=_TRANSLATION_TYPE)
    return ArrowColumn(_TRANSLATION, translations, each_row(xy.shape[0], 1))


def scalars_column(values: NDArray[np.float64], rows: pa.Array) -> rr.ComponentColumn:
    """A Scalars column: ``values`` flat, row r (a tick) the values ``rows[r]`` to ``rows[r + 1]``
    (one series each)."""
    return ArrowColumn(_SCALARS, arrow_copy(np.asarray(values, dtype=np.float64), _F64), rows)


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
    ids = arrow_copy(np.concatenate(owners).astype(np.uint16) if total else np.zeros(0, np.uint16), _CLASS_ID_TYPE)
    rows = row_offsets(counts)
    return [line_strips(coords.reshape(-1, 2), offsets, rows), ArrowColumn(_STRIP_CLASS_IDS, ids, rows)]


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
    return line_strips(closed.reshape(-1, 2), each_row(len(rings), vertices + 1), each_row(len(rings), 1))


def strips_column(rows: Sequence[Sequence[BaseGeometry]]) -> rr.ComponentColumn:
    """A LineStrips2D column with, for each row (tick), every ring of that row's geometries."""
    flat: list[BaseGeometry] = []
    row_of_geom: list[int] = []
    for row, geoms in enumerate(rows):
        flat.extend(geoms)
        row_of_geom.extend([row] * len(geoms))
    coords, offsets, owner = ring_strips(flat)
    row_of_strip = np.asarray(row_of_geom, dtype=np.intp)[owner] if owner.size else owner
    return line_strips(coords, offsets, row_offsets(np.bincount(row_of_strip, minlength=len(rows))))
