"""The tick's compiled passes (numba): each fuses what was a dozen or more numpy calls on a few
rows, which cost more in numpy's per-call overhead than in arithmetic (docs/performance.md).

- ``phase_moves``: what the vehicles' reports move the mission on by (stage "phases").
- ``who_is_controlled``: who the tick controls, and its arrays to fill (stage "targets").
- ``guarded_commands`` (with ``not_yielding``): the covering UAVs' commands held to their
  buffered cells and the fence (stage "guards").
- ``tick_outcome``: what the tick ends with: errors, who is inside, fence and band distances,
  close pairs (stage "outcome").

Each is longer than a reader would like a function to be: one pass over the rows is the point
(split, each piece would loop over the rows again and build its own arrays). They read and
write plain arrays, in place where the docstring says so; the codes are gcs.mission.codes'.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from gcs.coverage.voronoi import inside_rings
from gcs.mission.codes import (
    CHARGING,
    COVERING,
    DESCENDING,
    DOWN,
    FLYING,
    LANDED,
    LANDING,
    LAUNCHING,
    READY,
    RETURNING,
    WAITING,
)
from gcs.safety.fence import _dense_outside, _dense_walls, band_excess
from gcs.safety.separation import _close_pairs, _held_in_cells


@numba.njit(cache=True, nogil=True)
def not_yielding(
    phase: NDArray[np.int_],
    airborne: NDArray[np.bool_],
    altitude: NDArray[np.float64],
    cruise: NDArray[np.float64],
    caught_up: NDArray[np.bool_],
    cover_rows: NDArray[np.intp],
    band: float,
) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
    """Who the covering UAVs (``cover_rows``) do not yield: UAVs landing, taking off or holding at
    the boat, in the air (their rows, ascending); and near[i, o], whether covering UAV i keeps clear
    of o's column. It does below one landing or holding at the boat to land, above one taking off
    (up to its altitude ``cruise``), level with one on its way home; within ``band`` m.
    Compiled: a few dozen numpy calls on a few UAVs were 50 us of each tick."""
    count = 0
    others = np.empty(phase.shape[0], np.intp)
    for row in range(phase.shape[0]):
        p = phase[row]
        if airborne[row] and p in (LANDING, LAUNCHING, WAITING, RETURNING):
            others[count] = row
            count += 1
    others = others[:count]
    near = np.empty((cover_rows.shape[0], count), np.bool_)
    for o in range(count):
        row = others[o]
        p, theirs = phase[row], altitude[row]
        top = cruise[row] if p == LAUNCHING else theirs
        down = p in (LANDING, WAITING) or (p == RETURNING and caught_up[row])
        for i in range(cover_rows.shape[0]):
            mine = altitude[cover_rows[i]]
            near[i, o] = mine < theirs + band if down else (mine > theirs - band) and (mine < top + band)
    return others, near


@numba.njit(cache=True, nogil=True)
def guarded_commands(
    command, stop_at, cover_rows, controlled, phase, airborne, altitude, cruise, caught_up, band, velocity,
    predicted, keep_radius, dt, accel, max_speed, braking, usv_position, usv_velocity, swing, dense_walls,
    fence_a, fence_b, inset, wall_rows, wall_normals, wall_distances,
):  # fmt: skip
    """The covering UAVs' commands held (in place) to their buffered cells and the fence, in one
    compiled pass: the fence's walls at the controlled rows' stopping points (``dense_walls``:
    from the fence's segments, gcs.safety.fence; else the ``wall_*`` given, rows of the fleet), who the
    covering UAVs do not yield (``not_yielding``; one landing is kept clear of as its pad grown
    by its ``swing``) and gcs.safety.separation's programme for each covering row. Returns the walls
    (rows of the fleet, normals, distances less ``inset``) and how many covering rows the cells
    changed."""
    if dense_walls:
        m = controlled.shape[0]
        points, reach = np.empty((m, 2)), np.empty(m)
        for c in range(m):
            row = controlled[c]
            points[c, 0], points[c, 1] = stop_at[row, 0], stop_at[row, 1]
            # A stop from full speed, and a metre for what a tick misses.
            reach[c] = max_speed[row] * dt + braking[row] + (1.0 + inset)
        at, wall_normals, distance = _dense_walls(points, fence_a, fence_b, reach)
        wall_rows, wall_distances = np.empty(at.shape[0], np.intp), np.empty(at.shape[0])
        for w in range(at.shape[0]):
            wall_rows[w], wall_distances[w] = controlled[at[w]], distance[w] - inset
    k = cover_rows.shape[0]
    if k == 0 or keep_radius <= 0.0:
        return wall_rows, wall_normals, wall_distances, 0
    others, near = not_yielding(phase, airborne, altitude, cruise, caught_up, cover_rows, band)
    obstacles, moving, extra = np.empty((others.shape[0], 2)), np.empty((others.shape[0], 2)), np.zeros(others.shape[0])
    for o in range(others.shape[0]):
        row = others[o]
        if phase[row] == LANDING:  # the pad, as it moves, grown by how far the UAV strays from it
            obstacles[o, 0], obstacles[o, 1] = usv_position[0], usv_position[1]
            moving[o, 0], moving[o, 1], extra[o] = usv_velocity[0], usv_velocity[1], swing[row]
        else:
            obstacles[o, 0], obstacles[o, 1] = stop_at[row, 0], stop_at[row, 1]
            moving[o, 0], moving[o, 1] = velocity[row, 0], velocity[row, 1]
    slot = np.full(stop_at.shape[0], -1, np.intp)
    held, points, drift = np.empty((k, 2)), np.empty((k, 2)), np.empty((k, 2))
    reaction, own_accel, top = np.full(k, dt), np.empty(k), np.empty(k)
    for i in range(k):
        row = cover_rows[i]
        slot[row] = i
        held[i, 0], held[i, 1] = command[row, 0], command[row, 1]
        points[i, 0], points[i, 1] = stop_at[row, 0], stop_at[row, 1]
        drift[i, 0], drift[i, 1] = velocity[row, 0] - predicted[row, 0], velocity[row, 1] - predicted[row, 1]
        own_accel[i], top[i] = accel[row], max_speed[row]
    mine = 0
    for w in range(wall_rows.shape[0]):
        mine += slot[wall_rows[w]] >= 0
    rows, normals, distances = np.empty(mine, np.int64), np.empty((mine, 2)), np.empty(mine)
    mine = 0
    for w in range(wall_rows.shape[0]):  # the covering rows' walls, numbered by their place
        if slot[wall_rows[w]] >= 0:
            rows[mine], distances[mine] = slot[wall_rows[w]], wall_distances[w]
            normals[mine, 0], normals[mine, 1] = wall_normals[w, 0], wall_normals[w, 1]
            mine += 1
    _held_in_cells(
        held, points, keep_radius, reaction, own_accel, top, obstacles, near, moving, extra, drift, rows, normals,
        distances,
    )  # fmt: skip
    changed = 0
    for i in range(k):
        row = cover_rows[i]
        if abs(held[i, 0] - command[row, 0]) > 1e-12 or abs(held[i, 1] - command[row, 1]) > 1e-12:
            changed += 1
    if changed:
        for i in range(k):
            command[cover_rows[i], 0], command[cover_rows[i], 1] = held[i, 0], held[i, 1]
    return wall_rows, wall_normals, wall_distances, changed


# What phase_moves logs, in the order it decides them.
LINK_LOST, LINK_RECOVERED, MOVE_LANDED, MOVE_REJOIN, MOVE_TIMEOUT, MOVE_GROUNDED, MOVE_AT_BOAT = range(7)


@numba.njit(cache=True, nogil=True)
def phase_moves(
    phase, since, flight, link_ok, was_link_ok, t, timeout, positions, usv, swing, decay, caught_up, land_radius,
):  # fmt: skip
    """What the vehicles' reports move the mission on by, in one compiled pass (each check was a
    few numpy calls, most ticks for nobody), in this order: links lost and recovered (against
    ``was_link_ok``, updated), landed (LANDING and on the ground: CHARGING), rejoined (LAUNCHING
    and flying: COVERING), landing timeouts (LANDING for longer than ``timeout``: DOWN), grounded
    (heard, on the ground while COVERING, RETURNING or WAITING: READY if covering, else CHARGING),
    each landing UAV's ``swing`` (its offset from the pad, the larger of now and the last one
    times ``decay``; 0 for the others) and RETURNING UAVs at the boat (``caught_up``, within
    ``land_radius``, flying: WAITING). ``phase`` and ``since`` are updated in place; returns the
    log: (row, what, the phase it left) per move; the phases the scheduler sees the UAVs in now
    (a UAV not heard is DOWN), as a bit mask; and who is in the air and heard."""
    n = phase.shape[0]
    log = np.empty((4 * n + 1, 3), np.int64)
    count = 0
    for i in range(n):
        if link_ok[i] != was_link_ok[i]:
            log[count, 0], log[count, 1], log[count, 2] = i, LINK_RECOVERED if link_ok[i] else LINK_LOST, phase[i]
            count += 1
            was_link_ok[i] = link_ok[i]
    for step in range(4):
        for i in range(n):
            p = phase[i]
            flying = flight[i] == FLYING and link_ok[i]
            if step == 0 and p == LANDING and flight[i] == LANDED:
                move, to = MOVE_LANDED, CHARGING
            elif step == 1 and p == LAUNCHING and flying:
                move, to = MOVE_REJOIN, COVERING
            elif step == 2 and p == LANDING and t - since[i] > timeout:
                move, to = MOVE_TIMEOUT, DOWN
            elif step == 3 and link_ok[i] and flight[i] == LANDED and p in (COVERING, RETURNING, WAITING):
                move, to = MOVE_GROUNDED, READY if p == COVERING else CHARGING
            else:
                continue
            phase[i], since[i] = to, t
            log[count, 0], log[count, 1], log[count, 2] = i, move, p
            count += 1
    for i in range(n):
        offset = np.hypot(positions[i, 0] - usv[0], positions[i, 1] - usv[1])
        swing[i] = max(offset, swing[i] * decay) if phase[i] == LANDING else 0.0
        near = offset < land_radius
        if phase[i] == RETURNING and caught_up[i] and near and flight[i] == FLYING and link_ok[i]:
            phase[i], since[i] = WAITING, t
            log[count, 0], log[count, 1], log[count, 2] = i, MOVE_AT_BOAT, RETURNING
            count += 1
    seen = 0
    heard_up = np.empty(n, np.bool_)
    for i in range(n):
        seen |= 1 << (phase[i] if link_ok[i] else DOWN)
        heard_up[i] = flight[i] != LANDED and link_ok[i]
    return log[:count], seen, heard_up


@numba.njit(cache=True, nogil=True)
def who_is_controlled(phase, flight, link_ok):  # fmt: skip
    """Who the tick controls, in one compiled pass (a dozen numpy calls on a few rows were a
    twentieth of the tick): covering (flying, heard, COVERING), homing (flying, heard, RETURNING
    or WAITING), landing (heard, LANDING, and its autopilot landing), on the way to the USV
    (homing or landing), the covering rows and the controlled ones (covering, or on the way to
    the USV), how many are homing and landing; and the tick's arrays to fill: targets (NaN),
    masses and commands (0)."""
    n = phase.shape[0]
    covering, homing = np.zeros(n, np.bool_), np.zeros(n, np.bool_)
    landing, to_usv = np.zeros(n, np.bool_), np.zeros(n, np.bool_)
    cover_count = controlled_count = homing_count = landing_count = 0
    for i in range(n):
        flying = flight[i] == FLYING and link_ok[i]
        covering[i] = flying and phase[i] == COVERING
        homing[i] = flying and (phase[i] == RETURNING or phase[i] == WAITING)
        landing[i] = link_ok[i] and phase[i] == LANDING and flight[i] == DESCENDING
        to_usv[i] = homing[i] or landing[i]
        cover_count += covering[i]
        homing_count += homing[i]
        landing_count += landing[i]
        controlled_count += covering[i] or homing[i] or landing[i]
    cover_rows, controlled = np.empty(cover_count, np.intp), np.empty(controlled_count, np.intp)
    c = k = 0
    for i in range(n):
        if covering[i]:
            cover_rows[c] = i
            c += 1
        if covering[i] or homing[i] or landing[i]:
            controlled[k] = i
            k += 1
    target, mass, command = np.full((n, 2), np.nan), np.zeros(n), np.zeros((n, 2))
    return covering, homing, landing, to_usv, cover_rows, controlled, homing_count, landing_count, target, mass, command


@numba.njit(cache=True, nogil=True)
def tick_outcome(
    positions, altitude, flight, link_ok, phase, covering, target, mass, ra, rb, fence_a, fence_b, fence_out,
    low, high, within_m, layer_m, was_outside, was_out_of_band,
):  # fmt: skip
    """What a tick ends with, in one compiled pass (a dozen numpy calls each were most of its
    tail): who is airborne (not on the ground, and heard), each covering UAV's |p - c| and m_i
    (NaN for the others), who is inside D(t) (the even-odd rule over its rings ``ra`` -> ``rb``),
    how far each airborne UAV is outside the fence (``_dense_outside`` over its segments
    ``fence_a`` -> ``fence_b``; none given: ``fence_out`` as it is) and outside the altitude band
    [low, high] (those held to their altitude: covering, or at or on their way to the boat),
    whether either changed for anyone since ``was_outside``/``was_out_of_band``, and the pairs
    closer than the separation (``_close_pairs``; none when ``within_m`` is 0)."""
    n = positions.shape[0]
    airborne = np.empty(n, np.bool_)
    error, mass_seen = np.full(n, np.nan), np.full(n, np.nan)
    for i in range(n):
        airborne[i] = flight[i] != LANDED and link_ok[i]
        if covering[i]:
            error[i] = np.hypot(positions[i, 0] - target[i, 0], positions[i, 1] - target[i, 1])
            mass_seen[i] = mass[i]
    inside = inside_rings(positions, ra, rb)
    if fence_a.shape[0]:
        fence_out = _dense_outside(positions, airborne, fence_a, fence_b)
    band_out = np.zeros(n)
    crossed = False
    for i in range(n):
        if airborne[i] and (phase[i] == COVERING or phase[i] == RETURNING or phase[i] == WAITING):
            band_out[i] = band_excess(altitude[i], low, high)
        if (fence_out[i] > 0.0) != was_outside[i] or (band_out[i] > 0.0) != was_out_of_band[i]:
            crossed = True
    if within_m > 0.0:
        first, second, apart = _close_pairs(positions, airborne, altitude, within_m, layer_m)
    else:
        first, second, apart = np.empty(0, np.intp), np.empty(0, np.intp), np.empty(0)
    return airborne, error, mass_seen, inside, fence_out, band_out, crossed, first, second, apart
