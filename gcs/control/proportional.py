"""The proportional CVT controller u = -k e (Cortes et al. 2004), the paper's baseline."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from gcs.control.saturation import saturate


def proportional_command(e: NDArray[np.float64], k: float) -> NDArray[np.float64]:
    """u_i = -k e_i. Against a disturbance xi it settles at |e| ~ |xi| / k."""
    return -k * e


class ProportionalController:
    """u = -k e, stateless; the same interface as ``FatiiController``."""

    kind = "proportional"

    def __init__(self, k: float) -> None:
        self.k = float(k)

    def step(
        self,
        t: float,
        dt: float,
        ids: Sequence[str],
        e: NDArray[np.float64],
        c_dot: NDArray[np.float64],
        mass: NDArray[np.float64],
        max_speed: NDArray[np.float64],
        feedforward: NDArray[np.float64] | None = None,
        centroid_motion: object = None,
        position: object = None,
        covering: object = None,
    ) -> NDArray[np.float64]:
        u = proportional_command(e, self.k)
        return saturate(u if feedforward is None else u + feedforward, max_speed)

    def release(self, uav: str) -> None:
        """Nothing to keep: the law has no state."""
