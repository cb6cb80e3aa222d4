"""Voronoi cells clipped to a region, eq. (2), as oriented boundary segments, without polygons.

Green's theorem needs only the boundary of each cell, oriented with the cell on its left, and
that boundary is made of two kinds of segments:

- pieces of Voronoi edges (on the bisector of two sites i, j) that lie inside the region: each
  bounds cell i on one side and cell j on the other;
- pieces of the region's own edges, split where a Voronoi edge crosses them: each bounds the
  cell of the site nearest to it.

Both are found with arrays over all sites at once. A Voronoi edge of the pair (i, j) is the part
of their bisector x = q + s w where i (and j) is nearer than every other candidate site k: each
k bounds s on one side, so the edge is an interval [s_lo, s_hi] found by a max and a min. Small
fleets test every pair against every site; large ones take the pairs and candidates from qhull's
Delaunay triangulation (a cell's edges are bisectors with its Delaunay neighbours). The interval
is then cut where it crosses the region's boundary, and each piece is kept if its midpoint lies
inside the region. Pieces of a non-convex region, holes, and cells in several parts need nothing
special: every boundary segment is found and oriented, and the integrals add up.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.spatial import Delaunay, QhullError, cKDTree
from shapely.geometry.base import BaseGeometry

# Up to this many sites, every pair of sites is a candidate edge (no triangulation needed).
ALL_PAIRS_MAX = 24


@dataclass(frozen=True)
class Tessellation:
    """The clipped Voronoi diagram of distinct sites, as oriented boundary segments."""

    sites: NDArray[np.float64]  # (n, 2)
    edge_a: NDArray[np.float64]  # (S, 2) every cell's boundary, cell on the left of a -> b
    edge_b: NDArray[np.float64]
    edge_owner: NDArray[np.intp]  # (S,) the cell each segment bounds
    voronoi_a: NDArray[np.float64]  # (V, 2) Voronoi edges inside the region, once each
    voronoi_b: NDArray[np.float64]
    voronoi_left: NDArray[np.intp]  # (V,) the site on the left of a -> b
    voronoi_right: NDArray[np.intp]  # (V,) the site on the right
    region_pieces: int = 0  # the first this many segments of edge_a/edge_b lie on the region's boundary


def region_rings(region: BaseGeometry) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The region's edges A -> B, exteriors counter-clockwise and holes clockwise."""
    if isinstance(region, shapely.Polygon) and not region.interiors:  # the common case, quickly
        ring = region.exterior
        coords = shapely.get_coordinates(ring)
        if coords.shape[0] and not shapely.is_ccw(ring):
            coords = coords[::-1]
        return coords[:-1], coords[1:]
    parts = shapely.get_parts(region)
    parts = shapely.orient_polygons(parts[shapely.get_type_id(parts) == shapely.GeometryType.POLYGON])
    rings = shapely.get_rings(parts)
    coords, ring = shapely.get_coordinates(rings, return_index=True)
    same = ring[:-1] == ring[1:]
    return coords[:-1][same], coords[1:][same]


