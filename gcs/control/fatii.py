"""FATII robust adaptive coverage control, eq. (11) of the paper.

Names follow the paper: e = p - c (the error of eq. (6)), c_dot the centroid's velocity,
psi the Fourier basis of eq. (7), d_hat the estimates of the unknown coefficients d_ij,
beta = e psi, and k_i = k + m_i / 4 (Theorem 1). Arrays hold one row per UAV: e (m, 2),
d_hat (m, N, 2), psi (N,).
"""

from __future__ import annotations

from collections.abc import Sequence

import numba
import numpy as np
from numpy.typing import NDArray

from gcs.control.basis import FourierBasis
from gcs.control.saturation import saturate

SATURATION_TOL = 1e-9  # relative: a command cut by less than this is not saturated


# The equations are compiled (numba): a tick of FATII was about 25 numpy calls on arrays of a few
# UAVs, whose fixed costs were all of it (80 us of a 0.8 ms tick on the arducopter profile). Each
# equation is written once, here, and ``_fatii_update`` (the controller's tick) calls them.


@numba.njit(cache=True, nogil=True)
def fatii_gain(k: float, mass: NDArray[np.float64]) -> NDArray[np.float64]:
    """k_i = k + m_i / 4, the gain that makes V_dot negative semi-definite (Theorem 1)."""
    return k + mass / 4.0


@numba.njit(cache=True, nogil=True)
def fatii_beta(e: NDArray[np.float64], psi: NDArray[np.float64]) -> NDArray[np.float64]:
    """beta_ij = e_i psi_j, eq. (11) third line; shape (m, N, 2)."""
    beta = np.empty((e.shape[0], psi.shape[0], 2))
    for i in range(e.shape[0]):
        for j in range(psi.shape[0]):
            beta[i, j, 0] = e[i, 0] * psi[j]
            beta[i, j, 1] = e[i, 1] * psi[j]
    return beta


@numba.njit(cache=True, nogil=True)
def fatii_command(
    e: NDArray[np.float64], d_hat: NDArray[np.float64], psi: NDArray[np.float64], k_i: NDArray[np.float64]
) -> NDArray[np.float64]:
    """u_i = -k_i e_i - sum_j (d_hat_ij + beta_ij) psi_j(t), eq. (11) first line."""
    beta = fatii_beta(e, psi)
    u = np.empty((e.shape[0], 2))
    for i in range(e.shape[0]):
        for axis in range(2):
            estimate = 0.0  # sum over j
            for j in range(psi.shape[0]):
                estimate += (d_hat[i, j, axis] + beta[i, j, axis]) * psi[j]
            u[i, axis] = -k_i[i] * e[i, axis] - estimate
    return u


@numba.njit(cache=True, nogil=True)
def fatii_adaptation(
    e: NDArray[np.float64],
    c_dot: NDArray[np.float64],
    psi: NDArray[np.float64],
    psi_dot: NDArray[np.float64],
    k_i: NDArray[np.float64],
) -> NDArray[np.float64]:
    """d_hat_ij' = -e_i psi_j'(t) + (k_i e_i + c_dot_i) psi_j(t), eq. (11) second line."""
    rate = np.empty((e.shape[0], psi.shape[0], 2))
    for i in range(e.shape[0]):
        for j in range(psi.shape[0]):
            for axis in range(2):
                rate[i, j, axis] = -e[i, axis] * psi_dot[j] + (k_i[i] * e[i, axis] + c_dot[i, axis]) * psi[j]
    return rate


@numba.njit(cache=True, nogil=True)
def saturated_direction(u: NDArray[np.float64], u_sent: NDArray[np.float64]) -> NDArray[np.float64]:
    """n = (u - u_sent) / |u - u_sent| per row (m, 2), zero where nothing was cut."""
    n = np.zeros((u.shape[0], 2))
    for i in range(u.shape[0]):
        x, y = u[i, 0] - u_sent[i, 0], u[i, 1] - u_sent[i, 1]
        size = np.hypot(x, y)
        if size > SATURATION_TOL * max(1.0, np.hypot(u[i, 0], u[i, 1])):
            n[i, 0], n[i, 1] = x / size, y / size
    return n


