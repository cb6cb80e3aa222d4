"""The coverage step: Voronoi cells clipped to the region, eq. (2), and each cell's mass m_i and
centroid c_i of the density (defined under eq. (4)), from exact boundary integrals.

The cells' boundaries come from ``gcs.coverage.voronoi`` as oriented segments and the integrals
from ``gcs.coverage.integrals``; shapely polygons of the cells are only built when asked for.

Defined results for awkward inputs (never an exception):

- n = 0: empty arrays.
- n = 1: the one cell is the whole region.
- Coincident points: the first of a group gets the cell; the others get an empty cell, mass 0
  and, as their centroid, their own position (the fleet never puts two covering UAVs on one
  spot; this only keeps the maths defined).
- A point whose clipped cell is empty (it is outside the region, beyond its neighbours): mass 0
  and, as its centroid, the nearest point of the region, so that it is drawn back in.
- Non-convex regions: a centroid that falls outside its own cell is replaced by the nearest
  point of the cell (``projected`` marks them), so that every target stays inside the region.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry.base import BaseGeometry

from gcs.coverage.density import Gaussian
from gcs.coverage.derivatives import BoundaryVelocity, CentroidDerivatives, centroid_derivatives
from gcs.coverage.integrals import _moments_kernel, standard_moments
from gcs.coverage.region import polygonal_part
from gcs.coverage.voronoi import (
    ALL_PAIRS_MAX,
    Region,
    Tessellation,
    _small_cells,
    as_geometry,
    inside_rings,
    nearest_site,
    region_rings,
    tessellate,
)

_EMPTY = shapely.Polygon()
_NO_EDGES = np.zeros((0, 2))


class CVTResult:
    """One evaluation of the tessellation for n points (same order as the input points)."""

    def __init__(
        self,
        points: NDArray[np.float64],
        region: Region,
        tessellation: Tessellation | None,
        mass: NDArray[np.float64],
        centroid: NDArray[np.float64],
        projected: NDArray[np.bool_],
        second_moment: NDArray[np.float64],
        raw_centroid: NDArray[np.float64],
        density: Gaussian | None = None,
        distinct: NDArray[np.intp] | None = None,
    ) -> None:
        self.points = points
        self.region = region
        self.tessellation = tessellation
        """The cells' oriented boundary segments and the Voronoi edges inside the region."""
        self.mass = mass
        """(n,) m_i: the density's integral over each cell."""
        self.centroid = centroid
        """(n, 2) c_i: the density's centroid in each cell, moved into the cell if it fell outside."""
        self.projected = projected
        """(n,) True where the raw centroid lay outside its cell and was moved to the cell's edge."""
        self.second_moment = second_moment
        """(n, 2) int over the cell of (x - c_x)^2 phi and (y - c_y)^2 phi, about the raw centroid."""
        self.raw_centroid = raw_centroid
        """(n, 2) the centroid before any projection into the cell."""
        self.density = density
        self.distinct = distinct
        """Rows of the points the tessellation's sites are (None: all points are distinct)."""
        self._cells: NDArray[np.object_] | None = None

    @property
    def cells(self) -> NDArray[np.object_]:
        """(n,) shapely geometries: each Voronoi cell clipped to the region (possibly empty).

        Built on first use (with GEOS): the integrals do not need polygons.
        """
        if self._cells is None:
            self._cells = polygon_cells(self.points, as_geometry(self.region))
        return self._cells

    def derivatives(
        self, mean_velocity: ArrayLike = (0.0, 0.0), boundary_velocity: BoundaryVelocity | None = None
    ) -> CentroidDerivatives:
        """dc/dt (the region's and the density's motion) and dc/dp, from the same boundary
        integrals (``gcs.coverage.derivatives``). ``total(p_dot)`` of the result is c_dot.

        mean_velocity: the density's mean, m/s; boundary_velocity: the region outline's velocity
        at points of it (``polygon_velocity(vertices, vertex_velocities)``), None if at rest.
        """
        if self.density is None:
            raise ValueError("this result was built without its density")
        return centroid_derivatives(self, self.density, mean_velocity, boundary_velocity)

    def locational_cost(self) -> float:
        """H(p) = sum_i int_{V_i} |x - p_i|^2 phi dx, the locational cost under eq. (3).

        By the parallel-axis rule: int |x - p|^2 phi = int |x - c|^2 phi + m |c - p|^2.
        """
        return locational_cost(self.second_moment, self.mass, self.raw_centroid, self.points)


