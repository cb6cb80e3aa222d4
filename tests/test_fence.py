"""The fence (gcs.safety.fence): its walls by hand, no setpoint leading outside as a property, FATII's
adaptation frozen along a wall, and the whole loop on the mock (a UAV outside brought back and
reported; a fence that cuts the flood never crossed)."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely

from gcs.config import ConfigError, load_fleet
from gcs.control.basis import FourierBasis
from gcs.control.fatii import FatiiController
from gcs.control.saturation import saturate
from gcs.coverage.geojson import enu_to_geojson
from gcs.geodesy import LocalFrame
from gcs.record.inspect import inspect_recording
from gcs.run import RunOptions, run_fleet
from gcs.safety.fence import FenceShape, fence_outside, fence_polygon, fence_walls, outside_band, outside_distance
from gcs.safety.separation import limit_to_buffered_cells

ROOT = Path(__file__).resolve().parents[1]
SQUARE = shapely.Polygon([(0, 0), (100, 0), (100, 100), (0, 100)])
# An L: its reflex corner at (50, 50).
ELL = shapely.Polygon([(0, 0), (100, 0), (100, 50), (50, 50), (50, 100), (0, 100)])


def test_a_wall_is_the_nearest_point_of_the_boundary():
    rows, normal, distance = fence_walls(np.array([[95.0, 50.0]]), SQUARE, reach=np.array([10.0]))
    assert rows.tolist() == [0]
    np.testing.assert_allclose(normal, [[1.0, 0.0]])
    np.testing.assert_allclose(distance, [5.0])
    # In a corner: both edges.
    rows, normal, distance = fence_walls(np.array([[97.0, 96.0]]), SQUARE, reach=np.array([10.0]))
    assert sorted(map(tuple, np.round(normal, 9).tolist())) == [(0.0, 1.0), (1.0, 0.0)]
    assert sorted(distance.tolist()) == pytest.approx([3.0, 4.0])
    # Far from every edge: none.
    assert fence_walls(np.array([[50.0, 50.0]]), SQUARE, reach=np.array([10.0]))[0].size == 0


@pytest.mark.slow(seconds=3)
def test_on_the_boundary_the_edge_says_which_way_is_out():
    # A point on an edge (the direction to its nearest point means nothing): the edge's outward
    # normal, for an exterior and for a hole's edge (out of the fence is into the hole).
    holed = shapely.Polygon(SQUARE.exterior.coords, holes=[[(40, 40), (60, 40), (60, 60), (40, 60)]])
    rows, normal, distance = fence_walls(np.array([[100.0, 20.0], [40.0, 50.0]]), holed, reach=np.array([1.0, 1.0]))
    assert rows.tolist() == [0, 1]
    np.testing.assert_allclose(normal, [[1.0, 0.0], [1.0, 0.0]], atol=1e-12)
    np.testing.assert_allclose(distance, [0.0, 0.0])


def test_a_reflex_corner_holds_only_the_way_towards_it():
    # Diagonally inside the L's reflex corner: both its edges' nearest point is the corner, so the
    # walls point at it. The half-planes of both edges would forbid going up (y > 50) at x = 44,
    # where the L goes on.
    rows, normal, distance = fence_walls(np.array([[44.0, 44.0]]), ELL, reach=np.array([20.0]))
    assert rows.size == 2
    corner = np.array([1.0, 1.0]) / math.sqrt(2.0)
    for n, d in zip(normal, distance, strict=True):
        np.testing.assert_allclose(n, corner, atol=1e-9)
        assert d == pytest.approx(6.0 * math.sqrt(2.0))
    held = limit_to_buffered_cells(
        np.array([[0.0, 10.0]]),
        np.array([[44.0, 44.0]]),
        0.0,
        np.array([0.02]),
        np.array([math.inf]),
        np.array([15.0]),
        walls=(rows, normal, distance),
    )
    np.testing.assert_allclose(held, [[0.0, 10.0]])  # up, past the corner: free


def test_a_point_outside_has_one_wall_that_takes_it_back():
    rows, normal, distance = fence_walls(np.array([[110.0, 50.0]]), SQUARE, reach=np.array([1.0]))
    assert rows.tolist() == [0]
    np.testing.assert_allclose(normal, [[1.0, 0.0]])  # the way out
    assert distance[0] == pytest.approx(-10.0)
    held = limit_to_buffered_cells(
        np.array([[5.0, 3.0]]),
        np.array([[110.0, 50.0]]),
        0.0,
        np.array([0.02]),
        np.array([math.inf]),
        np.array([15.0]),
        walls=(rows, normal, distance),
    )
    assert held[0, 0] < 0.0 and np.hypot(*held[0]) <= 15.0 + 1e-9  # back in, at no more than full speed


def test_a_large_fence_finds_the_same_walls_through_its_tree():
    # A star of 3000 edges (non-convex): the walls near each point, looked up in the tree, are
    # those of looking at every edge.
    angle = np.linspace(0.0, 2.0 * math.pi, 3000, endpoint=False)
    radius = 100.0 + 8.0 * np.sin(25.0 * angle)
    star = shapely.Polygon(np.c_[radius * np.cos(angle), radius * np.sin(angle)])
    shape = FenceShape.of(star)
    assert shape.tree is not None
    dense = FenceShape(shape.polygon, shape.a, shape.b, None, shape.boundary)
    points = np.random.default_rng(5).uniform(-115.0, 115.0, size=(40, 2))
    reach = np.full(40, 6.0)

    def walls(fence: FenceShape) -> list[tuple[int, float, float, float]]:
        rows, normal, distance = fence_walls(points, fence, reach)
        return sorted(zip(rows.tolist(), *np.round(normal, 9).T.tolist(), np.round(distance, 9).tolist(), strict=True))

    found = walls(shape)
    assert len(found) > 40 and found == walls(dense)


def test_a_fence_of_two_parts_has_walls_in_both():
    """A MultiPolygon fence (a flood split in two, a GeoJSON fence of several parts): every
    part's boundary holds (it once gave no segments at all)."""
    two = shapely.MultiPolygon([ELL, shapely.box(150, 0, 200, 80)])
    rows, normal, distance = fence_walls(np.array([[95.0, 25.0], [195.0, 40.0]]), two, reach=np.array([10.0, 10.0]))
    assert rows.tolist() == [0, 1]
    np.testing.assert_allclose(normal, [[1.0, 0.0], [1.0, 0.0]])
    np.testing.assert_allclose(distance, [5.0, 5.0])


