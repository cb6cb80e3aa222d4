"""The fence: a polygon and an altitude band the fleet stays in (docs/safety.md).

The fence is the flood region grown by a margin (it moves with the flood) or a fixed polygon
from GeoJSON. No setpoint leads outside: each controlled UAV's command is held so that its
stopping point (where it ends if told to stop now: gcs.safety.separation) stays inside. Every part of
the fence's boundary within a stop from full speed is a wall at its nearest point q to the
stopping point s: the command's component towards q, n = (q - s) / |q - s|, is held to the
braking speed over d = |q - s| (v dt + v^2 / 2a = d). A wall's nearest point is a vertex or a
point of an edge, so a reflex corner of a non-convex fence holds only the direction towards the
corner, never the half-planes of both its edges. A stopping point outside has one wall, its
nearest point on the boundary, at d = -|q - s| < 0: the held command takes it back in (the
shortfall made up over gcs.safety.separation.PART_S), which is how a UAV outside is brought back.

Pure functions over numpy arrays and shapely geometry (a fence of up to DENSE_SEGMENTS segments
in one compiled pass, ``_dense_walls``; a larger one through a tree of its segments); the fleet
manager applies the walls with the buffered cells' faces in one quadratic programme
(gcs.safety.separation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry.base import BaseGeometry

from gcs.coverage.voronoi import Region, as_geometry, inside_rings, region_rings

ON_BOUNDARY_M = 1e-6  # a stopping point this close to an edge is on it
DENSE_SEGMENTS = 2_000  # up to this many boundary segments every UAV looks at all; beyond, a tree
BUFFER_QUAD_SEGS = 4  # a margin's rounded corners in 4 segments a quarter: walls enough, few of them


def fence_polygon(region: BaseGeometry, margin_m: float) -> BaseGeometry:
    """The region grown by ``margin_m`` (the default fence, moving with the flood)."""
    if margin_m <= 0.0:
        return region
    return shapely.buffer(region, margin_m, quad_segs=BUFFER_QUAD_SEGS)


def boundary_segments(polygon: BaseGeometry) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Every edge of the polygon's rings (exteriors and holes, of every part) as a -> b, (S, 2)
    each, oriented with the inside on the left (exteriors anticlockwise, holes clockwise): the
    region's rings (``region_rings``, part by part: a fence of several parts has walls on all)."""
    a, b = region_rings(polygon)
    return np.ascontiguousarray(a, dtype=np.float64), np.ascontiguousarray(b, dtype=np.float64)