def _candidate_pairs(
    sites: NDArray[np.float64],
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
    """Pairs (i, j) that may share a Voronoi edge, and for each the sites that may bound it.

    Returns i (P,), j (P,), k (P, K) the candidates, and a mask (P, K) of the candidates that are
    i or j themselves (padding included), which bound nothing.
    """
    n = sites.shape[0]
    if n <= ALL_PAIRS_MAX:
        return _all_pairs(n)
    try:
        tri = Delaunay(sites)
        indptr, indices = tri.vertex_neighbor_vertices
    except (QhullError, ValueError):
        i, j, k = _collinear_pairs(sites)
    else:
        degree = np.diff(indptr)
        width = int(degree.max())
        neighbours = np.repeat(np.arange(n)[:, None], width, axis=1)  # pad with the site itself
        column = np.arange(indices.size) - np.repeat(indptr[:-1], degree)
        neighbours[np.repeat(np.arange(n), degree), column] = indices
        i = np.repeat(np.arange(n), degree)
        j = indices.astype(np.intp)
        keep = i < j  # each Delaunay edge once; bounded by the neighbours of both its ends
        i, j = i[keep], j[keep]
        k = np.concatenate([neighbours[i], neighbours[j]], axis=1)
    return i, j, k, (k == i[:, None]) | (k == j[:, None])


@lru_cache(maxsize=ALL_PAIRS_MAX + 1)
def _all_pairs(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
    i, j = np.triu_indices(n, 1)
    k = np.tile(np.arange(n), (i.size, 1))
    own = (k == i[:, None]) | (k == j[:, None])
    for arr in (i, j, k, own):
        arr.setflags(write=False)
    return i, j, k, own


def _collinear_pairs(sites: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
    """All sites on one line: each cell is a strip between its neighbours along the line."""
    centred = sites - sites.mean(axis=0)
    direction = np.linalg.svd(centred, full_matrices=False)[2][0]
    order = np.argsort(centred @ direction)
    i, j = order[:-1], order[1:]
    before = np.concatenate([[order[0]], order[:-2]])
    after = np.concatenate([order[2:], [order[-1]]])
    return i, j, np.stack([i, j, before, after], axis=1)


def _bisector_intervals(
    sites: NDArray[np.float64], i: NDArray[np.intp], j: NDArray[np.intp], k: NDArray[np.intp], own: NDArray[np.bool_]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """For each pair: a point q and unit direction w of the bisector (site i on the left of w),
    and the interval [s_lo, s_hi] of x = q + s w where no candidate k is nearer than i and j.
    """
    pi, pj = sites[i], sites[j]
    q = 0.5 * (pi + pj)
    w = (pj - pi)[:, ::-1] * np.array([-1.0, 1.0])  # p_j - p_i turned by +90 degrees
    w /= np.hypot(w[:, 0], w[:, 1])[:, None]
    pk = sites[k]  # (P, K, 2)
    to_i = pk - pi[:, None, :]
    to_j = pk - pj[:, None, :]
    # |x - p_i|^2 <= |x - p_k|^2 on x = q + s w  <=>  alpha s <= beta, with:
    alpha = 2.0 * (to_i[..., 0] * w[:, None, 0] + to_i[..., 1] * w[:, None, 1])
    beta = to_i[..., 0] * to_j[..., 0] + to_i[..., 1] * to_j[..., 1]
    # i and j themselves bound nothing (their alpha is 0 only up to rounding).
    alpha = np.where(own, 0.0, alpha)
    bound = beta / alpha
    s_hi = np.min(np.where(alpha > 0, bound, np.inf), axis=1)
    s_lo = np.max(np.where(alpha < 0, bound, -np.inf), axis=1)
    # A site between i and j on their line leaves them no edge (beta of i and j is exactly 0).
    blocked = np.any((alpha == 0) & (beta < 0), axis=1)
    return q, w, s_lo, np.where(blocked, -np.inf, s_hi)


def tessellate(sites: NDArray[np.float64], region: BaseGeometry) -> Tessellation:
    """The boundary segments of the Voronoi cells of distinct ``sites`` clipped to ``region``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return _tessellate(sites, region)


def _tessellate(sites: NDArray[np.float64], region: BaseGeometry) -> Tessellation:
    n = sites.shape[0]
    ra, rb = region_rings(region)
    if ra.shape[0] == 0 or n == 0:
        empty = np.zeros((0, 2))
        none = np.zeros(0, dtype=np.intp)
        return Tessellation(sites, empty, empty, none, empty, empty, none, none, 0)
    # Work relative to a local origin: bisector arithmetic loses digits far from (0, 0).
    origin = ra.mean(axis=0)
    local = sites - origin
    ra = ra - origin
    re = rb - origin - ra
    va = vb = np.zeros((0, 2))
    v_left = v_right = np.zeros(0, dtype=np.intp)
    crossings = None

    if n >= 2:
        i, j, k, own = _candidate_pairs(local)
        q, w, s_lo, s_hi = _bisector_intervals(local, i, j, k, own)
        # Beyond this distance from q the bisector is outside the region for sure.
        reach = np.hypot(q[:, 0], q[:, 1]) + np.sqrt(np.max(ra[:, 0] ** 2 + ra[:, 1] ** 2)) + 1.0
        s_lo, s_hi = np.maximum(s_lo, -reach), np.minimum(s_hi, reach)
        live = np.flatnonzero(s_lo < s_hi)
        i, j, q, w, s_lo, s_hi = i[live], j[live], q[live], w[live], s_lo[live], s_hi[live]

        # Crossings of each Voronoi edge with each region edge: q + s w = a + tau (b - a).
        denom = w[:, None, 0] * re[None, :, 1] - w[:, None, 1] * re[None, :, 0]  # (P, R)
        rx = ra[None, :, 0] - q[:, None, 0]
        ry = ra[None, :, 1] - q[:, None, 1]
        s_cross = (rx * re[None, :, 1] - ry * re[None, :, 0]) / denom
        tau = (rx * w[:, None, 1] - ry * w[:, None, 0]) / denom
        valid = (tau >= 0) & (tau < 1) & (s_cross > s_lo[:, None]) & (s_cross < s_hi[:, None])
        crossings = (valid, tau)

        # Voronoi edges: cut at their crossings, keep the pieces whose midpoint is inside.
        most = int(valid.sum(axis=1).max()) if live.size else 0
        cuts = np.sort(np.where(valid, s_cross, np.inf), axis=1)[:, :most]
        breaks = np.concatenate([s_lo[:, None], np.minimum(cuts, s_hi[:, None]), s_hi[:, None]], axis=1)
        row, col = np.nonzero(breaks[:, 1:] > breaks[:, :-1])
        s0, s1 = breaks[row, col], breaks[row, col + 1]
        mid = q[row] + (0.5 * (s0 + s1))[:, None] * w[row]
        inside = shapely.contains_xy(region, mid[:, 0] + origin[0], mid[:, 1] + origin[1])
        row, s0, s1 = row[inside], s0[inside], s1[inside]
        va = q[row] + s0[:, None] * w[row]
        vb = q[row] + s1[:, None] * w[row]
        v_left, v_right = i[row], j[row]

    # Region edges: cut where Voronoi edges cross them; each piece belongs to its nearest site.
    if crossings is not None and crossings[0].any():
        per_edge, tau_t = crossings[0].T, crossings[1].T  # (R, P)
        taus = np.sort(np.where(per_edge, tau_t, np.inf), axis=1)[:, : int(per_edge.sum(axis=1).max())]
        ones = np.ones((re.shape[0], 1))
        breaks = np.concatenate([0.0 * ones, np.minimum(taus, 1.0), ones], axis=1)
        edge, col = np.nonzero(breaks[:, 1:] > breaks[:, :-1])
        t0, t1 = breaks[edge, col], breaks[edge, col + 1]
        pa = ra[edge] + t0[:, None] * re[edge]
        pb = ra[edge] + t1[:, None] * re[edge]
    else:
        pa, pb = ra, ra + re
    owner = nearest_site(local, 0.5 * (pa + pb))

    edge_a = np.concatenate([pa, va, vb]) + origin
    edge_b = np.concatenate([pb, vb, va]) + origin
    edge_owner = np.concatenate([owner, v_left, v_right])
    return Tessellation(sites, edge_a, edge_b, edge_owner, va + origin, vb + origin, v_left, v_right, pa.shape[0])


def nearest_site(sites: NDArray[np.float64], points: NDArray[np.float64]) -> NDArray[np.intp]:
    """Index of the nearest site to each point (ties to the lower index)."""
    if sites.shape[0] == 1 or points.shape[0] == 0:
        return np.zeros(points.shape[0], dtype=np.intp)
    if sites.shape[0] * points.shape[0] <= 200_000:
        dx = points[:, None, 0] - sites[None, :, 0]
        dy = points[:, None, 1] - sites[None, :, 1]
        return np.argmin(dx * dx + dy * dy, axis=1)
    return cKDTree(sites).query(points)[1].astype(np.intp)