def test_the_compiled_outside_distance_is_geos_s():
    """fence_outside (compiled, even-odd) against outside_distance (GEOS) on fences with holes,
    of two parts and grown by a margin, at random points, some rows skipped (they are 0)."""
    rng = np.random.default_rng(11)
    holed = shapely.Polygon(SQUARE.exterior.coords, [[(30, 30), (30, 60), (60, 60), (60, 30)]])
    two = shapely.MultiPolygon([ELL, shapely.box(150, 0, 200, 80)])
    for polygon in (SQUARE, ELL, holed, two, fence_polygon(ELL, 15.0)):
        shape = FenceShape.of(polygon)
        points = rng.uniform(-40.0, 240.0, (400, 2))
        rows = rng.random(400) < 0.8
        got = fence_outside(points, shape, rows)
        want = np.where(rows, outside_distance(points, polygon), 0.0)
        np.testing.assert_allclose(got, want, atol=1e-9)
        assert (got[rows] > 0.0).any() and (got[rows] == 0.0).any()


def test_outside_distances_and_the_band():
    np.testing.assert_allclose(outside_distance(np.array([[50.0, 50.0], [103.0, 104.0]]), SQUARE), [0.0, 5.0])
    np.testing.assert_allclose(outside_band(np.array([1.0, 10.0, 130.0]), 2.0, 120.0), [1.0, 0.0, 10.0])
    grown = fence_polygon(SQUARE, 20.0)
    assert grown.contains(shapely.Point(-19.0, 50.0)) and not grown.contains(shapely.Point(-21.0, 50.0))


def test_no_command_leads_outside_a_non_convex_fence():
    """The property: UAVs inside the L, sent random commands at up to 15 m/s for 60 s, held to the
    fence's walls at their stopping points, never leave it. The plant: each velocity is its
    command, one tick late. (Lagging, acceleration-limited vehicles: the whole loop below.)"""
    rng = np.random.default_rng(3)
    dt, speed, accel = 0.02, 15.0, math.inf
    position = rng.uniform(5.0, 45.0, size=(6, 2))
    velocity = np.zeros((6, 2))
    worst = 0.0
    for step in range(3000):
        if step % 50 == 0:  # a new wish every second, often straight at a wall (capped, as a controller's)
            wanted = saturate(rng.normal(0.0, speed, size=(6, 2)), np.full(6, speed))
        stop_at = position + velocity * dt
        reach = np.full(6, speed * dt + 1.0)
        held = limit_to_buffered_cells(
            wanted,
            stop_at,
            0.0,
            np.full(6, dt),
            np.full(6, accel),
            np.full(6, speed),
            walls=fence_walls(stop_at, ELL, reach),
        )
        position = position + velocity * dt
        velocity = held
        worst = max(worst, float(outside_distance(position, ELL).max()))
    assert worst <= 0.05  # within what a tick of integration misses


