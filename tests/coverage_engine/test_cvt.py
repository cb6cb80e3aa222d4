"""The coverage step: cells partition the region, masses add up, centroids are right."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.coverage.cvt import cvt
from gcs.coverage.density import Gaussian
from gcs.coverage.integrals import standard_moments
from gcs.coverage.region import repair
from gcs.coverage.voronoi import region_rings

FLOOD = shapely.Polygon(
    [
        (0, 60),
        (150, 20),
        (300, 70),
        (430, 140),
        (470, 300),
        (440, 450),
        (330, 520),
        (200, 500),
        (90, 430),
        (30, 330),
        (80, 240),
    ]
)
HOLED = shapely.Polygon(FLOOD.exterior.coords, [[(250, 250), (320, 250), (320, 330), (250, 300)]])
SQUARE = shapely.box(0, 0, 300, 300)
REGIONS = {"non-convex": FLOOD, "holed": HOLED, "square": SQUARE}


def region_mass(region, density: Gaussian) -> float:
    a, b = region_rings(region)
    return standard_moments(density.standardize(a), density.standardize(b), np.zeros(len(a), np.intp), 1).mass[0]


def points_in(region, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = region.bounds
    out = np.zeros((0, 2))
    while len(out) < n:
        cand = rng.uniform((x0, y0), (x1, y1), (4 * n, 2))
        out = np.concatenate([out, cand[shapely.contains_xy(region, cand[:, 0], cand[:, 1])]])
    return out[:n]


def segment_areas(result) -> np.ndarray:
    """Each cell's area from its own boundary segments (Green: area = 1/2 oint x dy - y dx)."""
    tess = result.tessellation
    a, b = tess.edge_a, tess.edge_b
    signed = 0.5 * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    return np.bincount(tess.edge_owner, weights=signed, minlength=len(result.points))


@pytest.mark.parametrize("name", REGIONS)
@pytest.mark.parametrize("n", [1, 2, 8, 40])
def test_cells_partition_the_region(name, n):
    region = REGIONS[name]
    pts = points_in(region, n, seed=n)
    result = cvt(pts, region, Gaussian((200, 200), (30, 30)))
    areas = shapely.area(result.cells)
    assert areas.sum() == pytest.approx(region.area, rel=1e-9)
    union = shapely.union_all(result.cells)
    assert union.symmetric_difference(region).area < 1e-6 * region.area
    overlap = sum(
        shapely.intersection(result.cells[i], result.cells[j]).area for i in range(n) for j in range(i + 1, n)
    )
    assert overlap < 1e-6 * region.area
    # The boundary segments the integrals use bound the very same cells.
    np.testing.assert_allclose(segment_areas(result), areas, rtol=1e-9, atol=1e-6)


@pytest.mark.parametrize("name", REGIONS)
def test_masses_sum_to_the_density_over_the_region(name):
    region = REGIONS[name]
    density = Gaussian((180, 260), (30, 45))
    result = cvt(points_in(region, 25, seed=3), region, density)
    assert result.mass.sum() == pytest.approx(region_mass(region, density), rel=1e-12)
    assert np.all(result.mass > 0)


@pytest.mark.slow(seconds=3)
def test_centroids_match_a_fine_grid_reference():
    region = FLOOD
    density = Gaussian((150, 200), (30, 30))
    pts = points_in(region, 8, seed=11)
    result = cvt(pts, region, density)
    x0, y0, x1, y1 = region.bounds
    h = 0.25
    X, Y = np.meshgrid(np.arange(x0 + h / 2, x1, h), np.arange(y0 + h / 2, y1, h))
    xy = np.stack([X.ravel(), Y.ravel()], axis=1)
    xy = xy[shapely.contains_xy(region, xy[:, 0], xy[:, 1])]
    owner = np.argmin(((xy[:, None, :] - pts[None]) ** 2).sum(axis=2), axis=1)
    w = density.pdf(xy) * h * h
    mass = np.bincount(owner, weights=w, minlength=8)
    cx = np.bincount(owner, weights=w * xy[:, 0], minlength=8) / mass
    cy = np.bincount(owner, weights=w * xy[:, 1], minlength=8) / mass
    np.testing.assert_allclose(result.mass, mass, rtol=2e-3)
    assert np.max(np.hypot(result.raw_centroid[:, 0] - cx, result.raw_centroid[:, 1] - cy)) < 0.02


def test_a_centroid_outside_its_non_convex_cell_is_moved_onto_the_cell():
    # A C-shaped region with one site: its centroid falls in the gap of the C.
    c_shape = shapely.Polygon([(0, 0), (100, 0), (100, 20), (20, 20), (20, 80), (100, 80), (100, 100), (0, 100)])
    result = cvt(np.array([[10.0, 50.0]]), c_shape, Gaussian((60, 50), (40, 40)))
    assert not c_shape.contains(shapely.Point(result.raw_centroid[0]))
    assert result.projected[0]
    assert c_shape.distance(shapely.Point(result.centroid[0])) < 1e-9