@numba.njit(cache=True, nogil=True)
def locational_cost(
    second_moment: NDArray[np.float64],
    mass: NDArray[np.float64],
    centroid: NDArray[np.float64],
    points: NDArray[np.float64],
) -> float:
    """H(p) = sum_i int_{V_i} |x - p_i|^2 phi dx (under eq. (3)), from each cell's second moments
    about its centroid c_i (n, 2), mass m_i and c_i: int |x - p|^2 phi = int |x - c|^2 phi + m |c - p|^2."""
    total = 0.0
    for i in range(points.shape[0]):
        dx, dy = centroid[i, 0] - points[i, 0], centroid[i, 1] - points[i, 1]
        total += second_moment[i, 0] + second_moment[i, 1] + mass[i] * (dx * dx + dy * dy)
    return total


@numba.njit(cache=True, nogil=True)
def _centroids(
    mass: NDArray[np.float64],
    first: NDArray[np.float64],
    second: NDArray[np.float64],
    mean: NDArray[np.float64],
    sigma: NDArray[np.float64],
    sites: NDArray[np.float64],
    test_own: bool,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_]]:
    """From the cells' standard moments (``gcs.coverage.integrals``): m_i (negative rounding
    clipped to 0), c_i (a cell with no mass: its site), the second moments about c_i (n, 2), whether
    each cell has mass, and (``test_own``, else all True) whether its own site is the nearest to
    c_i, ties to the lower index as ``nearest_site``. Compiled: a dozen numpy calls on a few cells
    each tick."""
    d = sites.shape[0]
    m = np.empty(d)
    c = np.empty((d, 2))
    about = np.empty((d, 2))
    has_mass = mass > 0.0
    own = np.empty(d, np.bool_)
    for i in range(d):
        m[i] = mass[i] if has_mass[i] else 0.0
        safe = m[i] if has_mass[i] else 1.0
        for axis in range(2):
            mean_u = first[i, axis] / safe
            var_u = max(second[i, 2 * axis] / safe - mean_u * mean_u, 0.0)
            c[i, axis] = mean[axis] + sigma[axis] * mean_u if has_mass[i] else sites[i, axis]
            about[i, axis] = (m[i] * sigma[axis] * sigma[axis]) * var_u
    for i in range(d):
        dx, dy = c[i, 0] - sites[i, 0], c[i, 1] - sites[i, 1]
        mine = dx * dx + dy * dy
        own[i] = True
        for j in range(d if test_own else 0):
            if j != i:
                gx, gy = c[i, 0] - sites[j, 0], c[i, 1] - sites[j, 1]
                theirs = gx * gx + gy * gy
                if theirs < mine or (theirs == mine and j < i):
                    own[i] = False
                    break
    return m, c, about, has_mass, own


@numba.njit(cache=True, nogil=True)
def _small_cvt(sites, ra, rb, mean, sigma):  # fmt: skip
    """cvt's arithmetic for a few distinct ``sites`` (at most PAIRWISE_NEAREST_MAX) in a region of
    rings ``ra`` -> ``rb``, one compiled pass: the clipped cells (``gcs.coverage.voronoi``), their
    standard moments (each Voronoi edge once, then the region's pieces;
    ``gcs.coverage.integrals``), the centroids (``_centroids``), and which raw centroids are to be
    projected into their cells: those with mass not in the region (even-odd over the rings, as
    the tessellation's own test) or nearer another site. Returns the Tessellation's arrays, then
    the masses, the raw centroids, the second moments, which cells have mass, the centroids (the
    raw ones, a copy, for cvt to finish), which are projected, and whether any cell is empty and
    any centroid projected. At the paper's n = 8 the numpy glue between these steps was a third
    of the step."""
    edge_a, edge_b, owner, va, vb, v_left, v_right, pieces = _small_cells(sites, ra, rb)
    shared = pieces + va.shape[0]
    a, b = np.empty((shared, 2)), np.empty((shared, 2))
    right = np.full(shared, -1, np.int64)
    for e in range(shared):
        for axis in range(2):  # standard coordinates u = (x - mean) / sigma
            a[e, axis] = (edge_a[e, axis] - mean[axis]) / sigma[axis]
            b[e, axis] = (edge_b[e, axis] - mean[axis]) / sigma[axis]
        if e >= pieces:
            right[e] = v_right[e - pieces]
    mass, first, second = _moments_kernel(a, b, owner[:shared].copy(), right, sites.shape[0])
    m, raw, about, has_mass, own = _centroids(mass, first, second, mean, sigma, sites, True)
    inside = inside_rings(raw, ra, rb)
    centroid = raw.copy()
    projected = np.empty(m.shape[0], np.bool_)
    any_empty = any_projected = False
    for i in range(m.shape[0]):
        projected[i] = has_mass[i] and not (inside[i] and own[i])
        any_empty |= not has_mass[i]
        any_projected |= projected[i]
    cells = (edge_a, edge_b, owner, va, vb, v_left, v_right, pieces)
    return cells, m, raw, about, has_mass, centroid, projected, any_empty, any_projected