@dataclass(frozen=True)
class FenceShape:
    """A fence polygon with its boundary as segments (inside on the left), and for a large one a
    tree of them, so that each tick looks only at the segments near each UAV."""

    polygon: BaseGeometry
    a: NDArray[np.float64]
    b: NDArray[np.float64]
    tree: shapely.STRtree | None
    boundary: BaseGeometry

    @classmethod
    def of(cls, polygon: BaseGeometry) -> FenceShape:
        a, b = boundary_segments(polygon)
        tree = None
        if a.shape[0] > DENSE_SEGMENTS:
            tree = shapely.STRtree(shapely.linestrings(np.stack([a, b], axis=1)))
        return cls(polygon, a, b, tree, shapely.boundary(polygon))

    def candidates(
        self, points: NDArray[np.float64], reach: NDArray[np.float64]
    ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Pairs (point, segment) that may hold a wall: every segment within ``reach`` of its
        point, and each point's nearest (all of them, for a small fence)."""
        m, count = points.shape[0], self.a.shape[0]
        if self.tree is None:
            rows, segs = np.divmod(np.arange(m * count), count)
            return rows.astype(np.intp), segs.astype(np.intp)
        xy = shapely.points(points)
        near = self.tree.query(xy, predicate="dwithin", distance=reach)
        nearest = self.tree.query_nearest(xy, all_matches=True)
        pairs = np.unique(np.concatenate([near, nearest], axis=1), axis=1)
        return pairs[0].astype(np.intp), pairs[1].astype(np.intp)


def fence_walls(
    stop_points: NDArray[np.float64], fence: FenceShape | BaseGeometry, reach: NDArray[np.float64]
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]]:
    """The walls each stopping point (m, 2) must stop at (module doc): their rows, outward unit
    normals (k, 2) and distances (k,), negative for a point outside. Walls further than
    ``reach`` (m,; a stop from full speed) cannot bind and are left out."""
    shape = fence if isinstance(fence, FenceShape) else FenceShape.of(fence)
    none = np.zeros(0, np.intp), np.zeros((0, 2)), np.zeros(0)
    if stop_points.shape[0] == 0 or shape.a.shape[0] == 0:
        return none
    if shape.tree is None:  # every point against every segment, compiled: the same rules as below
        return _dense_walls(
            np.ascontiguousarray(stop_points, dtype=np.float64),
            shape.a,
            shape.b,
            np.ascontiguousarray(np.broadcast_to(reach, stop_points.shape[:1]), dtype=np.float64),
        )
    # Most ticks nobody is near the fence: two vectorised calls say so.
    nearest = shapely.distance(shape.boundary, shapely.points(stop_points))
    # On the boundary counts as inside: held by every edge within reach, those it is on included.
    inside = shapely.contains_xy(shape.polygon, stop_points[:, 0], stop_points[:, 1]) | (nearest < ON_BOUNDARY_M)
    active = np.flatnonzero(~inside | (nearest <= reach))
    if active.size == 0:
        return none
    rows, segs = shape.candidates(stop_points[active], reach[active])
    rows = active[rows]
    a, b = shape.a[segs], shape.b[segs]
    edge = b - a
    length2 = np.maximum(np.einsum("pk,pk->p", edge, edge), 1e-18)
    along = np.clip(np.einsum("pk,pk->p", stop_points[rows] - a, edge) / length2, 0.0, 1.0)
    gap = a + along[:, None] * edge - stop_points[rows]  # to the nearest point q of the segment
    distance = np.hypot(gap[:, 0], gap[:, 1])
    # Outside: the nearest point only (every edge's that is as near: beyond a corner, both edges').
    keep = np.where(inside[rows], distance <= reach[rows], distance <= nearest[rows] + ON_BOUNDARY_M)
    rows, segs, gap, distance, edge = rows[keep], segs[keep], gap[keep], distance[keep], edge[keep]
    sign = np.where(inside[rows], 1.0, -1.0)  # outside: the way out is from q to the point
    on_it = distance < ON_BOUNDARY_M  # on the boundary: the direction to q means nothing, the edge's does
    normal = sign[:, None] * gap / np.where(on_it, 1.0, distance)[:, None]
    if on_it.any():
        e = edge[on_it]
        normal[on_it] = np.stack([e[:, 1], -e[:, 0]], axis=1) / np.hypot(e[:, 0], e[:, 1])[:, None]
    return rows, normal, np.where(on_it, 0.0, sign * distance)


def outside_distance(points: NDArray[np.float64], polygon: BaseGeometry) -> NDArray[np.float64]:
    """How far each point (m, 2) is outside the polygon, m (0 inside or on it)."""
    if points.shape[0] == 0:
        return np.zeros(0)
    xy = shapely.points(points)
    return np.where(shapely.contains_xy(polygon, points[:, 0], points[:, 1]), 0.0, shapely.distance(polygon, xy))


def fence_outside(points: NDArray[np.float64], shape: FenceShape, rows: NDArray[np.bool_]) -> NDArray[np.float64]:
    """How far each point (m, 2) of ``rows`` (m,) is outside the fence's polygon, m (0 inside or on
    it, and for the other rows): a fence of up to DENSE_SEGMENTS segments in one compiled pass
    (even-odd over its rings, and the nearest segment), a larger one as ``outside_distance``."""
    if shape.tree is None and shape.a.shape[0]:
        return _dense_outside(np.ascontiguousarray(points, dtype=np.float64), rows, shape.a, shape.b)
    out = np.zeros(points.shape[0])
    out[rows] = outside_distance(points[rows], shape.polygon)
    return out


@numba.njit(cache=True, nogil=True)
def band_excess(altitude: float, low: float, high: float) -> float:
    """How far one altitude is outside [low, high], m (0 within)."""
    return max(low - altitude, 0.0) + max(altitude - high, 0.0)


def outside_band(altitude: NDArray[np.float64], low: float, high: float) -> NDArray[np.float64]:
    """How far each altitude is outside [low, high], m (0 within): ``band_excess`` of each."""
    altitude = np.asarray(altitude, dtype=float)
    return np.array([band_excess(a, low, high) for a in altitude.reshape(-1).tolist()]).reshape(altitude.shape)


@numba.njit(cache=True, nogil=True)
def _nearest_on_segment(x, y, ax, ay, bx, by):  # the nearest point q of a -> b to (x, y): (qx - x, qy - y)
    ex, ey = bx - ax, by - ay
    along = min(1.0, max(0.0, ((x - ax) * ex + (y - ay) * ey) / max(ex * ex + ey * ey, 1e-18)))
    return ax + along * ex - x, ay + along * ey - y


