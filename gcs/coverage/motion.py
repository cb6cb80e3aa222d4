"""c_dot: the velocity of each UAV's target (its centroid, or a transit waypoint), per UAV id."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray


class TargetHistory:
    """The targets' velocity over the last tick, by UAV id: c_dot = (c(t) - c(t - dt)) / dt.

    This is the total time derivative of c that eq. (6) has, sampled at the control rate: it
    contains the motion of the region, of the density and of the UAVs themselves. When the
    tessellation reconfigures, c jumps and so does c_dot, for one tick; FATII's d_hat then moves
    by the same amount that beta = e psi jumps (see ``FatiiController``). A UAV that was not
    under control on the previous tick is taken to have had its target at its own position
    (e = 0), so that joining is treated as the same kind of jump.
    """

    def __init__(self) -> None:
        self._last: dict[str, NDArray[np.float64]] = {}

    def velocity(
        self, ids: Sequence[str], targets: NDArray[np.float64], positions: NDArray[np.float64], dt: float
    ) -> NDArray[np.float64]:
        previous = np.array([self._last.get(uav, positions[row]) for row, uav in enumerate(ids)]).reshape(-1, 2)
        c_dot = (targets - previous) / dt if dt > 0 else np.zeros_like(targets)
        self._last = {uav: targets[row].copy() for row, uav in enumerate(ids)}
        return c_dot