@numba.njit(cache=True, nogil=True)
def _finite_and_coincident(pts: NDArray[np.float64]) -> tuple[bool, bool]:
    """Whether the points are all finite, and whether two are at exactly the same place (all
    pairs: for a few dozen points), in one pass."""
    for i in range(pts.shape[0]):
        if not (math.isfinite(pts[i, 0]) and math.isfinite(pts[i, 1])):
            return False, False
    return True, _any_coincident(pts)


@numba.njit(cache=True, nogil=True)
def _any_coincident(pts: NDArray[np.float64]) -> bool:
    """Whether two of the points are at exactly the same place (all pairs: for a few dozen points)."""
    for i in range(pts.shape[0]):
        for j in range(i + 1, pts.shape[0]):
            if pts[i, 0] == pts[j, 0] and pts[i, 1] == pts[j, 1]:
                return True
    return False


# Up to this many points, coincidence and the nearest site are tested on all pairs (compiled);
# beyond, by sorting and by a k-d tree.
PAIRWISE_DUPLICATES_MAX = PAIRWISE_NEAREST_MAX = 64


def as_points(points: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(points, dtype=np.float64)
    if arr.size == 0:
        return arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"points must have shape (n, 2), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("points must be finite")
    return arr


def _draw_into_region(
    centroid: NDArray[np.float64], sites: NDArray[np.float64], has_mass: NDArray[np.bool_], region: Region
) -> None:
    """A point outside the region with no share of it (no mass): its centroid, in place, is the
    nearest point of the region, so that it is drawn back in."""
    empty_cell = ~has_mass
    with np.errstate(divide="ignore", invalid="ignore"):
        nearest = shapely.shortest_line(shapely.points(sites[empty_cell]), as_geometry(region))
    centroid[empty_cell] = shapely.get_coordinates(nearest)[1::2]


def _duplicate_groups(pts: NDArray[np.float64]) -> NDArray[np.intp] | None:
    """For each point, the index of the first point at the same place; None if all are distinct."""
    if pts.shape[0] <= PAIRWISE_DUPLICATES_MAX and not _any_coincident(pts):
        return None
    sorted_pts = pts[np.lexsort((pts[:, 1], pts[:, 0]))]
    same = (sorted_pts[1:, 0] == sorted_pts[:-1, 0]) & (sorted_pts[1:, 1] == sorted_pts[:-1, 1])
    if not same.any():
        return None
    _, group = np.unique(pts, axis=0, return_inverse=True)
    group = group.reshape(-1)
    first_of_group = np.full(group.max() + 1, pts.shape[0])
    np.minimum.at(first_of_group, group, np.arange(pts.shape[0]))
    return first_of_group[group]


def polygon_cells(points: NDArray[np.float64], region: BaseGeometry) -> NDArray[np.object_]:
    """Voronoi cells of the points, eq. (2), clipped to the region, as shapely polygons.

    In input order; coincident points after the first of their group get an empty cell.
    """
    region = polygonal_part(region)  # GEOS's overlay misbehaves on degenerate slivers
    n = points.shape[0]
    first = _duplicate_groups(points) if n else None
    if first is not None:
        distinct = np.flatnonzero(first == np.arange(n))
        out = np.full(n, _EMPTY, dtype=object)
        out[distinct] = polygon_cells(points[distinct], region)
        return out
    if n <= 1:
        return np.array([region] * n, dtype=object)
    xmin, ymin, xmax, ymax = region.bounds
    xmin, ymin = min(xmin, points[:, 0].min()), min(ymin, points[:, 1].min())
    xmax, ymax = max(xmax, points[:, 0].max()), max(ymax, points[:, 1].max())
    pad = max(xmax - xmin, ymax - ymin, 1.0)
    frame = shapely.box(xmin - pad, ymin - pad, xmax + pad, ymax + pad)
    diagram = shapely.voronoi_polygons(shapely.multipoints(points), extend_to=frame, ordered=True)
    cells = shapely.get_parts(diagram)
    if cells.size != n:  # GEOS merged nearly coincident points: match cells to points by position
        owner = shapely.STRtree(cells).query_nearest(shapely.points(points), all_matches=False)[1]
        cells = cells[owner]
    return shapely.intersection(cells, region)


def _scatter(values: NDArray[Any], rows: NDArray[np.intp], n: int, fill: Any) -> NDArray[Any]:
    """An n-row array holding ``values`` at ``rows`` and ``fill`` (a scalar or an n-row array) elsewhere."""
    out = (
        np.array(fill, dtype=values.dtype)
        if np.ndim(fill)
        else np.full((n, *values.shape[1:]), fill, dtype=values.dtype)
    )
    out[rows] = values
    return out


def _nearest_on_cells(tess: Tessellation, cells: NDArray[np.intp], points: NDArray[np.float64]) -> NDArray[np.float64]:
    """The nearest point to each of ``points`` on the boundary segments of its cell in ``cells``."""
    slot = np.full(tess.sites.shape[0], -1)
    slot[cells] = np.arange(cells.size)
    mine = np.flatnonzero(slot[tess.edge_owner] >= 0)
    which = slot[tess.edge_owner[mine]]
    a, b, p = tess.edge_a[mine], tess.edge_b[mine], points[which]
    ab = b - a
    length2 = np.sum(ab * ab, axis=1)
    t = np.clip(np.sum((p - a) * ab, axis=1) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    near = a + t[:, None] * ab
    gap = np.sum((near - p) ** 2, axis=1)
    order = np.lexsort((gap, which))  # per cell, the nearest segment first
    first = order[np.flatnonzero(np.r_[True, which[order][1:] != which[order][:-1]])]
    out = points.copy()
    out[which[first]] = near[first]
    return out


def cvt(points: ArrayLike, region: Region, density: Gaussian) -> CVTResult:
    """Voronoi cells of ``points`` clipped to ``region``, their masses and centroids of ``density``.

    points: (n, 2) metres; region: shapely Polygon or MultiPolygon (non-convex, holes allowed), or
    an ``Outline`` of one (its polygon is built only if a fallback below needs it);
    density: the normalised Gaussian of eq. (17). See the module docstring for the defined
    results on degenerate inputs.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim == 2 and pts.shape[1] == 2 and 0 < pts.shape[0] <= PAIRWISE_DUPLICATES_MAX:
        finite, coincident = _finite_and_coincident(pts)  # as_points's check and the duplicates', at once
        if not finite:
            raise ValueError("points must be finite")
        first = _duplicate_groups(pts) if coincident else None
    else:
        pts = as_points(pts)
        first = _duplicate_groups(pts)
    n = pts.shape[0]
    if n == 0:
        empty = np.zeros((0, 2))
        return CVTResult(pts, region, None, np.zeros(0), empty, np.zeros(0, bool), empty, empty, density)

    distinct = None if first is None else np.flatnonzero(first == np.arange(n))
    sites = pts if distinct is None else pts[distinct]
    d = sites.shape[0]
    ra, rb = region_rings(region) if d <= ALL_PAIRS_MAX else (_NO_EDGES, _NO_EDGES)
    if ra.shape[0]:  # a small fleet: cells, moments, centroids and which to project, one compiled pass
        cells, m, raw, second, has_mass, centroid, projected, any_empty, any_projected = _small_cvt(
            np.ascontiguousarray(sites, dtype=np.float64),
            np.ascontiguousarray(ra),
            np.ascontiguousarray(rb),
            density.mean_array,
            density.sigma_array,
        )
        tess = Tessellation(sites, *cells)
        if any_empty:
            _draw_into_region(centroid, sites, has_mass, region)
    else:
        tess = tessellate(sites, region)
        # Each Voronoi edge once, for the cells on both its sides; then the region's own pieces.
        shared = tess.region_pieces + tess.voronoi_a.shape[0]
        right = np.concatenate([np.full(tess.region_pieces, -1), tess.voronoi_right])
        moments = standard_moments(
            density.standardize(tess.edge_a[:shared]),
            density.standardize(tess.edge_b[:shared]),
            tess.edge_owner[:shared],
            d,
            right,
        )
        m, raw, second, has_mass, own = _centroids(
            moments.mass,
            moments.first,
            moments.second,
            density.mean_array,
            density.sigma_array,
            sites,
            d <= PAIRWISE_NEAREST_MAX,
        )
        centroid = raw.copy()
        if not has_mass.all():
            _draw_into_region(centroid, sites, has_mass, region)
        # A centroid lies in its own cell when it is in the region and its own point is the nearest.
        in_region = shapely.contains_xy(as_geometry(region), centroid[:, 0], centroid[:, 1])
        if d > PAIRWISE_NEAREST_MAX:
            own = nearest_site(sites, raw) == np.arange(d)  # (a cell without mass is never projected)
        projected = has_mass & ~(in_region & own)
        any_projected = projected.any()

    if any_projected:  # onto the nearest point of the cell: of its boundary, since it is outside
        centroid[projected] = _nearest_on_cells(tess, np.flatnonzero(projected), centroid[projected])

    if distinct is not None:  # coincident points after the first get nothing (module docstring)
        m, second, projected = (
            _scatter(m, distinct, n, 0.0),
            _scatter(second, distinct, n, 0.0),
            _scatter(projected, distinct, n, False),
        )
        raw, centroid = _scatter(raw, distinct, n, pts), _scatter(centroid, distinct, n, pts)
    result = CVTResult(pts, region, tess, m, centroid, projected, second, raw, density, distinct)
    return result
