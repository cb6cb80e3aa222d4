"""The disturbance xi_i(t) of eq. (1): the paper's eq. (16) is a rotating 20 m/s wind."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray


@numba.njit(cache=True, nogil=True)
def _midpoint_drift(
    amplitude: float, omega: float, epoch: float, start: float, dt: float, k: int
) -> tuple[float, float]:
    """The displacement a rotating wind of ``amplitude`` gives over ``dt`` from ``start``, by the
    midpoint rule on ``k`` points: h sum_s xi(start + h (s + 1/2)), h = dt / k, with no wind
    before ``epoch`` (and xi at t - epoch after it). Compiled, and the same arithmetic as the
    complex numbers of ``at_list`` summed and times h (bit for bit: every midpoint's product,
    the sum in order, and a complex times a float as CPython forms it), in a fortieth of the time."""
    h = dt / k
    re, im = 0.0, 0.0
    for s in range(k):
        t = start + h * (s + 0.5)
        if t < epoch or amplitude == 0.0:
            re, im = re + 0.0, im + 0.0
            continue
        since = t - epoch if epoch != 0.0 else t
        re, im = re + amplitude * math.cos(omega * since), im + amplitude * math.sin(omega * since)
    return re * h - im * 0.0, re * 0.0 + im * h


@dataclass(frozen=True)
class RotatingWind:
    """xi(t) = A [cos(omega t), sin(omega t)] m/s, the same for every UAV (eq. 16)."""

    amplitude: float
    omega: float

    def at_list(self, times: list[float]) -> list[complex]:
        """xi at a few times as complex numbers x + iy (plain Python: cheaper than numpy for few)."""
        if self.amplitude == 0.0:
            return [0j] * len(times)
        a, w = self.amplitude, self.omega
        return [complex(a * math.cos(w * t), a * math.sin(w * t)) for t in times]

    def drift(self, start: float, dt: float, k: int) -> tuple[float, float]:
        """The displacement it gives over dt from ``start``, by the midpoint rule on k points."""
        return _midpoint_drift(self.amplitude, self.omega, 0.0, start, dt, k)

    def at(self, t: ArrayLike) -> NDArray[np.float64]:
        """xi at times t: shape (..., 2)."""
        phase = self.omega * np.asarray(t, dtype=float)
        return self.amplitude * np.stack([np.cos(phase), np.sin(phase)], axis=-1)


@dataclass
class FromMissionStart:
    """A disturbance in mission time: none before ``epoch`` (the mission's start in the plant's
    time, later than 0 after the mock's preflight), then ``wind`` at t - epoch, so that xi(t) is
    the paper's at every mission time t whatever came before."""

    wind: RotatingWind
    epoch: float = 0.0

    @property
    def amplitude(self) -> float:
        return self.wind.amplitude

    def at_list(self, times: list[float]) -> list[complex]:
        if self.epoch == 0.0:
            return self.wind.at_list(times)
        since = [t - self.epoch if t >= self.epoch else 0.0 for t in times]  # epoch inf: calm
        return [0j if t < self.epoch else z for t, z in zip(times, self.wind.at_list(since), strict=True)]

    def drift(self, start: float, dt: float, k: int) -> tuple[float, float]:
        """The displacement it gives over dt from ``start``, by the midpoint rule on k points."""
        return _midpoint_drift(self.wind.amplitude, self.wind.omega, self.epoch, start, dt, k)

    def at(self, t: ArrayLike) -> NDArray[np.float64]:
        t = np.asarray(t, dtype=float)
        started = t >= self.epoch
        return np.where(started[..., None], self.wind.at(np.where(started, t - self.epoch, 0.0)), 0.0)
