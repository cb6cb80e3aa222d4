"""Separation by buffered Voronoi cells (gcs.safety.separation): the limits, by hand and as a property."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gcs.safety.separation import (
    PART_S,
    Stopping,
    braking_speed,
    buffered_cell_faces,
    close_pairs,
    closest_approach,
    closest_feasible,
    limit_to_buffered_cells,
)


def test_a_face_is_half_the_gap_less_the_radius_away():
    i, j, normal, distance = buffered_cell_faces(np.array([[0.0, 0.0], [10.0, 0.0]]), radius=2.5)
    assert i.tolist() == [0, 1] and j.tolist() == [1, 0]
    np.testing.assert_allclose(normal, [[1.0, 0.0], [-1.0, 0.0]])
    np.testing.assert_allclose(distance, [2.5, 2.5])


def test_coincident_uavs_are_parted_in_opposite_directions():
    _, _, normal, distance = buffered_cell_faces(np.zeros((2, 2)), radius=2.5)
    np.testing.assert_allclose(normal[0], -normal[1])
    np.testing.assert_allclose(distance, [-2.5, -2.5])


def test_the_braking_speed_stops_at_the_face():
    reaction, accel = 0.5, 3.0
    for d in (0.5, 2.0, 10.0, 40.0):
        v = float(braking_speed(np.array(d), np.array(reaction), np.array(accel)))
        assert Stopping(reaction, accel).distance(v) == pytest.approx(d)
    assert float(braking_speed(np.array(4.0), np.array(0.02), np.array(math.inf))) == pytest.approx(200.0)
    assert float(braking_speed(np.array(-1.0), np.array(0.5), np.array(3.0))) == pytest.approx(
        -1.0 / max(0.5, PART_S)
    )  # apart


def test_the_closest_feasible_command_by_hand():
    wanted = np.array([3.0, 1.0])
    # One face along x at 1 m/s: the command keeps its y, loses x down to 1.
    np.testing.assert_allclose(closest_feasible(wanted, np.array([[1.0, 0.0]]), np.array([1.0])), [1.0, 1.0])
    # A corner: x <= 1 and y <= 0.5.
    both = closest_feasible(wanted, np.array([[1.0, 0.0], [0.0, 1.0]]), np.array([1.0, 0.5]))
    np.testing.assert_allclose(both, [1.0, 0.5])
    # Already allowed: unchanged.
    np.testing.assert_allclose(closest_feasible(wanted, np.array([[1.0, 0.0]]), np.array([5.0])), wanted)


def test_far_apart_uavs_fly_the_controllers_command_unchanged():
    positions = np.array([[0.0, 0.0], [100.0, 0.0], [0.0, 100.0]])
    command = np.array([[10.0, 0.0], [-10.0, 0.0], [0.0, -10.0]])
    n = len(positions)
    held = limit_to_buffered_cells(command, positions, 2.5, np.full(n, 0.02), np.full(n, math.inf), np.full(n, 15.0))
    np.testing.assert_array_equal(held, command)


@pytest.mark.parametrize("lag", [0, 15])
def test_uavs_sent_at_each_other_never_come_closer_than_the_separation(lag):
    """The property: commands that would collide (every UAV at full speed towards one point),
    flown by a vehicle that takes each setpoint ``lag`` ticks late, keep every pair at least
    2 r apart when the cells are built on the stopping points (the position plus the setpoints
    still queued)."""
    rng = np.random.default_rng(7)
    n, radius, dt, top = 8, 2.5, 0.02, 12.0
    position = rng.uniform(-60.0, 60.0, (n, 2))
    queue = [np.zeros((n, 2))] * lag
    closest = math.inf
    for _ in range(1500):
        goal = -position
        wanted = top * goal / np.maximum(np.hypot(goal[:, 0], goal[:, 1]), 1e-9)[:, None]
        stop_at = position + dt * sum(queue, np.zeros((n, 2)))
        held = limit_to_buffered_cells(wanted, stop_at, radius, np.full(n, dt), np.full(n, math.inf), np.full(n, top))
        queue.append(held)
        position = position + queue.pop(0) * dt
        closest = min(closest, float(closest_approach(position)[2].min()))
    assert closest >= 2.0 * radius - 1e-6
    assert float(np.hypot(position[:, 0], position[:, 1]).max()) < 20.0  # and they did gather


def test_an_acceleration_limited_vehicle_brakes_in_time():
    """Two UAVs head-on at 12 m/s, braking at 3 m/s^2: the limit starts slowing them early
    enough (the stopping distance is v dt + v^2 / 2a)."""
    dt, accel, radius, top = 0.02, 3.0, 2.5, 12.0
    position = np.array([[-100.0, 0.0], [100.0, 0.0]])
    velocity = np.array([[top, 0.0], [-top, 0.0]])
    closest = math.inf
    for _ in range(2000):
        wanted = np.array([[top, 0.0], [-top, 0.0]])
        # The stopping point of a vehicle now at ``velocity``: its braking distance ahead.
        speed = np.hypot(velocity[:, 0], velocity[:, 1])
        stop_at = position + velocity * (speed / (2.0 * accel))[:, None]
        held = limit_to_buffered_cells(wanted, stop_at, radius, np.full(2, dt), np.full(2, accel), np.full(2, top))
        change = held - velocity
        size = np.maximum(np.hypot(change[:, 0], change[:, 1]), 1e-12)
        velocity = velocity + change * np.minimum(1.0, accel * dt / size)[:, None]
        position = position + velocity * dt
        closest = min(closest, float(closest_approach(position)[2].min()))
    assert 2.0 * radius - 0.05 <= closest < 2.0 * radius + 1.0  # kept apart, and not far more


def test_closest_approach_lists_every_pair_once():
    a, b, d = closest_approach(np.array([[0.0, 0.0], [3.0, 4.0], [0.0, 1.0]]))
    assert list(zip(a.tolist(), b.tolist(), strict=True)) == [(0, 1), (0, 2), (1, 2)]
    np.testing.assert_allclose(d, [5.0, 1.0, math.hypot(3.0, 3.0)])


def test_close_pairs_are_the_airborne_pairs_within_the_separation_and_a_layer():
    rng = np.random.default_rng(5)
    for _ in range(50):
        n = int(rng.integers(0, 12))
        position, altitude = rng.uniform(0.0, 20.0, (n, 2)), rng.choice([20.0, 21.0, 30.0], n)
        airborne = rng.random(n) < 0.8
        first, second, apart = close_pairs(position, airborne, altitude, 6.0, 3.0)
        a, b, d = closest_approach(position)
        want = airborne[a] & airborne[b] & (d < 6.0) & (np.abs(altitude[a] - altitude[b]) < 3.0)
        assert list(zip(first.tolist(), second.tolist(), strict=True)) == list(
            zip(a[want].tolist(), b[want].tolist(), strict=True)
        )
        np.testing.assert_array_equal(apart, d[want])


@pytest.mark.slow(seconds=3)
def test_a_mock_fleet_started_from_one_point_in_one_layer_is_kept_apart(tmp_path):
    """Every UAV of the paper's case started on one spot, all bound to 20 m: on the mock they
    start on the ground there and take off in turns, each moving off the spot (gcs.safety.takeoff);
    the two that leave wait their turn at the boat apart; no pair in breach the whole run."""
    import io

    from gcs.config import load_fleet
    from gcs.run import RunOptions, run_fleet

    root = Path(__file__).resolve().parents[1]
    same = [f"uavs.{i}.start=[120, 160]" for i in range(8)]
    config = load_fleet(root / "fleet.yaml", [*same, "uav_defaults.altitude=20"])
    summary, status = run_fleet(
        config, RunOptions(mock=True, rrd=tmp_path / "one-point.rrd", quiet=True), out=io.StringIO()
    )
    assert status == 0
    assert summary["separation"]["breach_ticks"] == 0
    assert summary["separation"]["closest_m"] >= 5.0
    assert [e["kind"] for e in summary["events"]].count("landed") == 2  # the leave/return cycle still works
    assert summary["tracking_error_m"]["settled_rms"] < 0.2


@pytest.mark.parametrize(
    ("vehicle", "duration", "top_speed"),
    [
        ("px4", 70.0, 9.76),  # the leave at 30 s and the return at 60 s: returning UAVs orbit the boat
        ("arducopter", 25.0, 11.2),  # the convergence from the spot: FATII asks for 60 m/s
    ],
)
@pytest.mark.slow(seconds=4)
def test_lagging_vehicles_from_one_point_in_one_layer_are_kept_apart(tmp_path, vehicle, duration, top_speed):
    """The same fleet on vehicles that cannot cancel the paper's disturbance (it needs 63 m/s^2):
    UAVs on their way home fly in transit layers of their own above the covering one, and
    commands are capped at what the vehicle flies (no prediction of where it stops from a 60 m/s
    setpoint it never reaches). Before both: px4 873 breach ticks (0.18 m), arducopter 435 (1.3 m)."""
    import io

    from gcs.config import load_fleet
    from gcs.run import RunOptions, run_fleet

    root = Path(__file__).resolve().parents[1]
    same = [f"uavs.{i}.start=[120, 160]" for i in range(8)]
    overrides = [*same, "uav_defaults.altitude=20", f"sim.vehicle={vehicle}", f"run.duration={duration}"]
    config = load_fleet(root / "fleet.yaml", overrides)
    summary, status = run_fleet(
        config, RunOptions(mock=True, rrd=tmp_path / "lagging.rrd", quiet=True), out=io.StringIO()
    )
    assert status == 0
    assert summary["separation"]["breach_ticks"] == 0
    assert summary["separation"]["closest_m"] >= 5.0
    assert summary["max_command_speed_mps"] == pytest.approx(top_speed, abs=0.05)
    leaves = [e for e in summary["events"] if e["kind"] == "leave"]
    if duration > 30.0:
        assert [e["detail"].rsplit("home at ", 1)[-1] for e in leaves] == ["24 m", "28 m"]  # a layer each


def test_transit_layers_by_hand():
    from gcs.safety.takeoff import CLIMBED_M, transit_layer

    layered = np.array([10.0, 13.0, 16.0])
    assert transit_layer(1, layered, np.array([])) == 13.0  # its own layer is its own: no climb
    one = np.array([20.0, 20.0, 20.0, 26.0])
    assert transit_layer(0, one, np.array([])) == 26.0 + CLIMBED_M  # above them all
    assert transit_layer(1, one, np.array([26.0 + CLIMBED_M])) == 26.0 + 2 * CLIMBED_M  # the next is taken
    assert transit_layer(1, one, np.array([26.0 + CLIMBED_M]), ceiling=31.0) == 20.0  # none under the ceiling
    assert transit_layer(3, one, np.array([])) == 26.0  # alone in its layer


def test_take_off_turns_by_hand():
    from gcs.safety.takeoff import clear_to_climb, spot_group, takeoff_rank, way_out

    position = np.zeros((3, 2))
    seen = np.ones(3, dtype=bool)
    bound = np.array([20.0, 20.0, 30.0])
    assert takeoff_rank(bound).tolist() == [2, 1, 0]  # the highest first; of equals the later row
    assert spot_group(0, position, seen, bound, 5.0) == [1, 0]  # uav 2 is a layer up: not in it
    told, flying, grounded = np.zeros(3, bool), np.zeros(3, bool), np.ones(3, bool)
    low = np.zeros(3)
    state = dict(told=told, flying=flying, grounded=grounded, altitude=low, separation=5.0)
    assert [clear_to_climb(i, position, seen, bound, **state) for i in range(3)] == [False, False, True]
    told[2], grounded[2], flying[2], low[2] = True, False, True, 30.0
    assert clear_to_climb(1, position, seen, bound, **state) and not clear_to_climb(0, position, seen, bound, **state)
    told[1], grounded[1], flying[1], low[1] = True, False, True, 20.0
    assert not clear_to_climb(0, position, seen, bound, **state)  # uav 1 is in its layer, on the spot
    way, far = way_out(1, [1, 0], 5.0)
    np.testing.assert_allclose(way, [1.0, 0.0])
    assert far == pytest.approx(6.0)  # two: the separation and a metre
    position[1] = way * far
    assert clear_to_climb(0, position, seen, bound, **state)  # it has gone: the last goes
    assert way_out(0, [1, 0], 5.0) is None  # the last stays on the spot
    _, far8 = way_out(0, list(range(8)), 5.0)
    assert 2.0 * far8 * math.sin(math.pi / 8) == pytest.approx(6.0)  # neighbours 6 m apart


def test_a_vehicle_up_before_the_mission_is_held_on_its_spot():
    """Zero velocity holds no position on PX4 (SIH's quads wandered 2-3 m in 20 s of it, and
    two that took off 5 m apart began the mission 4.3 m apart): pulled back, gently."""
    from gcs.safety.takeoff import HOLD_SPEED, hold_spot_velocity

    spot = np.array([100.0, 150.0])
    assert np.allclose(hold_spot_velocity(spot, spot), 0.0)
    pull = hold_spot_velocity(spot + np.array([0.8, 0.0]), spot)
    assert pull[0] < 0.0 and pull[1] == 0.0 and abs(pull[0]) < HOLD_SPEED  # back, in proportion
    far = hold_spot_velocity(spot + np.array([30.0, 40.0]), spot)
    assert np.isclose(np.hypot(*far), HOLD_SPEED) and np.allclose(far / HOLD_SPEED, [-0.6, -0.8])
