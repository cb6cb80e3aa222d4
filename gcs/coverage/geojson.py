"""Flood outlines as GeoJSON: lat/lon polygons to the fleet's ENU frame and back, and a flood
that moves by interpolating timed outlines.

GeoJSON (RFC 7946) gives positions as [longitude, latitude] (an altitude, if any, is ignored:
the region is the horizontal outline). They are converted around the fleet file's ``origin``
with ``gcs.geodesy.LocalFrame`` (pyproj), the same frame the MAVLink telemetry is in.

``FramedRegion`` moves the flood through outlines observed at given times: between two, each
point of the one moves at constant velocity to its partner on the next. Partners are found by
arc length: both outlines (counter-clockwise) get a vertex at every arc-length fraction where
either has one, so each keeps its own shape exactly at its time, and the starting point of
the later one is chosen (among its vertices) to minimise the distance the outline travels.
Outlines with holes are not interpolated (a hole has no partner to move to): give exteriors.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry.base import BaseGeometry

from gcs.coverage.derivatives import BoundaryVelocity, polygon_velocity
from gcs.coverage.region import outline_of_ring, repair
from gcs.coverage.voronoi import Outline, Region
from gcs.geodesy import LocalFrame
from gcs.outline_limits import MAX_FRAME_VERTICES, MAX_REGION_VERTICES


class GeoJsonError(ValueError):
    """A GeoJSON document that is not a usable flood outline."""


def _polygons_of(obj: Any) -> list[dict[str, Any]]:
    """The Polygon/MultiPolygon geometries in a GeoJSON object."""
    if not isinstance(obj, dict) or "type" not in obj:
        raise GeoJsonError("not a GeoJSON object (no 'type')")
    kind = obj["type"]
    if kind == "FeatureCollection":
        return [g for f in obj.get("features", []) for g in _polygons_of(f)]
    if kind == "Feature":
        return _polygons_of(obj.get("geometry") or {"type": "GeometryCollection", "geometries": []})
    if kind == "GeometryCollection":
        return [g for sub in obj.get("geometries", []) for g in _polygons_of(sub)]
    if kind in ("Polygon", "MultiPolygon"):
        return [obj]
    return []  # points, lines: not part of a flood's area


def geojson_to_enu(obj: Any, frame: LocalFrame, max_vertices: int = MAX_REGION_VERTICES) -> BaseGeometry:
    """The (multi)polygon of a GeoJSON object in ENU metres around ``frame``'s origin; at most
    ``max_vertices`` positions in all its rings (every control tick clips to them)."""
    geometries = _polygons_of(obj)
    if not geometries:
        raise GeoJsonError("no Polygon or MultiPolygon in it")
    count = 0

    def ring(coords: Sequence[Sequence[float]]) -> NDArray[np.float64]:
        nonlocal count
        count += len(coords)
        if count > max_vertices:
            raise GeoJsonError(f"more positions in its rings than the limit of {max_vertices}")
        lonlat = np.asarray([c[:2] for c in coords], dtype=float)
        if lonlat.ndim != 2 or lonlat.shape[0] < 4:
            raise GeoJsonError("a linear ring needs at least 4 positions")
        if not np.isfinite(lonlat).all():  # NaN and Infinity are valid to Python's json
            raise GeoJsonError("positions must be finite numbers")
        if np.any(np.abs(lonlat[:, 1]) > 90) or np.any(np.abs(lonlat[:, 0]) > 180):
            raise GeoJsonError("positions must be [longitude, latitude] in degrees")
        east, north, _ = frame.to_enu(lonlat[:, 1], lonlat[:, 0], np.full(lonlat.shape[0], frame.alt))
        return np.stack([east, north], axis=1)

    polygons = []
    try:
        for geometry in geometries:
            rings = [geometry["coordinates"]] if geometry["type"] == "Polygon" else geometry["coordinates"]
            for poly in rings:
                # each part made valid first: GEOS's union throws on a self-intersecting one
                polygons.append(repair(shapely.Polygon(ring(poly[0]), [ring(hole) for hole in poly[1:]]))[0])
    except GeoJsonError:
        raise
    except (KeyError, TypeError, IndexError, ValueError) as err:  # ValueError: ragged or non-numeric positions
        raise GeoJsonError(f"malformed coordinates ({err})") from None
    region, _ = repair(shapely.union_all(polygons) if len(polygons) > 1 else polygons[0])
    if region.is_empty or region.area <= 0:
        raise GeoJsonError("the outline encloses no area")
    return region


def enu_to_geojson(geometry: BaseGeometry, frame: LocalFrame, properties: dict[str, Any] | None = None) -> dict:
    """A GeoJSON Feature of an ENU (multi)polygon, positions [longitude, latitude]."""

    def ring(coords: NDArray[np.float64]) -> list[list[float]]:
        # Positions on the ground (at the origin's height), which lies below the ENU plane away
        # from the origin (by d^2 / 2R: 2 m at 5 km): find the up that puts them there.
        up = np.zeros(coords.shape[0])
        for _ in range(3):
            lat, lon, _ = frame.to_geodetic(coords[:, 0], coords[:, 1], up)
            up = frame.to_enu(lat, lon, np.full(coords.shape[0], frame.alt))[2]
        lat, lon, _ = frame.to_geodetic(coords[:, 0], coords[:, 1], up)
        return np.stack([lon, lat], axis=1).tolist()

    def polygon(p: shapely.Polygon) -> list[list[list[float]]]:
        p = shapely.orient_polygons(p)  # RFC 7946: exteriors counter-clockwise
        return [ring(np.asarray(p.exterior.coords))] + [ring(np.asarray(h.coords)) for h in p.interiors]

    parts = [p for p in shapely.get_parts(geometry) if isinstance(p, shapely.Polygon)]
    if len(parts) == 1:
        body = {"type": "Polygon", "coordinates": polygon(parts[0])}
    else:
        body = {"type": "MultiPolygon", "coordinates": [polygon(p) for p in parts]}
    return {"type": "Feature", "properties": properties or {}, "geometry": body}


class StaticRegion:
    """A flood outline that does not move (the same interface as ``MovingPolygon``)."""

    def __init__(self, polygon: BaseGeometry) -> None:
        self.polygon = polygon
        self._outline = Outline.of(polygon)  # its edges read out of GEOS once, not every tick

    def polygon_at(self, t: float) -> tuple[BaseGeometry, bool]:
        return self.polygon, False

    def outline_at(self, t: float) -> tuple[Region, bool]:
        return self._outline, False

    def boundary_velocity_at(self, t: float) -> BoundaryVelocity | None:
        return None


def _arc_fractions(ring: NDArray[np.float64]) -> NDArray[np.float64]:
    """Arc-length fraction of each vertex of a closed ring (without its closing point)."""
    step = np.hypot(*np.diff(np.vstack([ring, ring[:1]]), axis=0).T)
    return np.concatenate([[0.0], np.cumsum(step)[:-1]]) / step.sum()


def _at_fractions(ring: NDArray[np.float64], fractions: NDArray[np.float64]) -> NDArray[np.float64]:
    closed = np.vstack([ring, ring[:1]])
    own = np.concatenate([_arc_fractions(ring), [1.0]])
    return np.stack([np.interp(fractions, own, closed[:, k]) for k in (0, 1)], axis=1)


def _exterior(geometry: BaseGeometry, what: str) -> NDArray[np.float64]:
    if not isinstance(geometry, shapely.Polygon):
        raise GeoJsonError(f"{what}: interpolated outlines must be single polygons, got a {geometry.geom_type}")
    if geometry.interiors:
        raise GeoJsonError(f"{what}: interpolated outlines cannot have holes")
    ring = np.asarray(shapely.orient_polygons(geometry).exterior.coords)[:-1]
    return ring


def match_outlines(a: NDArray[np.float64], b: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Two counter-clockwise rings with the same number of vertices, vertex k of one the
    partner of vertex k of the other (module docstring); each keeps all its own vertices."""
    probe = np.linspace(0.0, 1.0, 64, endpoint=False)
    a_probe = _at_fractions(a, probe)
    best, best_cost = 0, np.inf
    for start in range(b.shape[0]):  # start the later outline at the vertex that moves it least
        cost = float(np.sum((_at_fractions(np.roll(b, -start, axis=0), probe) - a_probe) ** 2))
        if cost < best_cost:
            best, best_cost = start, cost
    b = np.roll(b, -best, axis=0)
    fractions = np.unique(np.round(np.concatenate([_arc_fractions(a), _arc_fractions(b)]), 12))
    return _at_fractions(a, fractions), _at_fractions(b, fractions)


