"""TVD-C (Lee, Diaz-Mercado and Egerstedt 2015) and FATII with the centroid feed-forward."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import shapely

from gcs.control import CentroidMotion, FatiiController, FatiiFeedforwardController, FourierBasis, TvdController
from gcs.control.tvd import centroid_feedforward
from gcs.coverage import Gaussian, cvt
from gcs.coverage.motion import TargetHistory

REGION = shapely.box(0.0, 0.0, 300.0, 300.0)
SIGMA = (50.0, 50.0)
MEAN_VELOCITY = np.array([4.0, 2.0])  # the density runs at 4.5 m/s


def lloyd(points, mean, iterations=400):
    for _ in range(iterations):
        points = cvt(points, REGION, Gaussian(mean, SIGMA)).centroid
    return points


def fly(controller, seconds=4.0, dt=0.01, offset=5.0):
    """Kinematic UAVs p' = u (no disturbance) under a moving density, from near a CVT."""
    rng = np.random.default_rng(7)
    mean = np.array([120.0, 130.0])
    p = lloyd(rng.uniform(80, 200, (6, 2)), mean) + rng.normal(0, offset, (6, 2))
    ids = [f"u{i}" for i in range(6)]
    history = TargetHistory()
    errors = []
    for step in range(int(seconds / dt)):
        t = step * dt
        density = Gaussian(mean + MEAN_VELOCITY * t, SIGMA)
        result = cvt(p, REGION, density)
        derivs = result.derivatives(MEAN_VELOCITY)
        e = p - result.raw_centroid
        errors.append(np.abs(e).max())
        motion = CentroidMotion(derivs.partial, derivs.jacobian)
        c_dot = history.velocity(ids, result.raw_centroid, p, dt)  # as the fleet has it
        u = controller.step(t, dt, ids, e, c_dot, result.mass, np.full(6, np.inf), centroid_motion=motion)
        p = p + dt * u
    return np.array(errors)


def test_tvd_converges_on_a_moving_density():
    errors = fly(TvdController(k=3.0))
    assert errors[0] > 3.0
    assert errors[-1] < 1e-3  # e' = -kappa e: 5 m x exp(-12), plus the Euler step's O(dt^2)
    # and it decays at the rate kappa, not faster or slower
    one_second = int(1.0 / 0.01)
    assert np.exp(-3.0) * 0.7 < errors[one_second] / errors[0] < np.exp(-3.0) * 1.4


def test_without_the_solve_a_proportional_law_lags_the_moving_density():
    class Proportional(TvdController):
        def step(self, t, dt, ids, e, c_dot, mass, max_speed, feedforward=None, centroid_motion=None):
            return -self.k * e

    lag = fly(Proportional(k=3.0))[-100:].min()
    assert lag > 0.1  # about |c_dot| / k


def test_fatii_ff_follows_the_moving_density_where_fatii_lags():
    plain = fly(FatiiController(3.0, FourierBasis(5, 2.0), mass_gain=False), seconds=8.0)
    ahead = fly(FatiiFeedforwardController(3.0, FourierBasis(5, 2.0), mass_gain=False), seconds=8.0)
    assert plain[-100:].min() > 0.5  # the density's steady run is not what its basis rejects quickly
    assert ahead[-1] < 0.05 and ahead[-1] < 0.1 * plain[-1]


def test_the_feedforward_solves_i_minus_j():
    jac = sp.csr_matrix(np.array([[0.5, 0.0], [0.25, 0.5]]))
    motion = CentroidMotion(np.array([[1.0, 1.0]]), jac)
    x = centroid_feedforward(motion, motion.partial)
    np.testing.assert_allclose((np.eye(2) - jac.toarray()) @ x.ravel(), [1.0, 1.0])
    singular = CentroidMotion(np.array([[1.0, 0.0]]), sp.csr_matrix(np.eye(2)))
    np.testing.assert_array_equal(centroid_feedforward(singular, singular.partial), [[1.0, 0.0]])
