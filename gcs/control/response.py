"""A vehicle's response to velocity setpoints, as a model the controller can plan with.

gcs sends a velocity setpoint every control tick and holds it until the next; a real autopilot
answers late and smoothly (ArduCopter: about 0.17 s of delay and a 0.4 s lag for small changes,
docs/sitl.md). Within the autopilot's linear range (commands that change no faster than its
acceleration limit) that answer is linear and time-invariant, so it is fully described, at the
control rate, by its pulse response:

    g_m = the ground displacement during tick j + m of a 1 m/s setpoint held over tick j only,
          in units of dt,

for m = 0, 1, ..., L - 1 (sum g_m = 1: a velocity loop ends at the velocity it was asked for).
From it, with u_j the setpoint sent at tick j:

- the displacement over tick k:  dt sum_{m >= 0} g_m u_{k-m}               (``displacement``);
- what is still to come of the setpoints already sent, were the setpoint zero from now on
  (the "stopping point" offset, a Smith predictor's correction):
      Delta_k = dt sum_{m >= 1} tail_m u_{k-m},  tail_m = 1 - sum_{l < m} g_l  (``pending``);
- its frequency response H(w) = sum_m g_m e^{-i w m dt}, so that the setpoint whose answer is
  a given sinusoid can be computed exactly (``inverse``).

The ideal vehicle of the paper (p' = u) is g = [1]: no delay, no lag, nothing pending.
``sim_backend.response`` measures the pulse response of a vehicle profile on the plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class VelocityResponse:
    """The pulse response ``pulse`` (g_m, (L,)) of a vehicle at control period ``dt``."""

    dt: float
    pulse: NDArray[np.float64]
    name: str = ""
    tail: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        g = np.asarray(self.pulse, dtype=float).ravel()
        if g.size == 0 or not np.all(np.isfinite(g)) or self.dt <= 0:
            raise ValueError("a velocity response needs a finite, non-empty pulse response and dt > 0")
        total = g.sum()
        if abs(total) < 1e-9:
            raise ValueError("a velocity response must have a non-zero gain")
        g = g / total  # a velocity loop's DC gain is 1: a truncated measurement is renormalised
        object.__setattr__(self, "pulse", g)
        object.__setattr__(self, "tail", 1.0 - np.cumsum(g)[:-1])  # tail_m, m = 1..L-1

    @classmethod
    def ideal(cls, dt: float) -> VelocityResponse:
        """p' = u: the setpoint is the velocity over its own tick."""
        return cls(dt, np.ones(1), "ideal")

    @classmethod
    def from_step(cls, dt: float, positions: ArrayLike, amplitude: float = 1.0, name: str = "") -> VelocityResponse:
        """From a step's positions at the tick boundaries: x_0 = 0 when a setpoint of ``amplitude``
        m/s begins, x_k after k ticks of it (a linear response: a small step)."""
        x = np.asarray(positions, dtype=float).ravel() / amplitude
        per_tick = np.diff(x) / dt  # the step's displacement per tick, in units of dt
        return cls(dt, np.diff(per_tick, prepend=0.0), name)

    def delayed(self, seconds: float) -> VelocityResponse:
        """The vehicle as seen through links that delay the loop by ``seconds`` (the round trip:
        the setpoint's way out and the position's way back). A delay that is not a whole number
        of ticks is split between the two ticks around it."""
        if seconds <= 0.0:
            return self
        ticks = seconds / self.dt
        whole, fraction = int(ticks), ticks - int(ticks)
        g = np.zeros(whole + self.length + 1)
        g[whole : whole + self.length] += (1.0 - fraction) * self.pulse
        g[whole + 1 : whole + 1 + self.length] += fraction * self.pulse
        return VelocityResponse(self.dt, np.trim_zeros(g, "b"), f"{self.name}+{seconds:g}s")

    @property
    def length(self) -> int:
        return int(self.pulse.size)

    @property
    def lag_s(self) -> float:
        """How far behind an ideal vehicle it ends up after a step, in seconds of that step:
        dt sum_m tail_m (a delay D and a first-order lag tau give D + tau)."""
        return float(self.dt * self.tail.sum())

    @property
    def rise_s(self) -> float:
        """When a step's displacement per tick first reaches 63 % of the step (0: within its tick)."""
        reached = np.flatnonzero(np.cumsum(self.pulse) >= 1.0 - math.exp(-1.0))
        return float(self.dt * reached[0]) if reached.size else float(self.dt * self.length)

    def frequency(self, omega: ArrayLike) -> NDArray[np.complex128]:
        """H(w) = sum_m g_m e^{-i w m dt}: the tick-by-tick displacement's answer to a sinusoid."""
        w = np.asarray(omega, dtype=float)
        m = np.arange(self.length)
        return np.exp(-1j * np.multiply.outer(w * self.dt, m)) @ self.pulse

    def inverse(self, omega: ArrayLike) -> NDArray[np.complex128]:
        """F(w): the setpoint Re(X F e^{i w t_k}) sent at every tick t_k makes the vehicle's
        displacement over each tick that of the velocity Re(X e^{i w t}) integrated over it, i.e.
        F = (e^{i w dt} - 1) / (i w dt H(w)), and 1 / H(0) at w = 0."""
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        x = w * self.dt
        with np.errstate(invalid="ignore", divide="ignore"):
            hold = np.where(x == 0.0, 1.0 + 0j, (np.exp(1j * x) - 1.0) / (1j * np.where(x == 0.0, 1.0, x)))
        return hold / self.frequency(w)


def displacement(pulse: NDArray[np.float64], history: NDArray[np.float64], dt: float) -> NDArray[np.float64]:
    """Each row's displacement over the tick of its latest setpoint: dt sum_m g_m u_{k-m}.

    pulse (m, L), history (m, L, 2) with history[:, 0] the latest setpoint."""
    return dt * np.einsum("ml,mlk->mk", pulse, history)


def pending(tail: NDArray[np.float64], history: NDArray[np.float64], dt: float) -> NDArray[np.float64]:
    """Delta = dt sum_{m >= 1} tail_m u_{k-m}: the displacement still to come of setpoints sent,
    after the tick of the latest (history[:, 0]). tail (m, L - 1), history (m, L, 2)."""
    return dt * (tail[:, None, :] @ history[:, : tail.shape[1]])[:, 0, :]  # batched dot products


@dataclass(frozen=True)
class VehicleModel:
    """What a controller knows of one vehicle: its response, and the acceleration it can follow."""

    response: VelocityResponse
    accel: float = math.inf  # m/s^2 (the autopilot's acceleration limit; inf: none)
    top_speed: float = math.inf  # m/s: the fastest it flies (inf: no limit)