def test_fatii_freezes_its_adaptation_along_a_wall_only():
    # One constant basis function (psi = 1): eq. (11) gives d_hat' = k e psi, so with e = (-5, -5)
    # d_hat falls and u = -k e - (d_hat + e psi) grows, in x straight into a wall on the right.
    basis = FourierBasis(1, 2.0)
    walled, free = FatiiController(1.0, basis), FatiiController(1.0, basis)
    e = np.array([[-5.0, -5.0]])
    for k in range(50):
        for controller in (walled, free):
            u = controller.step(0.02 * k, 0.02, ["a"], e, np.zeros((1, 2)), np.zeros(1), np.array([math.inf]))
        walled.limited(["a"], np.array([[0.0, u[0, 1]]]))  # the wall lets no x through
    np.testing.assert_allclose(walled.d_hat["a"][:, 1], free.d_hat["a"][:, 1])  # across it: eq. (11)
    np.testing.assert_allclose(free.d_hat["a"][:, 0], [-5.0 * 0.02 * 49])  # the free one winds up
    np.testing.assert_allclose(walled.d_hat["a"][:, 0], [0.0])  # along the wall: frozen
    # Away from the wall (the error turned round), it learns again.
    walled.step(1.0, 0.02, ["a"], -e, np.zeros((1, 2)), np.zeros(1), np.array([math.inf]))
    walled.step(1.02, 0.02, ["a"], -e, np.zeros((1, 2)), np.zeros(1), np.array([math.inf]))
    assert walled.d_hat["a"][0, 0] > 0.0


def test_the_altitude_band_must_hold_every_uav(tmp_path):
    with pytest.raises(ConfigError, match=r"uavs\.7\.altitude.*outside the fence's altitude band"):
        load_fleet(ROOT / "fleet.yaml", ["safety.fence.max_altitude_m=30"])  # the 8th flies at 31 m
    with pytest.raises(ConfigError, match=r"max_altitude_m.*not above min_altitude_m"):
        load_fleet(ROOT / "fleet.yaml", ["safety.fence.min_altitude_m=50", "safety.fence.max_altitude_m=40"])
    with pytest.raises(ConfigError, match=r"safety\.fence\.geojson"):
        load_fleet(ROOT / "fleet.yaml", [f"safety.fence.geojson={tmp_path / 'none.geojson'}"])
    assert load_fleet(ROOT / "fleet.yaml", ["safety.fence.enabled=false", "safety.fence.max_altitude_m=25"])


def _run(tmp_path: Path, name: str, overrides: list[str]) -> tuple[dict, Path]:
    config = load_fleet(ROOT / "fleet.yaml", overrides)
    rrd = tmp_path / f"{name}.rrd"
    summary, status = run_fleet(config, RunOptions(mock=True, rrd=rrd, quiet=True), out=io.StringIO())
    assert status == 0
    return summary, rrd


def test_a_uav_outside_is_brought_back_and_reported(tmp_path):
    # uav1 starts 60 m left of the flood's first vertex: 40 m outside the fence (20 m margin).
    summary, rrd = _run(tmp_path, "outside", ["uavs.0.start=[-60, 60]", "run.duration=20"])
    fence_events = [e for e in summary["events"] if e["kind"].startswith("fence")]
    assert [e["kind"] for e in fence_events] == ["fence_breach", "fence_return"]
    assert fence_events[0]["uav"] == "uav1" and fence_events[0]["t"] == 0.0
    assert "40.00 m outside the fence" in fence_events[0]["detail"]
    fence = summary["fence"]
    assert fence["polygon"] == "region + 20 m"
    assert fence["max_outside_m"] == pytest.approx(40.0, abs=0.5)
    # Back at full speed (60 m/s): well inside a second.
    assert 0.0 < fence["time_outside_s"] < 1.0 and fence_events[1]["t"] < 1.0
    assert inspect_recording(rrd)["fence"] == fence


# Three UAVs start a little further left than in fleet.yaml, inside the fence below.
INSIDE_STARTS = ["uavs.3.start=[220, 120]", "uavs.6.start=[215, 200]", "uavs.7.start=[210, 180]"]


