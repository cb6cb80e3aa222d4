"""The fleet manager: one control tick, telemetry -> region/density -> CVT -> control -> setpoints.

It owns no socket and does not know which backend it drives: it talks to ``Vehicle`` objects
and a ``Backend`` only through their interface. Per-UAV state is kept in arrays in fleet-file
order, indexed by each UAV's row; state that must follow a UAV through reconfigurations (the
controller's d_hat, the targets' history) is keyed by id where it lives.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numba
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from gcs.battery import Decisions, Phase, Scheduler, UavStatus, UsvState, intercept
from gcs.config import FleetConfig
from gcs.control import CentroidMotion, Controller
from gcs.control.response import pending
from gcs.coverage.cvt import CVTResult, cvt
from gcs.coverage.density import Gaussian
from gcs.coverage.motion import TargetHistory
from gcs.coverage.region import RegionMotion
from gcs.coverage.voronoi import Region, inside_rings, region_rings
from gcs.fence import FenceShape, _dense_outside, _dense_walls, band_excess, fence_outside, fence_walls
from gcs.regions import Fence
from gcs.separation import _close_pairs, _held_in_cells, limit_to_buffered_cells
from gcs.summary import ALTITUDE_GAP_M
from gcs.takeoff import CLIMBED_M, transit_layer
from gcs.vehicles.base import Backend, FleetTelemetry, Flight, UsvTelemetry

# Plain ints for the hot path: an enum member lookup costs as much as the comparison itself.
COVERING, RETURNING, WAITING, LANDING, CHARGING, READY, LAUNCHING, DOWN = (int(p) for p in Phase)
FLYING, LANDED, DESCENDING = int(Flight.FLYING), int(Flight.LANDED), int(Flight.LANDING)
_PHASE_TABLES: dict[tuple[int, ...], NDArray[np.bool_]] = {}


def in_phases(phase: NDArray[np.int_], *codes: int) -> NDArray[np.bool_]:
    """phase in codes, elementwise (np.isin costs tens of microseconds; a table lookup one). A
    phase of -1 (not seen yet) is in none."""
    table = _PHASE_TABLES.get(codes)
    if table is None:
        table = np.zeros(len(Phase) + 1, dtype=bool)
        table[list(codes)] = True
        _PHASE_TABLES[codes] = table
    return table[phase]


@numba.njit(cache=True, nogil=True)
def _not_yielding(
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
def _guarded_commands(
    command, stop_at, cover_rows, controlled, phase, airborne, altitude, cruise, caught_up, band, velocity,
    predicted, keep_radius, dt, accel, max_speed, braking, usv_position, usv_velocity, swing, dense_walls,
    fence_a, fence_b, inset, wall_rows, wall_normals, wall_distances,
):  # fmt: skip
    """The covering UAVs' commands held (in place) to their buffered cells and the fence, in one
    compiled pass: the fence's walls at the controlled rows' stopping points (``dense_walls``:
    from the fence's segments, gcs.fence; else the ``wall_*`` given, rows of the fleet), who the
    covering UAVs do not yield (``_not_yielding``; one landing is kept clear of as its pad grown
    by its ``swing``) and gcs.separation's programme for each covering row. Returns the walls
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
    others, near = _not_yielding(phase, airborne, altitude, cruise, caught_up, cover_rows, band)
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


# What _phase_moves logs, in the order it decides them.
LINK_LOST, LINK_RECOVERED, MOVE_LANDED, MOVE_REJOIN, MOVE_TIMEOUT, MOVE_GROUNDED, MOVE_AT_BOAT = range(7)


@numba.njit(cache=True, nogil=True)
def _phase_moves(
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
def _who_is_controlled(phase, flight, link_ok):  # fmt: skip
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
def _tick_outcome(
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


_PHASE_SETS: dict[int, frozenset[int]] = {}


def _phase_set(mask: int) -> frozenset[int]:
    """The Phase codes of a bit mask (kept: a fleet meets few)."""
    phases = _PHASE_SETS.get(mask)
    if phases is None:
        phases = _PHASE_SETS[mask] = frozenset(p for p in range(len(Phase)) if mask >> p & 1)
    return phases


_NO_ROWS = np.zeros(0, dtype=np.intp)
_NO_POINTS = np.zeros((0, 2))
_NO_WALLS = (_NO_ROWS, _NO_POINTS, np.zeros(0))
SEPARATION_MARGIN_M = 0.25  # the buffered cells' radius over half the separation
# Stopping points are held this far inside the fence: what a tick misses of a drift that changes
# within it (the paper's 20 m/s disturbance turns at 63 m/s^2 and took the ideal vehicle 0.3 m out).
FENCE_INSET_M = 0.5
# A UAV landing on the boat is somewhere within its recent straying from the pad: the largest
# offset, forgotten over this long (a vehicle that cannot cancel the disturbance swings about it).
SWING_MEMORY_S = 2.0
RISING_CLEAR_S = 3.0  # a UAV climbing to its transit layer heads home at once if none is this near


@dataclass(frozen=True)
class Event:
    t: float
    uav: str
    kind: str
    detail: str = ""

    def as_dict(self) -> dict[str, object]:
        out: dict[str, object] = {"t": round(self.t, 6), "uav": self.uav, "kind": self.kind}
        if self.detail:
            out["detail"] = self.detail
        return out


@dataclass(slots=True)  # not frozen: its frozen __init__ was a fortieth of the tick; it is never changed
class TickRecord:
    """Everything one tick saw and did; arrays have one row per UAV, in fleet-file order."""

    t: float
    ids: list[str]
    phase: NDArray[np.int_]  # (n,) Phase codes
    position: NDArray[np.float64]  # (n, 2)
    altitude: NDArray[np.float64]  # (n,)
    airborne: NDArray[np.bool_]  # (n,) not on the ground
    covering: NDArray[np.bool_]  # (n,) in the tessellation this tick
    target: NDArray[np.float64]  # (n, 2) centroid or transit waypoint; NaN if not controlled
    error: NDArray[np.float64]  # (n,) |p - c| for covering UAVs; NaN otherwise
    command: NDArray[np.float64]  # (n, 2) velocity sent; zeros if none
    soc: NDArray[np.float64]  # (n,) state of charge, 0..1 (NaN: unknown)
    mass: NDArray[np.float64]  # (n,) m_i for covering UAVs; NaN otherwise
    inside: NDArray[np.bool_]  # (n,) inside D(t)
    region: Region  # D(t); as_geometry gives its polygon
    cell_a: NDArray[np.float64]  # (S, 2) every covering UAV's cell boundary as segments a -> b,
    cell_b: NDArray[np.float64]  # (S, 2) the cell on the left of each
    cell_owner: NDArray[np.intp]  # (S,) the row (fleet-file order) of the UAV whose cell it bounds
    usv: NDArray[np.float64]  # (2,)
    coverage_cost: float
    events: list[Event] = field(default_factory=list)
    cvt_s: float = 0.0  # wall time of the coverage step
    tick_s: float = 0.0  # wall time of the whole tick (telemetry to setpoints)
    started: float = 0.0  # when the tick began (time.perf_counter): successive ones give the period
    link_ok: NDArray[np.bool_] | None = None  # (n,) heard within the link timeout
    modes: tuple[str, ...] = ()  # (n,) the autopilots' flight modes (MAVLink; empty on the mock)
    fence_out: NDArray[np.float64] | None = None  # (n,) m outside the fence's polygon (0: inside, or on the ground)
    band_out: NDArray[np.float64] | None = None  # (n,) m outside its altitude band (0: within, or not held to it)


class FleetManager:
    def __init__(
        self,
        config: FleetConfig,
        backend: Backend,
        controller: Controller,
        scheduler: Scheduler,
        region: RegionMotion,
        stopping: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None = None,
        fence: Fence | None = None,
    ) -> None:
        """``stopping``: each UAV's response tail (n, L - 1; ``VelocityResponse.tail``),
        acceleration limit (n,; inf: none) and top speed (n,; inf: none), for separation by
        buffered Voronoi cells (gcs.separation) and the fence; default: the ideal vehicle, which
        stops within its tick. Commands are capped at the top speed where it is below the fleet
        file's ``max_speed``: a setpoint the vehicle never reaches only winds up its controller
        and makes a prediction of where it stops that it does not keep.
        ``fence``: where every setpoint must keep its UAV (gcs.fence; None: nowhere)."""
        self.config = config
        self.backend = backend
        self.controller = controller
        self.scheduler = scheduler
        self.region = region
        self.ids = [u.id for u in config.uavs]
        self.row = {uav: i for i, uav in enumerate(self.ids)}
        n = len(self.ids)
        self.sigma = np.array(config.density.sigma, dtype=float)
        self._density = Gaussian((0.0, 0.0), self.sigma)  # eq. (17), moved to the USV each tick
        self.max_speed = np.array([config.uav_max_speed(i) for i in range(n)])
        self.altitude = np.array([config.uav_altitude(i) for i in range(n)])
        self.phase = np.full(n, -1)  # Phase codes; -1 until the first tick has seen the fleet
        self.since = np.zeros(n)  # when each UAV entered its phase
        self.waypoint = np.full((n, 2), np.nan)  # a returning UAV's target, flying to the USV
        self.caught_up = np.zeros(n, dtype=bool)  # its waypoint has reached the USV and rides on it
        self.transit = np.full(n, np.nan)  # the layer a UAV on its way home holds (NaN: its own altitude)
        self.swing = np.zeros(n)  # how far a landing UAV has strayed from the pad lately, m
        same = np.abs(self.altitude[:, None] - self.altitude[None, :]) < ALTITUDE_GAP_M
        np.fill_diagonal(same, False)
        self._shared = same.any(axis=1)  # its altitude is another's too: home in a transit layer
        self._any_shared = bool(self._shared.any())
        self.link_ok = np.ones(n, dtype=bool)
        self._targets = TargetHistory()
        self._repaired = False
        self.last_cvt: CVTResult | None = None
        self.separation_radius = 0.5 * config.safety.min_separation_m
        # What the buffered cells keep: a little more, for what a tick of measurement misses.
        self.keep_radius = self.separation_radius + SEPARATION_MARGIN_M if self.separation_radius > 0.0 else 0.0
        self.tail, self.accel, top_speed = (
            stopping if stopping is not None else (np.zeros((n, 1)), np.full(n, np.inf), np.full(n, np.inf))
        )
        self.max_speed = np.minimum(self.max_speed, top_speed)
        with np.errstate(divide="ignore", invalid="ignore"):  # how far each stops from full speed, m
            self._braking = np.where(np.isfinite(self.accel), self.max_speed**2 / (2.0 * self.accel), 0.0)
        self._sent = np.zeros((n, self.tail.shape[1], 2))  # the setpoints sent, newest first
        self._stops_at_once = not np.count_nonzero(self.tail)  # the ideal vehicle: nothing of a setpoint is left
        # The velocity response's pulse g_m = tail_(m-1) - tail_m (tail_(-1) = 1), per UAV: fixed.
        self._pulse = (
            np.concatenate([np.ones((n, 1)), self.tail], axis=1) - np.concatenate([self.tail, np.zeros((n, 1))], axis=1)
        )[:, None, : self._sent.shape[1]]
        self.separation_limited = 0  # ticks x UAVs whose command the buffered cells changed
        self._breaching: set[tuple[int, int]] = set()  # pairs closer than the separation now
        self.fence = fence
        self._outside = np.zeros(n, dtype=bool)  # outside the fence's polygon now (said once)
        self._transit_held = False  # some UAV holds a transit layer (transit is not all NaN)
        self._out_of_band = np.zeros(n, dtype=bool)  # outside its altitude band now (said once)
        self._controlled: tuple[bytes, list[str]] = (b"", [])  # the last tick's controlled rows and their ids

    def _say_region(self, t: float, repaired: bool, events: list[Event]) -> bool:
        """An event when the flood polygon has become self-intersecting (split by make_valid), or
        valid again."""
        detail = "self-intersecting flood polygon split by make_valid" if repaired else ""
        events.append(Event(t, "", "region_repaired" if repaired else "region_valid", detail))
        self._repaired = repaired
        return True

    def _set_phase(self, row: int, phase: int, t: float) -> None:
        self.phase[row] = phase
        self.since[row] = t

    def tick(self, t: float, dt: float) -> TickRecord:
        started = time.perf_counter()
        cvt_s = 0.0
        events: list[Event] = []
        vehicles = self.backend.vehicles
        tel = self.backend.telemetry()
        usv_state = self.backend.usv()
        usv = usv_state.position
        positions = tel.position
        if self.phase[0] < 0:  # first tick: whoever is in the air covers, the rest wait on the pad
            self.phase[:] = np.where(tel.flight == FLYING, COVERING, CHARGING)

        for uav, kind, detail in self.backend.drain_events():  # what the autopilots said
            events.append(Event(t, uav, kind, detail))
        link_ok = tel.link_ok

        region, repaired = self.region.outline_at(t)
        fence_shape = self.fence.shape_at(region, t) if self.fence is not None else None

        # What the vehicles report moves the mission on (_phase_moves): a UAV silent too long is
        # lost, out of the tessellation until it is heard again; one landed charges; one launched
        # and flying covers. One not down in time (a land detector that never fires, a refusal)
        # is counted out, rather than waited for for ever: it holds where it is for the operator.
        # One on the ground while the mission had it in the air (restarted, disarmed) flies no
        # more, whatever it was doing: ready to be launched again if it was covering, else
        # waiting where it is, as if charging, for the schedule. One on its way home at the boat
        # waits for a pad (or holds near it).
        moves, seen_mask, heard_up = _phase_moves(
            self.phase, self.since, tel.flight, link_ok, self.link_ok, t, self.config.transit.landing_timeout_s,
            positions, usv, self.swing, float(np.exp(-dt / SWING_MEMORY_S)), self.caught_up,
            self.config.transit.land_radius,
        )  # fmt: skip
        said_region = repaired == self._repaired
        for row, move, was in moves.tolist():
            if move > LINK_RECOVERED and not said_region:
                said_region = self._say_region(t, repaired, events)
            uav = self.ids[row]
            if move in (LINK_LOST, LINK_RECOVERED):
                events.append(Event(t, uav, "recovered" if move == LINK_RECOVERED else "lost"))
            elif move == MOVE_LANDED:
                self.controller.release(uav)
                events.append(Event(t, uav, "landed"))
            elif move == MOVE_REJOIN:
                events.append(Event(t, uav, "rejoin"))
            elif move == MOVE_TIMEOUT:
                vehicles[uav].hold()
                self.controller.release(uav)
                detail = f"not landed {self.config.transit.landing_timeout_s:.0f} s after it began; unavailable"
                events.append(Event(t, uav, "landing_timeout", detail))
            elif move == MOVE_GROUNDED:
                self.controller.release(uav)
                label = Phase(was).label
                events.append(Event(t, uav, "grounded", f"on the ground while {label}; out of the tessellation"))
        if not said_region:
            self._say_region(t, repaired, events)

        # A UAV not heard is nobody's to send home or launch: the scheduler sees it as out. Each is
        # seen at the altitude it would land from: a UAV of a shared layer flies home above it.
        if self.scheduler.idle(t, _phase_set(seen_mask)):  # nothing it could decide now (most ticks of a schedule)
            decisions = Decisions()
        else:
            seen = np.where(link_ok, self.phase, DOWN).tolist()
            home_altitude = tel.altitude
            if self._any_shared and self.separation_radius > 0.0:
                held = np.isfinite(self.transit)
                ceiling = self.fence.high if self.fence is not None else None
                first = self._shared.argmax()
                next_layer = transit_layer(int(first), self.altitude, self.transit[held], ceiling)
                home_altitude = np.where(held, np.fmax(tel.altitude, self.transit), tel.altitude)
                home_altitude = np.where(self._shared & ~held, np.maximum(home_altitude, next_layer), home_altitude)
            statuses = list(  # (map: a comprehension unpacking zip's tuples costs a third more)
                map(
                    UavStatus,
                    self.ids,
                    seen,
                    positions,
                    self.since.tolist(),
                    tel.battery.tolist(),
                    home_altitude.tolist(),
                )
            )
            decisions = self.scheduler.decide(t, statuses, UsvState(usv, usv_state.velocity))
        for uav in decisions.critical:  # it cannot reach the USV: down where it is, and say so
            row = self.row[uav]
            vehicles[uav].land_here()
            self.controller.release(uav)
            self._set_phase(row, DOWN, t)
            events.append(Event(t, uav, "battery_critical", f"{100 * tel.battery[row]:.0f}% left"))
        # The boat's column is one UAV's at a time (docs/safety.md): a UAV starts down, or up, only
        # when no other is landing, and nothing else in the air is in the way, within the
        # separation, of the altitudes it will pass through. The others hold (waiting at their
        # altitudes, or ready on the deck) and are cleared again on a later tick.
        keep = self.separation_radius > 0.0
        # heard_up: in the air and heard (read only: the guards' view)
        up = heard_up.copy()  # and who is in the way of the next launch (grows as they are told to go)
        landing_now = bool(seen_mask >> LANDING & 1)  # a UAV heard is landing (none of those is critical)
        # Launches go before the next landing: a charged UAV climbs off the deck in a few seconds,
        # while UAVs waiting to land hold at their altitudes; the other way round, landings one
        # after another kept a relief on the deck until a UAV held by min_airborne had to leave
        # (18 s, three landings, in the MAVLink endurance watch). A launch under way (at the pad)
        # keeps the next landing out of the column (_path_clear), as a landing keeps launches out.
        for uav in decisions.charged:
            self._set_phase(self.row[uav], READY, t)
            events.append(Event(t, uav, "charged"))
        for uav in decisions.launch:
            row = self.row[uav]
            if keep:
                # Covering UAVs make way once it climbs (it is an obstacle to them); the rest must
                # be out of its way first: each launch is in the next one's way (from when it is
                # told to go, before its autopilot says it has left the deck) until it is a layer
                # up, bound a layer above the next.
                target = float(self.altitude[row])
                climbing = (self.phase == LAUNCHING) & link_ok
                ahead = climbing & (tel.altitude >= ALTITUDE_GAP_M + 1.0) & (self.altitude >= target + ALTITUDE_GAP_M)
                others = (up | climbing) & (self.phase != COVERING) & ~ahead
                # Off a moving deck it goes on with the boat's velocity until it has braked: that
                # much further from where the check sees it (0 for a vehicle that stops at once).
                boat_speed = float(np.hypot(*usv_state.velocity))
                carried = boat_speed * boat_speed / (2.0 * self.accel[row]) if np.isfinite(self.accel[row]) else 0.0
                clear = self._path_clear(row, 0.0, target, positions, tel.altitude, others, carried)
                if landing_now or not clear:
                    break
            vehicles[uav].takeoff(float(self.altitude[row]))
            self._set_phase(row, LAUNCHING, t)
            events.append(Event(t, uav, "launch", decisions.why.get(uav, "")))
            up[row] = True  # in the way of the next, from now
        cleared = decisions.land
        if cleared and keep:
            # The lowest of those holding or on their way goes first: none descends through another.
            # Of those in one layer (one altitude for several), the one nearest the boat.
            homing = np.flatnonzero(in_phases(self.phase, WAITING, RETURNING) & (tel.flight == FLYING) & link_ok)
            lowest = -1
            if homing.size:
                layer = homing[tel.altitude[homing] < tel.altitude[homing].min() + ALTITUDE_GAP_M]
                lowest = int(layer[np.argmin(np.hypot(*(positions[layer] - usv).T))])
            clear = (
                lowest >= 0
                and not landing_now
                and self.phase[lowest] == WAITING
                and self._path_clear(lowest, 0.0, float(tel.altitude[lowest]), positions, tel.altitude, up, at=usv)
            )
            cleared = [self.ids[lowest]] if clear else []
        for uav in cleared:
            row = self.row[uav]
            vehicles[uav].land()  # it keeps tracking the USV on the way down
            self._set_phase(row, LANDING, t)
            landing_now = True
        # A layer is held on the way home and while waiting: one landing leaves it (and the boat's
        # column rules keep those above it clear of it on its way down).
        if self._transit_held:  # (most ticks nobody holds one)
            self.transit[~in_phases(self.phase, RETURNING, WAITING)] = np.nan
            self._transit_held = bool(np.isfinite(self.transit).any())
            if keep and self._transit_held:
                self._step_down(positions, tel.altitude, up)
        for uav in decisions.leave:
            row = self.row[uav]
            self._set_phase(row, RETURNING, t)
            self.waypoint[row] = positions[row]
            self.caught_up[row] = False
            why = decisions.why.get(uav, "")
            if keep:  # one altitude for several UAVs: home in a layer of its own, above them all
                ceiling = self.fence.high if self.fence is not None else None
                layer = transit_layer(row, self.altitude, self.transit[np.isfinite(self.transit)], ceiling)
                if layer != self.altitude[row]:
                    self.transit[row] = layer
                    self._transit_held = True
                    vehicles[uav].hold_altitude(layer)
                    why = f"{why}; home at {layer:.0f} m" if why else f"home at {layer:.0f} m"
            events.append(Event(t, uav, "leave", why))

        n = len(self.ids)
        (
            covering,
            returning,
            landing,
            to_usv,
            cover_rows,
            controlled,
            homing_count,
            landing_count,
            target,
            mass,
            command,
        ) = _who_is_controlled(self.phase, tel.flight, link_ok)
        cell_a = cell_b = _NO_POINTS  # (none covering: shared, never written)
        cell_owner = _NO_ROWS
        cost = 0.0
        if cover_rows.size:
            cvt_started = time.perf_counter()
            result = cvt(positions[cover_rows], region, self._density.centred_at(usv))
            cvt_s = time.perf_counter() - cvt_started
            self.last_cvt = result
            target[cover_rows] = result.centroid
            mass[cover_rows] = result.mass
            if result.tessellation is not None:
                tess = result.tessellation
                cell_a, cell_b, cell_owner = tess.edge_a, tess.edge_b, cover_rows[tess.edge_owner]
            cost = result.locational_cost()
        feedforward = None
        if homing_count or landing_count:
            feedforward = np.zeros((n, 2))
            before = self.waypoint[to_usv].copy()
            # Climbing to its transit layer: it holds where it left until it is a layer up, if
            # another UAV of the layer it leaves is near (within what it flies in RISING_CLEAR_S).
            rising = (
                (self.phase == RETURNING)
                & np.isfinite(self.transit)
                & (tel.altitude < self.transit - (CLIMBED_M - ALTITUDE_GAP_M))
            )
            for row in np.flatnonzero(rising):
                gap = positions - positions[row]
                reach = 2.0 * self.keep_radius + self.config.transit.speed * RISING_CLEAR_S
                near = up & (np.hypot(gap[:, 0], gap[:, 1]) < reach)
                near &= np.abs(tel.altitude - tel.altitude[row]) < ALTITUDE_GAP_M
                near[row] = False
                rising[row] = bool(near.any())
            self._fly_waypoints(to_usv & ~rising, usv, usv_state.velocity, self.config.transit.speed, dt)
            target[to_usv] = self.waypoint[to_usv]
            # The waypoint's own velocity is known: fed forward, the UAV follows it without lag.
            feedforward[to_usv] = (self.waypoint[to_usv] - before) / dt

        rows_key = controlled.tobytes()
        if rows_key != self._controlled[0]:  # most ticks: the same UAVs as the last
            self._controlled = (rows_key, [self.ids[row] for row in controlled])
        ids = self._controlled[1]
        c_dot = self._targets.velocity(ids, target[controlled], positions[controlled], dt)
        if controlled.size:
            e = positions[controlled] - target[controlled]
            motion = None
            if getattr(self.controller, "uses_centroid_motion", False):
                motion = self._centroid_motion(t, controlled, cover_rows, usv_state.velocity)
            command[controlled] = self.controller.step(
                t,
                dt,
                ids,
                e,
                c_dot,
                mass[controlled],
                self.max_speed[controlled],
                feedforward=feedforward[controlled] if feedforward is not None else np.zeros((controlled.size, 2)),
                centroid_motion=motion,
                position=positions[controlled],
                covering=covering[controlled],
            )
            walls = None
            sep = self.separation_radius > 0.0 and cover_rows.size > 0
            # Where each would stop if told to now: the separation's and the fence's reference.
            if not (sep or fence_shape is not None):
                stop_at = positions
            elif self._stops_at_once:  # nothing sent is still to come: it stops where it is
                stop_at = positions.copy()
            else:
                stop_at = positions + pending(self.tail, self._sent, dt)
            if sep or fence_shape is not None:
                walls = self._guard(
                    command, stop_at, controlled, cover_rows if sep else _NO_ROWS, dt, tel, usv_state, fence_shape,
                    heard_up,
                )  # fmt: skip
            if self.separation_radius > 0.0 and homing_count:
                homing = np.flatnonzero(returning)
                self._homing_apart(command, stop_at, homing, dt, heard_up, tel.altitude, tel.velocity)
            if walls is not None:  # those in transit (not in the buffered cells): the fence alone
                transit = controlled[~covering[controlled]] if self.separation_radius > 0.0 else controlled
                self._hold_to_fence(command, positions, transit, dt, tel.velocity, walls)
                told = getattr(self.controller, "limited", None)
                if told is not None and walls[0].size:  # FATII freezes its adaptation along the wall
                    walled = np.zeros(n, dtype=bool)
                    walled[walls[0]] = True
                    fenced = walled[controlled]
                    if np.count_nonzero(fenced):
                        told([uav for uav, hit in zip(ids, fenced, strict=True) if hit], command[controlled[fenced]])
            self.backend.send_velocities(ids, command[controlled])
        for row in np.flatnonzero(landing) if landing_count else ():  # the pad, for the hand-over
            vehicles[self.ids[row]].track_pad(positions[row] - usv, tel.velocity[row] - usv_state.velocity)

        if self._sent.shape[1] > 1:  # newest first: one shift, in place (an ideal vehicle keeps one)
            self._sent[:, 1:] = self._sent[:, :-1].copy()
        self._sent[:, 0] = command
        fence_on = self.fence is not None and fence_shape is not None
        dense = fence_on and fence_shape.tree is None and fence_shape.a.shape[0] > 0
        # A large fence (a tree of segments) is measured by GEOS; a small one in _tick_outcome.
        given = np.zeros(n) if not fence_on or dense else fence_outside(positions, fence_shape, heard_up)
        ra, rb = region_rings(region)
        airborne, error, mass_seen, inside, fence_out, band_out, crossed, first, second, apart = _tick_outcome(
            positions, tel.altitude, tel.flight, tel.link_ok, self.phase, covering, target, mass,
            np.ascontiguousarray(ra), np.ascontiguousarray(rb),
            fence_shape.a if dense else _NO_POINTS, fence_shape.b if dense else _NO_POINTS, given,
            self.fence.low if fence_on else 0.0, self.fence.high if fence_on else 0.0,
            2.0 * self.separation_radius, ALTITUDE_GAP_M, self._outside, self._out_of_band,
        )  # fmt: skip
        if self.separation_radius > 0.0 and (first.size or self._breaching):
            self._breaches(t, first, second, apart, events)
        if not fence_on:
            fence_out = band_out = None
        elif crossed:
            self._fence_breaches(t, tel.altitude, fence_out, band_out, events)
        return TickRecord(
            t=t,
            ids=self.ids,
            phase=self.phase.copy(),
            position=positions,
            altitude=tel.altitude,
            airborne=airborne,
            covering=covering,
            target=target,
            error=error,
            command=command,
            soc=tel.battery,
            mass=mass_seen,
            inside=inside,
            region=region,
            cell_a=cell_a,
            cell_b=cell_b,
            cell_owner=cell_owner,
            usv=usv.copy(),
            coverage_cost=cost,
            events=events,
            cvt_s=cvt_s,
            tick_s=time.perf_counter() - started,
            started=started,
            link_ok=tel.link_ok,
            modes=tel.modes,
            fence_out=fence_out,
            band_out=band_out,
        )

    def _predicted_velocity_all(self) -> NDArray[np.float64]:
        """_predicted_velocity of every row (n, 2)."""
        if self._stops_at_once:  # g = [1]: it flies the last setpoint
            return self._sent[:, 0, :].copy()
        return (self._pulse @ self._sent)[:, 0, :]

    def _predicted_velocity(self, rows: NDArray[np.intp]) -> NDArray[np.float64]:
        """The velocity each UAV's response makes of the setpoints sent (sum_m g_m u_(k-m), with
        g_m = tail_(m-1) - tail_m): what it flies now were nothing else moving it."""
        return (self._pulse @ self._sent)[rows, 0, :]  # every UAV's at once: a batched dot product

    def _path_clear(
        self,
        row: int,
        low: float,
        high: float,
        positions: NDArray[np.float64],
        altitude: NDArray[np.float64],
        candidates: NDArray[np.bool_],
        extra_m: float = 0.0,
        at: NDArray[np.float64] | None = None,
    ) -> bool:
        """No other of ``candidates`` within the separation (and ``extra_m``) of ``row`` in the
        plane (and of ``at``, where it is going: the pad) and within a layer (ALTITUDE_GAP_M) of
        the altitudes from ``low`` to ``high`` it is about to fly through."""
        gap = positions - positions[row]
        within = np.hypot(gap[:, 0], gap[:, 1]) < 2.0 * self.keep_radius + extra_m
        if at is not None:
            to_pad = positions - at
            within |= np.hypot(to_pad[:, 0], to_pad[:, 1]) < 2.0 * self.separation_radius
        level = (altitude > low - ALTITUDE_GAP_M) & (altitude < high + ALTITUDE_GAP_M)
        blocking = candidates & within & level
        blocking[row] = False
        return not blocking.any()

    def _breaches(
        self,
        t: float,
        first: NDArray[np.intp],
        second: NDArray[np.intp],
        apart: NDArray[np.float64],
        events: list[Event],
    ) -> None:
        """The pairs (``first``, ``second``: rows; ``apart``: m in the plane) of airborne UAVs
        closer than the separation and within ALTITUDE_GAP_M in altitude (``_close_pairs``): an
        event when one begins (and not again until it has ended)."""
        now: set[tuple[int, int]] = set()
        for i, j, gap in zip(first.tolist(), second.tolist(), apart.tolist(), strict=True):
            now.add((i, j))
            if (i, j) not in self._breaching:
                phases = f"{Phase(int(self.phase[i])).label}/{Phase(int(self.phase[j])).label}"
                detail = f"{self.ids[i]} and {self.ids[j]} {gap:.1f} m apart ({phases})"
                events.append(Event(t, "", "separation_breach", detail))
        self._breaching = now

    def _guard(
        self,
        command: NDArray[np.float64],
        stop_at: NDArray[np.float64],
        controlled: NDArray[np.intp],
        cover_rows: NDArray[np.intp],
        dt: float,
        tel: FleetTelemetry,
        usv: UsvTelemetry,
        fence: FenceShape | None,
        airborne: NDArray[np.bool_],
    ) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]] | None:
        """The fence's walls at the controlled rows' stopping points, and the covering rows'
        commands held (in place) to their buffered cells and those walls, in one compiled pass
        (``_guarded_commands``). Returns the walls as rows of the fleet (None: no fence).
        ``airborne``: who is in the air and heard.

        The buffered cells are built on the UAVs' stopping points (gcs.separation). A UAV landing
        is kept clear of as the pad (``usv``) grown by how far it has strayed from it lately
        (``swing``): where it will be is known no better than that when it cannot cancel the
        disturbance, and the pad moves as the boat does.
        The controller is not told of the cells (it is of the walls): fed back into FATII's
        adaptation (as its speed cap is) or into model_based's history, the held command made a
        fleet started from one point converge worse (arducopter profile, 40 s: FATII 18.2 m settled
        rms against 13.6 m, model_based 43.9 m against 15.9 m; docs/safety.md)."""
        dense = fence is not None and fence.tree is None and fence.a.shape[0] > 0
        given = _NO_WALLS
        if fence is not None and not dense:  # a fence of many segments: through its tree
            rows, normal, distance = self._fence_walls(stop_at, controlled, fence, dt)
            given = rows.astype(np.intp), np.ascontiguousarray(normal, dtype=np.float64).reshape(-1, 2), distance
        predicted = self._predicted_velocity_all() if cover_rows.size else tel.velocity
        rows, normal, distance, changed = _guarded_commands(
            command,
            stop_at,
            cover_rows,
            controlled,
            self.phase,
            airborne,
            tel.altitude,
            self.altitude,
            self.caught_up,
            ALTITUDE_GAP_M + 1.0,
            tel.velocity,
            predicted,
            self.keep_radius,
            dt,
            self.accel,
            self.max_speed,
            self._braking,
            usv.position,
            usv.velocity,
            self.swing,
            dense,
            fence.a if dense else _NO_POINTS,
            fence.b if dense else _NO_POINTS,
            FENCE_INSET_M,
            *given,
        )
        self.separation_limited += changed
        return (rows, normal, distance) if fence is not None else None

    def _step_down(self, positions: NDArray[np.float64], altitude: NDArray[np.float64], up: NDArray[np.bool_]) -> None:
        """UAVs in transit layers move down a layer (CLIMBED_M) where it is free, down to the first:
        the next to land comes down from the lowest layer, not from where it was when it left (each
        layer is 2.7 s more of MAVLink's 1.5 m/s descent, in battery). A layer is free when
        no other UAV holds it, and nobody is within the separation in the plane and a layer of the
        altitudes on the way down."""
        first = float(self.altitude.max()) + CLIMBED_M
        for row in np.flatnonzero(np.isfinite(self.transit))[np.argsort(self.transit[np.isfinite(self.transit)])]:
            lower = float(self.transit[row]) - CLIMBED_M
            if lower < first - 1e-9 or altitude[row] < self.transit[row] - 1.0:  # at the first, or not up yet
                continue
            others = np.delete(self.transit, row)
            if np.any(np.abs(others[np.isfinite(others)] - lower) < ALTITUDE_GAP_M):
                continue
            if self._path_clear(int(row), lower, float(self.transit[row]), positions, altitude, up):
                self.transit[row] = lower
                self.backend.vehicles[self.ids[row]].hold_altitude(lower)

    def _homing_apart(
        self,
        command: NDArray[np.float64],
        stop_at: NDArray[np.float64],
        homing: NDArray[np.intp],
        dt: float,
        airborne: NDArray[np.bool_],
        altitude: NDArray[np.float64],
        velocity: NDArray[np.float64],
    ) -> None:
        """UAVs on their way to the boat or holding at it, in one layer (fleets that give several
        UAVs one altitude), are held in buffered cells among themselves: they wait their turn
        apart, not on one point. And each keeps clear of the column under one landing."""
        alt = altitude[homing]
        mates = np.abs(alt[:, None] - alt[None, :]) < ALTITUDE_GAP_M
        np.fill_diagonal(mates, False)
        landing = np.flatnonzero(airborne & (self.phase == LANDING))
        under = alt[:, None] < altitude[landing][None, :] + ALTITUDE_GAP_M + 1.0
        pick = mates.any(axis=1) | under.any(axis=1)
        if not pick.any():
            return
        rows = homing[pick]
        command[rows] = limit_to_buffered_cells(
            command[rows],
            stop_at[rows],
            self.keep_radius if mates[pick].any() else 0.0,
            np.full(rows.size, dt),
            self.accel[rows],
            self.max_speed[rows],
            obstacles=stop_at[landing],
            near=under[pick],
            obstacle_velocity=velocity[landing],
            drift=velocity[rows] - self._predicted_velocity(rows),
        )

    def _fence_walls(
        self, stop_at: NDArray[np.float64], rows: NDArray[np.intp], fence: FenceShape, dt: float
    ) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]]:
        """The fence's walls (gcs.fence) at the stopping points (n, 2) of ``rows``, as rows of the fleet."""
        # A stop from full speed, and a metre for what a tick misses.
        reach = self.max_speed[rows] * dt + self._braking[rows] + (1.0 + FENCE_INSET_M)
        at, normal, distance = fence_walls(stop_at[rows], fence, reach)
        return rows[at], normal, distance - FENCE_INSET_M

    @staticmethod
    def _walls_of(
        walls: tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]] | None, rows: NDArray[np.intp]
    ) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]] | None:
        """The walls of ``rows`` only, numbered by their place in ``rows``."""
        if walls is None or walls[0].size == 0:
            return None
        of_rows = np.zeros(int(max(walls[0].max(), rows.max(initial=0))) + 1, dtype=bool)
        of_rows[rows] = True
        mine = of_rows[walls[0]]
        return np.searchsorted(rows, walls[0][mine]).astype(np.intp), walls[1][mine], walls[2][mine]

    def _hold_to_fence(
        self,
        command: NDArray[np.float64],
        positions: NDArray[np.float64],
        rows: NDArray[np.intp],
        dt: float,
        velocity: NDArray[np.float64],
        walls: tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]],
    ) -> None:
        """Hold the commands of ``rows`` so that each stops inside the fence (no buffered cells)."""
        if rows.size == 0:
            return
        own = self._walls_of(walls, rows)
        if own is None or own[0].size == 0:
            return
        command[rows] = limit_to_buffered_cells(
            command[rows],
            positions[rows],
            0.0,
            np.full(rows.size, dt),
            self.accel[rows],
            self.max_speed[rows],
            drift=velocity[rows] - self._predicted_velocity(rows),
            walls=own,
        )

    def _fence_breaches(
        self,
        t: float,
        altitude: NDArray[np.float64],
        out: NDArray[np.float64],
        band: NDArray[np.float64],
        events: list[Event],
    ) -> None:
        """How far each airborne UAV is outside the fence's polygon (``out``), and each UAV held
        to its altitude outside the band (``band``), m, against the tick before: an event when it
        goes out and when it is back (``fence_breach``/``fence_return``, ``altitude_breach``/
        ``altitude_return``). Called when some UAV crossed (``_tick_outcome``)."""
        for now, before, far, kind, what in (
            (out > 0.0, self._outside, out, "fence", "outside the fence"),
            (band > 0.0, self._out_of_band, band, "altitude", "outside the altitude band"),
        ):
            for row in np.flatnonzero(now != before):
                phase = Phase(int(self.phase[row])).label
                if now[row]:
                    detail = f"{far[row]:.2f} m {what} ({phase}); brought back"
                    if kind == "altitude":
                        detail = f"at {altitude[row]:.1f} m, {far[row]:.2f} m {what} ({phase}); brought back"
                    events.append(Event(t, self.ids[row], f"{kind}_breach", detail))
                else:
                    events.append(Event(t, self.ids[row], f"{kind}_return", f"back inside ({phase})"))
            before[:] = now

    def _centroid_motion(
        self, t: float, controlled: NDArray[np.intp], cover_rows: NDArray[np.intp], usv_velocity: NDArray[np.float64]
    ) -> CentroidMotion:
        """dc/dt and dc/dp of this tick's CVT, for the controlled rows (zero for those in transit)."""
        m = controlled.size
        if cover_rows.size == 0 or self.last_cvt is None:
            return CentroidMotion(np.zeros((m, 2)), sp.csr_matrix((2 * m, 2 * m)))
        derivs = self.last_cvt.derivatives(usv_velocity, self.region.boundary_velocity_at(t))
        at = np.searchsorted(controlled, cover_rows)  # covering rows among the controlled
        partial = np.zeros((m, 2))
        partial[at] = derivs.partial
        rows, cols, values = derivs.entries
        moved = 2 * at[rows // 2] + rows % 2, 2 * at[cols // 2] + cols % 2
        return CentroidMotion(partial, sp.coo_matrix((values, moved), shape=(2 * m, 2 * m)))

    def _fly_waypoints(
        self,
        returning: NDArray[np.bool_],
        usv: NDArray[np.float64],
        usv_velocity: NDArray[np.float64],
        speed: float,
        dt: float,
    ) -> None:
        """Each returning UAV's waypoint flies at transit speed to meet the USV, then rides on it.

        It heads for the meeting point of a moving boat (the intercept) when the policy says so,
        else for where the boat is now (a pursuit, which a moving boat makes longer).
        """
        step = speed * dt
        gap = usv - self.waypoint
        distance = np.hypot(gap[:, 0], gap[:, 1])
        arrive = returning & (self.caught_up | (distance <= step))
        self.caught_up |= arrive
        self.waypoint[arrive] = usv
        for row in np.flatnonzero(returning & ~arrive):
            aim = usv
            if self.scheduler.aim_at_intercept:
                met = intercept(self.waypoint[row], speed, usv, usv_velocity)
                aim = met[0] if met is not None else usv
            heading = aim - self.waypoint[row]
            self.waypoint[row] = self.waypoint[row] + heading * (step / max(float(np.hypot(*heading)), step))

    def hold_all(self) -> None:
        """Tell every vehicle to stop: on exit, interrupt or error, nothing keeps streaming."""
        for vehicle in self.backend.vehicles.values():
            vehicle.hold()
