"""The engine against the independent reference, at fleet scale, on random regions of each kind."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.coverage import Gaussian, cvt
from gcs.coverage.reference import bench_scene, points_in, reference_moments
from gcs.coverage.voronoi import nearest_site

SCENE = bench_scene()
SQUARE = shapely.box(0.0, 0.0, 300.0, 300.0)


@pytest.mark.parametrize("region", [SCENE, SQUARE], ids=["non-convex scene", "square"])
@pytest.mark.parametrize("n", [8, 32, 128, 512, 2048])
def test_centroids_to_1e9_m_and_masses_to_1e12_against_the_reference(region, n):
    density = Gaussian((region.centroid.x, region.centroid.y), 30.0)
    points = points_in(region, n, seed=n)
    result = cvt(points, region, density)
    mass, centroid = reference_moments(points, region, density)
    assert np.all(mass > 0)
    assert np.max(np.abs(result.mass - mass) / mass) <= 1e-12
    assert np.max(np.hypot(*(result.raw_centroid - centroid).T)) <= 1e-9


def _star(rng: np.random.Generator, vertices: int, inner: float) -> shapely.Polygon:
    """Star-shaped about its centre (angles in order, jittered), so always simple."""
    angle = (np.arange(vertices) + rng.uniform(0.0, 0.9, vertices)) * (2 * np.pi / vertices)
    radius = rng.uniform(inner, 1.0, vertices)
    return shapely.Polygon(150 + 140 * np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1))


def random_region(kind: str, seed: int) -> shapely.Polygon:
    rng = np.random.default_rng(seed)
    if kind == "convex":
        return shapely.convex_hull(shapely.multipoints(rng.uniform(0, 300, (12, 2))))
    if kind == "non-convex":
        return _star(rng, int(rng.integers(5, 40)), 0.3)
    outer = _star(rng, int(rng.integers(8, 30)), 0.8)
    hole = shapely.affinity.scale(_star(rng, 8, 0.6), 0.3, 0.3, origin=(150, 150))  # within 42 m of the centre
    return shapely.Polygon(outer.exterior.coords, [hole.exterior.coords])


@settings(max_examples=40, deadline=None)
@given(
    kind=st.sampled_from(["convex", "non-convex", "holed"]),
    seed=st.integers(0, 2**20),
    n=st.sampled_from([1, 3, 20, 60, 300]),
    sigma=st.floats(10.0, 200.0),
)
def test_random_regions_partition_and_add_up(kind, seed, n, sigma):
    region = random_region(kind, seed)
    assert region.is_valid
    rng = np.random.default_rng(seed)
    density = Gaussian(rng.uniform(50, 250, 2), (sigma, 0.7 * sigma))
    points = rng.uniform(-10, 310, (n, 2))  # some outside the region
    result = cvt(points, region, density)
    tess = result.tessellation
    # the cells' boundaries enclose the region exactly (Green: area = 1/2 oint x dy - y dx)
    a, b = tess.edge_a, tess.edge_b
    areas = np.bincount(tess.edge_owner, weights=0.5 * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]), minlength=n)
    assert areas.sum() == pytest.approx(region.area, rel=1e-9)
    assert np.all(areas > -1e-6 * region.area)
    # the masses sum to the density's integral over the region, and match the reference
    mass, centroid = reference_moments(points, region, density)
    total = reference_moments([[region.centroid.x, region.centroid.y]], region, density)[0][0]
    assert result.mass.sum() == pytest.approx(total, rel=1e-11, abs=1e-15)
    heavy = mass > 1e-9
    np.testing.assert_allclose(result.mass[heavy], mass[heavy], rtol=1e-10, atol=1e-16)
    np.testing.assert_allclose(result.raw_centroid[heavy], centroid[heavy], atol=1e-7)
    # every centroid lies in the region and in its own cell (projected there if need be)
    has = result.mass > 0
    c = result.centroid[has]
    assert np.all(shapely.distance(shapely.points(c), region) < 1e-7)
    own = nearest_site(points, c)
    gap = np.hypot(*(c - points[has]).T) - np.hypot(*(c - points[own]).T)
    assert np.all(gap < 1e-7)


def test_collinear_and_coincident_fleets_beyond_the_all_pairs_size():
    region = shapely.box(0, 0, 300, 300)
    density = Gaussian((150, 150), 50.0)
    line = np.stack([np.linspace(10, 290, 40), np.linspace(20, 280, 40)], axis=1)  # qhull cannot triangulate
    result = cvt(line, region, density)
    mass, _ = reference_moments(line, region, density)
    np.testing.assert_allclose(result.mass, mass, rtol=1e-10)
    doubled = np.concatenate([points_in(region, 40, seed=1)] * 2)  # each point twice
    result = cvt(doubled, region, density)
    assert np.all(result.mass[40:] == 0) and np.all(result.centroid[40:] == doubled[40:])
    total = reference_moments([[150.0, 150.0]], region, density)[0][0]
    assert result.mass.sum() == pytest.approx(total, rel=1e-12)
