"""Take-off turns for vehicles that start on one spot (docs/safety.md): pure functions over
arrays, used by both backends before the mission (SITL puts every copter at its home; on the
mock, UAVs that start on one spot in one layer start on the ground there).

- Vehicles within the separation of each other take off one after the other, the one bound
  highest first (ties: the later row first), each once the last is a layer up
  (ALTITUDE_GAP_M + 1 m), so that none climbs through another.
- Vehicles that share their spot and their layer (bound less than ALTITUDE_GAP_M apart) cannot
  be kept apart by altitude: each, once up, moves off the spot along a direction of its own
  (the j-th of m: 2 pi j / m) as far as keeps every two of them the separation (and
  MOVE_OUT_MARGIN_M) apart, R = max(s, s / (2 sin(pi / m))); the next climbs into the layer only
  once it has gone. The last of a group stays on the spot.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from gcs.safety import ALTITUDE_GAP_M

MOVE_OUT_SPEED = 2.0  # m/s: a vehicle sharing its spot and layer moves off it this fast
HOLD_GAIN = 0.5  # 1/s: a vehicle up before the mission is pulled back to its spot this hard ...
HOLD_SPEED = 1.0  # m/s: ... and at most this fast
MOVE_OUT_MARGIN_M = 1.0  # and this much further than the separation
CLIMBED_M = ALTITUDE_GAP_M + 1.0  # a vehicle this high is a layer above the next to take off


def takeoff_rank(bound: NDArray[np.float64]) -> NDArray[np.intp]:
    """Each vehicle's place in the take-off order (0 first): highest bound altitude first, and
    of equal ones the later row first."""
    order = np.lexsort((-np.arange(bound.size), -np.asarray(bound, dtype=float)))
    rank = np.empty(bound.size, dtype=np.intp)
    rank[order] = np.arange(bound.size)
    return rank


def clear_to_climb(
    i: int,
    position: NDArray[np.float64],
    seen: NDArray[np.bool_],
    bound: NDArray[np.float64],
    told: NDArray[np.bool_],
    flying: NDArray[np.bool_],
    grounded: NDArray[np.bool_],
    altitude: NDArray[np.float64],
    separation: float,
) -> bool:
    """Whether vehicle ``i`` may take off now (module doc). ``position`` (n, 2) and ``altitude``
    (n,, above its spot) as last seen (``seen``); ``bound`` the altitudes they climb to; ``told``
    those told to take off, ``flying`` those up and on velocity setpoints, ``grounded`` those on
    the ground."""
    if separation <= 0.0 or not seen[i]:
        return True
    gap = position - position[i]
    close = seen & (np.hypot(gap[:, 0], gap[:, 1]) < separation)
    close[i] = False
    rank = takeoff_rank(bound)
    for j in np.flatnonzero(close):
        if told[j] and not flying[j] and altitude[j] < CLIMBED_M:
            return False  # still low on the way up: the next waits for a layer between them
        if told[j] and abs(bound[j] - bound[i]) < ALTITUDE_GAP_M:
            return False  # in the layer this one climbs to, still over the spot: it moves off first
        if not told[j] and grounded[j] and rank[j] < rank[i]:
            return False  # it goes first
    return True


def spot_group(
    i: int, position: NDArray[np.float64], seen: NDArray[np.bool_], bound: NDArray[np.float64], separation: float
) -> list[int]:
    """The vehicles (``i`` among them) on its spot, within the separation, bound to its layer,
    in their take-off order."""
    gap = position - position[i]
    mates = np.flatnonzero(
        seen & (np.hypot(gap[:, 0], gap[:, 1]) < separation) & (np.abs(bound - bound[i]) < ALTITUDE_GAP_M)
    )
    rank = takeoff_rank(bound)
    return sorted(mates.tolist(), key=lambda j: rank[j])


def way_out(i: int, group: list[int], separation: float) -> tuple[NDArray[np.float64], float] | None:
    """Where vehicle ``i`` of ``group`` (its spot and layer, in take-off order) goes once up:
    the direction (unit) and how far from the spot (module doc); None for one alone or the last."""
    if separation <= 0.0 or len(group) < 2 or group[-1] == i:
        return None
    keep = separation + MOVE_OUT_MARGIN_M
    far = max(keep, 0.5 * keep / math.sin(math.pi / len(group)))
    angle = 2.0 * math.pi * group.index(i) / len(group)
    return np.array([math.cos(angle), math.sin(angle)]), far


def move_out_velocity(
    here: NDArray[np.float64], plan: tuple[NDArray[np.float64], NDArray[np.float64], float] | None
) -> tuple[NDArray[np.float64], bool]:
    """The velocity for a vehicle up on its spot: along its way out (``plan``: the spot, the
    direction, how far) until it is that far from the spot, then none; and whether it is done."""
    if plan is None:
        return np.zeros(2), True
    spot, way, far = plan
    if float(np.hypot(*(here - spot))) < far:
        return MOVE_OUT_SPEED * way, False
    return np.zeros(2), True


def hold_spot_velocity(here: NDArray[np.float64], spot: NDArray[np.float64]) -> NDArray[np.float64]:
    """The velocity that keeps a vehicle on its spot until the mission starts. A zero velocity
    does not: PX4 holds no position under velocity setpoints, and SIH's quad was seen to wander
    2-3 m in 20 s of them, so that copters that took off 5 m apart met inside the separation."""
    pull = HOLD_GAIN * (np.asarray(spot, dtype=float) - np.asarray(here, dtype=float))
    speed = float(np.hypot(*pull))
    return pull if speed <= HOLD_SPEED else pull * (HOLD_SPEED / speed)


def transit_layer(
    row: int, bound: NDArray[np.float64], taken: NDArray[np.float64], ceiling: float | None = None
) -> float:
    """The altitude UAV ``row`` flies home and waits at (docs/safety.md, "Altitude layers").

    Its own ``bound`` altitude when no other UAV's is within ALTITUDE_GAP_M of it: crossing paths
    are then a layer apart already. Otherwise (fleets that give several UAVs one altitude) the
    lowest of the layers above every bound altitude, CLIMBED_M apart (the first CLIMBED_M above
    the highest), that no UAV already homing holds (``taken``) and that is not above
    ``ceiling`` (the fence's); its own when none is left."""
    own = float(bound[row])
    others = np.delete(np.asarray(bound, dtype=float), row)
    if not np.any(np.abs(others - own) < ALTITUDE_GAP_M):
        return own
    held = np.asarray(taken, dtype=float)
    top = float(np.max(bound))
    for k in range(1, bound.size + 1):
        layer = top + CLIMBED_M * k
        if ceiling is not None and layer > ceiling:
            break
        if not np.any(np.abs(held - layer) < ALTITUDE_GAP_M):
            return layer
    return own
