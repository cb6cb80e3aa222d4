"""The vehicle response model (gcs.control.response) and its measurement on the plant."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.control.basis import FourierBasis
from gcs.control.response import VelocityResponse, displacement, pending
from sim_backend.profiles import profile
from sim_backend.response import measure_response, model_error, vehicle_model

DT = 0.05


def fly_fir(pulse: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """Displacement per tick of setpoints u (ticks, 2) through pulse response g."""
    return dt * np.stack([np.convolve(u[:, a], pulse)[: u.shape[0]] for a in (0, 1)], axis=1)


def test_the_ideal_vehicle_moves_at_its_setpoint_over_its_own_tick():
    r = VelocityResponse.ideal(DT)
    assert r.pulse.tolist() == [1.0] and r.lag_s == 0.0 and r.rise_s == 0.0
    history = np.array([[[3.0, -1.0]]])
    np.testing.assert_allclose(displacement(r.pulse[None], history, DT), [[3.0 * DT, -1.0 * DT]])
    assert pending(r.tail[None], history, DT).shape == (1, 2)
    np.testing.assert_allclose(pending(r.tail[None], history, DT), 0.0)


def test_a_pure_delay_holds_its_setpoints_in_flight():
    # Two ticks of delay: g = [0, 0, 1]. A setpoint sent one tick ago is all still to come.
    r = VelocityResponse(DT, np.array([0.0, 0.0, 1.0]))
    assert r.lag_s == pytest.approx(2 * DT) and r.rise_s == pytest.approx(2 * DT)
    history = np.zeros((1, 3, 2))
    history[0, 0] = [1.0, 0.0]  # sent last tick
    history[0, 1] = [0.0, 2.0]  # sent the tick before
    np.testing.assert_allclose(displacement(r.pulse[None], history, DT), 0.0)
    np.testing.assert_allclose(pending(r.tail[None], history, DT), [[1.0 * DT, 2.0 * DT]])


def test_a_truncated_measurement_is_renormalised_to_unit_gain():
    r = VelocityResponse(DT, np.array([0.2, 0.5, 0.2]))
    assert r.pulse.sum() == pytest.approx(1.0)


def test_a_step_gives_back_the_pulse_response_it_came_from():
    g = np.array([0.0, 0.1, 0.4, 0.3, 0.2])
    x = np.concatenate([[0.0], np.cumsum(DT * np.cumsum(g))])  # a unit step's positions
    np.testing.assert_allclose(VelocityResponse.from_step(DT, x).pulse, g, atol=1e-12)


@pytest.mark.parametrize("omega", [0.3, 2 * math.pi / 10, 2.0])
def test_the_inverse_makes_each_ticks_displacement_that_of_the_sinusoid(omega):
    """The property F exists for: setpoints Re(X F e^{iwt_k}) through g move the vehicle over each
    tick exactly as the velocity Re(X e^{iwt}) integrated over that tick."""
    rng = np.random.default_rng(3)
    g = rng.random(12) * np.exp(-np.arange(12) / 3.0)
    g[:2] = 0.0  # a delay
    r = VelocityResponse(DT, g)
    x = 1.5 - 0.7j
    t = DT * np.arange(400)
    setpoint = np.real(x * r.inverse(omega)[0] * np.exp(1j * omega * t))
    u = np.stack([setpoint, np.zeros_like(setpoint)], axis=1)
    moved = fly_fir(r.pulse, u, DT)[:, 0]
    wanted = np.real(x * (np.exp(1j * omega * (t + DT)) - np.exp(1j * omega * t)) / (1j * omega))
    np.testing.assert_allclose(moved[40:], wanted[40:], atol=1e-12)  # after g's memory


def test_the_basis_through_the_ideal_inverse_is_its_mean_over_the_coming_tick():
    basis = FourierBasis(5, 2.0)
    factor = VelocityResponse.ideal(DT).inverse(basis.harmonics)
    for t in (0.0, 0.37, 1.9):
        np.testing.assert_allclose(basis.psi_through(t, factor), basis.psi_mean(t, t + DT), atol=1e-12)


def test_the_basis_mean_is_the_integral_over_the_interval():
    basis = FourierBasis(4, 3.0, amplitude=0.5)
    t0, t1 = 0.4, 1.1
    s = np.linspace(t0, t1, 20001)
    numeric = np.trapezoid(np.array([basis.psi(x) for x in s]), s, axis=0) / (t1 - t0)
    np.testing.assert_allclose(basis.psi_mean(t0, t1), numeric, atol=1e-8)


@pytest.mark.parametrize("name", ["arducopter", "px4"])
def test_a_profiles_measured_response_predicts_its_plant_for_small_setpoints(name):
    """Within the vehicle's linear range the model is the plant (a small random setpoint walk)."""
    from sim_backend.disturbance import RotatingWind
    from sim_backend.plant import Law, VehiclePlant

    p = profile(name)
    r = measure_response(p, DT)
    assert r.pulse.sum() == pytest.approx(1.0)
    rng = np.random.default_rng(0)
    u = np.cumsum(rng.normal(0.0, 0.004, (400, 2)), axis=0)  # slow and small: well inside the limits
    plant = VehiclePlant(np.array([[0.0, 0.0, 10.0]]), [p], RotatingWind(0.0, 0.0))
    plant.set_law(0, Law.VELOCITY)
    x = [plant.position[0, :2].copy()]
    for k in range(u.shape[0]):
        plant.command_velocity(0, u[k], k * DT)
        plant.advance(k * DT, DT, k * DT)
        x.append(plant.position[0, :2].copy())
    flown = np.diff(np.array(x), axis=0)
    assert np.abs(flown - fly_fir(r.pulse, u, DT)).max() < 1e-3 * DT


def test_the_arducopter_model_lags_as_the_fitted_profile_does():
    r = measure_response(profile("arducopter"), DT)
    # The fit's delay (0.10 s) plus the shaper's lag (accel / jerk = 0.49 s), less what the
    # position loop wins back: about 0.58 s behind an ideal vehicle after a small step.
    assert 0.5 < r.lag_s < 0.65
    assert vehicle_model(profile("arducopter"), DT).accel == pytest.approx(profile("arducopter").accel_max)
    assert measure_response(profile("ideal"), DT).pulse.tolist() == [1.0]


def test_the_model_error_for_a_turning_setpoint_is_small_on_arducopter():
    """What docs/sitl.md's bound on the cancelled disturbance is made of."""
    assert model_error(profile("arducopter"), DT, 2.0, 2 * math.pi / 10) < 0.05
    assert model_error(profile("ideal"), DT, 2.0, 1.0) == 0.0
