"""The flood region D(t): a polygon whose vertices move, and its repair when it self-intersects.

The paper (Sec. IV) moves every vertex with an x and a y speed drawn uniformly from [0, 1.5] m/s
and re-drawn as time goes. ``MovingPolygon`` draws all the speeds up front from a seeded
generator, one set per ``redraw_s`` interval, so that the region is a pure function of t:
the same seed gives the same flood, whatever the control rate or the backend.
"""

from __future__ import annotations

import math
from typing import Protocol

import numba
import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry.base import BaseGeometry

from gcs.coverage.derivatives import BoundaryVelocity, polygon_velocity
from gcs.coverage.voronoi import Outline, Region, as_geometry

# A piece of a repaired polygon smaller than this share of the whole is a sliver left where two
# edges crossed: it carries no area worth covering, and GEOS's overlay misbehaves on it.
SLIVER_SHARE = 1e-9


def polygonal_part(geometry: BaseGeometry) -> BaseGeometry:
    """The polygons of a geometry (dropping lines, points and slivers), as one geometry."""
    parts = shapely.get_parts(shapely.get_parts(geometry))  # collections, then multipolygons
    polygons = parts[shapely.get_type_id(parts) == shapely.GeometryType.POLYGON]
    areas = shapely.area(polygons)
    polygons = polygons[areas > SLIVER_SHARE * areas.sum()] if polygons.size else polygons
    if polygons.size == 0:
        return shapely.Polygon()
    if polygons.size == 1:
        return polygons[0]
    return shapely.union_all(polygons)


SIMPLE_TEST_MAX = 64  # rings of up to this many vertices are tested here (all pairs), larger by GEOS


@numba.njit(cache=True, nogil=True)
def _segment_gap(ax: float, ay: float, bx: float, by: float, px: float, py: float) -> float:
    """Distance from p to the segment a b."""
    ex, ey = bx - ax, by - ay
    length2 = ex * ex + ey * ey
    s = 0.0 if length2 <= 0.0 else min(1.0, max(0.0, ((px - ax) * ex + (py - ay) * ey) / length2))
    dx, dy = ax + s * ex - px, ay + s * ey - py
    return math.sqrt(dx * dx + dy * dy)


@numba.njit(cache=True, nogil=True)
def _side(ax: float, ay: float, bx: float, by: float, px: float, py: float) -> float:
    return (bx - ax) * (py - ay) - (by - ay) * (px - ax)


@numba.njit(cache=True, nogil=True)
def simple_ring_area(vertices: NDArray[np.float64]) -> float:
    """The signed area of the ring through ``vertices`` (V, 2; not closed) if it is plainly a
    simple polygon: every edge clear of every other by more than a rounding's width, beyond the
    vertex two neighbours share, and an area that is not nothing. 0.0 otherwise: not simple, or too
    close to call (GEOS decides those). Counter-clockwise is positive."""
    v = vertices.shape[0]
    if v < 3:
        return 0.0
    size = 0.0
    for i in range(v):
        size = max(size, abs(vertices[i, 0]), abs(vertices[i, 1]))
    tol = 1e-9 * (1.0 + size)
    area = 0.0
    for i in range(v):
        j = (i + 1) % v
        area += vertices[i, 0] * vertices[j, 1] - vertices[j, 0] * vertices[i, 1]
    area *= 0.5
    if not abs(area) > tol * tol * v:
        return 0.0
    for i in range(v):
        ax, ay = vertices[i, 0], vertices[i, 1]
        bx, by = vertices[(i + 1) % v, 0], vertices[(i + 1) % v, 1]
        if math.hypot(bx - ax, by - ay) <= tol:  # a repeated vertex: leave it to GEOS
            return 0.0
        for k in range(i + 1, v):
            cx, cy = vertices[k, 0], vertices[k, 1]
            dx, dy = vertices[(k + 1) % v, 0], vertices[(k + 1) % v, 1]
            if k == i + 1 or (i == 0 and k == v - 1):  # neighbours: the far ends clear of the other edge
                far_c = (dx, dy) if k == i + 1 else (cx, cy)
                far_a = (ax, ay) if k == i + 1 else (bx, by)
                if _segment_gap(ax, ay, bx, by, far_c[0], far_c[1]) <= tol:
                    return 0.0
                if _segment_gap(cx, cy, dx, dy, far_a[0], far_a[1]) <= tol:
                    return 0.0
                continue
            s1, s2 = _side(ax, ay, bx, by, cx, cy), _side(ax, ay, bx, by, dx, dy)
            s3, s4 = _side(cx, cy, dx, dy, ax, ay), _side(cx, cy, dx, dy, bx, by)
            if (s1 > 0.0) != (s2 > 0.0) and (s3 > 0.0) != (s4 > 0.0):  # they cross
                return 0.0
            gap = min(
                _segment_gap(ax, ay, bx, by, cx, cy),
                _segment_gap(ax, ay, bx, by, dx, dy),
                _segment_gap(cx, cy, dx, dy, ax, ay),
                _segment_gap(cx, cy, dx, dy, bx, by),
            )
            if gap <= tol:
                return 0.0
    return area


@numba.njit(cache=True, nogil=True)
def ring_edges(vertices: NDArray[np.float64], ccw: bool) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The edges a -> b of the ring through ``vertices`` (V, 2; not closed), counter-clockwise:
    as given if ``ccw``, else reversed (from the same first vertex)."""
    v = vertices.shape[0]
    a, b = np.empty((v, 2)), np.empty((v, 2))
    for i in range(v):
        k = i if ccw else (v - i) % v
        a[i, 0], a[i, 1] = vertices[k, 0], vertices[k, 1]
    for i in range(v):
        b[i, 0], b[i, 1] = a[(i + 1) % v, 0], a[(i + 1) % v, 1]
    return a, b


@numba.njit(cache=True, nogil=True)
def _simple_ring(vertices: NDArray[np.float64]) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """simple_ring_area, and if it is not 0 the ring's edges counter-clockwise (ring_edges)."""
    area = simple_ring_area(vertices)
    if area == 0.0:
        return area, np.empty((0, 2)), np.empty((0, 2))
    a, b = ring_edges(vertices, area > 0.0)
    return area, a, b