@numba.njit(cache=True, nogil=True)
def _dense_walls(points, a, b, reach):
    """fence_walls for a fence of few segments: each point's nearest distance to the boundary and
    whether it is inside (``inside_rings``: even-odd over the rings' edges; on the boundary counts
    as inside), then
    the walls within reach (inside) or the nearest (outside), in two passes (count, fill)."""
    m, count = points.shape[0], a.shape[0]
    nearest = np.full(m, np.inf)
    inside = inside_rings(points, a, b)
    for i in range(m):
        x, y = points[i, 0], points[i, 1]
        for k in range(count):
            gx, gy = _nearest_on_segment(x, y, a[k, 0], a[k, 1], b[k, 0], b[k, 1])
            nearest[i] = min(nearest[i], math.hypot(gx, gy))
        inside[i] = inside[i] or nearest[i] < ON_BOUNDARY_M
    rows = np.empty(0, np.int64)
    normal = np.empty((0, 2))
    distance = np.empty(0)
    for fill in range(2):
        w = 0
        for i in range(m):
            if inside[i] and nearest[i] > reach[i]:
                continue
            x, y = points[i, 0], points[i, 1]
            for k in range(count):
                gx, gy = _nearest_on_segment(x, y, a[k, 0], a[k, 1], b[k, 0], b[k, 1])
                d = math.hypot(gx, gy)
                if not (d <= reach[i] if inside[i] else d <= nearest[i] + ON_BOUNDARY_M):
                    continue
                if fill:
                    sign = 1.0 if inside[i] else -1.0  # outside: the way out is from q to the point
                    rows[w] = i
                    if d < ON_BOUNDARY_M:  # on the boundary: the direction to q means nothing, the edge's does
                        ex, ey = b[k, 0] - a[k, 0], b[k, 1] - a[k, 1]
                        norm = math.hypot(ex, ey)
                        normal[w, 0], normal[w, 1], distance[w] = ey / norm, -ex / norm, 0.0
                    else:
                        normal[w, 0], normal[w, 1], distance[w] = sign * gx / d, sign * gy / d, sign * d
                w += 1
        if not fill:
            rows, normal, distance = np.empty(w, np.int64), np.empty((w, 2)), np.empty(w)
    return rows, normal, distance


@numba.njit(cache=True, nogil=True)
def _dense_outside(points, rows, a, b):
    """fence_outside for a fence of few segments: 0 for a point inside by the even-odd rule over
    the rings' edges (``inside_rings``), else its distance to the nearest segment (0 on the boundary, as GEOS's)."""
    out = np.zeros(points.shape[0])
    inside = inside_rings(points, a, b)
    for i in range(points.shape[0]):
        if not rows[i] or inside[i]:
            continue
        nearest = np.inf
        for k in range(a.shape[0]):
            gx, gy = _nearest_on_segment(points[i, 0], points[i, 1], a[k, 0], a[k, 1], b[k, 0], b[k, 1])
            nearest = min(nearest, math.hypot(gx, gy))
        out[i] = nearest
    return out


FENCE_REFRESH_S = 0.5


class Fence:
    """The fence at any time: the flood region grown by the margin (it moves with the flood),
    or a fixed polygon; and the altitude band (gcs.safety.fence)."""

    def __init__(self, fixed: BaseGeometry | None, margin_m: float, low: float, high: float) -> None:
        self.fixed = fixed
        self.margin_m = margin_m
        self.low, self.high = low, high
        self._shape = FenceShape.of(fixed) if fixed is not None else None
        self._around: Region | None = None  # the region the shape was grown from
        self._built = -math.inf  # and when

    def shape_at(self, region: Region, t: float) -> FenceShape:
        """The fence around this tick's flood polygon: grown again when the flood has changed and
        FENCE_REFRESH_S has passed (a flood's edge moves a metre or two in that time, a tenth of
        the margin; growing it takes a tenth of a millisecond, every tick)."""
        stale = region is not self._around and (t - self._built >= FENCE_REFRESH_S or t < self._built)
        if self.fixed is None and (self._shape is None or stale):
            self._shape = FenceShape.of(fence_polygon(as_geometry(region), self.margin_m))
            self._around, self._built = region, t
        assert self._shape is not None
        return self._shape

    def describe(self) -> dict[str, object]:
        """What the summary and the recording say of it."""
        return {
            "polygon": "geojson" if self.fixed is not None else f"region + {self.margin_m:g} m",
            "altitude_m": [self.low, None if math.isinf(self.high) else self.high],
        }
