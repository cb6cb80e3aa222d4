"""The moving flood polygon and its repair."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from gcs.coverage.region import MovingPolygon, repair

SQUARE = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]])


def test_vertices_move_at_speeds_drawn_from_the_range_and_redrawn():
    region = MovingPolygon.random(SQUARE, speed_range=(0.0, 1.5), redraw_s=5.0, horizon_s=100.0, seed=1)
    v0, v1 = region.vertex_velocities_at(1.0), region.vertex_velocities_at(7.0)
    assert np.all((v0 >= 0) & (v0 <= 1.5)) and np.all((v1 >= 0) & (v1 <= 1.5))
    assert not np.allclose(v0, v1)  # a new draw after 5 s
    # Positions are continuous across a redraw and follow the velocities in between.
    np.testing.assert_allclose(region.vertices_at(5.0 - 1e-9), region.vertices_at(5.0), atol=1e-7)
    np.testing.assert_allclose(region.vertices_at(3.0), SQUARE + 3.0 * v0)


def test_the_same_seed_gives_the_same_flood():
    a = MovingPolygon.random(SQUARE, seed=4, horizon_s=50.0)
    b = MovingPolygon.random(SQUARE, seed=4, horizon_s=50.0)
    c = MovingPolygon.random(SQUARE, seed=5, horizon_s=50.0)
    np.testing.assert_array_equal(a.vertices_at(33.3), b.vertices_at(33.3))
    assert not np.allclose(a.vertices_at(33.3), c.vertices_at(33.3))


def test_a_self_intersecting_polygon_is_repaired_into_valid_pieces():
    bow_tie = shapely.Polygon([(0, 0), (10, 10), (10, 0), (0, 10)])
    assert not bow_tie.is_valid
    fixed, repaired = repair(bow_tie)
    assert repaired and fixed.is_valid
    assert fixed.area == pytest.approx(50.0)
    valid, repaired = repair(shapely.box(0, 0, 1, 1))
    assert not repaired and valid.area == 1.0


def test_polygon_at_reports_the_repair():
    # Two vertices that cross: the right edge moves left past the left edge.
    vertices = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    velocities = np.zeros((1, 4, 2))
    velocities[0, 1] = [-4.0, 0.0]  # vertex 1 runs left, through the opposite edge
    region = MovingPolygon(vertices, velocities, redraw_s=1.0)
    _, repaired0 = region.polygon_at(0.0)
    poly5, repaired5 = region.polygon_at(5.0)
    assert not repaired0
    assert repaired5 and poly5.is_valid and poly5.area > 0
