"""Separation by construction: each covering UAV's command keeps it inside its buffered Voronoi cell.

The buffered Voronoi cell (Zhou, Wang, Bandyopadhyay and Schwager, "Fast, on-line collision
avoidance for dynamic vehicles using buffered Voronoi cells", RA-L 2017) of UAV i is its Voronoi
cell shrunk by r = min_separation / 2 along every bisector:

    BVC_i = { x : (x - (s_i + s_j) / 2) . n_ij <= -r  for every j != i },   n_ij = (s_j - s_i) / |s_j - s_i|

Two buffered cells are at least 2 r apart, so UAVs that stay in their own never come closer
than ``min_separation``. The cells are built on each UAV's stopping point s_i: its position
plus what is still to come of the setpoints already sent (the vehicle's pending displacement,
``gcs.control.response.pending``: its delay and lag, and the positions' age), where it would end
if told to stop now. s_i is d_ij = |s_j - s_i| / 2 - r from face j. This tick's setpoint v moves
it v dt further (a velocity response ends at the velocity asked for, so a held setpoint's
displacement is its speed times the tick), and braking from v within an acceleration limit a
takes v^2 / (2 a) more; so the command's component along n_ij is held to

    v_max(d) = a (sqrt(T^2 + 2 d / a) - T),  T = dt        (d / T with no acceleration limit),

and to d / T < 0 (moving apart) when a pair is already closer than the separation. Each UAV's
command is the one closest to what the controller asked for that meets all its faces' limits
(a two-dimensional quadratic programme, solved exactly: the vertex or edge projection nearest
the wanted command); faces further than a stop from full speed cannot bind and are left out.

Pure functions over numpy arrays; each call's faces and programmes are one pass compiled with
numba (``_held_in_cells``: at a few UAVs, numpy's per-call cost was most of it). The fleet
manager calls ``limit_to_buffered_cells`` after its controller (docs/safety.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numba
import numpy as np
from numpy.typing import NDArray

FEASIBLE_TOL = 1e-9  # m/s: a candidate within this of every limit meets it
PART_S = 0.3  # UAVs already too close part at the shortfall over this long (not in one tick)
GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))  # coincident UAVs part along distinct directions


@dataclass(frozen=True)
class Stopping:
    """How one UAV stops: its reaction time T (s) and acceleration limit a (m/s^2; inf: none)."""

    reaction_s: float
    accel: float = math.inf

    def distance(self, speed: NDArray[np.float64] | float) -> NDArray[np.float64]:
        """How far a UAV at ``speed`` (m/s) goes before it has stopped, m."""
        v = np.asarray(speed, dtype=float)
        braking = 0.0 if math.isinf(self.accel) else v * v / (2.0 * self.accel)
        return v * self.reaction_s + braking


@numba.njit(cache=True, nogil=True)
def _braking_speed(d, reaction_s, accel):
    t = max(reaction_s, 1e-6)
    if d <= 0.0:
        return d / max(t, PART_S)
    linear = d / t
    if math.isinf(accel):
        return linear
    return min(accel * (math.sqrt(t * t + 2.0 * d / accel) - t), linear)


@numba.vectorize(cache=True)
def _braking_speeds(d, reaction_s, accel):
    return _braking_speed(d, reaction_s, accel)


def braking_speed(
    d: NDArray[np.float64], reaction_s: NDArray[np.float64], accel: NDArray[np.float64]
) -> NDArray[np.float64]:
    """v_max(d): the speed towards a face d metres away that stops at the face (negative when d < 0:
    away from it, making up the shortfall over PART_S)."""
    return _braking_speeds(
        np.asarray(d, dtype=float), np.asarray(reaction_s, dtype=float), np.asarray(accel, dtype=float)
    )


@numba.njit(cache=True, nogil=True)
def _face(positions, i, j, radius):
    """UAV i's buffered face towards j: its unit normal (towards j) and its distance from p_i."""
    gx, gy = positions[j, 0] - positions[i, 0], positions[j, 1] - positions[i, 1]
    length = math.hypot(gx, gy)
    if length < 1e-6:  # a fleet started from one point: each UAV parts along a direction of its own
        gx = math.cos(GOLDEN_ANGLE * j) - math.cos(GOLDEN_ANGLE * i)
        gy = math.sin(GOLDEN_ANGLE * j) - math.sin(GOLDEN_ANGLE * i)
    norm = math.hypot(gx, gy)
    return gx / norm, gy / norm, 0.5 * length - radius


