"""Speed caps: real vehicles limit their speed, the paper's kinematics do not."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def saturate(u: NDArray[np.float64], max_speed: NDArray[np.float64]) -> NDArray[np.float64]:
    """Scale each row of u (m, 2) down to at most max_speed (m,), keeping its direction."""
    speed = np.hypot(u[:, 0], u[:, 1])
    over = speed > max_speed
    if not over.any():
        return u
    scale = np.ones_like(speed)
    scale[over] = max_speed[over] / speed[over]
    return u * scale[:, None]
