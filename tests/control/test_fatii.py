"""FATII, eq. (11), against the proportional baseline."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.control import make_controller
from gcs.control.basis import FourierBasis
from gcs.control.fatii import FatiiController, fatii_adaptation, fatii_beta, fatii_command, fatii_gain


def simulate(controller, target, start, seconds, dt=0.02, substeps=10, amplitude=20.0, omega=np.pi, cap=np.inf):
    """The kinematics of eq. (1) with the disturbance of eq. (16), fixed target; returns |e|(t)."""
    p = np.array([start], dtype=float)
    errors = []
    for k in range(round(seconds / dt)):
        t = k * dt
        e = p - target
        u = controller.step(t, dt, ["uav1"], e, np.zeros((1, 2)), np.array([0.1]), np.array([cap]))
        for s in range(substeps):
            tm = t + (s + 0.5) * dt / substeps
            p = p + (u + amplitude * np.array([np.cos(omega * tm), np.sin(omega * tm)])) * dt / substeps
        errors.append(float(np.linalg.norm(p - target)))
    return np.array(errors)


def test_the_equations_are_as_printed():
    e = np.array([[1.0, -2.0]])
    psi = np.array([1.0, 0.5, -0.25])
    psi_dot = np.array([0.0, 2.0, 3.0])
    d_hat = np.arange(6, dtype=float).reshape(1, 3, 2)
    c_dot = np.array([[0.5, 0.1]])
    k_i = fatii_gain(40.0, np.array([0.2]))
    assert k_i[0] == pytest.approx(40.05)
    np.testing.assert_allclose(fatii_beta(e, psi)[0], np.outer(psi, e[0]))
    want_u = -k_i[0] * e[0] - sum((d_hat[0, j] + e[0] * psi[j]) * psi[j] for j in range(3))
    np.testing.assert_allclose(fatii_command(e, d_hat, psi, k_i)[0], want_u)
    want_rate = [-e[0] * psi_dot[j] + (k_i[0] * e[0] + c_dot[0]) * psi[j] for j in range(3)]
    np.testing.assert_allclose(fatii_adaptation(e, c_dot, psi, psi_dot, k_i)[0], want_rate)


def test_fatii_cancels_a_disturbance_in_its_basis_and_proportional_does_not():
    target = np.array([10.0, -4.0])
    fatii = simulate(make_controller("fatii", 40.0, 5, 2.0), target, start=[3.0, 2.0], seconds=30.0)
    prop = simulate(make_controller("proportional", 40.0, 5, 2.0), target, start=[3.0, 2.0], seconds=30.0)
    assert fatii[-100:].max() < 1e-3
    # Proportional settles at |xi| / k = 20 / 40 = 0.5 m and stays there.
    assert prop[-100:].min() > 0.45
    assert prop[-100:].max() == pytest.approx(0.5, abs=0.02)


def test_fatii_with_a_speed_cap_still_converges():
    # The cap cuts the first seconds (anti-windup), then the disturbance is learnt as before.
    target = np.array([80.0, 0.0])
    errors = simulate(make_controller("fatii", 40.0, 5, 2.0), target, start=[0.0, 0.0], seconds=30.0, cap=30.0)
    assert errors[-100:].max() < 1e-3


def test_d_hat_belongs_to_the_uav_and_survives_reconfiguration():
    controller = FatiiController(40.0, FourierBasis(5, 2.0))
    zeros, mass, cap = np.zeros((2, 2)), np.array([0.1, 0.1]), np.array([np.inf, np.inf])
    e = np.array([[0.3, -0.1], [0.2, 0.4]])
    for k in range(50):  # both UAVs covering
        controller.step(k * 0.02, 0.02, ["a", "b"], e, zeros, mass, cap)
    kept = controller.d_hat["a"]
    controller.release("a")  # a leaves; b covers alone, then in a new order with a back
    for k in range(50, 100):
        controller.step(k * 0.02, 0.02, ["b"], e[1:], zeros[1:], mass[1:], cap[1:])
    np.testing.assert_array_equal(controller.d_hat["a"], kept)
    before_b = controller.d_hat["b"]
    controller.step(2.0, 0.02, ["b", "a"], np.zeros((2, 2)), zeros, mass, cap)
    np.testing.assert_allclose(controller.d_hat["a"], kept)  # a's state is where it left it
    assert not np.allclose(controller.d_hat["b"], 0.0) and controller.d_hat["b"].shape == before_b.shape


def test_a_jump_of_the_target_keeps_the_disturbance_estimate_continuous():
    # When c jumps by dc in one tick (reconfiguration), c_dot = dc / dt moves d_hat by dc psi,
    # exactly what beta = e psi loses: d_hat + beta, the estimate of d, does not jump.
    basis = FourierBasis(5, 2.0)
    controller = FatiiController(40.0, basis)
    dt, cap, mass = 0.02, np.array([np.inf]), np.array([0.1])
    e0 = np.array([[0.01, 0.02]])
    controller.step(0.0, dt, ["a"], e0, np.zeros((1, 2)), mass, cap)
    estimate_before = controller.disturbance_estimate("a", e0[0], dt)
    jump = np.array([[15.0, -7.0]])  # the centroid moves by +jump: e moves by -jump
    controller.step(dt, dt, ["a"], e0 - jump, jump / dt, mass, cap)
    estimate_after = controller.disturbance_estimate("a", (e0 - jump)[0], dt)
    # Only the ordinary Euler step of eq. (11) separates them, not the 15 m jump.
    assert np.linalg.norm(estimate_after - estimate_before) < 0.1
