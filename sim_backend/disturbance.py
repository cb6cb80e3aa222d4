"""The disturbance xi_i(t) of eq. (1): the paper's eq. (16) is a rotating 20 m/s wind."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class RotatingWind:
    """xi(t) = A [cos(omega t), sin(omega t)] m/s, the same for every UAV (eq. 16)."""

    amplitude: float
    omega: float

    def at(self, t: ArrayLike) -> NDArray[np.float64]:
        """xi at times t: shape (..., 2)."""
        phase = self.omega * np.asarray(t, dtype=float)
        return self.amplitude * np.stack([np.cos(phase), np.sin(phase)], axis=-1)
