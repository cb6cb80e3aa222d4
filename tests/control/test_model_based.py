"""model_based (gcs.control.model_based): its parts against hand-checkable cases, then the law."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp

from gcs.control import make_controller
from gcs.control.basis import FourierBasis
from gcs.control.model_based import (
    BasisLeastSquares,
    ModelBasedController,
    default_gain,
    rate_limit,
    residual_velocity,
    sqrt_feedback,
)
from gcs.control.response import VehicleModel, VelocityResponse
from gcs.control.tvd import CentroidMotion, centroid_feedforward

DT = 0.05


def test_sqrt_feedback_is_linear_near_the_target_and_brakes_in_time_beyond():
    k, a = np.array([2.0]), np.array([1.0])
    near = np.array([[0.1, 0.0]])
    np.testing.assert_allclose(sqrt_feedback(near, k, a), -2.0 * near)
    far = np.array([[0.0, 10.0]])
    speed = -sqrt_feedback(far, k, a)[0, 1]
    # From that speed a constant braking a stops exactly where the linear zone's line would
    # take over: v^2 / 2a = |e| - a / 2k^2 (ArduPilot's sqrt_controller).
    assert speed**2 / (2 * a[0]) == pytest.approx(10.0 - a[0] / (2 * k[0] ** 2))
    edge = np.array([[a[0] / k[0] ** 2, 0.0]])
    np.testing.assert_allclose(sqrt_feedback(edge * (1 + 1e-9), k, a), sqrt_feedback(edge, k, a), rtol=1e-6)
    np.testing.assert_allclose(sqrt_feedback(np.zeros((1, 2)), k, a), 0.0)
    np.testing.assert_allclose(sqrt_feedback(far, k, np.array([np.inf])), -2.0 * far)  # no limit: k e


def test_rate_limit_moves_at_most_the_step_along_the_change():
    previous = np.array([[0.0, 0.0], [1.0, 1.0]])
    u = np.array([[3.0, 4.0], [1.1, 1.0]])
    out = rate_limit(u, previous, np.array([1.0, 1.0]))
    np.testing.assert_allclose(out[0], [0.6, 0.8])  # 1 along (3, 4) / 5
    np.testing.assert_allclose(out[1], [1.1, 1.0])  # within the step: unchanged
    np.testing.assert_allclose(rate_limit(u, previous, np.array([np.inf, np.inf])), u)


def test_the_residual_is_the_disturbance_when_the_plant_is_the_model():
    g = np.array([0.0, 0.3, 0.5, 0.2])
    history = np.array([[[1.0, 0.0], [2.0, 0.0], [0.0, 1.0], [4.0, 4.0]]])
    model = DT * (g @ history[0])
    wind = np.array([0.7, -0.2])
    np.testing.assert_allclose(residual_velocity(model[None] + DT * wind, g[None], history, DT), [wind])


def test_least_squares_recovers_the_coefficients_of_a_disturbance_in_its_basis():
    basis = FourierBasis(5, 10.0)
    truth = np.array([[0.5, -0.2], [2.0, 0.0], [0.0, 2.0], [0.3, 0.1], [-0.1, 0.4]])
    fit = BasisLeastSquares(5, DT, memory_s=20.0, prior=100.0)
    fit.grow(1)
    for k in range(1, 400):
        phi = basis.psi_mean((k - 1) * DT, k * DT)
        fit.update(np.array([0]), phi, (phi @ truth)[None])
    np.testing.assert_allclose(fit.d[0], truth, atol=1e-3)  # what is left of the prior: 1e-4
    assert np.trace(fit.P[0]) <= 100.0 * 5 + 1e-9  # the covariance's cap


def test_the_feedforwards_regularisation_keeps_a_null_direction_at_the_right_hand_side():
    # dc/dp = I along (1, 1)/sqrt2 for one UAV: I - dc/dp vanishes there.
    v = np.array([1.0, 1.0]) / math.sqrt(2)
    jac = sp.csr_matrix(np.outer(v, v))
    motion = CentroidMotion(np.zeros((1, 2)), jac)
    rhs = np.array([[2.0, 0.0]])
    x = centroid_feedforward(motion, rhs, floor=0.1)
    assert np.all(np.isfinite(x)) and np.hypot(*x[0]) < 10 * np.hypot(*rhs[0])
    along = np.array([[1.0, -1.0]])  # where I - dc/dp is I, the solve is exact
    np.testing.assert_allclose(centroid_feedforward(motion, along, floor=1e-3), along, rtol=1e-5)
    np.testing.assert_allclose(centroid_feedforward(motion, rhs, floor=1e6), rhs, atol=1e-9)
    np.testing.assert_allclose(centroid_feedforward(motion, along), along)  # floor 0: as TVD-C


def test_the_cancellation_budget_of_a_turning_wind_is_its_acceleration():
    controller = ModelBasedController(FourierBasis(3, 10.0), DT)
    slots = controller._slots(["a"])
    controller._estimate.d[slots[0]] = [[0.0, 0.0], [2.0, 0.0], [0.0, 2.0]]  # 2 [cos wt, sin wt]
    w = 2 * math.pi / 10
    factor = abs(VelocityResponse.ideal(DT).inverse(np.array([w]))[0])
    assert controller._cancel_accel(slots)[0] == pytest.approx(2.0 * w * factor)


def fly_ideal(controller, wind, ticks: int, start: float = 3.0, dt: float = DT) -> np.ndarray:
    """One UAV on p' = u + xi (xi integrated exactly over each tick), target at the origin."""
    p = np.array([[start, -start]])
    errors = []
    for k in range(ticks):
        t = k * dt
        u = controller.step(t, dt, ["uav"], p.copy(), np.zeros((1, 2)), np.ones(1), np.array([np.inf]), position=p)
        p = p + dt * u + wind(t, t + dt)[None]
        errors.append(float(np.hypot(*p[0])))
    return np.array(errors)


