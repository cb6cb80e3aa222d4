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
        self._ids: tuple[str, ...] = ()  # last tick's UAVs under control, and their targets
        self._targets: NDArray[np.float64] = np.zeros((0, 2))

    def velocity(
        self, ids: Sequence[str], targets: NDArray[np.float64], positions: NDArray[np.float64], dt: float
    ) -> NDArray[np.float64]:
        now = tuple(ids)
        if now == self._ids:  # the usual tick: the same UAVs as the last
            previous = self._targets
        else:
            last = dict(zip(self._ids, self._targets, strict=True))
            previous = np.array([last.get(uav, positions[row]) for row, uav in enumerate(ids)]).reshape(-1, 2)
        c_dot = (targets - previous) / dt if dt > 0 else np.zeros_like(targets)
        self._ids, self._targets = now, np.array(targets, dtype=float).reshape(-1, 2)
        return c_dot
