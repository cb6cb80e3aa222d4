"""A slow, independent reference for the coverage engine: what ``gcs bench coverage`` and the
tests measure its accuracy against.

Independent of the engine in both halves:

- cells: GEOS's Voronoi diagram (``shapely.voronoi_polygons``) intersected with the region by
  GEOS's overlay, not the engine's bisector intervals and boundary segments;
- integrals: Green's theorem with the other antiderivative, int int g(u) g(v) du dv =
  oint Phi(u) g(v) dv (and oint -g(u) g(v) dv, oint Phi(u) v g(v) dv for the first moments),
  by Gauss-Legendre quadrature on short pieces of every edge, not the engine's closed forms and
  radial flux. Phi is replaced by Phi - 1 = -Phi(-u) for cells right of the mean (a closed ring
  integrates any constant to zero), so that far cells do not cancel O(1) terms.

Its own error is below 1e-14 relative (pieces of at most 0.05 sigma, 16 nodes, on an entire
integrand); it costs GEOS's overlay per cell, milliseconds to seconds.
"""

from __future__ import annotations

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from scipy.special import ndtr
from shapely.geometry.base import BaseGeometry

from gcs.coverage.cvt import polygon_cells
from gcs.coverage.density import Gaussian

PIECE = 0.05  # sigma
NODES = 16
_X, _W = np.polynomial.legendre.leggauss(NODES)


def reference_moments(
    points: ArrayLike, region: BaseGeometry, density: Gaussian
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(mass (n,), centroid (n, 2)) of each point's Voronoi cell clipped to the region.

    The raw centroids (no projection into the cell); a cell with no mass has a NaN centroid.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    cells = polygon_cells(pts, region)
    parts = shapely.get_parts(cells, return_index=True)
    polygons, cell_of_part = parts
    keep = shapely.get_type_id(polygons) == shapely.GeometryType.POLYGON
    polygons, cell_of_part = shapely.orient_polygons(polygons[keep]), cell_of_part[keep]
    rings, part_of_ring = shapely.get_rings(polygons, return_index=True)
    coords, ring_of_coord = shapely.get_coordinates(rings, return_index=True)
    same = ring_of_coord[:-1] == ring_of_coord[1:]
    a = density.standardize(coords[:-1][same])
    b = density.standardize(coords[1:][same])
    owner = cell_of_part[part_of_ring[ring_of_coord[:-1][same]]]
    n = pts.shape[0]

    # Which cells lie right of the mean: their Phi(u) is taken as -Phi(-u).
    mean_u = np.bincount(owner, weights=0.5 * (a[:, 0] + b[:, 0]), minlength=n) / np.maximum(
        np.bincount(owner, minlength=n), 1
    )
    right = (mean_u > 0)[owner]

    length = np.hypot(*(b - a).T)
    pieces = np.maximum(1, np.ceil(length / PIECE).astype(np.intp))
    edge = np.repeat(np.arange(a.shape[0]), pieces)
    k = np.arange(edge.size) - np.repeat(np.cumsum(pieces) - pieces, pieces)
    frac0 = k / pieces[edge]
    frac1 = (k + 1) / pieces[edge]
    s = 0.5 * (frac0 + frac1)[:, None] + 0.5 * (frac1 - frac0)[:, None] * _X  # (P, NODES) in [0, 1]
    ab = b - a
    u = a[edge, 0][:, None] + s * ab[edge, 0][:, None]
    v = a[edge, 1][:, None] + s * ab[edge, 1][:, None]
    dv = ab[edge, 1][:, None] * (0.5 * (frac1 - frac0))[:, None]  # dv/ds times the node scale
    g_v = np.exp(-0.5 * v * v) / np.sqrt(2.0 * np.pi)
    big_phi = np.where(right[edge][:, None], -ndtr(-u), ndtr(u))
    g_u = np.exp(-0.5 * u * u) / np.sqrt(2.0 * np.pi)
    mass_terms = (big_phi * g_v * dv) @ _W
    mu_terms = (-g_u * g_v * dv) @ _W
    mv_terms = (big_phi * v * g_v * dv) @ _W
    owner_p = owner[edge]
    mass = np.bincount(owner_p, weights=mass_terms, minlength=n)
    first = np.stack(
        [np.bincount(owner_p, weights=mu_terms, minlength=n), np.bincount(owner_p, weights=mv_terms, minlength=n)],
        axis=1,
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        centroid = density.mean_array + density.sigma_array * first / mass[:, None]
    centroid[mass <= 0] = np.nan
    return mass, centroid


def bench_scene(vertices: int = 40, area: float = 39_000.0, box: float = 300.0, seed: int = 0) -> shapely.Polygon:
    """The benchmark's region: a non-convex, star-shaped polygon of ``vertices`` vertices and
    about ``area`` square metres, centred in a ``box``-metre square (seeded)."""
    rng = np.random.default_rng(seed)
    angle = np.sort(rng.uniform(0, 2 * np.pi, vertices))
    radius = rng.uniform(0.45, 1.0, vertices)
    unit = shapely.Polygon(np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1))
    scale = np.sqrt(area / unit.area)
    centre = box / 2.0
    return shapely.Polygon(shapely.get_coordinates(unit.exterior) * scale + centre)


def points_in(region: BaseGeometry, n: int, seed: int = 0) -> NDArray[np.float64]:
    """n distinct points drawn uniformly inside the region (seeded)."""
    rng = np.random.default_rng(seed)
    xmin, ymin, xmax, ymax = region.bounds
    out = np.zeros((0, 2))
    while out.shape[0] < n:
        cand = rng.uniform((xmin, ymin), (xmax, ymax), (2 * n + 16, 2))
        cand = cand[shapely.contains_xy(region, cand[:, 0], cand[:, 1])]
        out = np.unique(np.concatenate([out, cand]), axis=0)
    return rng.permutation(out)[:n]
