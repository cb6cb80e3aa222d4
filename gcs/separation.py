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
    return closest_feasible_rows(wanted[None, :], normals[None, :, :], limits[None, :])[0]


# Candidates of all rows at once are (rows, candidates, faces) arrays: rows go in chunks of at
# most this many elements (a fleet whose UAVs each have scores of binding faces).
CANDIDATE_BUDGET = 2_000_000


def closest_feasible_rows(
    wanted: NDArray[np.float64], normals: NDArray[np.float64], limits: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``closest_feasible`` for many rows at once: ``wanted`` (R, 2), ``normals`` (R, K, 2),
    ``limits`` (R, K); a face with normal (0, 0) and an infinite limit is padding.

    The optimum of a 2-D quadratic programme is the wanted point, its projection on one face's
    line, or two lines' crossing: every candidate of every row is made and checked in one pass."""
    rows, k = limits.shape
    out = np.empty((rows, 2))
    per_row = (1 + k + k * (k - 1) // 2) * max(k, 1)
    step = max(1, CANDIDATE_BUDGET // per_row)
    for start in range(0, rows, step):
        part = slice(start, min(rows, start + step))
        out[part] = _closest_feasible_chunk(wanted[part], normals[part], limits[part])
    return out


def _closest_feasible_chunk(
    wanted: NDArray[np.float64], normals: NDArray[np.float64], limits: NDArray[np.float64]
) -> NDArray[np.float64]:
    k = limits.shape[1]
    finite = np.isfinite(limits)
    bound = np.where(finite, limits, 0.0)  # padding: a zero normal at zero is met by any v
    excess = np.einsum("rkc,rc->rk", normals, wanted) - bound
    projections = wanted[:, None, :] - excess[:, :, None] * normals  # (R, K, 2)
    a, b = np.triu_indices(k, 1)
    na, nb, la, lb = normals[:, a], normals[:, b], bound[:, a], bound[:, b]
    det = na[..., 0] * nb[..., 1] - na[..., 1] * nb[..., 0]
    solvable = np.abs(det) > 1e-9
    safe = np.where(solvable, det, 1.0)
    crossings = np.stack(
        [(la * nb[..., 1] - lb * na[..., 1]) / safe, (na[..., 0] * lb - nb[..., 0] * la) / safe], axis=-1
    )  # (R, P, 2): Cramer's rule on [na; nb] v = [la, lb]
    points = np.concatenate([wanted[:, None, :], projections, crossings], axis=1)  # (R, C, 2)
    violation = (np.einsum("rck,rfk->rcf", points, normals) - bound[:, None, :]).max(axis=2)
    violation[:, 1 : 1 + k] = np.where(finite, violation[:, 1 : 1 + k], np.inf)
    violation[:, 1 + k :] = np.where(solvable, violation[:, 1 + k :], np.inf)
    distance = np.hypot(*(points - wanted[:, None, :]).transpose(2, 0, 1))
    feasible = violation <= FEASIBLE_TOL
    pick = np.where(
        feasible.any(axis=1),
        np.argmin(np.where(feasible, distance, np.inf), axis=1),
        np.argmin(violation, axis=1),
    )
    return points[np.arange(points.shape[0]), pick]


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
    i, normal, limit, wall = i[order], normal[order], limit[order], wall[order]
    rows, first, count = np.unique(i, return_index=True, return_counts=True)
    slot = np.arange(i.size) - np.repeat(first, count)  # each face's place among its row's
    which = np.repeat(np.arange(rows.size), count)
    k = int(count.max())
    normals = np.zeros((rows.size, k, 2))
    limits = np.full((rows.size, k), np.inf)
    normals[which, slot] = normal
    limits[which, slot] = limit
    held = closest_feasible_rows(out[rows], normals, limits)
    walled = np.zeros((rows.size, k), dtype=bool)
    walled[which, slot] = wall
    mixed = walled.any(axis=1) & (np.isfinite(limits) & ~walled).any(axis=1)
    if mixed.any():
        # Where the walls and the other UAVs cannot all be kept, the other UAVs are: a fence
        # has its margin, a UAV none.
        apart = np.isfinite(limits) & ~walled
        broken = (np.einsum("rkc,rc->rk", normals, held) > np.where(apart, limits, np.inf) + FEASIBLE_TOL).any(axis=1)
        redo = mixed & broken
        if redo.any():
            held[redo] = closest_feasible_rows(
                out[rows[redo]],
                np.where(apart[redo, :, None], normals[redo], 0.0),
                np.where(apart[redo], limits[redo], np.inf),
            )
    # Never faster than the UAV may fly: where the limits cannot all be met, this is the best it
    # can do, in their direction.
    speed = np.hypot(held[:, 0], held[:, 1])
    scale = np.minimum(1.0, max_speed[rows] / np.where(speed > 0.0, speed, 1.0))
    out[rows] = held * scale[:, None]
    return out


def closest_approach(positions: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """Every unordered pair (a < b) of rows and their distance in the plane."""
    a, b = np.triu_indices(positions.shape[0], k=1)
    gap = positions[b] - positions[a]
    return a, b, np.hypot(gap[:, 0], gap[:, 1])
