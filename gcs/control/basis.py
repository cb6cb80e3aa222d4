"""The Fourier basis psi_j(t) in which FATII approximates the disturbance, eq. (7)."""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray


@numba.njit(cache=True, nogil=True)
def fourier_psi(
    w: NDArray[np.float64], is_cos: NDArray[np.bool_], amplitude: float, t: float, derivative: bool
) -> NDArray[np.float64]:
    """psi_j(t) of eq. (7), or its derivative, for harmonics ``w`` (rad/s, 0: the constant) and
    whether each function is a cosine. Compiled: the controllers ask for it every tick."""
    psi = np.empty(w.shape[0])
    for j in range(w.shape[0]):
        phase = w[j] * t
        if derivative:
            psi[j] = amplitude * w[j] * (-np.sin(phase) if is_cos[j] else np.cos(phase))
        else:
            psi[j] = amplitude * (np.cos(phase) if is_cos[j] else np.sin(phase))
    return psi


@dataclass(frozen=True)
class FourierBasis:
    """psi(t) = a [1, cos wt, sin wt, cos 2wt, sin 2wt, ...], n functions, w = 2 pi / period.

    The amplitude a is 1 in the paper. Any basis spans the same disturbances, but beta = e psi
    adds a gain a^2 sum_j psi_j^2 on top of k (3 a^2 for N = 5): against a velocity loop that
    lags, a smaller a keeps that extra gain from overdriving it (docs/sitl.md).

    The paper's case uses n = 5 and a base period of 2 s (w = pi), which holds the
    disturbance of eq. (16) exactly.
    """

    n: int
    period: float
    amplitude: float = 1.0  # every function scaled by this (the paper's basis: 1)

    def __post_init__(self) -> None:
        if self.n < 1:
            raise ValueError("a basis needs at least one function")
        if self.period <= 0:
            raise ValueError("the basis period must be positive")
        # Function j >= 1 is the cos (odd j) or sin (even j) of harmonic (j + 1) // 2.
        j = np.arange(self.n)
        object.__setattr__(self, "_w", ((j + 1) // 2 * self.omega).astype(float))
        object.__setattr__(self, "_is_cos", (j % 2 == 1) | (j == 0))

    @property
    def omega(self) -> float:
        return 2.0 * np.pi / self.period

    def psi(self, t: float) -> NDArray[np.float64]:
        """psi_j(t), j = 1..n, as an (n,) array (psi_1 = cos(0) = 1)."""
        return fourier_psi(self._w, self._is_cos, self.amplitude, float(t), False)

    @property
    def harmonics(self) -> NDArray[np.float64]:
        """w_j of each function (0 for the constant), rad/s, as an (n,) array."""
        return self._w

    def psi_mean(self, t0: float, t1: float) -> NDArray[np.float64]:
        """The mean of psi_j over [t0, t1] (exact), as an (n,) array; psi(t0) if t1 <= t0."""
        if t1 <= t0:
            return self.psi(t0)
        w = np.where(self._w > 0, self._w, 1.0)
        span = t1 - t0
        cos_mean = (np.sin(w * t1) - np.sin(w * t0)) / (w * span)
        sin_mean = (np.cos(w * t0) - np.cos(w * t1)) / (w * span)
        mean = np.where(self._is_cos, cos_mean, sin_mean)
        return self.amplitude * np.where(self._w > 0, mean, 1.0)

    def psi_through(self, t: float, factor: NDArray[np.complex128]) -> NDArray[np.float64]:
        """psi_j passed through a linear filter whose answer at w_j is ``factor`` (..., n): the
        cos and sin of harmonic w scaled by |F| and advanced by arg F; the constant times Re F."""
        phase = self._w * t + np.angle(factor)
        return self.amplitude * np.abs(factor) * np.where(self._is_cos, np.cos(phase), np.sin(phase))

    def psi_dot(self, t: float) -> NDArray[np.float64]:
        """d psi_j / dt at t, as an (n,) array."""
        return fourier_psi(self._w, self._is_cos, self.amplitude, float(t), True)
