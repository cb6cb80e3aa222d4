"""Gaussian moments over polygons from boundary integrals, against closed forms."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from scipy.special import ndtr

from gcs.coverage.density import Gaussian
from gcs.coverage.integrals import normal_cdf_difference, standard_moments
from gcs.coverage.voronoi import region_rings


def polygon_moments(polygon: shapely.Polygon, density: Gaussian):
    a, b = region_rings(polygon)
    return standard_moments(density.standardize(a), density.standardize(b), np.zeros(len(a), dtype=np.intp), 1)


def box_mass(x0: float, x1: float, y0: float, y1: float, density: Gaussian) -> float:
    (mx, my), (sx, sy) = density.mean, density.sigma
    return (ndtr((x1 - mx) / sx) - ndtr((x0 - mx) / sx)) * (ndtr((y1 - my) / sy) - ndtr((y0 - my) / sy))


@pytest.mark.parametrize(
    "box",
    [(-1, 1, -1, 1), (0, 3, -2, 5), (5, 7, 5, 9), (-9, -7, 1, 2), (2.5, 40, -40, 40)],
    ids=["around-mean", "off-centre", "far-corner", "far-left", "half-plane"],
)
def test_mass_of_a_box_matches_the_product_of_normal_cdfs(box):
    density = Gaussian((0.0, 0.0), (1.0, 1.0))
    got = polygon_moments(shapely.box(box[0], box[2], box[1], box[3]), density).mass[0]
    want = box_mass(*box, density)
    assert got == pytest.approx(want, rel=1e-12)


def test_moments_of_a_box_match_closed_forms_with_unequal_sigmas():
    density = Gaussian((10.0, -5.0), (3.0, 7.0))
    x0, x1, y0, y1 = 4.0, 19.0, -20.0, 2.0
    moments = polygon_moments(shapely.box(x0, y0, x1, y1), density)
    # In standard coordinates the box is [a, b] x [c, d] and the moments factorise.
    a, b = (x0 - 10) / 3, (x1 - 10) / 3
    c, d = (y0 + 5) / 7, (y1 + 5) / 7
    pdf = lambda t: np.exp(-t * t / 2) / np.sqrt(2 * np.pi)  # noqa: E731
    px, py = ndtr(b) - ndtr(a), ndtr(d) - ndtr(c)
    ex, ey = pdf(a) - pdf(b), pdf(c) - pdf(d)  # int u g(u) du over [a, b]
    exx = px + a * pdf(a) - b * pdf(b)  # int u^2 g(u) du over [a, b]
    eyy = py + c * pdf(c) - d * pdf(d)
    assert moments.mass[0] == pytest.approx(px * py, rel=1e-13)
    np.testing.assert_allclose(moments.first[0], [ex * py, px * ey], rtol=1e-12)
    np.testing.assert_allclose(moments.second[0], [exx * py, ex * ey, px * eyy], rtol=1e-12)


def test_far_light_cells_keep_their_relative_accuracy():
    # Eight sigma out a cell weighs ~1e-16 of the total; cancellation would destroy it.
    density = Gaussian((0.0, 0.0), (1.0, 1.0))
    got = polygon_moments(shapely.box(8.0, -0.5, 8.5, 0.5), density).mass[0]
    assert got == pytest.approx(box_mass(8.0, 8.5, -0.5, 0.5, density), rel=1e-12)


def test_orientation_and_holes_follow_greens_theorem():
    density = Gaussian((0.0, 0.0), (2.0, 2.0))
    outer, hole = shapely.box(-5, -5, 5, 5), shapely.box(-1, -1, 1, 1)
    holed = shapely.Polygon(outer.exterior.coords, [hole.exterior.coords])
    got = polygon_moments(holed, density).mass[0]
    want = box_mass(-5, 5, -5, 5, density) - box_mass(-1, 1, -1, 1, density)
    assert got == pytest.approx(want, rel=1e-13)
    # A clockwise input ring gives the same positive mass: rings are oriented first.
    reversed_box = shapely.Polygon(list(outer.exterior.coords)[::-1])
    assert polygon_moments(reversed_box, density).mass[0] == pytest.approx(box_mass(-5, 5, -5, 5, density), rel=1e-13)


def test_a_triangle_matches_fine_quadrature():
    density = Gaussian((1.0, 2.0), (1.5, 0.8))
    triangle = shapely.Polygon([(-1.0, 0.0), (4.0, 1.0), (0.5, 4.0)])
    moments = polygon_moments(triangle, density)
    # Reference: the midpoint rule on a fine grid (error ~1e-7 at this spacing).
    xs = np.linspace(-1, 4, 2001)
    ys = np.linspace(0, 4, 1601)
    X, Y = np.meshgrid(0.5 * (xs[1:] + xs[:-1]), 0.5 * (ys[1:] + ys[:-1]))
    inside = shapely.contains_xy(triangle, X, Y)
    w = density.pdf(np.stack([X, Y], axis=-1)) * inside * (xs[1] - xs[0]) * (ys[1] - ys[0])
    assert moments.mass[0] == pytest.approx(w.sum(), rel=1e-5)


def test_cdf_difference_is_accurate_in_both_tails():
    a = np.array([8.0, -9.0, -1.0, 30.0])
    b = np.array([9.0, -8.0, 1.0, 31.0])
    got = normal_cdf_difference(a, b)
    from scipy.special import log_ndtr

    want = np.exp(log_ndtr(-a)) - np.exp(log_ndtr(-b))  # upper tails, exact enough
    want[1] = np.exp(log_ndtr(b[1])) - np.exp(log_ndtr(a[1]))
    want[2] = ndtr(1.0) - ndtr(-1.0)
    np.testing.assert_allclose(got, want, rtol=1e-12)
