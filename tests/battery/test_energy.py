"""The power model, the intercept of a moving boat, the energy to get home and the bound."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.battery import PowerModel, intercept, plan_return
from gcs.battery.energy import covering_bound


def test_power_is_hover_plus_a_term_in_speed_squared():
    model = PowerModel(capacity_wh=60.0, hover_w=360.0, drag=0.002)
    assert model.power(0.0) == pytest.approx(360.0)
    assert model.power(10.0) == pytest.approx(432.0)  # +20 % at 10 m/s
    assert model.energy_wh(3600.0) == pytest.approx(360.0)
    assert model.endurance_s == pytest.approx(600.0)


@pytest.mark.parametrize(
    ("boat", "velocity", "speed", "meet", "t"),
    [
        ((100, 0), (0, 0), 10.0, (100, 0), 10.0),  # a boat at rest
        ((100, 0), (5, 0), 10.0, (200, 0), 20.0),  # running away at half the speed: 100 + 5t = 10t
        ((100, 0), (-5, 0), 10.0, (100 - 5 * 100 / 15, 0), 100 / 15),  # coming: 100 - 5t = 10t
        ((0, 30), (4, 0), 5.0, (40, 30), 10.0),  # crossing: (4t)^2 + 30^2 = (5t)^2
        ((100, 0), (-10, 0), 10.0, (50, 0), 5.0),  # as fast as the UAV, coming its way
        ((100, 0), (-10, 0), 5.0, (100 - 10 * 100 / 15, 0), 100 / 15),  # faster, coming: the first meeting
    ],
)
def test_intercept_hand_cases(boat, velocity, speed, meet, t):
    met = intercept((0.0, 0.0), speed, boat, velocity)
    assert met is not None
    point, when = met
    assert when == pytest.approx(t)
    np.testing.assert_allclose(point, meet, atol=1e-9)


@pytest.mark.parametrize(
    ("boat", "velocity", "speed"),
    [
        ((100, 0), (12, 0), 10.0),  # faster, running away
        ((100, 0), (10, 0), 10.0),  # as fast, running away
        ((0, 100), (10, 0), 1.0),  # faster, passing far off
    ],
)
def test_a_boat_the_uav_cannot_catch(boat, velocity, speed):
    assert intercept((0.0, 0.0), speed, boat, velocity) is None


def test_already_there():
    point, when = intercept((3.0, 4.0), 10.0, (3.0, 4.0), (1.0, 0.0))
    assert when == 0.0
    np.testing.assert_array_equal(point, (3.0, 4.0))


coordinate = st.floats(-2000, 2000)


@settings(max_examples=200, deadline=None)
@given(coordinate, coordinate, st.floats(-3, 3), st.floats(-3, 3), st.floats(4.3, 20))  # |v| <= 4.25
def test_a_faster_uav_always_meets_the_boat_where_both_are(bx, by, vx, vy, speed):
    met = intercept((0.0, 0.0), speed, (bx, by), (vx, vy))
    assert met is not None
    point, t = met
    assert t >= 0
    np.testing.assert_allclose(point, np.array([bx, by]) + np.array([vx, vy]) * t, atol=1e-6)
    assert math.hypot(*point) == pytest.approx(speed * t, rel=1e-9, abs=1e-6)


def test_energy_to_return_is_flight_to_the_meeting_point_plus_the_descent():
    model = PowerModel(capacity_wh=60.0, hover_w=360.0, drag=0.002)
    plan = plan_return(model, (0, 0), 20.0, (100, 0), (0, 0), transit_speed=10.0, descent_rate=2.0)
    assert plan.catchable
    assert plan.flight_s == pytest.approx(10.0)
    # 10 s at 432 W (1.2 Wh) and a 10 s descent at hover power (1.0 Wh)
    assert plan.energy_wh == pytest.approx(2.2)


def test_the_meeting_point_not_where_the_boat_is_now():
    model = PowerModel()
    plan = plan_return(model, (0, 0), 0.0, (100, 0), (5, 0), transit_speed=10.0, descent_rate=2.0)
    np.testing.assert_allclose(plan.meet, (200, 0))
    assert plan.energy_wh == pytest.approx(model.energy_wh(20.0, 10.0))  # twice the trip to where it is now


def test_an_uncatchable_boat_costs_infinite_energy():
    plan = plan_return(PowerModel(), (0, 0), 20.0, (100, 0), (12, 0), transit_speed=10.0, descent_rate=2.0)
    assert not plan.catchable and math.isinf(plan.energy_wh)


def test_covering_bound():
    # 8 UAVs, 480 s of flight per 240 s charge, 35 s transit, 2 pads: the pads limit it to 4
    assert covering_bound(8, 480.0, 240.0, 35.0, 2) == pytest.approx(4.0)
    # plenty of pads: each UAV covers T_f of every T_f + T_c + T_t
    assert covering_bound(8, 480.0, 240.0, 35.0, 8) == pytest.approx(8 * 480 / 755)
    assert covering_bound(3, 480.0, 0.0, 0.0, 1) == pytest.approx(3.0)
