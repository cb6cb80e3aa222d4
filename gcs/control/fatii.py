"""FATII robust adaptive coverage control, eq. (11) of the paper.

Names follow the paper: e = p - c (the error of eq. (6)), c_dot the centroid's velocity,
psi the Fourier basis of eq. (7), d_hat the estimates of the unknown coefficients d_ij,
beta = e psi, and k_i = k + m_i / 4 (Theorem 1). Arrays hold one row per UAV: e (m, 2),
d_hat (m, N, 2), psi (N,).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from gcs.control.basis import FourierBasis
from gcs.control.saturation import saturate

SATURATION_TOL = 1e-9  # relative: a command cut by less than this is not saturated


def fatii_gain(k: float, mass: NDArray[np.float64]) -> NDArray[np.float64]:
    """k_i = k + m_i / 4, the gain that makes V_dot negative semi-definite (Theorem 1)."""
    return k + np.asarray(mass, dtype=float) / 4.0


def fatii_beta(e: NDArray[np.float64], psi: NDArray[np.float64]) -> NDArray[np.float64]:
    """beta_ij = e_i psi_j, eq. (11) third line; shape (m, N, 2)."""
    return e[:, None, :] * psi[None, :, None]


def fatii_command(
    e: NDArray[np.float64], d_hat: NDArray[np.float64], psi: NDArray[np.float64], k_i: NDArray[np.float64]
) -> NDArray[np.float64]:
    """u_i = -k_i e_i - sum_j (d_hat_ij + beta_ij) psi_j(t), eq. (11) first line."""
    estimate = np.matmul(psi, d_hat + fatii_beta(e, psi))  # sum over j, per UAV: (m, 2)
    return -k_i[:, None] * e - estimate


def fatii_adaptation(
    e: NDArray[np.float64],
    c_dot: NDArray[np.float64],
    psi: NDArray[np.float64],
    psi_dot: NDArray[np.float64],
    k_i: NDArray[np.float64],
) -> NDArray[np.float64]:
    """d_hat_ij' = -e_i psi_j'(t) + (k_i e_i + c_dot_i) psi_j(t), eq. (11) second line."""
    return -e[:, None, :] * psi_dot[None, :, None] + (k_i[:, None] * e + c_dot)[:, None, :] * psi[None, :, None]


def saturated_direction(u: NDArray[np.float64], u_sent: NDArray[np.float64]) -> NDArray[np.float64]:
    """n = (u - u_sent) / |u - u_sent| per row (m, 2), zero where nothing was cut."""
    excess = u - u_sent
    size = np.hypot(excess[:, 0], excess[:, 1])
    cut = size > SATURATION_TOL * np.maximum(1.0, np.hypot(u[:, 0], u[:, 1]))
    return np.where(cut[:, None], excess / np.where(cut, size, 1.0)[:, None], 0.0)


def frozen_along(step: NDArray[np.float64], n: NDArray[np.float64], psi: NDArray[np.float64]) -> NDArray[np.float64]:
    """A step of d_hat (m, N, 2) without its component along each row's unit n (m, 2; 0: none),
    where that component would push the command further along n (deeper into saturation)."""
    if not n.any():  # no wall this tick (most ticks): nothing to freeze
        return step
    along = np.einsum("mjk,mk->mj", step, n)
    deeper = -(along @ psi) > 0.0  # u = -psi . d_hat - ...: the step's effect on u . n
    return step - (deeper[:, None] * along)[:, :, None] * n[:, None, :]


class FatiiController:
    """Eq. (11) per UAV, with d_hat kept by UAV id so that it survives reconfiguration.

    Discrete time: explicit Euler. At each tick the step from the previous tick is completed
    first: the e-terms of eq. (11) evaluated at the previous tick, and the c_dot term over the
    interval just ended (c_dot is the centroid's displacement over that interval / dt, see
    ``CentroidHistory``). Then the command uses the updated d_hat. Done in this order, a
    reconfiguration (c jumps, so beta = e psi jumps) moves d_hat by the opposite amount in the
    same tick, which keeps d_hat + beta, FATII's estimate of the disturbance, continuous: the
    property eq. (13) has in continuous time, where z's motion does not depend on c_dot at all.

    Saturation (the paper has none), two kinds, two rules:

    - The speed cap: the excess u - sat(u) is fed back into d_hat along psi. This is exactly the
      term that restores z' = -psi (psi . z), eq. (13), when the plant receives sat(u) instead of
      u; it is zero whenever the cap is not reached. The UAV still moves along u at full speed.
    - A wall (the fence, which the fleet manager applies afterwards and tells through
      ``limited``): along it the UAV does not move at all, so the error there cannot close and
      learning it would only wind d_hat up against the wall (and fling the UAV off once free).
      The adaptation is frozen along the saturated direction n = (u_capped - u_sent) / |...|:
      over the next step each d_hat_ij keeps its component along n wherever that component
      would push the command further along n (``frozen_along``); across n, and in every step
      with no wall, FATII is eq. (11) unchanged.
    """

    kind = "fatii"

    def __init__(self, k: float, basis: FourierBasis, mass_gain: bool = True) -> None:
        self.k = float(k)
        self.basis = basis
        self.mass_gain = mass_gain
        # State by UAV id: each id owns a row (slot) of these arrays for as long as we run.
        self._slot: dict[str, int] = {}
        self._d_hat = np.zeros((0, basis.n, 2))
        self._rate = np.zeros((0, basis.n, 2))  # the known part of d_hat' at the last tick
        self._t_last = np.zeros(0)
        self._open = np.zeros(0, dtype=bool)  # has an Euler step to finish
        self._capped = np.zeros((0, 2))  # the command of the last tick, capped (before any wall)
        self._frozen = np.zeros((0, 2))  # the saturated direction n of the last tick (0: none)

    @property
    def d_hat(self) -> dict[str, NDArray[np.float64]]:
        """d_hat of every UAV seen so far, by id (a copy)."""
        return {uav: self._d_hat[slot].copy() for uav, slot in self._slot.items()}

    def _slots(self, ids: Sequence[str]) -> NDArray[np.intp]:
        for uav in ids:
            if uav not in self._slot:
                self._slot[uav] = len(self._slot)
        grow = len(self._slot) - self._d_hat.shape[0]
        if grow > 0:
            self._d_hat = np.concatenate([self._d_hat, np.zeros((grow, self.basis.n, 2))])
            self._rate = np.concatenate([self._rate, np.zeros((grow, self.basis.n, 2))])
            self._t_last = np.concatenate([self._t_last, np.zeros(grow)])
            self._open = np.concatenate([self._open, np.zeros(grow, dtype=bool)])
            self._capped = np.concatenate([self._capped, np.zeros((grow, 2))])
            self._frozen = np.concatenate([self._frozen, np.zeros((grow, 2))])
        return np.array([self._slot[uav] for uav in ids], dtype=np.intp)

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
        """Commands (m, 2) for UAVs ``ids`` at time t, capped at ``max_speed`` (inf: no cap).

        ``feedforward``: a velocity added to the command (the known motion of a reference that
        does not depend on the UAV, like a transit waypoint's). Since it cancels that much of
        c_dot in eq. (6), it is taken out of the c_dot that eq. (11) integrates.
        """
        if len(ids) == 0:
            return np.zeros((0, 2))
        if feedforward is not None:
            c_dot = c_dot - feedforward
        slots = self._slots(ids)
        psi, psi_dot = self.basis.psi(t), self.basis.psi_dot(t)
        k_i = fatii_gain(self.k, mass) if self.mass_gain else np.full(len(ids), self.k)
        # Finish last tick's Euler step: its e-terms, over the time that has passed since.
        elapsed = np.where(self._open[slots], t - self._t_last[slots], 0.0)
        # ... and the c_dot term over the interval that just ended (eq. 11, second line); both
        # frozen along the direction the last command was saturated in.
        step = elapsed[:, None, None] * self._rate[slots] + dt * c_dot[:, None, :] * psi[None, :, None]
        d_hat = self._d_hat[slots] + frozen_along(step, self._frozen[slots], psi)

        u = fatii_command(e, d_hat, psi, k_i)
        if feedforward is not None:
            u = u + feedforward
        u_sent = saturate(u, max_speed)
        rate = fatii_adaptation(e, np.zeros_like(c_dot), psi, psi_dot, k_i)
        rate += (u - u_sent)[:, None, :] * psi[None, :, None]
        self._capped[slots] = u_sent
        self._frozen[slots] = 0.0  # until a wall says otherwise (``limited``)
        self._d_hat[slots] = d_hat
        self._rate[slots] = rate
        self._t_last[slots] = t
        self._open[slots] = True
        return u_sent

    def limited(self, ids: Sequence[str], sent: NDArray[np.float64]) -> None:
        """The commands (m, 2) actually sent to ``ids`` this tick, after a limit of the fleet
        manager's (the fence): the adaptation freezes along the direction they were cut in."""
        slots = np.array([self._slot[uav] for uav in ids], dtype=np.intp)
        self._frozen[slots] = saturated_direction(self._capped[slots], np.asarray(sent, dtype=float))

    def release(self, uav: str) -> None:
        """The UAV stops being controlled (it lands): its d_hat is kept, nothing more is integrated."""
        if uav in self._slot:
            self._open[self._slot[uav]] = False

    def disturbance_estimate(self, uav: str, e: NDArray[np.float64], t: float) -> NDArray[np.float64]:
        """sum_j (d_hat_ij + beta_ij) psi_j(t): what FATII currently believes d_i(t) is."""
        psi = self.basis.psi(t)
        d_hat = self._d_hat[self._slot[uav]] if uav in self._slot else np.zeros((self.basis.n, 2))
        return np.einsum("jk,j->k", d_hat + e[None, :] * psi[:, None], psi)
