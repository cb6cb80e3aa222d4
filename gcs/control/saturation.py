"""Speed caps: real vehicles limit their speed, the paper's kinematics do not."""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray


@numba.njit(cache=True, nogil=True)
def saturate(u: NDArray[np.float64], max_speed: NDArray[np.float64]) -> NDArray[np.float64]:
    """Scale each row of u (m, 2) down to at most max_speed (m,), keeping its direction (a new
    array). Compiled: every controller calls it once a tick, on a few rows."""
    out = np.empty((u.shape[0], 2))
    for i in range(u.shape[0]):
        speed = np.hypot(u[i, 0], u[i, 1])
        scale = max_speed[i] / speed if speed > max_speed[i] else 1.0
        out[i, 0], out[i, 1] = u[i, 0] * scale, u[i, 1] * scale
    return out