def buffered_cell_faces(
    positions: NDArray[np.float64], radius: float
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]]:
    """Every ordered pair (i, j), i != j: the unit normal n_ij (towards j) of i's buffered face
    and its distance d_ij = |p_j - p_i| / 2 - radius from p_i. Coincident UAVs get an arbitrary
    but opposite normal each (they must part)."""
    i, j = _ordered_pairs(positions.shape[0])
    normal, distance = _faces(np.ascontiguousarray(positions, dtype=np.float64), i, j, float(radius))
    return i, j, normal, distance


@numba.njit(cache=True, nogil=True)
def _faces(positions, i, j, radius):
    normal = np.empty((i.size, 2))
    distance = np.empty(i.size)
    for p in range(i.size):
        normal[p, 0], normal[p, 1], distance[p] = _face(positions, i[p], j[p], radius)
    return normal, distance


def closest_feasible(
    wanted: NDArray[np.float64], normals: NDArray[np.float64], limits: NDArray[np.float64]
) -> NDArray[np.float64]:
    """argmin |v - wanted| subject to normals[k] . v <= limits[k] (2-D). If no v meets them all
    (faces closing in from both sides), the one that breaks the worst of them least."""
    normals = np.ascontiguousarray(normals, dtype=np.float64).reshape(-1, 2)
    limits = np.ascontiguousarray(limits, dtype=np.float64).reshape(-1)
    x, y = _closest_feasible(float(wanted[0]), float(wanted[1]), normals, limits, np.ones(limits.size, np.bool_))
    return np.array([x, y])


@numba.njit(cache=True, nogil=True)
def _violation(x, y, normals, limits, use):
    worst = -np.inf
    for f in range(limits.size):
        if use[f]:
            worst = max(worst, normals[f, 0] * x + normals[f, 1] * y - limits[f])
    return worst


@numba.njit(cache=True, nogil=True)
def _closest_feasible(wx, wy, normals, limits, use):
    """closest_feasible over the faces ``use`` marks. The optimum of a 2-D quadratic programme is
    the wanted point, its projection on one face's line, or two lines' crossing: each candidate is
    checked against every face, the nearest feasible one kept (else the least violating)."""
    best_x, best_y, best_d = wx, wy, np.inf
    least_x, least_y, least_v = wx, wy, np.inf
    k = limits.size
    for c in range(-1, k + k * k):  # -1: wanted; 0..k-1: projections; then the pairs (a < b)
        if c < 0:
            x, y = wx, wy
        elif c < k:
            if not use[c]:
                continue
            excess = normals[c, 0] * wx + normals[c, 1] * wy - limits[c]
            x, y = wx - excess * normals[c, 0], wy - excess * normals[c, 1]
        else:
            a, b = divmod(c - k, k)
            if b <= a or not (use[a] and use[b]):
                continue
            det = normals[a, 0] * normals[b, 1] - normals[a, 1] * normals[b, 0]
            if abs(det) <= 1e-9:
                continue
            # Cramer's rule on [n_a; n_b] v = [l_a, l_b].
            x = (limits[a] * normals[b, 1] - limits[b] * normals[a, 1]) / det
            y = (normals[a, 0] * limits[b] - normals[b, 0] * limits[a]) / det
        violation = _violation(x, y, normals, limits, use)
        if violation <= FEASIBLE_TOL:
            d = math.hypot(x - wx, y - wy)
            if d < best_d:
                best_x, best_y, best_d = x, y, d
                if c < 0:
                    break  # the wanted command itself meets every limit
        elif violation < least_v:
            least_x, least_y, least_v = x, y, violation
    if best_d < np.inf:
        return best_x, best_y
    return least_x, least_y