def test_on_the_ideal_vehicle_it_cancels_a_disturbance_in_its_basis():
    a, w = 20.0, math.pi  # the paper's eq. (16)

    def wind(t0: float, t1: float) -> np.ndarray:
        return a / w * np.array([math.sin(w * t1) - math.sin(w * t0), math.cos(w * t0) - math.cos(w * t1)])

    controller = make_controller("model_based", None, 5, 2.0, dt=0.02)
    errors = fly_ideal(controller, wind, ticks=500, dt=0.02)
    assert errors[-100:].max() < 1e-4  # u = -k e alone would leave |xi| / k = 0.5 m
    np.testing.assert_allclose(controller.disturbance_estimate("uav", 10.0), [a * math.cos(10 * w), 0.0], atol=1e-3)


def test_gains_come_from_the_model_unless_the_fleet_file_gives_them():
    lagging = VehicleModel(VelocityResponse(DT, np.array([0.0, 0.0, 0.2, 0.5, 0.3])), accel=2.0)
    controller = ModelBasedController(FourierBasis(1, 10.0), DT, {"a": lagging})
    assert controller.gain("a") == pytest.approx(default_gain(lagging))
    assert controller.gain("a") < 1.0 / (3 * DT)  # no faster than it rises (63 % at the fourth tick)
    assert controller.command_accel("a") == pytest.approx(0.9 * 2.0)
    assert controller.gain("other") == pytest.approx(0.8 / DT)  # the ideal vehicle: k dt = 0.8
    fixed = ModelBasedController(FourierBasis(1, 10.0), DT, {"a": lagging}, k=1.0, accel=1.5)
    assert fixed.gain("a") == 1.0 and fixed.command_accel("a") == 1.5
    with pytest.raises(ValueError, match="dt"):
        ModelBasedController(FourierBasis(1, 10.0), 0.02, {"a": lagging})._slots(["a"])


def test_a_uav_keeps_its_estimate_across_a_landing_and_restarts_its_model():
    a, w = 2.0, 2 * math.pi / 10

    def wind(t0: float, t1: float) -> np.ndarray:
        return a / w * np.array([math.sin(w * t1) - math.sin(w * t0), math.cos(w * t0) - math.cos(w * t1)])

    controller = make_controller("model_based", None, 3, 10.0, dt=DT)
    fly_ideal(controller, wind, ticks=600)
    learnt = controller.disturbance_estimate("uav", 30.0).copy()
    controller.release("uav")
    # Back after a gap: its first tick learns nothing (its model restarts at rest), then goes on.
    p = np.array([[1.0, 0.0]])
    controller.step(60.0, DT, ["uav"], p, np.zeros((1, 2)), np.ones(1), np.array([np.inf]), position=p)
    np.testing.assert_allclose(controller.disturbance_estimate("uav", 30.0), learnt)
    assert controller._sent[controller._slot["uav"], 1:].any() == np.False_


def test_a_position_that_jumps_or_is_not_finite_is_not_learnt_as_wind():
    controller = make_controller("model_based", None, 3, 10.0, dt=DT)
    p = np.zeros((1, 2))
    cap = np.array([10.0])
    for k in range(5):
        controller.step(k * DT, DT, ["uav"], p, np.zeros((1, 2)), np.ones(1), cap, position=p)
    before = controller._estimate.d.copy()
    jumped = np.array([[50.0, 0.0]])  # 1000 m/s for a tick: an EKF reset, not a gust
    controller.step(5 * DT, DT, ["uav"], jumped, np.zeros((1, 2)), np.ones(1), cap, position=jumped)
    np.testing.assert_array_equal(controller._estimate.d, before)
    broken = np.array([[np.nan, np.inf]])
    u = controller.step(6 * DT, DT, ["uav"], jumped, np.zeros((1, 2)), np.ones(1), cap, position=broken)
    np.testing.assert_array_equal(controller._estimate.d, before)
    assert np.all(np.isfinite(u))
