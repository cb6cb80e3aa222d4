"""The fence: a polygon and an altitude band the fleet stays in (docs/safety.md).

The fence is the flood region grown by a margin (it moves with the flood) or a fixed polygon
from GeoJSON. No setpoint leads outside: each controlled UAV's command is held so that its
stopping point (where it ends if told to stop now: gcs.separation) stays inside. Every part of
the fence's boundary within a stop from full speed is a wall at its nearest point q to the
stopping point s: the command's component towards q, n = (q - s) / |q - s|, is held to the
braking speed over d = |q - s| (v dt + v^2 / 2a = d). A wall's nearest point is a vertex or a
point of an edge, so a reflex corner of a non-convex fence holds only the direction towards the
corner, never the half-planes of both its edges. A stopping point outside has one wall, its
nearest point on the boundary, at d = -|q - s| < 0: the held command takes it back in (the
shortfall made up over gcs.separation.PART_S), which is how a UAV outside is brought back.

Pure functions over numpy arrays and shapely geometry; the fleet manager applies the walls
with the buffered cells' faces in one quadratic programme (gcs.separation).
"""

from __future__ import annotations

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient

ON_BOUNDARY_M = 1e-6  # a stopping point this close to an edge is on it
BUFFER_QUAD_SEGS = 4  # a margin's rounded corners in 4 segments a quarter: walls enough, few of them


def fence_polygon(region: BaseGeometry, margin_m: float) -> BaseGeometry:
    """The region grown by ``margin_m`` (the default fence, moving with the flood)."""
    if margin_m <= 0.0:
        return region
    return shapely.buffer(region, margin_m, quad_segs=BUFFER_QUAD_SEGS)


def boundary_segments(polygon: BaseGeometry) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Every edge of the polygon's rings (exteriors and holes, of every part) as a -> b, (S, 2)
    each, oriented with the inside on the left (exteriors anticlockwise, holes clockwise)."""
    parts = [orient(part, sign=1.0) for part in shapely.get_parts(polygon) if isinstance(part, shapely.Polygon)]
    rings = shapely.get_rings(parts) if parts else []
    starts, ends = [], []
    for ring in rings:
        xy = shapely.get_coordinates(ring)
        starts.append(xy[:-1])
        ends.append(xy[1:])
    if not starts:
        return np.zeros((0, 2)), np.zeros((0, 2))
    return np.concatenate(starts), np.concatenate(ends)


def nearest_on_segments(
    points: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """For every point (m, 2) and segment (S, 2): the nearest point of the segment (m, S, 2)
    and its distance (m, S)."""
    edge = b - a
    length2 = np.maximum(np.einsum("sk,sk->s", edge, edge), 1e-18)
    along = np.einsum("msk,sk->ms", points[:, None, :] - a[None, :, :], edge) / length2
    q = a[None, :, :] + np.clip(along, 0.0, 1.0)[:, :, None] * edge[None, :, :]
    gap = q - points[:, None, :]
    return q, np.hypot(gap[..., 0], gap[..., 1])


def fence_walls(
    stop_points: NDArray[np.float64], polygon: BaseGeometry, reach: NDArray[np.float64]
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]]:
    """The walls each stopping point (m, 2) must stop at (module doc): their rows, outward unit
    normals (k, 2) and distances (k,), negative for a point outside. Walls further than
    ``reach`` (m,; a stop from full speed) cannot bind and are left out."""
    a, b = boundary_segments(polygon)
    m = stop_points.shape[0]
    if m == 0 or a.shape[0] == 0:
        return np.zeros(0, np.intp), np.zeros((0, 2)), np.zeros(0)
    q, distance = nearest_on_segments(stop_points, a, b)
    nearest = distance.min(axis=1)
    # On the boundary counts as inside: held by every edge within reach, those it is on included.
    inside = shapely.contains_xy(polygon, stop_points[:, 0], stop_points[:, 1]) | (nearest < ON_BOUNDARY_M)
    rows_in, segs_in = np.nonzero(inside[:, None] & (distance <= reach[:, None]))
    # Outside: the nearest point only (every edge's that is as near: beyond a corner, both edges').
    out_rows, out_segs = np.nonzero(~inside[:, None] & (distance <= nearest[:, None] + ON_BOUNDARY_M))
    rows = np.concatenate([rows_in, out_rows]).astype(np.intp)
    segs = np.concatenate([segs_in, out_segs]).astype(np.intp)
    gap = q[rows, segs] - stop_points[rows]
    length = distance[rows, segs]
    sign = np.where(inside[rows], 1.0, -1.0)  # outside: the way out is from q to the point
    on_it = length < ON_BOUNDARY_M  # on the boundary: the direction to q means nothing, the edge's does
    normal = sign[:, None] * gap / np.where(on_it, 1.0, length)[:, None]
    if on_it.any():
        edge = b[segs[on_it]] - a[segs[on_it]]
        normal[on_it] = np.stack([edge[:, 1], -edge[:, 0]], axis=1) / np.hypot(edge[:, 0], edge[:, 1])[:, None]
    return rows, normal, np.where(on_it, 0.0, sign * length)


def outside_distance(points: NDArray[np.float64], polygon: BaseGeometry) -> NDArray[np.float64]:
    """How far each point (m, 2) is outside the polygon, m (0 inside or on it)."""
    if points.shape[0] == 0:
        return np.zeros(0)
    xy = shapely.points(points)
    return np.where(shapely.contains_xy(polygon, points[:, 0], points[:, 1]), 0.0, shapely.distance(polygon, xy))


def outside_band(altitude: NDArray[np.float64], low: float, high: float) -> NDArray[np.float64]:
    """How far each altitude is outside [low, high], m (0 within)."""
    altitude = np.asarray(altitude, dtype=float)
    return np.maximum(low - altitude, 0.0) + np.maximum(altitude - high, 0.0)