@numba.njit(cache=True, nogil=True)
def frozen_along(step: NDArray[np.float64], n: NDArray[np.float64], psi: NDArray[np.float64]) -> NDArray[np.float64]:
    """A step of d_hat (m, N, 2) without its component along each row's unit n (m, 2; 0: none),
    where that component would push the command further along n (deeper into saturation)."""
    out = step.copy()
    for i in range(step.shape[0]):
        if n[i, 0] == 0.0 and n[i, 1] == 0.0:  # no wall this tick (most ticks): nothing to freeze
            continue
        effect = 0.0  # u = -psi . d_hat - ...: the step's effect on u . n
        for j in range(psi.shape[0]):
            effect -= (step[i, j, 0] * n[i, 0] + step[i, j, 1] * n[i, 1]) * psi[j]
        if effect > 0.0:  # deeper
            for j in range(psi.shape[0]):
                along = step[i, j, 0] * n[i, 0] + step[i, j, 1] * n[i, 1]
                out[i, j, 0] -= along * n[i, 0]
                out[i, j, 1] -= along * n[i, 1]
    return out


@numba.njit(cache=True, nogil=True)
def _fatii_update(
    d_hat_all: NDArray[np.float64],
    rate_all: NDArray[np.float64],
    t_last: NDArray[np.float64],
    is_open: NDArray[np.bool_],
    capped: NDArray[np.float64],
    frozen: NDArray[np.float64],
    slots: NDArray[np.intp],
    t: float,
    dt: float,
    e: NDArray[np.float64],
    c_dot: NDArray[np.float64],
    k_i: NDArray[np.float64],
    max_speed: NDArray[np.float64],
    feedforward: NDArray[np.float64],
    psi: NDArray[np.float64],
    psi_dot: NDArray[np.float64],
) -> NDArray[np.float64]:
    """One tick of ``FatiiController.step`` on its state arrays (rows ``slots``), in place; the
    commands sent. See the class for the order of the Euler step."""
    m, n_basis = slots.shape[0], psi.shape[0]
    step = np.empty((m, n_basis, 2))
    d_hat = np.empty((m, n_basis, 2))
    for i in range(m):
        s = slots[i]
        # Finish last tick's Euler step: its e-terms, over the time that has passed since...
        elapsed = t - t_last[s] if is_open[s] else 0.0
        for j in range(n_basis):
            for axis in range(2):
                # ... and the c_dot term over the interval that just ended (eq. 11, second line),
                # less the feed-forward's part of c_dot; both frozen along last tick's cut.
                known = c_dot[i, axis] - feedforward[i, axis]
                step[i, j, axis] = elapsed * rate_all[s, j, axis] + dt * known * psi[j]
    frozen_step = frozen_along(step, frozen[slots], psi)
    for i in range(m):
        d_hat[i] = d_hat_all[slots[i]] + frozen_step[i]
    u = fatii_command(e, d_hat, psi, k_i) + feedforward
    u_sent = saturate(u, max_speed)
    rate = fatii_adaptation(e, np.zeros_like(c_dot), psi, psi_dot, k_i)
    for i in range(m):
        s = slots[i]
        for j in range(n_basis):
            for axis in range(2):  # the speed cap's excess, fed back along psi (the class's docstring)
                rate[i, j, axis] += (u[i, axis] - u_sent[i, axis]) * psi[j]
        capped[s] = u_sent[i]
        frozen[s] = 0.0  # until a wall says otherwise (``limited``)
        d_hat_all[s] = d_hat[i]
        rate_all[s] = rate[i]
        t_last[s] = t
        is_open[s] = True
    return u_sent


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
        self._last_ids: list[str] = []  # the UAVs of the last step, and their slots (not to be written)
        self._last_slots = np.zeros(0, dtype=np.intp)

    @property
    def d_hat(self) -> dict[str, NDArray[np.float64]]:
        """d_hat of every UAV seen so far, by id (a copy)."""
        return {uav: self._d_hat[slot].copy() for uav, slot in self._slot.items()}

    def _slots(self, ids: Sequence[str]) -> NDArray[np.intp]:
        if self._last_ids == ids:  # most ticks: the same UAVs as the last
            return self._last_slots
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
        self._last_ids = list(ids)
        self._last_slots = np.array([self._slot[uav] for uav in ids], dtype=np.intp)
        return self._last_slots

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
        slots = self._slots(ids)
        mass = np.asarray(mass, dtype=float)
        k_i = fatii_gain(self.k, mass) if self.mass_gain else np.full(len(ids), self.k)
        return _fatii_update(
            self._d_hat,
            self._rate,
            self._t_last,
            self._open,
            self._capped,
            self._frozen,
            slots,
            float(t),
            float(dt),
            np.asarray(e, dtype=float),
            np.asarray(c_dot, dtype=float),
            k_i,
            np.asarray(max_speed, dtype=float),
            np.zeros_like(e, dtype=float) if feedforward is None else np.asarray(feedforward, dtype=float),
            self.basis.psi(t),
            self.basis.psi_dot(t),
        )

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
