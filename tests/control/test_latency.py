"""A link's delay: the model seen through it, and when gcs says the gains cannot take it."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.control.latency import WELL_DAMPED_K_DELAY, latency_warning
from gcs.control.response import VelocityResponse


def test_a_delay_of_whole_ticks_shifts_the_pulse_response():
    delayed = VelocityResponse(0.1, np.array([0.5, 0.5])).delayed(0.2)
    np.testing.assert_allclose(delayed.pulse, [0.0, 0.0, 0.5, 0.5])
    assert delayed.lag_s == pytest.approx(VelocityResponse(0.1, np.array([0.5, 0.5])).lag_s + 0.2)


def test_a_delay_between_ticks_is_split_between_them_and_keeps_the_gain():
    delayed = VelocityResponse.ideal(0.1).delayed(0.125)
    np.testing.assert_allclose(delayed.pulse, [0.0, 0.75, 0.25])
    assert delayed.pulse.sum() == pytest.approx(1.0) and delayed.lag_s == pytest.approx(0.125)
    assert VelocityResponse.ideal(0.1).delayed(0.0).pulse.tolist() == [1.0]


def test_the_inverse_of_a_delayed_vehicle_leads_by_the_delay():
    """F(w) of a pure delay D is e^{i w D} times the ideal's: cancelling through it is on time."""
    dt, delay, w = 0.01, 0.2, np.pi
    ratio = VelocityResponse.ideal(dt).delayed(delay).inverse(w) / VelocityResponse.ideal(dt).inverse(w)
    assert np.angle(ratio)[0] == pytest.approx(w * delay) and abs(ratio[0]) == pytest.approx(1.0)


def test_a_gain_the_round_trip_cannot_take_is_said_with_what_to_do():
    text = latency_warning("fatii", 40.0, 0.0, 0.2, dt=0.01)
    assert text is not None and "k = 40" in text and "k <= 2.5" in text and "model_based" in text
    assert latency_warning("proportional", WELL_DAMPED_K_DELAY / 0.2 - 0.01, 0.0, 0.2, dt=0.01) is None


def test_model_based_is_told_when_it_plans_with_the_wrong_delay():
    assert "controller.latency_s: 0.20" in latency_warning("model_based", 80.0, 0.0, 0.2, dt=0.01)
    assert latency_warning("model_based", 4.7, 0.2, 0.21, dt=0.01) is None
    assert latency_warning("model_based", None, 0.2, 0.21, dt=0.01) is None  # its own gain


def test_model_based_is_told_when_a_gain_set_by_hand_counts_on_a_perfect_prediction():
    """The paper's k = 40 through 0.2 s rang at 60 m/s after every reconfiguration."""
    text = latency_warning("model_based", 40.0, 0.2, 0.2, dt=0.01)
    assert text is not None and "k = 40" in text and "leave controller.k unset" in text and "k <= 5" in text


def test_a_round_trip_of_a_tick_or_two_is_what_every_link_has():
    assert latency_warning("fatii", 40.0, 0.0, 0.015, dt=0.01) is None
    assert latency_warning("fatii", 40.0, 0.0, None, dt=0.01) is None
