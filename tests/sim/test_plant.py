"""The one plant of both mocks: exact kinematics for ideal vehicles, the profiles' limits, and
ArduCopter's land detector."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_backend.disturbance import RotatingWind
from sim_backend.plant import QUEUE_START, Law, VehiclePlant
from sim_backend.profiles import ARDUCOPTER, IDEAL, PX4

CALM = RotatingWind(0.0, 0.0)


def flying(profile, n=1, wind=CALM, altitude=10.0) -> VehiclePlant:
    plant = VehiclePlant(np.tile([0.0, 0.0, altitude], (n, 1)), [profile] * n, wind, physics_hz=100.0)
    for i in range(n):
        plant.set_law(i, Law.VELOCITY)
    plant.target_altitude[:] = altitude
    return plant


def run(plant: VehiclePlant, seconds: float, dt: float = 0.02, t0: float = 0.0, each=None) -> float:
    t = t0
    for _ in range(round(seconds / dt)):
        if each is not None:
            each(t)
        plant.advance(t, dt, t)
        t += dt
    return t


@pytest.mark.parametrize("profile", [ARDUCOPTER, PX4])
def test_a_vehicle_asked_for_more_than_its_top_speed_flies_at_it(profile):
    """top_speed (the cap gcs holds commands to): where the lean limit meets the drag, below either
    autopilot's own cap: ArduCopter's quadratic drag at about 11 m/s (GUIDED has no cap), SIH's
    linear drag at 9.8 m/s (PX4's MPC_XY_VEL_MAX is 12); a 60 m/s setpoint leaves it there."""
    plant = flying(profile)
    plant.command_velocity(0, np.array([60.0, 0.0]), 0.0)
    run(plant, 30.0)
    assert math.isinf(IDEAL.top_speed)
    assert float(np.hypot(*plant.velocity[0, :2])) == pytest.approx(profile.top_speed, rel=0.02)


def test_an_ideal_vehicle_moves_exactly_as_eq_1_says():
    """p(t + dt) = p(t) + u dt + the integral of xi, for any held u (the midpoint rule is exact
    for the rotating wind's integral to its quadrature order)."""
    wind = RotatingWind(20.0, math.pi)
    plant = flying(IDEAL, wind=wind)
    u = np.array([3.0, -4.0])
    plant.command_velocity(0, u, 0.0)
    plant.advance(0.0, 0.02, 0.0, substeps=10)
    drift = 20.0 / math.pi * np.array([math.sin(math.pi * 0.02), 1.0 - math.cos(math.pi * 0.02)])
    assert plant.position[0, :2] == pytest.approx(u * 0.02 + drift, rel=1e-5)


def test_arducopter_answers_late_and_with_limited_acceleration_and_jerk():
    plant = flying(ARDUCOPTER)
    plant.command_velocity(0, np.array([10.0, 0.0]), 0.0)
    speeds = []
    run(plant, 8.0, each=lambda t: speeds.append(plant.velocity[0, 0]))
    v = np.array(speeds)
    assert np.all(np.abs(v[: int(ARDUCOPTER.delay_s / 0.02)]) < 1e-12)  # nothing before the delay
    accel = np.diff(v) / 0.02
    assert accel.max() <= ARDUCOPTER.lean_accel_max + 1e-9  # the tilt limit
    assert accel.max() == pytest.approx(2.5, abs=0.4)  # in practice the shaper's WPNAV_ACCEL
    jerk = np.diff(accel[: int(0.6 / 0.02)]) / 0.02  # the start: jerk limited
    assert jerk.max() <= 2 * ARDUCOPTER.jerk_max
    assert v[-1] == pytest.approx(10.0, abs=0.3)  # SITL: 10.15 at that time


def test_px4_takes_setpoints_without_a_shaper_and_creeps_to_them():
    """Its velocity PID acts on the whole step at once: 10 % within its delay and tilt lag plus
    0.06 s (ArduCopter's shaper, 0.4 s), 63 % in about 1 s. Then P alone holds P / (P + drag), 64 %,
    against SIH's linear drag, and the rest comes only through the integrator: about 75 % after
    2 s and 90 % after 8 s (PX4 SITL: 85-90 %), all of it only after half a minute."""
    plant = flying(PX4)
    plant.command_velocity(0, np.array([2.0, 0.0]), 0.0)
    shares = []
    run(plant, 30.0, each=lambda t: shares.append(plant.velocity[0, 0] / 2.0))

    def at(t: float) -> float:
        return shares[round(t / 0.02)]

    assert at(PX4.delay_s + PX4.attitude_tau_s + 0.06) > 0.1
    assert at(1.0) > 0.6
    assert 0.7 < at(2.0) < 0.8
    assert 0.85 < at(8.0) < 0.93
    assert shares[-1] == pytest.approx(1.0, abs=0.01)


def test_px4_s_d_term_acts_on_the_measured_acceleration_not_on_the_step():
    """MPC_XY_VEL_D_ACC: no kick when a step takes effect (the vehicle is not yet accelerating),
    then less asked for while it accelerates."""
    with_d, without = flying(PX4), flying(PX4.replace(vel_d=0.0))
    for plant in (with_d, without):
        plant.command_velocity(0, np.array([3.0, 0.0]), 0.0)
        plant.advance(0.0, 0.14, 0.0)  # the step is in effect from the physics step at 0.13 s
    assert with_d.lean_request[0] == without.lean_request[0] == pytest.approx(PX4.vel_p * 3.0, rel=0.01)  # P (and I)
    for plant in (with_d, without):
        plant.advance(0.14, 0.2, 0.14)
    assert 0.0 < with_d.lean_request[0] < without.lean_request[0]


def land(plant: VehiclePlant, seconds: float, t0: float = 0.0) -> list[float]:
    """Switch to LAND now and run; the times the land detector fired (at most one)."""
    plant.set_law(0, Law.DESCEND)
    fired = []
    run(plant, seconds, t0=t0, each=lambda t: fired.append(t) if plant.landed[0] else None)
    return fired


def switched_to_land_on_the_way_down(speed: float) -> list[float]:
    """Descending at 1.5 m/s after the boat, moving at ``speed``, switched to LAND at 1.5 m."""
    plant = flying(ARDUCOPTER, altitude=4.0)
    t = 0.0
    while plant.position[0, 2] > 1.5:
        plant.command_velocity(0, np.array([speed, 0.0, -1.5]), t)
        t = run(plant, 0.05, t0=t)
    assert plant.velocity[0, 0] == pytest.approx(speed, abs=0.3)
    fired = land(plant, 60.0, t0=t)
    if not fired:
        assert plant.on_ground[0] and plant.law[0] == Law.DESCEND  # down, armed, in LAND
        assert plant.lean_request[0] > ARDUCOPTER.land_lean_accel  # and still asking for a lean
    return fired


def test_a_copter_switched_to_land_while_moving_never_declares_its_landing():
    """SITL: at about 3 m/s it touched down before its brake had ended and never landed."""
    assert switched_to_land_on_the_way_down(3.0) == []


def test_one_that_came_in_slower_lands():
    assert len(switched_to_land_on_the_way_down(1.0)) == 1


def test_a_copter_still_over_its_spot_lands_once_its_throttle_is_down_and_a_second_has_passed():
    plant = flying(ARDUCOPTER, altitude=1.5)
    t = run(plant, 2.0)
    plant.set_law(0, Law.DESCEND)
    touched, fired = [], []

    def watch(t: float) -> None:
        if plant.touched_down[0]:
            touched.append(t)
        if plant.landed[0]:
            fired.append(t)

    run(plant, 10.0, t0=t, each=watch)
    assert len(touched) == 1 and len(fired) == 1 and plant.law[0] == Law.GROUND
    wait = ARDUCOPTER.land_spool_s + ARDUCOPTER.land_trigger_s
    assert fired[0] - touched[0] == pytest.approx(wait, abs=0.05)


def test_an_ideal_vehicle_lands_as_it_touches_down():
    plant = flying(IDEAL, altitude=1.0)
    fired = land(plant, 2.0)
    assert fired and fired[0] == pytest.approx(1.0 / IDEAL.descent_rate - 0.02, abs=0.021)


def test_a_mixed_fleet_steps_each_vehicle_by_its_own_profile():
    plant = VehiclePlant(np.tile([0.0, 0.0, 10.0], (3, 1)), [IDEAL, ARDUCOPTER, PX4], CALM, physics_hz=100.0)
    for i in range(3):
        plant.set_law(i, Law.VELOCITY)
        plant.command_velocity(i, np.array([0.0, 4.0]), 0.0)
    run(plant, 0.5)
    vy = plant.velocity[:, 1]
    assert vy[0] == 4.0 and 0.0 < vy[1] < vy[2] < 4.0  # ideal at once, PX4 quicker than ArduCopter


def test_setpoints_sent_at_once_are_those_sent_one_by_one():
    """The whole tick's setpoints in one call (MockBackend.send_velocities) fly the fleet as each
    vehicle's send_velocity does: delayed profiles' rings (grown past their first size), ideal
    ones at once, a UAV off its altitude climbing back, one not flying left alone."""
    from pathlib import Path

    from gcs.config import load_fleet
    from gcs.vehicles.mock import MockBackend

    root = Path(__file__).resolve().parents[2]
    config = load_fleet(root / "fleet.yaml", ["uavs.1.vehicle=arducopter", "uavs.4.vehicle=px4"])
    one, many = MockBackend(config), MockBackend(config)
    ids = list(one.vehicles)
    rng = np.random.default_rng(3)
    for backend in (one, many):
        backend.vehicles[ids[2]].hold_altitude(35.0)
        backend.vehicles[ids[6]].land()
    for k in range(40):  # more setpoints in flight than a ring's first size
        velocity = rng.normal(0.0, 5.0, (len(ids), 2))
        for uav, v in zip(ids, velocity, strict=True):
            one.vehicles[uav].send_velocity(v)
        many.send_velocities(ids, velocity)
        for backend in (one, many):
            if k % 10 == 9:  # ten setpoints sent in one instant, on top of those still in flight
                backend.advance_to(0.01 * (k + 1))
    a, b = one.telemetry(), many.telemetry()
    np.testing.assert_array_equal(a.position, b.position)
    np.testing.assert_array_equal(a.altitude, b.altitude)
    np.testing.assert_array_equal(a.velocity, b.velocity)
    assert a.altitude[2] > config.uav_altitude(2) + 0.5 and a.flight[6] != a.flight[0]
    assert one._fleet.plant._queue_due.shape[1] > QUEUE_START


def test_the_compiled_wind_drift_is_the_midpoint_sum_of_at_list_bit_for_bit():
    """``drift`` (compiled) against the complex numbers of ``at_list`` summed and times h, as the
    plant did it: the same floats, signs of zeros included, for calm, a mission not begun and
    one under way."""
    from sim_backend.disturbance import FromMissionStart

    rng = np.random.default_rng(7)
    for _ in range(2000):
        wind = RotatingWind(float(rng.choice([0.0, 5.0, 20.0, rng.uniform(0.0, 30.0)])), float(rng.uniform(-1.0, 1.0)))
        later = FromMissionStart(wind, float(rng.choice([0.0, math.inf, rng.uniform(0.0, 50.0)])))
        start, dt, k = (
            float(rng.uniform(0.0, 100.0)),
            float(rng.choice([0.02, rng.uniform(0.0, 1.0)])),
            int(rng.integers(1, 12)),
        )
        for source in (wind, later):
            moved = sum(source.at_list([start + (dt / k) * (s + 0.5) for s in range(k)])) * (dt / k)
            got = source.drift(start, dt, k)
            assert got == (moved.real, moved.imag)
            assert [math.copysign(1.0, v) for v in got] == [math.copysign(1.0, v) for v in (moved.real, moved.imag)]
