"""Controllers that feed the centroids' own motion forward: TVD-C, and FATII with it.

TVD-C (Lee, Diaz-Mercado and Egerstedt, "Multirobot control using time-varying density
functions", IEEE T-RO 2015; the paper's reference [6]) makes the error e = p - c decay as
e' = -kappa e for a density and a region that move, by solving for the velocity that keeps up:

    p' = (I - dc/dp)^-1 (-kappa (p - c) + dc/dt).

The total c_dot contains the UAVs' own motion (c' = dc/dt + dc/dp p'), so feeding it forward
would close a loop on itself (and go unstable once the vehicles lag); the partial dc/dt through
(I - dc/dp)^-1 is the part that does not depend on what the UAVs do.

``fatii_ff`` is the paper's FATII (eq. 11) with that same term added to its command as a known
feed-forward: FATII then only has to cancel the disturbance, not the centroids' motion.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from gcs.control.fatii import FatiiController
from gcs.control.saturation import saturate

DENSE_MAX = 64  # up to this many UAVs, a dense solve is quicker than a sparse one


@dataclass(frozen=True)
class CentroidMotion:
    """For the controlled UAVs, in their row order: dc/dt (m, 2) and dc/dp (2m x 2m, sparse;
    rows and columns of a UAV that is not covering are zero)."""

    partial: NDArray[np.float64]
    jacobian: sp.spmatrix


def centroid_feedforward(motion: CentroidMotion, rhs: NDArray[np.float64], floor: float = 0.0) -> NDArray[np.float64]:
    """(I - dc/dp)^-1 rhs, rhs (m, 2). Falls back to rhs itself if the system is singular.

    ``floor`` > 0 regularises it toward rhs itself (Tikhonov): x minimises |A x - rhs|^2 +
    floor^2 |x - rhs|^2 with A = I - dc/dp, x = (A^T A + floor^2 I)^-1 (A^T + floor^2 I) rhs, so that
    a direction in which A nearly vanishes keeps rhs rather than being amplified, and a large floor
    gives rhs. One always nearly vanishes: a fleet turning about an isotropic density takes every
    centroid with it (dc/dp = I along that turn).
    """
    m = rhs.shape[0]
    if m == 0:
        return rhs.copy()
    b = rhs.reshape(-1)
    with np.errstate(all="ignore"):
        try:
            if m <= DENSE_MAX:
                a = np.eye(2 * m) - motion.jacobian.toarray()
                if floor > 0:
                    x = np.linalg.solve(a.T @ a + floor * floor * np.eye(2 * m), a.T @ b + floor * floor * b)
                else:
                    x = np.linalg.solve(a, b)
            else:
                a = (sp.identity(2 * m, format="csc") - motion.jacobian).tocsc()
                if floor > 0:
                    x = spla.spsolve(
                        (a.T @ a + floor * floor * sp.identity(2 * m)).tocsc(), a.T @ b + floor * floor * b
                    )
                else:
                    x = spla.spsolve(a, b)
        except (np.linalg.LinAlgError, RuntimeError):
            return rhs.copy()
    return x.reshape(m, 2) if np.all(np.isfinite(x)) else rhs.copy()


def tvd_command(e: NDArray[np.float64], motion: CentroidMotion, kappa: float) -> NDArray[np.float64]:
    """TVD-C: p' = (I - dc/dp)^-1 (-kappa e + dc/dt), with e = p - c."""
    return centroid_feedforward(motion, -kappa * e + motion.partial)


class TvdController:
    """``controller.kind: tvd``: TVD-C with gain kappa = ``controller.k``; stateless."""

    kind = "tvd"
    uses_centroid_motion = True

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
        centroid_motion: CentroidMotion | None = None,
        position: object = None,
        covering: object = None,
    ) -> NDArray[np.float64]:
        if centroid_motion is None:  # nothing known of the centroids' motion: plain u = -k e
            return saturate(-self.k * e if feedforward is None else feedforward - self.k * e, max_speed)
        u = tvd_command(e, centroid_motion, self.k)
        return saturate(u if feedforward is None else u + feedforward, max_speed)

    def release(self, uav: str) -> None:
        """Nothing to keep: the law has no state."""


class FatiiFeedforwardController(FatiiController):
    """``controller.kind: fatii_ff``: FATII, eq. (11), plus the feed-forward (I - dc/dp)^-1 dc/dt."""

    kind = "fatii_ff"
    uses_centroid_motion = True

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
        centroid_motion: CentroidMotion | None = None,
        position: object = None,
        covering: object = None,
    ) -> NDArray[np.float64]:
        if centroid_motion is not None:
            ahead = centroid_feedforward(centroid_motion, centroid_motion.partial)
            feedforward = ahead if feedforward is None else feedforward + ahead
        return super().step(t, dt, ids, e, c_dot, mass, max_speed, feedforward=feedforward)