@pytest.fixture(scope="module")
def cut_fence(tmp_path_factory) -> Path:
    """A GeoJSON fence that leaves the flood's right-hand part out (x > 230 m)."""
    origin = load_fleet(ROOT / "fleet.yaml").origin
    frame = LocalFrame(origin.lat, origin.lon, origin.alt)
    feature = enu_to_geojson(shapely.box(-100.0, -100.0, 230.0, 700.0), frame)
    path = tmp_path_factory.mktemp("fence") / "fence.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": [feature]}))
    return path


@pytest.mark.parametrize(
    "vehicle",
    [
        # The paper's vehicle and disturbance (20 m/s): the drift is made up for as it is met.
        ["sim.vehicle=ideal"],
        # The fitted ArduCopter under model_based, no disturbance (one of 20 m/s turning at pi rad/s
        # needs 63 m/s^2 to cancel: no copter of 3 m/s^2 stays inside it, docs/safety.md).
        ["sim.vehicle=arducopter", "controller.kind=model_based", "controller.k=null", "disturbance.amplitude=0"],
    ],
    ids=["ideal", "arducopter"],
)
@pytest.mark.slow(seconds=5)
def test_a_fence_that_cuts_the_flood_is_never_crossed(tmp_path, cut_fence, vehicle):
    """The CVT puts centroids beyond the fence; the fleet stays behind it (and without the fence
    it would have gone there)."""
    from gcs.record.reader import read_run

    common = ["run.duration=60", *INSIDE_STARTS, *vehicle]
    fenced, rrd = _run(tmp_path, "fenced", [*common, f"safety.fence.geojson={cut_fence}"])
    assert inspect_recording(rrd)["fence"] == fenced["fence"]
    assert fenced["fence"]["polygon"] == "geojson"
    assert fenced["fence"]["max_outside_m"] == 0.0 and fenced["fence"]["time_outside_s"] == 0.0
    assert not [e for e in fenced["events"] if e["kind"] == "fence_breach"]
    assert read_run(rrd).state["x"].max() <= 230.0
    if vehicle == ["sim.vehicle=ideal"]:
        free, free_rrd = _run(tmp_path, "free", [*common, "safety.fence.enabled=false"])
        assert free["fence"] is None
        assert read_run(free_rrd).state["x"].max() > 250.0  # where the CVT sent them


def test_a_uav_outside_the_altitude_band_is_reported_and_brought_back():
    from gcs.config.regions import build_fence, build_region
    from gcs.mission import FleetManager
    from gcs.run.build import build_controller, make_backend, make_scheduler, stopping_of

    config = load_fleet(ROOT / "fleet.yaml", ["safety.fence.max_altitude_m=40", "battery.schedule=[]"])
    dt = 1.0 / config.run.rate_hz
    backend = make_backend(config, mock=True)
    fleet = FleetManager(
        config,
        backend,
        build_controller(config, dt, mavlink=False),
        make_scheduler(config),
        build_region(config, 10.0),
        stopping_of(config, dt, mavlink=False),
        fence=build_fence(config),
    )
    kinds: list[tuple[str, str]] = []
    for k in range(600):  # back at 2 m/s: 7.5 s
        if k == 10:
            backend._fleet.altitude[2] = 55.0  # uav3 thrown up 15 m over the ceiling (a gust, a glitch)
        record = fleet.tick(k * dt, dt)
        kinds += [(e.kind, e.uav) for e in record.events if e.kind.startswith("altitude")]
        backend.advance_to((k + 1) * dt)
        if k == 10:
            assert record.band_out is not None and record.band_out[2] == pytest.approx(15.0)
    assert kinds == [("altitude_breach", "uav3"), ("altitude_return", "uav3")]


def test_a_fence_looked_up_through_its_tree_flies_as_a_dense_one(tmp_path, monkeypatch):
    """The fleet's two ways to the walls (a fence of many segments through its tree, a small one
    in the compiled pass) hold the same commands: the whole run the same, a UAV brought back
    from outside included."""
    import gcs.safety.fence

    common = ["uavs.0.start=[-60, 60]", "run.duration=10", "disturbance.amplitude=5"]
    dense, _ = _run(tmp_path, "dense", common)
    monkeypatch.setattr(gcs.safety.fence, "DENSE_SEGMENTS", 0)  # every fence through its tree
    tree, _ = _run(tmp_path, "tree", common)
    assert [e["kind"] for e in dense["events"] if e["kind"].startswith("fence")] == ["fence_breach", "fence_return"]
    assert tree["events"] == dense["events"] and tree["fence"] == dense["fence"]
    assert tree["tracking_error_m"] == pytest.approx(dense["tracking_error_m"], abs=1e-9)
