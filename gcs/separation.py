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

Pure functions over numpy arrays; the fleet manager calls ``limit_to_buffered_cells`` after its
controller (docs/safety.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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


def braking_speed(
    d: NDArray[np.float64], reaction_s: NDArray[np.float64], accel: NDArray[np.float64]
) -> NDArray[np.float64]:
    """v_max(d): the speed towards a face d metres away that stops at the face (negative when d < 0:
    away from it, making up the shortfall over PART_S)."""
    d = np.asarray(d, dtype=float)
    t = np.maximum(np.asarray(reaction_s, dtype=float), 1e-6)
    a = np.asarray(accel, dtype=float)
    linear = d / t
    with np.errstate(invalid="ignore", over="ignore"):
        curved = np.where(np.isfinite(a), a * (np.sqrt(t * t + 2.0 * np.maximum(d, 0.0) / a) - t), linear)
    return np.where(d > 0.0, np.minimum(curved, linear), d / np.maximum(t, PART_S))


def buffered_cell_faces(
    positions: NDArray[np.float64], radius: float
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]]:
    """Every ordered pair (i, j), i != j: the unit normal n_ij (towards j) of i's buffered face
    and its distance d_ij = |p_j - p_i| / 2 - radius from p_i. Coincident UAVs get an arbitrary
    but opposite normal each (they must part)."""
    m = positions.shape[0]
    i, j = np.nonzero(~np.eye(m, dtype=bool))
    gap = positions[j] - positions[i]
    length = np.hypot(gap[:, 0], gap[:, 1])
    same = length < 1e-6
    if same.any():  # a fleet started from one point: each UAV parts along a direction of its own
        angle = GOLDEN_ANGLE * np.arange(m)
        spread = np.stack([np.cos(angle), np.sin(angle)], axis=1)
        gap[same] = spread[j[same]] - spread[i[same]]
    normal = gap / np.hypot(gap[:, 0], gap[:, 1])[:, None]
    return i, j, normal, 0.5 * length - radius


def closest_feasible(
    wanted: NDArray[np.float64], normals: NDArray[np.float64], limits: NDArray[np.float64]
) -> NDArray[np.float64]:
    """argmin |v - wanted| subject to normals[k] . v <= limits[k] (2-D). If no v meets them all
    (faces closing in from both sides), the one that breaks the worst of them least."""
    normals = np.ascontiguousarray(normals, dtype=np.float64).reshape(-1, 2)
    limits = np.ascontiguousarray(limits, dtype=np.float64).reshape(-1)
    x, y = _closest_feasible(float(wanted[0]), float(wanted[1]), normals, limits, np.ones(limits.size, np.bool_))
    return np.array([x, y])


@numba.njit(cache=True)
def _violation(x, y, normals, limits, use):
    worst = -np.inf
    for f in range(limits.size):
        if use[f]:
            worst = max(worst, normals[f, 0] * x + normals[f, 1] * y - limits[f])
    return worst


@numba.njit(cache=True)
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


@numba.njit(cache=True)
def _held_commands(out, row_of, normal, limit, wall, max_speed):
    """Each row's command held to its faces (``row_of`` sorted): the closest feasible command;
    where walls and other UAVs cannot all be kept, the other UAVs are (a fence has its margin, a
    UAV none); never faster than the UAV may fly (where the limits cannot all be met, this is the
    best it can do, in their direction)."""
    f = 0
    while f < row_of.size:
        r = row_of[f]
        g = f
        while g < row_of.size and row_of[g] == r:
            g += 1
        normals, limits, walls = normal[f:g], limit[f:g], wall[f:g]
        every = np.ones(g - f, np.bool_)
        x, y = _closest_feasible(out[r, 0], out[r, 1], normals, limits, every)
        if walls.any() and not walls.all():
            apart = ~walls
            if _violation(x, y, normals, limits, apart) > FEASIBLE_TOL:
                x, y = _closest_feasible(out[r, 0], out[r, 1], normals, limits, apart)
        speed = math.hypot(x, y)
        scale = min(1.0, max_speed[r] / speed) if speed > 0.0 else 1.0
        out[r, 0], out[r, 1] = x * scale, y * scale
        f = g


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
    (rows, unit normals, distances) (the fence's: gcs.fence.fence_walls), in the same programme.
    Returns a new array; rows whose faces are all beyond a stop from full speed are the command
    unchanged."""
    out = np.array(command, dtype=float, copy=True)
    m = positions.shape[0]
    if radius > 0.0:
        i, _, normal, distance = buffered_cell_faces(positions, radius)
    else:
        i, normal, distance = np.zeros(0, np.intp), np.zeros((0, 2)), np.zeros(0)
    carried = np.zeros(i.size)  # the speed a face itself moves at along its normal
    if radius > 0.0 and obstacles is not None and obstacles.shape[0]:
        rows, cols = np.nonzero(near if near is not None else np.ones((m, obstacles.shape[0]), dtype=bool))
        gap = obstacles[cols] - positions[rows]
        length = np.maximum(np.hypot(gap[:, 0], gap[:, 1]), 1e-9)
        towards = gap / length[:, None]
        i = np.concatenate([i, rows])
        normal = np.concatenate([normal, towards])
        room = 2.0 * radius if obstacle_extra is None else 2.0 * radius + obstacle_extra[cols]
        distance = np.concatenate([distance, length - room])
        moving = (
            np.zeros(rows.size)
            if obstacle_velocity is None
            else np.einsum("pk,pk->p", obstacle_velocity[cols], towards)
        )
        carried = np.concatenate([carried, moving])
    wall = np.zeros(i.size, dtype=bool)
    if walls is not None and walls[0].size:
        i = np.concatenate([i, walls[0]])
        normal = np.concatenate([normal, walls[1]])
        distance = np.concatenate([distance, walls[2]])
        carried = np.concatenate([carried, np.zeros(walls[0].size)])
        wall = np.concatenate([wall, np.ones(walls[0].size, dtype=bool)])
    if i.size == 0:
        return out
    limit = braking_speed(distance, reaction_s[i], accel[i]) + carried
    if drift is not None:
        limit = limit - np.einsum("pk,pk->p", drift[i], normal)
    binding = limit < max_speed[i]  # a face that full speed can reach before stopping
    if not binding.any():
        return out
    i, normal, limit, wall = i[binding], normal[binding], limit[binding], wall[binding]
    order = np.argsort(i, kind="stable")
    _held_commands(
        out,
        np.ascontiguousarray(i[order], dtype=np.int64),
        np.ascontiguousarray(normal[order]),
        np.ascontiguousarray(limit[order]),
        np.ascontiguousarray(wall[order]),
        np.ascontiguousarray(max_speed, dtype=np.float64),
    )
    return out


def closest_approach(positions: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """Every unordered pair (a < b) of rows and their distance in the plane."""
    a, b = np.triu_indices(positions.shape[0], k=1)
    gap = positions[b] - positions[a]
    return a, b, np.hypot(gap[:, 0], gap[:, 1])
