"""Energy: what flying costs, where a UAV meets the moving USV, and what it needs to get home.

Pure functions of numbers and arrays; the scheduler's estimates and the mock's drain share the
one power model, so what the scheduler plans is what the mock spends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class PowerModel:
    """Electrical power of a multicopter: hover power plus a term in speed squared.

    P(v) = hover_w (1 + drag v^2) W; a full battery holds capacity_wh.
    """

    capacity_wh: float = 60.0
    hover_w: float = 360.0
    drag: float = 0.002  # per (m/s)^2: +20 % at 10 m/s

    def power(self, speed: ArrayLike) -> NDArray[np.float64]:
        v = np.asarray(speed, dtype=float)
        return self.hover_w * (1.0 + self.drag * v * v)

    def energy_wh(self, seconds: ArrayLike, speed: ArrayLike = 0.0) -> NDArray[np.float64]:
        """Energy of flying ``seconds`` at ``speed``, Wh."""
        return self.power(speed) * np.asarray(seconds, dtype=float) / 3600.0

    @property
    def endurance_s(self) -> float:
        """Hovering from full to empty."""
        return self.capacity_wh * 3600.0 / self.hover_w


def intercept(
    position: ArrayLike, speed: float, boat: ArrayLike, boat_velocity: ArrayLike
) -> tuple[NDArray[np.float64], float] | None:
    """Where and when a UAV flying at ``speed`` from ``position`` meets a boat moving steadily.

    Solves |boat + v t - position| = speed t for the smallest t >= 0: (v.v - s^2) t^2 +
    2 (d.v) t + d.d = 0 with d = boat - position. None when the UAV cannot catch the boat (it is
    not faster and the boat is not coming its way).
    """
    p = np.asarray(position, dtype=float)
    b = np.asarray(boat, dtype=float)
    v = np.asarray(boat_velocity, dtype=float)
    d = b - p
    dd = float(d @ d)
    if dd == 0.0:
        return b.copy(), 0.0
    a = float(v @ v) - speed * speed
    half_b = float(d @ v)
    if abs(a) < 1e-12:  # as fast as the boat: one root, if the boat is not running away
        if half_b >= 0:
            return None
        t = -dd / (2.0 * half_b)
        return b + v * t, t
    disc = half_b * half_b - a * dd
    if disc < 0:
        return None
    root = math.sqrt(disc)
    times = [t for t in ((-half_b - root) / a, (-half_b + root) / a) if t >= 0]
    if not times:
        return None
    t = min(times)
    return b + v * t, t


@dataclass(frozen=True)
class ReturnPlan:
    """What flying home would take, from where a UAV is now."""

    meet: NDArray[np.float64]  # where it meets the USV
    flight_s: float  # time to get there at transit speed
    energy_wh: float  # flight and landing, without any reserve
    catchable: bool


def plan_return(
    model: PowerModel,
    position: ArrayLike,
    altitude: float,
    boat: ArrayLike,
    boat_velocity: ArrayLike,
    transit_speed: float,
    descent_rate: float,
) -> ReturnPlan:
    """The energy to fly to the USV's meeting point at transit speed and land on it.

    Infinite when the UAV cannot catch the boat.
    """
    b = np.asarray(boat, dtype=float)
    met = intercept(position, transit_speed, b, boat_velocity)
    if met is None:
        return ReturnPlan(b.copy(), math.inf, math.inf, False)
    meet, flight = met
    land = max(altitude, 0.0) / descent_rate
    energy = float(model.energy_wh(flight, transit_speed) + model.energy_wh(land))
    return ReturnPlan(meet, flight, energy, True)


def covering_bound(n: int, flight_s: float, charge_s: float, transit_s: float, pads: int) -> float:
    """The most UAVs that can cover on average: min(n T_f / (T_f + T_c + T_t), P T_f / T_c).

    Each UAV spends T_f in the air per charge, T_c on a pad and T_t getting there and back; and
    the P pads can charge only P UAVs every T_c, each good for T_f of flight.
    """
    cycle = flight_s + charge_s + transit_s
    return min(n * flight_s / cycle, pads * flight_s / charge_s if charge_s > 0 else float(n), float(n))
