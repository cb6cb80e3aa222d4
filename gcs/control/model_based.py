"""``controller.kind: model_based``: coverage control for vehicles whose velocity loop lags.

The paper's FATII (eq. 11) assumes p' = u + xi. A real autopilot answers a velocity setpoint
late, smoothly and with limited acceleration (ArduCopter: docs/sitl.md), and FATII limit-cycles
on it: a speed-capped command from a large error overshoots, and eq. (11)'s adaptation, driven
by the tracking error, learns the resulting oscillation as if it were the disturbance. This law
keeps the paper's structure (a disturbance in a known Fourier basis, estimated and cancelled,
eq. 7) but plans with a model of the vehicle, its pulse response g (gcs.control.response):

    u_i = shape( f_i - sum_j d_hat_ij (F psi_j)(t) + s(e~_i + Delta_i) )

- f_i: the target's known motion, fed forward: a transit waypoint's velocity, or the centroid's
  own motion (I - dc/dp)^-1 dc/dt (TVD-C's term, gcs.control.tvd), regularised, so that the
  feedback only has to correct what is not known;
- d_hat: the disturbance's coefficients in the basis psi (eq. 7), by recursive least squares on
  the residual of each tick, the displacement measured minus the one the model predicts for the
  setpoints sent (``residual_velocity``). What the vehicle does with gcs's own commands is in
  the model, so the loop's own motion (an oscillation, an overshoot, a reconfiguration's jump of
  c) is not in the residual and cannot be learnt as a disturbance; only what the autopilot
  leaves is. Cancelling it goes through the model's inverse F (``VelocityResponse.inverse``):
  exact, per harmonic, for the vehicle the model describes;
- e~_i: the error as the distance the UAV itself must go, e through the same regularised
  (I - dc/dp)^-1 (its centroid moves as it and its neighbours move), blended back to e as the
  error grows (a linearisation) and left as e where k dt could not take the amplification;
- Delta_i: the displacement still to come of the feedback commands already sent (a Smith
  predictor): the feedback acts on where the vehicle will stop, so that its lag cannot make it
  overshoot; with the model exact, the feedback sees the paper's p' = u;
- s: ArduPilot's square-root controller, -k e near the target and -sqrt(2 a (|e| - a / 2k^2))
  along e beyond, so that the speed asked for is one the vehicle can still brake from at a;
- shape: the open loop and the feedback each limited in acceleration (``rate_limit``), the
  feedback to what the cancellation leaves of the vehicle's limit, and the sum in speed to
  max_speed, so that the autopilot stays in the linear range where its model holds.

With the ideal model (g = [1]) Delta = 0, F is the mean over the coming tick, shape does
nothing (no acceleration limit), e~ = e at the paper's k dt, and the law is u = f - xi_hat - k e
with xi_hat from the least squares: the paper's case at the paper's gain. docs/sitl.md has the
design's measurements.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from gcs.control.basis import FourierBasis
from gcs.control.response import VehicleModel, VelocityResponse, displacement, pending
from gcs.control.saturation import saturate
from gcs.control.tvd import CentroidMotion, centroid_feedforward

ACCEL_SHARE = 0.9  # of the vehicle's acceleration limit, for the command: a margin for the model
BRAKE_SHARE = 0.8  # of the feedback's acceleration, for its braking (the rest: the feed-forward's changes)
MIN_FEEDBACK_SHARE = 0.25  # of the command's acceleration, kept for the feedback whatever the estimate
FEEDFORWARD_FLOOR = 0.01  # (I - dc/dp)'s regularisation for the feed-forward: only its null direction dropped
# And for the feedback, which bounds the error's amplification to 1 / (2 floor): 2.5x for a
# command whose acceleration is limited (docs/sitl.md: more leaves the autopilot's linear range),
# 10x for a vehicle with none, whose model holds at any size (the paper's case, also through
# delayed links: 0.29 m of steady error at 0.2, 0.019 m at 0.05, docs/reliability.md).
FEEDBACK_FLOOR = 0.2
LINEAR_FEEDBACK_FLOOR = 0.05
STABLE_KDT = 0.8  # k dt of the discrete loop with an ideal vehicle (stable below 2; the paper's 40 at 50 Hz)
IMPLAUSIBLE_SPEEDS = 3.0  # a residual beyond this many times max_speed is a jump of the position
MEMORY_PERIODS = 2.0  # the least squares' memory, in basis periods
PRIOR_SPEED = 10.0  # m/s: the prior spread of a coefficient (sets the least squares' first steps)


def default_gain(model: VehicleModel) -> float:
    """k = 1 / (rise + dt / 0.8): the discrete loop's k dt = 0.8 for an ideal vehicle (the paper's
    k = 40 at 50 Hz), and for a lagging one no faster than the vehicle rises (docs/sitl.md)."""
    r = model.response
    return 1.0 / (r.rise_s + r.dt / STABLE_KDT)


def sqrt_feedback(e: NDArray[np.float64], k: NDArray[np.float64], accel: NDArray[np.float64]) -> NDArray[np.float64]:
    """The velocity toward the target: k e within |e| <= a / k^2, sqrt(2 a (|e| - a / 2k^2)) e/|e|
    beyond (ArduPilot's sqrt_controller: a constant braking a from that speed stops at the target).
    e (m, 2); k, accel (m,), accel inf for none."""
    size = np.hypot(e[:, 0], e[:, 1])
    linear = accel / (k * k)
    far = size > linear
    speed = k * size
    if far.any():
        speed[far] = np.sqrt(2.0 * accel[far] * (size[far] - 0.5 * linear[far]))
    scale = np.divide(speed, size, out=np.zeros_like(size), where=size > 0)
    return -e * scale[:, None]


def rate_limit(u: NDArray[np.float64], previous: NDArray[np.float64], step: NDArray[np.float64]) -> NDArray[np.float64]:
    """u, moved from ``previous`` by at most ``step`` (m,) (acceleration x dt; inf: no limit)."""
    change = u - previous
    size = np.hypot(change[:, 0], change[:, 1])
    scale = np.minimum(1.0, np.divide(step, size, out=np.ones_like(size), where=size > 0))
    return previous + change * scale[:, None]


def residual_velocity(
    moved: NDArray[np.float64], pulse: NDArray[np.float64], history: NDArray[np.float64], dt: float
) -> NDArray[np.float64]:
    """The mean velocity over the last tick that the model does not explain: (measured
    displacement - the model's for the setpoints sent) / dt. Only the disturbance (and the model's
    error) is in it; moved (m, 2), history (m, L, 2) with history[:, 0] that tick's setpoint."""
    return (moved - displacement(pulse, history, dt)) / dt


class BasisLeastSquares:
    """Recursive least squares with forgetting of y = d^T psi over rows (slots): one estimate d
    (n, 2) and one covariance P (n, n) per row; every row updated at a tick shares its regressor.

    Memory: a sample's weight falls by e after ``memory_s``; the covariance is capped (at its
    prior) so that a direction the regressor does not excite for a while cannot blow it up.
    """

    def __init__(self, n: int, dt: float, memory_s: float, prior: float) -> None:
        self.n = n
        self.forget = math.exp(-dt / memory_s)
        self.prior = prior
        self.d = np.zeros((0, n, 2))
        self.P = np.zeros((0, n, n))

    def grow(self, rows: int) -> None:
        extra = rows - self.d.shape[0]
        if extra > 0:
            self.d = np.concatenate([self.d, np.zeros((extra, self.n, 2))])
            self.P = np.concatenate([self.P, np.broadcast_to(self.prior * np.eye(self.n), (extra, self.n, self.n))])

    def update(self, rows: NDArray[np.intp], phi: NDArray[np.float64], y: NDArray[np.float64]) -> None:
        """One sample per row: regressor phi (n,) (the same for all), measurement y (q, 2)."""
        P, d, lam = self.P[rows], self.d[rows], self.forget
        p_phi = P @ phi  # (q, n)
        gain = p_phi / (lam + p_phi @ phi)[:, None]
        innovation = y - np.einsum("qnk,n->qk", d, phi)
        d = d + gain[:, :, None] * innovation[:, None, :]
        P = P - gain[:, :, None] * p_phi[:, None, :]
        P = 0.5 * (P + np.swapaxes(P, 1, 2))
        capped = np.trace(P, axis1=1, axis2=2) > self.prior * self.n
        P = np.where(capped[:, None, None], P, P / lam)
        self.d[rows], self.P[rows] = d, P


class ModelBasedController:
    """The law of the module docstring, with all state kept by UAV id (it survives reconfiguration).

    ``models`` gives each UAV's vehicle model (default: the ideal vehicle at ``dt``); ``k`` and
    ``accel`` the feedback gain (1/s) and the command's acceleration limit (m/s^2) for every UAV,
    or None for each model's own (``default_gain``; ``ACCEL_SHARE`` of its acceleration);
    ``memory_s`` the estimate's; ``coupling_m`` the error (m) from which the feedback no longer
    counts on the centroids' linearised motion (the fleet file's density sigma: the distance over
    which the density, and with it dc/dp, changes).
    """

    kind = "model_based"
    uses_centroid_motion = True

    def __init__(
        self,
        basis: FourierBasis,
        dt: float,
        models: Mapping[str, VehicleModel] | None = None,
        k: float | None = None,
        accel: float | None = None,
        memory_s: float | None = None,
        coupling_m: float = 30.0,
    ) -> None:
        self.basis = basis
        self.coupling_m = float(coupling_m)
        self.dt = float(dt)
        self.models = dict(models or {})
        self.k = k
        self.accel = accel
        self.memory_s = memory_s if memory_s is not None else MEMORY_PERIODS * basis.period
        self._ideal = VehicleModel(VelocityResponse.ideal(self.dt))
        length = max([m.response.length for m in self.models.values()] + [1])
        self._length = length
        self._slot: dict[str, int] = {}
        self._pulse = np.zeros((0, length))
        self._tail = np.zeros((0, max(1, length - 1)))
        self._factor = np.zeros((0, basis.n), dtype=complex)  # F(w_j) of each function, per slot
        self._gain = np.zeros(0)
        self._accel = np.zeros(0)
        self._sent = np.zeros((0, length, 2))  # setpoints sent, latest first
        self._fed_back = np.zeros((0, length, 2))  # the feedback's part of them
        self._open_loop = np.zeros((0, 2))  # the open-loop part of the latest, as shaped
        self._last_p = np.zeros((0, 2))
        self._t_last = np.full(0, -math.inf)
        self._open = np.zeros(0, dtype=bool)
        self._estimate = BasisLeastSquares(basis.n, self.dt, self.memory_s, (PRIOR_SPEED / basis.amplitude) ** 2)

    def model(self, uav: str) -> VehicleModel:
        return self.models.get(uav, self._ideal)

    def gain(self, uav: str) -> float:
        """The feedback gain k of this UAV (1/s)."""
        return self.k if self.k is not None else default_gain(self.model(uav))

    def command_accel(self, uav: str) -> float:
        """The limit on this UAV's command's acceleration (m/s^2; inf: none)."""
        return self.accel if self.accel is not None else ACCEL_SHARE * self.model(uav).accel

    def _slots(self, ids: Sequence[str]) -> NDArray[np.intp]:
        new = [uav for uav in ids if uav not in self._slot]
        if new:
            first = len(self._slot)
            for i, uav in enumerate(new):
                self._slot[uav] = first + i
            rows = len(new)
            pulse = np.zeros((rows, self._length))
            tail = np.zeros((rows, self._tail.shape[1]))
            factor = np.zeros((rows, self.basis.n), dtype=complex)
            for row, uav in enumerate(new):
                response = self.model(uav).response
                if abs(response.dt - self.dt) > 1e-9 * self.dt:
                    raise ValueError(f"{uav}: its model is at dt {response.dt:g} s, the controller at {self.dt:g} s")
                pulse[row, : response.length] = response.pulse
                tail[row, : response.length - 1] = response.tail
                factor[row] = response.inverse(self.basis.harmonics)
            self._pulse = np.concatenate([self._pulse, pulse])
            self._tail = np.concatenate([self._tail, tail])
            self._factor = np.concatenate([self._factor, factor])
            self._gain = np.concatenate([self._gain, [self.gain(uav) for uav in new]])
            self._accel = np.concatenate([self._accel, [self.command_accel(uav) for uav in new]])
            self._sent = np.concatenate([self._sent, np.zeros((rows, self._length, 2))])
            self._fed_back = np.concatenate([self._fed_back, np.zeros((rows, self._length, 2))])
            self._open_loop = np.concatenate([self._open_loop, np.zeros((rows, 2))])
            self._last_p = np.concatenate([self._last_p, np.zeros((rows, 2))])
            self._t_last = np.concatenate([self._t_last, np.full(rows, -math.inf)])
            self._open = np.concatenate([self._open, np.zeros(rows, dtype=bool)])
            self._estimate.grow(len(self._slot))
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
        centroid_motion: CentroidMotion | None = None,
        position: NDArray[np.float64] | None = None,
        covering: NDArray[np.bool_] | None = None,
    ) -> NDArray[np.float64]:
        """Commands (m, 2) at tick t. ``position`` (m, 2) is what the estimate learns from (without
        it nothing is learnt); ``covering`` (m,) which rows are in the tessellation: only those
        adapt (a UAV in transit may be doing what its autopilot, not gcs, tells it)."""
        m = len(ids)
        if m == 0:
            return np.zeros((0, 2))
        slots = self._slots(ids)
        # A UAV not under this controller on the previous tick starts afresh: as far as its model
        # knows, at rest (it has just taken off, or comes back from a loss of link).
        fresh = ~(self._open[slots] & (np.abs(t - dt - self._t_last[slots]) < 0.5 * dt))
        if fresh.any():
            self._sent[slots[fresh]] = 0.0
            self._fed_back[slots[fresh]] = 0.0
            self._open_loop[slots[fresh]] = 0.0
        sent, fed_back = self._sent[slots], self._fed_back[slots]

        if position is not None:
            learn = ~fresh if covering is None else ~fresh & covering
            if learn.any():
                moved = position[learn] - self._last_p[slots[learn]]
                y = residual_velocity(moved, self._pulse[slots[learn]], sent[learn], dt)
                # No wind moves a UAV at several times its own top speed: a position that jumped
                # (an EKF reset, a glitch, a bad fix) is not learnt, nor one that is not finite.
                plausible = np.hypot(y[:, 0], y[:, 1]) < IMPLAUSIBLE_SPEEDS * max_speed[learn]
                if plausible.any():
                    rows = slots[learn][plausible]
                    self._estimate.update(rows, self.basis.psi_mean(t - dt, t), y[plausible])
            self._last_p[slots] = np.where(np.isfinite(position), position, self._last_p[slots])

        known = np.zeros((m, 2)) if feedforward is None else np.array(feedforward, dtype=float)
        if centroid_motion is not None:
            known += centroid_feedforward(centroid_motion, centroid_motion.partial, FEEDFORWARD_FLOOR)
        shaped_psi = self.basis.psi_through(t, self._factor[slots])  # (m, n)
        cancel = -np.einsum("mn,mnk->mk", shaped_psi, self._estimate.d[slots])
        gain, accel = self._gain[slots], self._accel[slots]
        # The open loop shaped on its own, so that what the vehicle cannot follow of it (a jump of
        # the feed-forward) is not taken for feedback by the prediction below.
        open_loop = saturate(rate_limit(known + cancel, self._open_loop[slots], accel * dt), max_speed)
        ahead = pending(self._tail[slots], fed_back, dt)
        # How far each UAV itself has to go: its centroid moves as it and its neighbours move
        # (dc/dp), so e is taken through the same (regularised) inverse as the feed-forward. That
        # amplifies it up to 1 / (2 floor), which k dt must still take in one stable step (the
        # paper's k = 40 at 50 Hz is k dt = 0.8 already: there e stays as it is); and it is a
        # linearisation, so it is blended back to e as the error grows to ``coupling_m``.
        travel = e
        floor = FEEDBACK_FLOOR if np.isfinite(accel).any() else LINEAR_FEEDBACK_FLOOR  # one solve for all
        coupled = gain * dt / (2.0 * floor) <= STABLE_KDT
        if centroid_motion is not None and coupled.any():
            size = np.hypot(e[:, 0], e[:, 1])
            near = (np.clip(1.0 - size / self.coupling_m, 0.0, 1.0) * coupled)[:, None]
            travel = near * centroid_feedforward(centroid_motion, e, floor) + (1.0 - near) * e
        # The feedback gets the acceleration the open loop leaves (what the cancellation of the
        # estimate needs at most, ``_cancel_accel``), and brakes within it: a sqrt curve steeper
        # than the rate limit lets it follow would overshoot, and a rate-limited loop limit-cycles.
        budget = np.maximum(MIN_FEEDBACK_SHARE * accel, accel - self._cancel_accel(slots))
        wanted = sqrt_feedback(travel + ahead, gain, BRAKE_SHARE * budget)
        u = saturate(open_loop + rate_limit(wanted, fed_back[:, 0], budget * dt), max_speed)

        self._sent[slots] = np.concatenate([u[:, None], sent[:, :-1]], axis=1)
        self._fed_back[slots] = np.concatenate([(u - open_loop)[:, None], fed_back[:, :-1]], axis=1)
        self._open_loop[slots] = open_loop
        self._t_last[slots] = t
        self._open[slots] = True
        return u

    def _cancel_accel(self, slots: NDArray[np.intp]) -> NDArray[np.float64]:
        """The largest acceleration the cancellation of the current estimate asks for (m/s^2):
        per harmonic w, |F(w)| w a times the largest singular value of [d_cos d_sin] (a 2 m/s wind
        turning at w needs 2 w, not the 4 w of adding its two coefficients' lengths)."""
        d = self._estimate.d[slots]  # (m, n, 2)
        total = np.zeros(len(slots))
        for cos_j in range(1, self.basis.n, 2):
            pair = d[:, cos_j : cos_j + 2, :]  # cos (and sin) coefficients, (m, 1 or 2, 2)
            gram = np.einsum("mjk,mlk->mjl", pair, pair)
            trace = np.trace(gram, axis1=1, axis2=2)
            det = np.linalg.det(gram) if pair.shape[1] == 2 else np.zeros(len(slots))
            largest = np.sqrt(0.5 * (trace + np.sqrt(np.maximum(trace * trace - 4.0 * det, 0.0))))
            rate = self.basis.amplitude * self.basis.harmonics[cos_j] * np.abs(self._factor[slots, cos_j])
            total += largest * rate
        return total

    def release(self, uav: str) -> None:
        """The UAV leaves gcs's control (it lands): its estimate is kept, its model state is not."""
        if uav in self._slot:
            self._open[self._slot[uav]] = False

    def disturbance_estimate(self, uav: str, t: float) -> NDArray[np.float64]:
        """sum_j d_hat_ij psi_j(t): what the law currently believes xi_i(t) is (m/s)."""
        if uav not in self._slot:
            return np.zeros(2)
        return self.basis.psi(t) @ self._estimate.d[self._slot[uav]]