def limit_to_buffered_cells(
    command: NDArray[np.float64],
    positions: NDArray[np.float64],
    radius: float,
    reaction_s: NDArray[np.float64],
    accel: NDArray[np.float64],
    max_speed: NDArray[np.float64],
    obstacles: NDArray[np.float64] | None = None,
    near: NDArray[np.bool_] | None = None,
    obstacle_velocity: NDArray[np.float64] | None = None,
    obstacle_extra: NDArray[np.float64] | None = None,
    drift: NDArray[np.float64] | None = None,
    walls: tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> NDArray[np.float64]:
    """Commands (m, 2) held so that each UAV stops inside its buffered Voronoi cell (module doc).

    ``reaction_s``, ``accel``, ``max_speed``: (m,) per UAV. ``obstacles`` (k, 2): other UAVs'
    stopping points that do not yield (landing or taking off at the boat); UAV i keeps 2 r from
    obstacle o where ``near[i, o]`` (their altitudes are close), all of it its own to keep, its
    limit taken relative to the obstacle's ``obstacle_velocity`` (k, 2): one riding the moving
    boat is followed at the boat's speed, not stopped for. ``obstacle_extra`` (k,): more room to
    keep from each obstacle, m (how far from the point given it may be). ``drift`` (m, 2): what
    moves each UAV besides its setpoint (a wind its autopilot does not cancel: the velocity flown
    less the one asked for), which the held command makes up for. ``walls``: more faces to stop at, as
    (rows, unit normals, distances) (the fence's: gcs.safety.fence.fence_walls), in the same programme.
    Returns a new array; rows whose faces are all beyond a stop from full speed are the command
    unchanged."""
    m = positions.shape[0]
    out = np.array(command, dtype=float, copy=True)
    if m == 0:
        return out
    k = 0 if obstacles is None or radius <= 0.0 else obstacles.shape[0]
    _held_in_cells(
        out,
        np.ascontiguousarray(positions, dtype=np.float64),
        float(radius),
        np.ascontiguousarray(reaction_s, dtype=np.float64),
        np.ascontiguousarray(accel, dtype=np.float64),
        np.ascontiguousarray(max_speed, dtype=np.float64),
        np.ascontiguousarray(obstacles if k else np.zeros((0, 2)), dtype=np.float64),
        np.ascontiguousarray(near if k and near is not None else np.ones((m, k), dtype=bool)),
        np.ascontiguousarray(obstacle_velocity if k and obstacle_velocity is not None else np.zeros((k, 2))),
        np.ascontiguousarray(obstacle_extra if k and obstacle_extra is not None else np.zeros(k), dtype=np.float64),
        np.ascontiguousarray(drift if drift is not None else np.zeros((m, 2)), dtype=np.float64),
        np.ascontiguousarray(walls[0] if walls is not None else np.zeros(0), dtype=np.int64),
        np.ascontiguousarray(walls[1] if walls is not None else np.zeros((0, 2)), dtype=np.float64).reshape(-1, 2),
        np.ascontiguousarray(walls[2] if walls is not None else np.zeros(0), dtype=np.float64),
    )
    return out


@numba.njit(cache=True, nogil=True)
def _held_in_cells(
    out, positions, radius, reaction_s, accel, max_speed, obstacles, near, obstacle_velocity,
    obstacle_extra, drift, wall_rows, wall_normals, wall_distances,
):  # fmt: skip
    """limit_to_buffered_cells row by row: each row's faces (the other UAVs', the obstacles', the
    walls'), each face's limit v_max(d) + the face's own speed - the drift along it; those full
    speed can reach (binding) go to the row's programme (``_held_commands``' rules)."""
    m = positions.shape[0]
    size = (m - 1 if radius > 0.0 else 0) + obstacles.shape[0] + wall_rows.size
    normals = np.empty((max(size, 1), 2))
    limits = np.empty(max(size, 1))
    walled = np.empty(max(size, 1), np.bool_)
    for i in range(m):
        count = 0
        t, a, top = reaction_s[i], accel[i], max_speed[i]
        for f in range(size):
            if radius > 0.0 and f < m - 1:  # the other UAVs' faces, j in order
                j = f if f < i else f + 1
                nx, ny, d = _face(positions, i, j, radius)
                carried, is_wall = 0.0, False
            elif f < (m - 1 if radius > 0.0 else 0) + obstacles.shape[0]:
                o = f - (m - 1 if radius > 0.0 else 0)
                if not near[i, o]:
                    continue
                gx, gy = obstacles[o, 0] - positions[i, 0], obstacles[o, 1] - positions[i, 1]
                length = max(math.hypot(gx, gy), 1e-9)
                nx, ny = gx / length, gy / length
                d = length - (2.0 * radius + obstacle_extra[o])
                carried = obstacle_velocity[o, 0] * nx + obstacle_velocity[o, 1] * ny
                is_wall = False
            else:
                w = f - (m - 1 if radius > 0.0 else 0) - obstacles.shape[0]
                if wall_rows[w] != i:
                    continue
                nx, ny, d, carried, is_wall = wall_normals[w, 0], wall_normals[w, 1], wall_distances[w], 0.0, True
            limit = _braking_speed(d, t, a) + carried - (drift[i, 0] * nx + drift[i, 1] * ny)
            if limit < top:  # a face that full speed can reach before stopping
                normals[count, 0], normals[count, 1], limits[count], walled[count] = nx, ny, limit, is_wall
                count += 1
        if count:
            _hold_row(out, i, normals[:count], limits[:count], walled[:count], top)


@numba.njit(cache=True, nogil=True)
def _hold_row(out, r, normals, limits, walls, top):
    """Row r's command held to its faces: the closest feasible command; where walls and other UAVs
    cannot all be kept, the other UAVs are (a fence has its margin, a UAV none); never faster than
    the UAV may fly (where the limits cannot all be met, this is the best it can do, in their
    direction)."""
    every = np.ones(limits.size, np.bool_)
    x, y = _closest_feasible(out[r, 0], out[r, 1], normals, limits, every)
    if walls.any() and not walls.all():
        apart = ~walls
        if _violation(x, y, normals, limits, apart) > FEASIBLE_TOL:
            x, y = _closest_feasible(out[r, 0], out[r, 1], normals, limits, apart)
    speed = math.hypot(x, y)
    scale = min(1.0, top / speed) if speed > 0.0 else 1.0
    out[r, 0], out[r, 1] = x * scale, y * scale


def closest_approach(positions: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """Every unordered pair (a < b) of rows and their distance in the plane."""
    a, b = _unordered_pairs(positions.shape[0])
    gap = positions[b] - positions[a]
    return a, b, np.hypot(gap[:, 0], gap[:, 1])


def close_pairs(
    positions: NDArray[np.float64],
    airborne: NDArray[np.bool_],
    altitude: NDArray[np.float64],
    within_m: float,
    layer_m: float,
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """The pairs (i < j) of ``airborne`` rows closer than ``within_m`` in the plane and than
    ``layer_m`` in altitude, and their distances in the plane: a separation breach. One
    compiled pass (closest_approach and a few masks were 20 us of every tick)."""
    return _close_pairs(
        np.ascontiguousarray(positions, dtype=np.float64), airborne, altitude, float(within_m), float(layer_m)
    )


@numba.njit(cache=True, nogil=True)
def _close_pairs(positions, airborne, altitude, within_m, layer_m):  # fmt: skip
    m = positions.shape[0]
    count = 0
    first = np.empty(0, np.intp)
    second = np.empty(0, np.intp)
    apart = np.empty(0)
    for fill in range(2):
        for i in range(m):
            if not airborne[i]:
                continue
            for j in range(i + 1, m):
                if not airborne[j]:
                    continue
                d = math.hypot(positions[j, 0] - positions[i, 0], positions[j, 1] - positions[i, 1])
                if d < within_m and abs(altitude[i] - altitude[j]) < layer_m:
                    if fill:
                        first[count], second[count], apart[count] = i, j, d
                    count += 1
        if not fill:
            first, second, apart = np.empty(count, np.intp), np.empty(count, np.intp), np.empty(count)
            count = 0
    return first, second, apart


@lru_cache(maxsize=64)
def _ordered_pairs(m: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Every (i, j), i != j, of m rows (kept: asked for every tick, for a handful of sizes)."""
    i, j = np.nonzero(~np.eye(m, dtype=bool))
    i.setflags(write=False)
    j.setflags(write=False)
    return i, j


@lru_cache(maxsize=64)
def _unordered_pairs(m: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    a, b = np.triu_indices(m, k=1)
    a.setflags(write=False)
    b.setflags(write=False)
    return a, b