@numba.njit(cache=True, nogil=True)
def _ring_at(vertices, offset, velocity, tau):  # fmt: skip
    """vertices + offset + velocity tau, elementwise in that order (MovingPolygon.vertices_at)."""
    out = np.empty(vertices.shape)
    for i in range(vertices.shape[0]):
        for axis in range(2):
            out[i, axis] = vertices[i, axis] + offset[i, axis] + velocity[i, axis] * tau
    return out


def outline_of_ring(vertices: NDArray[np.float64]) -> tuple[Region, bool]:
    """The region of one ring of vertices (V, 2; not closed), valid, and whether it needed repair
    (``repair``). A ring plainly simple skips GEOS altogether: an ``Outline`` of its edges, whose
    polygon is built if something asks for it; else GEOS checks it, and repairs it if need be."""
    if vertices.shape[0] <= SIMPLE_TEST_MAX:
        ring = np.ascontiguousarray(vertices, dtype=np.float64)
        area, a, b = _simple_ring(ring)
        if area != 0.0:
            return Outline(a, b, vertices=ring), False
    return repair(shapely.polygons(vertices))


def polygon_of_ring(vertices: NDArray[np.float64]) -> tuple[BaseGeometry, bool]:
    """``outline_of_ring`` as a shapely polygon."""
    region, repaired = outline_of_ring(vertices)
    return as_geometry(region), repaired


def repair(polygon: BaseGeometry) -> tuple[BaseGeometry, bool]:
    """A valid, polygonal version of ``polygon`` and whether it had to be repaired.

    A self-intersecting ring (two moving vertices crossing an edge) is split by
    ``shapely.make_valid`` into the pieces it encloses; lower-dimensional leftovers are dropped.
    """
    if shapely.is_valid(polygon):
        return polygon, False
    return polygonal_part(shapely.make_valid(polygon)), True


class RegionMotion(Protocol):
    """What the fleet manager needs of the flood: D(t) (``outline_at``: as an ``Outline`` where
    its polygon can wait until asked for), and its outline's velocity at t."""

    def polygon_at(self, t: float) -> tuple[BaseGeometry, bool]: ...

    def outline_at(self, t: float) -> tuple[Region, bool]: ...

    def boundary_velocity_at(self, t: float) -> BoundaryVelocity | None: ...


class MovingPolygon:
    """Vertices that move at piecewise-constant velocities (Sec. IV of the paper).

    vertices: (V, 2) positions at t = 0; velocities: (segments, V, 2), segment k holding from
    k * redraw_s to (k + 1) * redraw_s (the last one holds on after that).
    """

    def __init__(self, vertices: ArrayLike, velocities: ArrayLike, redraw_s: float) -> None:
        self.vertices = np.asarray(vertices, dtype=float)
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 2 or self.vertices.shape[0] < 3:
            raise ValueError("a region needs at least 3 vertices of [x, y]")
        self.velocities = np.asarray(velocities, dtype=float).reshape(-1, *self.vertices.shape)
        if redraw_s <= 0:
            raise ValueError("redraw_s must be positive")
        self.redraw_s = float(redraw_s)
        # Position at the start of each segment, so that vertices_at(t) is one lookup.
        steps = self.velocities * self.redraw_s
        self._offsets = np.concatenate([np.zeros((1, *self.vertices.shape)), np.cumsum(steps, axis=0)[:-1]])

    @classmethod
    def random(
        cls,
        vertices: ArrayLike,
        speed_range: tuple[float, float] = (0.0, 1.5),
        redraw_s: float = 5.0,
        horizon_s: float = 3600.0,
        seed: int = 0,
    ) -> MovingPolygon:
        """Each vertex's x and y speed drawn uniformly from speed_range, re-drawn every redraw_s."""
        vertices = np.asarray(vertices, dtype=float)
        segments = int(np.ceil(horizon_s / redraw_s)) + 1
        rng = np.random.default_rng(seed)
        return cls(vertices, rng.uniform(speed_range[0], speed_range[1], (segments, *vertices.shape)), redraw_s)

    def _segment(self, t: float) -> tuple[int, float]:
        t = max(t, 0.0)
        k = min(int(t // self.redraw_s), self.velocities.shape[0] - 1)
        return k, t - k * self.redraw_s

    def vertices_at(self, t: float) -> NDArray[np.float64]:
        k, tau = self._segment(t)
        return self.vertices + self._offsets[k] + self.velocities[k] * tau

    def vertex_velocities_at(self, t: float) -> NDArray[np.float64]:
        return self.velocities[self._segment(t)[0]].copy()

    def polygon_at(self, t: float) -> tuple[BaseGeometry, bool]:
        """D(t), valid and polygonal, and whether it needed repair at this t."""
        return polygon_of_ring(self.vertices_at(t))

    def outline_at(self, t: float) -> tuple[Region, bool]:
        """``polygon_at``, the polygon built only when asked for if D(t) is plainly simple."""
        k, tau = self._segment(t)
        return outline_of_ring(_ring_at(self.vertices, self._offsets[k], self.velocities[k], tau))

    def boundary_velocity_at(self, t: float) -> BoundaryVelocity:
        """The velocity of the outline's points at t (linear along each edge, as the vertices move)."""
        return polygon_velocity(self.vertices_at(t), self.vertex_velocities_at(t))
