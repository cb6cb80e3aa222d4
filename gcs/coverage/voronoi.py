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
fleets test every pair against every site, in one compiled pass (numba: at the paper's n = 8 the
same steps as arrays cost ~100 numpy calls' fixed overhead, 6x the compiled pass). Large ones
take the edges straight from qhull's Delaunay triangulation: the Voronoi edge of a Delaunay edge
runs between the circumcentres of its two triangles (from the one circumcentre outwards, on the
hull); points qhull cannot triangulate cleanly (collinear, or merged) go the general way, pairs
and candidates from their Delaunay neighbours or their order on the line. The interval is then
cut where it crosses the region's boundary (only edges near it, found on a coarse grid, are
tested), and each piece is kept if its midpoint lies inside the region. Pieces of a non-convex
region, holes, and cells in several parts need nothing special: every boundary segment is found
and oriented, and the integrals add up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.spatial import Delaunay, QhullError, cKDTree
from shapely.geometry.base import BaseGeometry

# Up to this many sites, every pair of sites is a candidate edge (no triangulation needed), compiled.
ALL_PAIRS_MAX = 24


@dataclass(slots=True)  # built every tick: a frozen dataclass's __init__ costs twice as much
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


class Outline:
    """A region known by its rings' edges ``ra`` -> ``rb`` (exteriors counter-clockwise, holes
    clockwise), its shapely polygon built only when something asks for it (``polygon``): the
    tessellation of a small fleet and the even-odd tests read only the edges, and building the
    polygon of a moving flood every tick cost a tenth of the tick. Give ``polygon`` if it is
    built already, else the ``vertices`` of its one ring (V, 2; not closed) to build it from."""

    __slots__ = ("_polygon", "_vertices", "ra", "rb")

    def __init__(
        self,
        ra: NDArray[np.float64],
        rb: NDArray[np.float64],
        polygon: BaseGeometry | None = None,
        vertices: NDArray[np.float64] | None = None,
    ) -> None:
        if polygon is None and vertices is None:
            raise ValueError("an Outline needs its polygon or the vertices of its ring")
        self.ra, self.rb = ra, rb
        self._polygon, self._vertices = polygon, vertices

    @classmethod
    def of(cls, region: BaseGeometry) -> Outline:
        """The outline of a shapely geometry (its edges read out of GEOS once)."""
        ra, rb = region_rings(region)
        return cls(np.ascontiguousarray(ra), np.ascontiguousarray(rb), polygon=region)

    @property
    def vertices(self) -> NDArray[np.float64] | None:
        """The vertices of its one ring (V, 2; not closed), if it was given by them."""
        return self._vertices

    @property
    def polygon(self) -> BaseGeometry:
        if self._polygon is None:
            self._polygon = shapely.polygons(self._vertices)
        return self._polygon


Region = BaseGeometry | Outline  # D(t) as a polygon, or as an Outline whose polygon is built on demand


def as_geometry(region: Region) -> BaseGeometry:
    """The shapely geometry of a region given either way."""
    return region.polygon if isinstance(region, Outline) else region


def region_rings(region: Region) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The region's edges A -> B, exteriors counter-clockwise and holes clockwise."""
    if isinstance(region, Outline):
        return region.ra, region.rb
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