class FramedRegion:
    """A flood moving through outlines observed at ``times`` (interpolated; held outside them)."""

    def __init__(self, times: Sequence[float], outlines: Sequence[BaseGeometry]) -> None:
        if len(times) != len(outlines) or len(times) < 1:
            raise GeoJsonError("frames need one outline per time, and at least one")
        order = np.argsort(times)
        self.times = np.asarray(times, dtype=float)[order]
        if np.any(np.diff(self.times) <= 0):
            raise GeoJsonError("frames need distinct times")
        rings = [_exterior(outlines[i], f"frame at t = {self.times[k]:g}") for k, i in enumerate(order)]
        for k, ring in enumerate(rings):  # match_outlines costs the product of two outlines' sizes
            if ring.shape[0] > MAX_FRAME_VERTICES:
                raise GeoJsonError(
                    f"frame at t = {self.times[k]:g}: {ring.shape[0]} vertices, more than the limit of"
                    f" {MAX_FRAME_VERTICES} for an interpolated outline"
                )
        if sum(ring.shape[0] for ring in rings) > MAX_REGION_VERTICES:
            raise GeoJsonError(f"more vertices in all the outlines than the limit of {MAX_REGION_VERTICES}")
        self.pairs = [match_outlines(rings[k], rings[k + 1]) for k in range(len(rings) - 1)]
        self.first, self.last = rings[0], rings[-1]

    def _interval(self, t: float) -> int | None:
        if len(self.times) == 1 or t <= self.times[0] or t >= self.times[-1]:
            return None
        return int(np.searchsorted(self.times, t, side="right") - 1)

    def vertices_at(self, t: float) -> NDArray[np.float64]:
        k = self._interval(t)
        if k is None:
            return self.first if t <= self.times[0] else self.last
        a, b = self.pairs[k]
        w = (t - self.times[k]) / (self.times[k + 1] - self.times[k])
        return (1.0 - w) * a + w * b

    def vertex_velocities_at(self, t: float) -> NDArray[np.float64]:
        k = self._interval(t)
        if k is None:
            return np.zeros_like(self.vertices_at(t))
        a, b = self.pairs[k]
        return (b - a) / (self.times[k + 1] - self.times[k])

    def polygon_at(self, t: float) -> tuple[BaseGeometry, bool]:
        return repair(shapely.Polygon(self.vertices_at(t)))

    def outline_at(self, t: float) -> tuple[Region, bool]:
        return outline_of_ring(self.vertices_at(t))

    def boundary_velocity_at(self, t: float) -> BoundaryVelocity | None:
        if self._interval(t) is None:
            return None
        return polygon_velocity(self.vertices_at(t), self.vertex_velocities_at(t))
