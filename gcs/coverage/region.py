"""The flood region D(t): a polygon whose vertices move, and its repair when it self-intersects.

The paper (Sec. IV) moves every vertex with an x and a y speed drawn uniformly from [0, 1.5] m/s
and re-drawn as time goes. ``MovingPolygon`` draws all the speeds up front from a seeded
generator, one set per ``redraw_s`` interval, so that the region is a pure function of t:
the same seed gives the same flood, whatever the control rate or the backend.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry.base import BaseGeometry

from gcs.coverage.derivatives import BoundaryVelocity, polygon_velocity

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


def repair(polygon: BaseGeometry) -> tuple[BaseGeometry, bool]:
    """A valid, polygonal version of ``polygon`` and whether it had to be repaired.

    A self-intersecting ring (two moving vertices crossing an edge) is split by
    ``shapely.make_valid`` into the pieces it encloses; lower-dimensional leftovers are dropped.
    """
    if shapely.is_valid(polygon):
        return polygon, False
    return polygonal_part(shapely.make_valid(polygon)), True


class RegionMotion(Protocol):
    """What the fleet manager needs of the flood: D(t), and its outline's velocity at t."""

    def polygon_at(self, t: float) -> tuple[BaseGeometry, bool]: ...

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
        return repair(shapely.polygons(self.vertices_at(t)))

    def boundary_velocity_at(self, t: float) -> BoundaryVelocity:
        """The velocity of the outline's points at t (linear along each edge, as the vertices move)."""
        return polygon_velocity(self.vertices_at(t), self.vertex_velocities_at(t))
