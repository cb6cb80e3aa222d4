"""The plant of the MAVLink mock vehicles, vectorised over every vehicle a ``gcs sim`` hosts.

Each vehicle's autopilot personality (``sim_backend.autopilots``) decides, from its mode and the
commands it received, what its motion law is (``Law``) and its desired velocity; this module
integrates all vehicles at once: a first-order velocity response with a dead time, the
vehicles' own speed limit, the configured disturbance as wind on top of the ground velocity
while airborne, climbs and descents, touch-downs.
"""

from __future__ import annotations

import enum
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from gcs.battery.energy import PowerModel
from gcs.battery.pads import ChargeModel
from sim_backend.disturbance import RotatingWind


class Law(enum.IntEnum):
    """How a vehicle moves this step."""

    GROUND = 0  # on the ground (or a pad): not moving on its own
    VELOCITY = 1  # follow the velocity setpoint (GUIDED, OFFBOARD)
    HOLD = 2  # brake to a stop and hold position and altitude
    CLIMB = 3  # take-off: straight up to the target altitude
    DESCEND = 4  # land: straight down to the ground
    CRUISE = 5  # a boat on its mission: a constant velocity


@dataclass
class FleetPlant:
    """State of n mock vehicles in the shared ENU frame (x east, y north, z up, metres)."""

    position: NDArray[np.float64]  # (n, 3)
    wind: RotatingWind
    tau_s: float = 0.6
    dead_time_s: float = 0.1
    max_speed: float = 15.0
    climb_rate: float = 1.2
    descent_rate: float = 1.0
    velocity: NDArray[np.float64] = field(init=False)  # (n, 3) the vehicle's own (air) velocity
    ground_velocity: NDArray[np.float64] = field(init=False)  # (n, 3) velocity + wind
    law: NDArray[np.int_] = field(init=False)
    setpoint: NDArray[np.float64] = field(init=False)  # (n, 3) velocity setpoint in effect
    target_altitude: NDArray[np.float64] = field(init=False)
    cruise: NDArray[np.float64] = field(init=False)  # (n, 3) a boat's mission velocity
    touched_down: NDArray[np.bool_] = field(init=False)  # set by step when a descent ends
    _delayed: list[deque[tuple[float, NDArray[np.float64]]]] = field(init=False)

    def __post_init__(self) -> None:
        n = self.position.shape[0]
        self.position = np.array(self.position, dtype=float)
        self.velocity = np.zeros((n, 3))
        self.ground_velocity = np.zeros((n, 3))
        self.law = np.full(n, int(Law.GROUND))
        self.setpoint = np.zeros((n, 3))
        self.target_altitude = np.zeros(n)
        self.cruise = np.zeros((n, 3))
        self.touched_down = np.zeros(n, dtype=bool)
        self._delayed = [deque() for _ in range(n)]

    def command_velocity(self, i: int, velocity_enu: NDArray[np.float64], now: float) -> None:
        """A velocity setpoint, taking effect after the dead time."""
        self._delayed[i].append((now + self.dead_time_s, np.asarray(velocity_enu, dtype=float)))

    def clear_setpoint(self, i: int) -> None:
        self._delayed[i].clear()
        self.setpoint[i] = 0.0

    def step(self, now: float, dt: float, wind_t: float) -> None:
        """Integrate dt at clock time ``now`` (that of the setpoints); the wind's phase is wind_t."""
        for i, queue in enumerate(self._delayed):
            while queue and queue[0][0] <= now:
                self.setpoint[i] = queue.popleft()[1]
        law = self.law
        desired = np.zeros_like(self.velocity)
        flying = law == Law.VELOCITY
        desired[flying] = self.setpoint[flying]
        cruising = law == Law.CRUISE
        desired[cruising] = self.cruise[cruising]
        climbing = law == Law.CLIMB
        gap = self.target_altitude - self.position[:, 2]
        desired[climbing, 2] = np.clip(gap[climbing] / max(dt, 1e-3), -self.climb_rate, self.climb_rate)
        holding = law == Law.HOLD
        desired[holding, 2] = np.clip(gap[holding], -1.0, 1.0)  # hold altitude
        descending = law == Law.DESCEND
        desired[descending, 2] = -self.descent_rate

        # First-order response of the horizontal velocity (ideal when tau is 0); direct vertically.
        alpha = 1.0 if self.tau_s <= 0 else 1.0 - np.exp(-dt / self.tau_s)
        self.velocity[:, :2] += alpha * (desired[:, :2] - self.velocity[:, :2])
        self.velocity[:, 2] = desired[:, 2]
        speed = np.hypot(self.velocity[:, 0], self.velocity[:, 1])
        over = speed > self.max_speed
        self.velocity[over, :2] *= (self.max_speed / speed[over])[:, None]
        grounded = law == Law.GROUND
        self.velocity[grounded] = 0.0

        airborne = ~grounded & ~cruising
        self.ground_velocity = self.velocity.copy()
        self.ground_velocity[airborne, :2] += self.wind.at(wind_t)
        self.position += self.ground_velocity * dt
        below = self.position[:, 2] <= 0.0
        self.touched_down = descending & below
        landed = below & ~cruising
        self.position[landed, 2] = 0.0
        self.law[self.touched_down] = Law.GROUND
        self.velocity[self.touched_down] = 0.0
        self.ground_velocity[self.touched_down] = 0.0


@dataclass
class Battery:
    """A battery that drains in the air (the fleet's power model) and charges on the ground."""

    power: PowerModel
    charge: ChargeModel
    soc: float = 1.0
    charging: bool = False
    _on_pad_s: float = 0.0

    def step(self, dt: float, airborne: bool, speed: float, charging: bool = False) -> None:
        """Drain in the air; charge on a pad of the USV (``charging``); on the deck, neither."""
        if airborne:
            used = float(self.power.energy_wh(dt, speed)) / self.power.capacity_wh
            self.soc = max(0.0, self.soc - used)
        self.charging = charging and not airborne
        if not self.charging:
            self._on_pad_s = 0.0
            return
        self._on_pad_s += dt
        if self.charge.swap_time_s is not None:
            if self._on_pad_s >= self.charge.swap_time_s:
                self.soc = 1.0
        else:
            self.soc = self.charge.soc_after(self.soc, dt)

    @property
    def capacity_wh(self) -> float:
        return self.power.capacity_wh

    @property
    def energy_wh(self) -> float:
        return self.soc * self.power.capacity_wh

    @property
    def remaining(self) -> float:
        return self.soc

    @property
    def voltage(self) -> float:
        return 10.5 + 2.1 * self.soc  # a 3S pack, 12.6 V full

    def current(self, airborne: bool) -> float:
        if airborne:
            return self.power.hover_w / self.voltage
        if not self.charging or self.soc >= 1.0:
            return 0.0
        return -self.power.capacity_wh * 3600.0 / self.charge.charge_time_s / self.voltage