@numba.njit(cache=True, nogil=True)
def inside_rings(points: NDArray[np.float64], ra: NDArray[np.float64], rb: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Whether each point (m, 2) is inside the rings given as edges ``ra`` -> ``rb`` (a region's
    ``region_rings``: holes and parts included): the even-odd rule, as the tessellation's own
    test. A point on the boundary may fall either way; GEOS's contains_xy costs more than this
    whole test on the few points of a tick."""
    inside = np.zeros(points.shape[0], np.bool_)
    for i in range(points.shape[0]):
        x, y = points[i, 0], points[i, 1]
        for k in range(ra.shape[0]):
            spans = (ra[k, 1] > y) != (rb[k, 1] > y)
            if spans and x < ra[k, 0] + (y - ra[k, 1]) * (rb[k, 0] - ra[k, 0]) / (rb[k, 1] - ra[k, 1]):
                inside[i] = not inside[i]
    return inside


def _candidate_pairs(
    sites: NDArray[np.float64],
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
    """Pairs (i, j) that may share a Voronoi edge, and for each the sites that may bound it.

    Returns i (P,), j (P,), k (P, K) the candidates, and a mask (P, K) of the candidates that are
    i or j themselves (padding included), which bound nothing.
    """
    n = sites.shape[0]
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
    kx, ky = sites[k, 0], sites[k, 1]  # (P, K)
    to_ix, to_iy = kx - pi[:, 0, None], ky - pi[:, 1, None]
    # |x - p_i|^2 <= |x - p_k|^2 on x = q + s w  <=>  alpha s <= beta, with:
    alpha = 2.0 * (to_ix * w[:, 0, None] + to_iy * w[:, 1, None])
    beta = to_ix * (kx - pj[:, 0, None]) + to_iy * (ky - pj[:, 1, None])
    # i and j themselves bound nothing (their alpha is 0 only up to rounding).
    alpha = np.where(own, 0.0, alpha)
    bound = beta / alpha
    s_hi = np.min(np.where(alpha > 0, bound, np.inf), axis=1)
    s_lo = np.max(np.where(alpha < 0, bound, -np.inf), axis=1)
    # A site between i and j on their line leaves them no edge (beta of i and j is exactly 0).
    blocked = np.any((alpha == 0) & (beta < 0), axis=1)
    return q, w, s_lo, np.where(blocked, -np.inf, s_hi)


def _delaunay_edges(
    sites: NDArray[np.float64],
) -> (
    tuple[
        NDArray[np.intp],
        NDArray[np.intp],
        NDArray[np.float64],
        NDArray[np.float64],
        NDArray[np.float64],
        NDArray[np.float64],
    ]
    | None
):
    """The Voronoi edges from qhull's Delaunay triangulation: the bisector of each Delaunay edge
    between the circumcentres of its two triangles, or from the one to infinity on the hull.

    Same (i, j, q, w, s_lo, s_hi) as ``_bisector_intervals``; None when qhull cannot give a
    clean triangulation (collinear points, or points it merged), for the general path.
    """
    try:
        tri = Delaunay(sites)
    except (QhullError, ValueError):
        return None
    if tri.coplanar.size:
        return None
    simplex, neighbour = tri.simplices, tri.neighbors
    pa, pb, pc = sites[simplex[:, 0]], sites[simplex[:, 1]], sites[simplex[:, 2]]
    b, c = pb - pa, pc - pa
    d = 2.0 * (b[:, 0] * c[:, 1] - b[:, 1] * c[:, 0])
    b2, c2 = np.sum(b * b, axis=1), np.sum(c * c, axis=1)
    centre = pa + np.stack([c[:, 1] * b2 - b[:, 1] * c2, b[:, 0] * c2 - c[:, 0] * b2], axis=1) / d[:, None]
    if not np.all(np.isfinite(centre)):
        return None
    t_count = simplex.shape[0]
    tri_of = np.tile(np.arange(t_count), 3)
    k = np.repeat(np.arange(3), t_count)
    i = simplex[tri_of, (k + 1) % 3]
    j = simplex[tri_of, (k + 2) % 3]
    opposite = simplex[tri_of, k]
    other = neighbour[tri_of, k]
    keep = (other == -1) | (tri_of < other)  # each Delaunay edge once
    i, j, tri_of, opposite, other = i[keep], j[keep], tri_of[keep], opposite[keep], other[keep]
    pi, pj = sites[i], sites[j]
    q = 0.5 * (pi + pj)
    w = (pj - pi)[:, ::-1] * np.array([-1.0, 1.0])
    w /= np.hypot(w[:, 0], w[:, 1])[:, None]
    s_here = np.sum((centre[tri_of] - q) * w, axis=1)
    s_there = np.sum((centre[np.maximum(other, 0)] - q) * w, axis=1)
    hull = other == -1
    # On the hull the edge runs from the circumcentre away from the triangle's third vertex.
    outward_positive = np.sum((sites[opposite] - q) * w, axis=1) < 0
    s_lo = np.where(hull, np.where(outward_positive, s_here, -np.inf), np.minimum(s_here, s_there))
    s_hi = np.where(hull, np.where(outward_positive, np.inf, s_here), np.maximum(s_here, s_there))
    return i.astype(np.intp), j.astype(np.intp), q, w, s_lo, s_hi


GRID = 32  # cells a side of the grid that finds the Voronoi edges near the region's boundary
NEAR_TEST_MIN = 20_000  # Voronoi edges x region edges below which testing them all is quicker


def _near_boundary(
    a: NDArray[np.float64], b: NDArray[np.float64], ra: NDArray[np.float64], re: NDArray[np.float64]
) -> NDArray[np.intp]:
    """Indices of the segments a -> b whose bounding box may touch a region edge (ra, ra + re).

    A superset, found on a coarse grid over the region: the grid cells the region edges' boxes
    cover are marked, and a short segment (its box within 2 x 2 cells) is kept only if one of
    the cells its box covers is marked. Long segments are always kept.
    """
    rb = ra + re
    lo = np.minimum(ra, rb).min(axis=0)
    hi = np.maximum(ra, rb).max(axis=0)
    size = np.maximum((hi - lo) / GRID, 1e-9)
    marked = np.zeros((GRID + 2, GRID + 2), dtype=bool)  # one cell of margin on each side
    cell_lo = np.floor((np.minimum(ra, rb) - lo) / size).astype(np.intp) + 1
    cell_hi = np.floor((np.maximum(ra, rb) - lo) / size).astype(np.intp) + 1
    np.clip(cell_lo, 0, GRID + 1, out=cell_lo)
    np.clip(cell_hi, 0, GRID + 1, out=cell_hi)
    for (x0, y0), (x1, y1) in zip(cell_lo.tolist(), cell_hi.tolist(), strict=True):
        marked[x0 : x1 + 1, y0 : y1 + 1] = True
    box_lo = np.floor((np.minimum(a, b) - lo) / size) + 1
    box_hi = np.floor((np.maximum(a, b) - lo) / size) + 1
    short = np.all(box_hi - box_lo <= 1, axis=1) & np.all(box_lo >= 0, axis=1) & np.all(box_hi <= GRID + 1, axis=1)
    x0, y0 = box_lo[:, 0].astype(np.intp), box_lo[:, 1].astype(np.intp)
    x1, y1 = box_hi[:, 0].astype(np.intp), box_hi[:, 1].astype(np.intp)
    x0, y0, x1, y1 = (np.clip(v, 0, GRID + 1) for v in (x0, y0, x1, y1))
    touches = marked[x0, y0] | marked[x1, y0] | marked[x0, y1] | marked[x1, y1]
    return np.flatnonzero(~short | touches)


def _cut(
    lo: NDArray[np.float64], hi: NDArray[np.float64], row: NDArray[np.intp], at: NDArray[np.float64]
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]]:
    """Intervals [lo, hi] (one per row) cut at the points ``at`` of rows ``row``: the pieces,
    as (row, start, end), in order along each row; a row with no cut is one piece."""
    rows = lo.size
    cut_rows = np.zeros(rows, dtype=bool)
    cut_rows[row] = True
    whole = np.flatnonzero(~cut_rows)
    cut = np.flatnonzero(cut_rows)
    all_rows = np.concatenate([cut, row, cut])
    all_at = np.concatenate([lo[cut], np.clip(at, lo[row], hi[row]), hi[cut]])
    order = np.lexsort((all_at, all_rows))
    all_rows, all_at = all_rows[order], all_at[order]
    same = np.flatnonzero((all_rows[1:] == all_rows[:-1]) & (all_at[1:] > all_at[:-1]))
    out_row = np.concatenate([whole, all_rows[same]])
    return out_row, np.concatenate([lo[whole], all_at[same]]), np.concatenate([hi[whole], all_at[same + 1]])


def tessellate(sites: NDArray[np.float64], region: Region) -> Tessellation:
    """The boundary segments of the Voronoi cells of distinct ``sites`` clipped to ``region``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return _tessellate(sites, region)


def _tessellate(sites: NDArray[np.float64], region: Region) -> Tessellation:
    n = sites.shape[0]
    ra, rb = region_rings(region)
    if ra.shape[0] == 0 or n == 0:
        empty = np.zeros((0, 2))
        none = np.zeros(0, dtype=np.intp)
        return Tessellation(sites, empty, empty, none, empty, empty, none, none, 0)
    if n <= ALL_PAIRS_MAX:  # small fleets: one compiled pass
        edge_a, edge_b, owner, va, vb, v_left, v_right, pieces = _small_cells(
            np.ascontiguousarray(sites, dtype=np.float64), np.ascontiguousarray(ra), np.ascontiguousarray(rb)
        )
        return Tessellation(sites, edge_a, edge_b, owner, va, vb, v_left, v_right, pieces)
    # Work relative to a local origin: bisector arithmetic loses digits far from (0, 0).
    origin = ra.mean(axis=0)
    local = sites - origin
    ra = ra - origin
    re = rb - origin - ra
    va = vb = np.zeros((0, 2))
    v_left = v_right = np.zeros(0, dtype=np.intp)
    crossings = None

    if n >= 2:
        edges = _delaunay_edges(local)
        if edges is None:  # points qhull cannot triangulate as they are
            i, j, k, own = _candidate_pairs(local)
            q, w, s_lo, s_hi = _bisector_intervals(local, i, j, k, own)
        else:
            i, j, q, w, s_lo, s_hi = edges
        # Beyond this distance from q the bisector is outside the region for sure.
        reach = np.hypot(q[:, 0], q[:, 1]) + np.sqrt(np.max(ra[:, 0] ** 2 + ra[:, 1] ** 2)) + 1.0
        s_lo, s_hi = np.maximum(s_lo, -reach), np.minimum(s_hi, reach)
        live = np.flatnonzero(s_lo < s_hi)
        i, j, q, w, s_lo, s_hi = i[live], j[live], q[live], w[live], s_lo[live], s_hi[live]

        # Crossings of each Voronoi edge with each region edge: q + s w = a + tau (b - a); only
        # the edges that come near the region's boundary can have any.
        if q.shape[0] * re.shape[0] <= NEAR_TEST_MIN:
            near = np.arange(q.shape[0])
        else:
            near = _near_boundary(q + s_lo[:, None] * w, q + s_hi[:, None] * w, ra, re)
        qn, wn = q[near], w[near]
        denom = wn[:, None, 0] * re[None, :, 1] - wn[:, None, 1] * re[None, :, 0]  # (P near, R)
        rx = ra[None, :, 0] - qn[:, None, 0]
        ry = ra[None, :, 1] - qn[:, None, 1]
        s_cross = (rx * re[None, :, 1] - ry * re[None, :, 0]) / denom
        tau = (rx * wn[:, None, 1] - ry * wn[:, None, 0]) / denom
        valid = (tau >= 0) & (tau < 1) & (s_cross > s_lo[near, None]) & (s_cross < s_hi[near, None])
        cross_p, cross_r = np.nonzero(valid)
        cross_s, cross_tau = s_cross[cross_p, cross_r], tau[cross_p, cross_r]
        cross_p = near[cross_p]

        # Voronoi edges: cut at their crossings, keep the pieces whose midpoint is inside.
        row, s0, s1 = _cut(s_lo, s_hi, cross_p, cross_s)
        mid = q[row] + (0.5 * (s0 + s1))[:, None] * w[row]
        inside = shapely.contains_xy(as_geometry(region), mid[:, 0] + origin[0], mid[:, 1] + origin[1])
        row, s0, s1 = row[inside], s0[inside], s1[inside]
        va = q[row] + s0[:, None] * w[row]
        vb = q[row] + s1[:, None] * w[row]
        v_left, v_right = i[row], j[row]
        crossings = (cross_r, cross_tau)

    # Region edges: cut where Voronoi edges cross them; each piece belongs to its nearest site.
    if crossings is not None and crossings[0].size:
        r_count = re.shape[0]
        edge, t0, t1 = _cut(np.zeros(r_count), np.ones(r_count), crossings[0], crossings[1])
        pa = ra[edge] + t0[:, None] * re[edge]
        pb = ra[edge] + t1[:, None] * re[edge]
    else:
        pa, pb = ra, ra + re
    owner = nearest_site(local, 0.5 * (pa + pb))
    return _assembled(sites, origin, pa, pb, owner, va, vb, v_left, v_right)


def _assembled(
    sites: NDArray[np.float64],
    origin: NDArray[np.float64],
    pa: NDArray[np.float64],
    pb: NDArray[np.float64],
    owner: NDArray[np.intp],
    va: NDArray[np.float64],
    vb: NDArray[np.float64],
    v_left: NDArray[np.intp],
    v_right: NDArray[np.intp],
) -> Tessellation:
    """The Tessellation of region pieces pa -> pb (owned by ``owner``) and Voronoi edges va -> vb
    (``v_left`` on their left), all relative to ``origin``: each Voronoi edge bounds both its cells."""
    edge_a = np.concatenate([pa, va, vb]) + origin
    edge_b = np.concatenate([pb, vb, va]) + origin
    edge_owner = np.concatenate([owner, v_left, v_right])
    return Tessellation(sites, edge_a, edge_b, edge_owner, va + origin, vb + origin, v_left, v_right, pa.shape[0])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _small_cells(sites, ra, rb):
    """``_small_tessellation`` in the region's own frame, relative to a local origin (bisector
    arithmetic loses digits far from (0, 0)), and assembled as a Tessellation's arrays: the region
    pieces, then each Voronoi edge once for the cell on its left and once reversed for the other."""
    origin = np.zeros(2)
    for r in range(ra.shape[0]):
        origin += ra[r]
    origin /= ra.shape[0]
    local = sites - origin
    a = ra - origin
    pa, pb, owner, va, vb, left, right = _small_tessellation(local, a, rb - origin - a)
    p, v = pa.shape[0], va.shape[0]
    edge_a = np.empty((p + 2 * v, 2))
    edge_b = np.empty((p + 2 * v, 2))
    edge_owner = np.empty(p + 2 * v, np.int64)
    edge_a[:p], edge_b[:p], edge_owner[:p] = pa + origin, pb + origin, owner
    edge_a[p : p + v], edge_b[p : p + v], edge_owner[p : p + v] = va + origin, vb + origin, left
    edge_a[p + v :], edge_b[p + v :], edge_owner[p + v :] = vb + origin, va + origin, right
    return edge_a, edge_b, edge_owner, va + origin, vb + origin, left, right, p


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _small_tessellation(sites, ra, re):
    """_tessellate's every-pair path, compiled (small fleets: numpy's per-call cost would dominate).

    Same steps as the arrays' path: each pair's bisector interval [s_lo, s_hi] bounded by every
    other site, cut where it crosses the region's edges, pieces kept whose midpoint is inside
    (even-odd rule over every ring's edges); then the region's edges cut at those crossings, each
    piece owned by its nearest site. Returns (pa, pb, owner, va, vb, left, right).

    Long on purpose: one compiled pass over the pairs, the candidates and the region's edges, its
    intermediate arrays shared by the steps; split into functions, each would allocate and loop
    its own (the paper's n = 8 spends most of its coverage step here, docs/performance.md)."""
    n, r_count = sites.shape[0], ra.shape[0]
    pairs = n * (n - 1) // 2
    pi_ = np.empty(pairs, np.int64)
    pj_ = np.empty(pairs, np.int64)
    q = np.empty((pairs, 2))
    w = np.empty((pairs, 2))
    lo = np.empty(pairs)
    hi = np.empty(pairs)
    radius = 0.0
    for r in range(r_count):
        radius = max(radius, ra[r, 0] ** 2 + ra[r, 1] ** 2)
    radius = math.sqrt(radius) + 1.0
    p = 0
    for i in range(n):
        for j in range(i + 1, n):
            xi, yi, xj, yj = sites[i, 0], sites[i, 1], sites[j, 0], sites[j, 1]
            qx, qy = 0.5 * (xi + xj), 0.5 * (yi + yj)
            wx, wy = -(yj - yi), xj - xi  # p_j - p_i turned by +90 degrees
            norm = math.hypot(wx, wy)
            wx, wy = wx / norm, wy / norm
            s_lo, s_hi = -np.inf, np.inf
            for k in range(n):
                if k in (i, j):
                    continue
                tox, toy = sites[k, 0] - xi, sites[k, 1] - yi
                # |x - p_i|^2 <= |x - p_k|^2 on x = q + s w  <=>  alpha s <= beta
                alpha = 2.0 * (tox * wx + toy * wy)
                beta = tox * (sites[k, 0] - xj) + toy * (sites[k, 1] - yj)
                if alpha > 0.0:
                    s_hi = min(s_hi, beta / alpha)
                elif alpha < 0.0:
                    s_lo = max(s_lo, beta / alpha)
                elif beta < 0.0:  # a site between i and j on their line leaves them no edge
                    s_hi = -np.inf
            reach = math.hypot(qx, qy) + radius  # beyond it the bisector is outside the region
            pi_[p], pj_[p], q[p, 0], q[p, 1], w[p, 0], w[p, 1] = i, j, qx, qy, wx, wy
            lo[p], hi[p] = max(s_lo, -reach), min(s_hi, reach)
            p += 1
    # Crossings of each live bisector interval with each region edge, q + s w = a + tau e.
    count = np.zeros(pairs, np.int64)
    cross_s = np.empty(pairs * r_count)
    cross_r = np.empty(pairs * r_count, np.int64)
    cross_tau = np.empty(pairs * r_count)
    c = 0
    start = np.zeros(pairs + 1, np.int64)
    for p in range(pairs):
        start[p] = c
        if not lo[p] < hi[p]:
            continue
        qx, qy, wx, wy = q[p, 0], q[p, 1], w[p, 0], w[p, 1]
        for r in range(r_count):
            denom = wx * re[r, 1] - wy * re[r, 0]
            rx, ry = ra[r, 0] - qx, ra[r, 1] - qy
            s = (rx * re[r, 1] - ry * re[r, 0]) / denom
            tau = (rx * wy - ry * wx) / denom
            if tau >= 0.0 and tau < 1.0 and s > lo[p] and s < hi[p]:
                cross_s[c], cross_r[c], cross_tau[c] = s, r, tau
                c += 1
        count[p] = c - start[p]
    start[pairs] = c
    # Voronoi pieces: each interval cut at its crossings, kept where the midpoint is inside.
    va = np.empty((c + pairs, 2))
    vb = np.empty((c + pairs, 2))
    left = np.empty(c + pairs, np.int64)
    right = np.empty(c + pairs, np.int64)
    v = 0
    for p in range(pairs):
        if not lo[p] < hi[p]:
            continue
        cuts = np.sort(cross_s[start[p] : start[p + 1]])
        prev = lo[p]
        for k in range(cuts.size + 1):
            nxt = cuts[k] if k < cuts.size else hi[p]
            if nxt > prev:
                mx = q[p, 0] + 0.5 * (prev + nxt) * w[p, 0]
                my = q[p, 1] + 0.5 * (prev + nxt) * w[p, 1]
                if _inside(mx, my, ra, re):
                    va[v, 0], va[v, 1] = q[p, 0] + prev * w[p, 0], q[p, 1] + prev * w[p, 1]
                    vb[v, 0], vb[v, 1] = q[p, 0] + nxt * w[p, 0], q[p, 1] + nxt * w[p, 1]
                    left[v], right[v] = pi_[p], pj_[p]
                    v += 1
            prev = nxt
    # Region edges: cut at the crossings on them; each piece belongs to its nearest site.
    by_edge = np.argsort(cross_r[:c], kind="mergesort")
    pa = np.empty((c + r_count, 2))
    pb = np.empty((c + r_count, 2))
    owner = np.empty(c + r_count, np.int64)
    e = 0
    k = 0
    for r in range(r_count):
        first = k
        while k < c and cross_r[by_edge[k]] == r:
            k += 1
        taus = np.sort(cross_tau[by_edge[first:k]])
        prev = 0.0
        for m in range(taus.size + 1):
            nxt = taus[m] if m < taus.size else 1.0
            if nxt > prev:
                pa[e, 0], pa[e, 1] = ra[r, 0] + prev * re[r, 0], ra[r, 1] + prev * re[r, 1]
                pb[e, 0], pb[e, 1] = ra[r, 0] + nxt * re[r, 0], ra[r, 1] + nxt * re[r, 1]
                mx, my = 0.5 * (pa[e, 0] + pb[e, 0]), 0.5 * (pa[e, 1] + pb[e, 1])
                best, nearest = np.inf, 0
                for s in range(n):
                    gap = (mx - sites[s, 0]) ** 2 + (my - sites[s, 1]) ** 2
                    if gap < best:
                        best, nearest = gap, s
                owner[e] = nearest
                e += 1
            prev = nxt
    return pa[:e], pb[:e], owner[:e], va[:v], vb[:v], left[:v], right[:v]


@numba.njit(cache=True, nogil=True)
def _inside(x, y, ra, re):
    """Strictly inside the rings (even-odd rule over all their edges): on an edge is outside."""
    inside = False
    for r in range(ra.shape[0]):
        x0, y0 = ra[r, 0], ra[r, 1]
        x1, y1 = x0 + re[r, 0], y0 + re[r, 1]
        cross = (x - x0) * re[r, 1] - (y - y0) * re[r, 0]
        if cross == 0.0 and min(x0, x1) <= x <= max(x0, x1) and min(y0, y1) <= y <= max(y0, y1):
            return False
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * re[r, 0] / re[r, 1]:
            inside = not inside
    return inside


def nearest_site(sites: NDArray[np.float64], points: NDArray[np.float64]) -> NDArray[np.intp]:
    """Index of the nearest site to each point (ties to the lower index)."""
    if sites.shape[0] == 1 or points.shape[0] == 0:
        return np.zeros(points.shape[0], dtype=np.intp)
    if sites.shape[0] * points.shape[0] <= 200_000:
        dx = points[:, None, 0] - sites[None, :, 0]
        dy = points[:, None, 1] - sites[None, :, 1]
        return np.argmin(dx * dx + dy * dy, axis=1)
    return cKDTree(sites).query(points)[1].astype(np.intp)
