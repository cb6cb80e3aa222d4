"""dc/dt and dc/dp from the boundary integrals, against central differences of the whole CVT."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from gcs.coverage import Gaussian, cvt
from gcs.coverage.derivatives import polygon_velocity

H = 1e-4  # central differences: truncation ~ H^2, rounding ~ 1e-16 * 300 m / H


def scene(seed: int, kind: str):
    rng = np.random.default_rng(seed)
    if kind == "square":
        verts = np.array([[0, 0], [300, 0], [300, 300], [0, 300]], float)
    else:  # non-convex: a notch on the north side
        verts = np.array([[0, 0], [300, -20], [320, 200], [150, 260], [160, 120], [100, 130], [-20, 220]], float)
    region = shapely.Polygon(verts)
    pts = rng.uniform(-20, 320, (40, 2))
    pts = pts[shapely.contains_xy(region, pts[:, 0], pts[:, 1])][:12]
    return verts, rng.uniform(-1.5, 1.5, verts.shape), region, pts


def raw_centroids(pts, verts, mean, sigma=(40.0, 30.0)):
    return cvt(pts, shapely.Polygon(verts), Gaussian(mean, sigma)).raw_centroid


@pytest.mark.parametrize("kind", ["square", "nonconvex"])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_jacobian_matches_central_differences(kind, seed):
    verts, _, region, pts = scene(seed, kind)
    mean = np.array([140.0, 110.0])
    result = cvt(pts, region, Gaussian(mean, (40.0, 30.0)))
    assert not result.projected.any()
    jac = result.derivatives().jacobian.toarray()
    n = pts.shape[0]
    fd = np.zeros((2 * n, 2 * n))
    for j in range(n):
        for axis in (0, 1):
            step = np.zeros_like(pts)
            step[j, axis] = H
            fd[:, 2 * j + axis] = (
                (raw_centroids(pts + step, verts, mean) - raw_centroids(pts - step, verts, mean)) / (2 * H)
            ).ravel()
    np.testing.assert_allclose(jac, fd, atol=1e-6)
    assert np.abs(jac).max() > 0.05  # not trivially zero


@pytest.mark.parametrize("kind", ["square", "nonconvex"])
def test_partial_and_total_time_derivative_match_central_differences(kind):
    verts, vel, region, pts = scene(4, kind)
    mean, mean_dot = np.array([140.0, 110.0]), np.array([2.0, -1.0])
    p_dot = np.random.default_rng(5).normal(size=pts.shape)
    derivs = cvt(pts, region, Gaussian(mean, (40.0, 30.0))).derivatives(mean_dot, polygon_velocity(verts, vel))

    def at(t, moving_points):
        return raw_centroids(pts + moving_points * p_dot * t, verts + vel * t, mean + mean_dot * t)

    partial = (at(H, 0) - at(-H, 0)) / (2 * H)
    total = (at(H, 1) - at(-H, 1)) / (2 * H)
    np.testing.assert_allclose(derivs.partial, partial, atol=1e-6)
    np.testing.assert_allclose(derivs.total(p_dot), total, atol=1e-6)
    assert np.abs(partial).max() > 0.1


def test_a_density_moving_over_one_big_cell_drags_its_centroid_along():
    # one UAV, a region much larger than sigma: the centroid is the mean, and moves with it
    region = shapely.box(-1000, -1000, 1000, 1000)
    derivs = cvt([[10.0, 0.0]], region, Gaussian((0, 0), 20.0)).derivatives((3.0, -2.0))
    np.testing.assert_allclose(derivs.partial, [[3.0, -2.0]], atol=1e-9)
    np.testing.assert_allclose(derivs.jacobian.toarray(), 0.0, atol=1e-12)  # no neighbours


def test_coincident_and_outside_points_get_zero_rows():
    region = shapely.box(0, 0, 100, 100)
    pts = np.array([[20.0, 20.0], [20.0, 20.0], [80.0, 70.0], [500.0, 500.0]])
    derivs = cvt(pts, region, Gaussian((50, 50), 30.0)).derivatives((1.0, 0.0))
    blocks = derivs.jacobian_blocks()
    assert np.all(blocks[1] == 0) and np.all(blocks[3] == 0)
    assert np.all(derivs.partial[[1, 3]] == 0)
    assert np.all(np.isfinite(derivs.partial))