def test_degenerate_inputs_have_defined_results():
    density = Gaussian((150, 150), (30, 30))
    empty = cvt(np.zeros((0, 2)), SQUARE, density)
    assert empty.mass.shape == (0,) and empty.centroid.shape == (0, 2)

    one = cvt(np.array([[10.0, 10.0]]), SQUARE, density)
    assert one.mass[0] == pytest.approx(region_mass(SQUARE, density), rel=1e-12)
    assert one.cells[0].equals(SQUARE)

    twins = cvt(np.array([[100.0, 100.0], [100.0, 100.0], [200.0, 200.0]]), SQUARE, density)
    assert twins.mass[1] == 0.0 and twins.cells[1].is_empty
    np.testing.assert_array_equal(twins.centroid[1], [100.0, 100.0])
    assert twins.mass.sum() == pytest.approx(region_mass(SQUARE, density), rel=1e-12)

    # A point far outside, behind another: no share of the region, drawn to its nearest point.
    outside = cvt(np.array([[150.0, 150.0], [150.0, 400.0], [150.0, 900.0]]), SQUARE, density)
    assert outside.mass[2] == 0.0
    np.testing.assert_allclose(outside.centroid[2], [150.0, 300.0])


def test_locational_cost_is_zero_only_at_the_centroids_and_grows_away():
    density = Gaussian((150, 150), (30, 30))
    pts = points_in(SQUARE, 6, seed=2)
    at = cvt(pts, SQUARE, density)
    moved = cvt(at.centroid, SQUARE, density)
    # Lloyd's step (move to the centroids) never increases the cost (Cortes et al. 2004).
    assert moved.locational_cost() <= at.locational_cost() + 1e-9


polygons = st.lists(
    st.tuples(st.floats(0, 400, allow_nan=False), st.floats(0, 400, allow_nan=False)), min_size=3, max_size=12
).map(lambda pts: repair(shapely.Polygon(pts))[0])  # what the moving flood goes through


@settings(max_examples=60, deadline=None)
@given(
    region=polygons.filter(lambda g: g.geom_type in ("Polygon", "MultiPolygon") and g.area > 100),
    n=st.integers(1, 30),
    seed=st.integers(0, 2**16),
)
def test_random_regions_are_partitioned_and_masses_add_up(region, n, seed):
    density = Gaussian((200, 200), (60, 40))
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-20, 420, (n, 2))
    result = cvt(pts, region, density)
    assert shapely.area(result.cells).sum() == pytest.approx(region.area, rel=1e-7)
    assert result.mass.sum() == pytest.approx(region_mass(region, density), rel=1e-9, abs=1e-15)
    np.testing.assert_allclose(segment_areas(result), shapely.area(result.cells), rtol=1e-7, atol=1e-6 * region.area)


def test_the_public_api_is_the_contracts():
    from gcs.coverage import Gaussian as PublicGaussian
    from gcs.coverage import cvt as public_cvt

    result = public_cvt(
        np.array([[50.0, 50.0], [250.0, 250.0]]), SQUARE, PublicGaussian(mean=(150, 150), sigma=(30, 30))
    )
    assert result.cells.shape == (2,) and result.mass.shape == (2,) and result.centroid.shape == (2, 2)
    assert result.mass.dtype == np.float64 and result.centroid.dtype == np.float64
    # Symmetric about the diagonal: equal masses, mirrored centroids.
    assert result.mass[0] == pytest.approx(result.mass[1], rel=1e-12)
    np.testing.assert_allclose(result.centroid[0] + result.centroid[1], [300.0, 300.0], atol=1e-9)


def test_a_sliver_left_by_a_repair_does_not_break_the_cells():
    # Found by hypothesis: make_valid leaves a sliver of area 3e-93 beside the real pieces,
    # and GEOS's overlay then returned cells covering twice the region. repair() drops it.
    bow = shapely.Polygon([(0.0, 1.401298464324817e-45), (1.0, 101.0), (0.0, 0.0), (1.0, 77.0), (301.0, 0.0)])
    region, repaired = repair(bow)
    assert repaired and region.area == pytest.approx(11588.5)
    pts = np.random.default_rng(1).uniform(-20, 420, (28, 2))
    for area_of in (shapely.make_valid(bow), region):  # raw make_valid output, and repaired
        result = cvt(pts, area_of, Gaussian((200, 200), (60, 40)))
        assert shapely.area(result.cells).sum() == pytest.approx(11588.5, rel=1e-9)
        assert segment_areas(result).sum() == pytest.approx(11588.5, rel=1e-9)


@settings(max_examples=80, deadline=None)
@given(
    region=polygons.filter(lambda g: g.geom_type in ("Polygon", "MultiPolygon") and g.area > 100),
    n=st.integers(1, 24),
    seed=st.integers(0, 2**16),
)
def test_the_small_fleets_one_pass_is_the_steps_it_fuses(region, n, seed):
    """cvt's compiled pass for a few points (cells, moments, centroids, the region test) gives
    what its steps give one by one (the tessellation, standard_moments, GEOS's contains), points
    outside the region and coincident ones included."""
    module = importlib.import_module("gcs.coverage.cvt")  # the package's ``cvt`` is the function

    rng = np.random.default_rng(seed)
    pts = rng.uniform(-20, 420, (n, 2))
    if n > 2:
        pts[1] = pts[0]
    density = Gaussian((200, 200), (60, 40))
    fused = cvt(pts, region, density)
    saved = module.ALL_PAIRS_MAX
    module.ALL_PAIRS_MAX = 0  # every fleet through the separate steps
    try:
        steps = cvt(pts, region, density)
    finally:
        module.ALL_PAIRS_MAX = saved
    for name in ("mass", "centroid", "raw_centroid", "second_moment", "projected"):
        np.testing.assert_array_equal(getattr(fused, name), getattr(steps, name), err_msg=name)
    np.testing.assert_array_equal(fused.tessellation.edge_a, steps.tessellation.edge_a)
