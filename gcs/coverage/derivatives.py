"""How the centroids move: the partial time derivative dc/dt and the Jacobian dc_i/dp_j.

Both come from the same boundary segments as the masses and centroids (``gcs.coverage.voronoi``),
by the Leibniz rule for an integral over a moving domain: if the boundary of cell V_i moves with
outward normal velocity v_n, then

    c_i' = (1 / m_i) oint_{dV_i} (x - c_i) phi(x) v_n ds  (+ the density's own motion),

the derivative of c_i = int x phi / int phi with m_i' and (int x phi)' from the same rule. Three
things move a cell's boundary:

- a site: the bisector of sites i and j moves with v_n = ((x - p_i) . p_i' - (x - p_j) . p_j') /
  |p_j - p_i| (outward for cell i), so (Cortes et al. 2004)
      dc_i/dp_j = -1 / (m_i d_ij) int_{edge ij} phi (x - c_i)(x - p_j)^T ds,
      dc_i/dp_i = sum_j 1 / (m_i d_ij) int_{edge ij} phi (x - c_i)(x - p_i)^T ds;
- the region: its boundary moves with the velocity of the flood's outline, linear along each
  edge between the velocities of its vertices;
- the density: phi(x - mu(t)) moving at mu' is the same as every boundary moving at -mu' and
  the centroid carried along at mu', so c_i' = mu' - (1 / m_i) oint (x - c_i) phi (mu' . n) ds.

The last two make the partial derivative dc/dt (what the centroids do if the UAVs stand still);
the first is the Jacobian. Every integrand is a polynomial of degree at most 2 in the arc
length times the Gaussian, so each segment needs only the closed-form moments of t^0, t^1 and
t^2 against the standard normal (erfc, as the masses use).

These are the derivatives of the raw centroid (``CVTResult.raw_centroid``), before a centroid
outside its cell is moved onto the cell; cells with no mass, and coincident points after the
first, get zero rows.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Protocol

import numba
import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from gcs.coverage.density import Gaussian
from gcs.coverage.integrals import _INV_SQRT_2PI, _cdf_difference
from gcs.coverage.voronoi import Tessellation

BoundaryVelocity = Callable[[NDArray[np.float64]], NDArray[np.float64]]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def segment_moment(
    ax: float, ay: float, bx: float, by: float, mean: NDArray[np.float64], sigma: NDArray[np.float64]
) -> tuple[float, float, float, float, float, float, float, float, float, float, float, float]:
    """Closed-form line integrals of phi along the straight segment a -> b (metres, not of zero
    length), relative to the density's mean.

    Along the segment, x - mean = y0 + t ed with t the standard-normal coordinate along its line;
    int_seg phi(x) F(t) ds = k int_tA^tB F(t) g(t) dt, and t0, t1, t2 are those integrals for
    F = 1, t, t^2. Returns k, t0, t1, t2, tA, tB, y0 (x, y), ed (x, y) and the unit normal to the
    right of a -> b (x, y: outward, for a cell on the left). Compiled: the derivatives need it for
    every boundary segment of every cell, each tick.
    """
    ua, va = (ax - mean[0]) / sigma[0], (ay - mean[1]) / sigma[1]  # standard coordinates
    ub, vb = (bx - mean[0]) / sigma[0], (by - mean[1]) / sigma[1]
    length = math.hypot(ub - ua, vb - va)
    dx, dy = (ub - ua) / length, (vb - va) / length  # direction, distance h, along-line tA, tB
    h = ua * dy - va * dx
    ta = ua * dx + va * dy
    tb = ta + length
    edx, edy = dx * sigma[0], dy * sigma[1]  # dx/dt
    speed = math.hypot(edx, edy)
    ga, gb = math.exp(-0.5 * ta * ta) * _INV_SQRT_2PI, math.exp(-0.5 * tb * tb) * _INV_SQRT_2PI
    t0 = _cdf_difference(ta, tb)
    k = speed * math.exp(-0.5 * h * h) * _INV_SQRT_2PI / (sigma[0] * sigma[1])
    y0x, y0y = (ua - ta * dx) * sigma[0], (va - ta * dy) * sigma[1]
    return k, t0, ga - gb, t0 + ta * ga - tb * gb, ta, tb, y0x, y0y, edx, edy, edy / speed, -edx / speed


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _derivatives_kernel(
    edge_a, edge_b, edge_owner, region_pieces, outline_a, outline_b, voronoi_a, voronoi_b, left, right,
    sites, c, mass, mean, sigma, mu_dot, rows,
):  # fmt: skip
    """``centroid_derivatives``' arithmetic (the module docstring's formulas), one segment at a time.
    c: the raw centroids relative to the mean; outline_a, outline_b: the outline's velocity at the
    ends of the region's pieces (the first ``region_pieces`` segments). Returns dc/dt per site (d, 2)
    and dc/dp as COO triplets (rows and columns of the points: 2 * rows[site] + axis)."""
    d = sites.shape[0]
    inv_m = np.zeros(d)
    for i in range(d):
        if mass[i] > 0.0:
            inv_m[i] = 1.0 / mass[i]
    # dc/dt: the region's outline and the density's motion, over every boundary segment.
    moved = np.zeros((d, 2))
    for e in range(edge_a.shape[0]):
        ax, ay, bx, by = edge_a[e, 0], edge_a[e, 1], edge_b[e, 0], edge_b[e, 1]
        if ax == bx and ay == by:
            continue
        k, t0, t1, t2, ta, tb, y0x, y0y, edx, edy, nx, ny = segment_moment(ax, ay, bx, by, mean, sigma)
        vn_a = -(nx * mu_dot[0] + ny * mu_dot[1])  # the boundary's normal velocity at a and at b
        vn_b = vn_a
        if e < region_pieces:
            vn_a += outline_a[e, 0] * nx + outline_a[e, 1] * ny
            vn_b += outline_b[e, 0] * nx + outline_b[e, 1] * ny
        beta = (vn_b - vn_a) / (tb - ta)  # linear along the segment: alpha + beta t
        alpha = vn_a - beta * ta
        # int_seg phi (x - c) (alpha + beta t) ds = k (y (alpha t0 + beta t1) + ed (alpha t1 + beta t2)), y = y0 - c
        o = edge_owner[e]
        w0, w1 = alpha * t0 + beta * t1, alpha * t1 + beta * t2
        moved[o, 0] += k * ((y0x - c[o, 0]) * w0 + edx * w1)
        moved[o, 1] += k * ((y0y - c[o, 1]) * w0 + edy * w1)
    partial = np.zeros((d, 2))
    for i in range(d):
        if mass[i] > 0.0:
            partial[i, 0] = mu_dot[0] + inv_m[i] * moved[i, 0]
            partial[i, 1] = mu_dot[1] + inv_m[i] * moved[i, 1]
    # dc/dp: each Voronoi edge moves with the two sites it separates (Cortes et al. 2004).
    size = 16 * voronoi_a.shape[0]
    out_r, out_c, out_v = np.empty(size, np.int64), np.empty(size, np.int64), np.empty(size)
    count = 0
    for e in range(voronoi_a.shape[0]):
        ax, ay, bx, by = voronoi_a[e, 0], voronoi_a[e, 1], voronoi_b[e, 0], voronoi_b[e, 1]
        if ax == bx and ay == by:
            continue
        k, t0, t1, t2, ta, tb, y0x, y0y, edx, edy, nx, ny = segment_moment(ax, ay, bx, by, mean, sigma)
        i, j = left[e], right[e]
        gap = math.hypot(sites[j, 0] - sites[i, 0], sites[j, 1] - sites[i, 1])
        si, sj = inv_m[i] / gap, inv_m[j] / gap
        for block in range(4):  # dc_i/dp_j, dc_i/dp_i, dc_j/dp_i, dc_j/dp_j
            r, col = (i, j) if block == 0 else (i, i) if block == 1 else (j, i) if block == 2 else (j, j)
            scale = -si if block == 0 else si if block == 1 else -sj if block == 2 else sj
            # int_seg phi (x - c_r)(x - p_col)^T ds, with x - mean = y0 + t ed
            ycx, ycy = y0x - c[r, 0], y0y - c[r, 1]
            yqx, yqy = y0x - (sites[col, 0] - mean[0]), y0y - (sites[col, 1] - mean[1])
            for a_axis in range(2):
                yc, ea = (ycx, edx) if a_axis == 0 else (ycy, edy)
                for b_axis in range(2):
                    yq, eb = (yqx, edx) if b_axis == 0 else (yqy, edy)
                    out_r[count] = 2 * rows[r] + a_axis
                    out_c[count] = 2 * rows[col] + b_axis
                    out_v[count] = scale * k * (yc * yq * t0 + (yc * eb + ea * yq) * t1 + ea * eb * t2)
                    count += 1
    return partial, out_r[:count], out_c[:count], out_v[:count]


@dataclass(frozen=True)
class CentroidDerivatives:
    """dc/dt (n, 2) and dc/dp (2n x 2n, sparse; row 2i + a is c_i's axis a, column 2j + b p_j's).

    ``total(p_dot)`` is the centroids' total time derivative for UAV velocities p_dot. dc/dp's
    non-zeros are ``entries`` (rows, columns, values; repeated places add up), and ``jacobian``
    the matrix, built when first asked for (scipy's constructors cost more than the integrals).
    """

    partial: NDArray[np.float64]
    entries: tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]

    @cached_property
    def jacobian(self) -> sp.csr_matrix:
        n = self.partial.shape[0]
        rows, cols, values = self.entries
        return sp.csr_matrix((values, (rows, cols)), shape=(2 * n, 2 * n))

    def total(self, point_velocity: ArrayLike) -> NDArray[np.float64]:
        p_dot = np.asarray(point_velocity, dtype=float).reshape(-1)
        return self.partial + (self.jacobian @ p_dot).reshape(-1, 2)

    def jacobian_blocks(self) -> NDArray[np.float64]:
        """dc_i/dp_j as a dense (n, n, 2, 2) array (for small fleets and tests)."""
        n = self.partial.shape[0]
        return self.jacobian.toarray().reshape(n, 2, n, 2).transpose(0, 2, 1, 3)


def polygon_velocity(vertices: ArrayLike, velocities: ArrayLike) -> BoundaryVelocity:
    """The velocity of points on a closed polygon whose vertices move: linear along each edge.

    vertices, velocities: (V, 2), the ring without its closing point. A point is given the
    velocity of the nearest point of the nearest edge.
    """
    va = np.asarray(vertices, dtype=float)
    vel = np.asarray(velocities, dtype=float)
    vb, velb = np.roll(va, -1, axis=0), np.roll(vel, -1, axis=0)
    edge = vb - va
    length2 = np.maximum(np.sum(edge * edge, axis=1), 1e-300)

    def velocity(points: NDArray[np.float64]) -> NDArray[np.float64]:
        rel = points[:, None, :] - va[None, :, :]
        tau = np.clip(np.sum(rel * edge[None], axis=2) / length2, 0.0, 1.0)
        gap = rel - tau[..., None] * edge[None]
        nearest = np.argmin(np.sum(gap * gap, axis=2), axis=1)
        t = tau[np.arange(points.shape[0]), nearest][:, None]
        return (1.0 - t) * vel[nearest] + t * velb[nearest]

    return velocity


class Evaluation(Protocol):
    """What the derivatives need of a CVT evaluation (``gcs.coverage.cvt.CVTResult`` has it)."""

    points: NDArray[np.float64]  # (n, 2) the sites
    tessellation: Tessellation | None  # the cells' boundary segments
    mass: NDArray[np.float64]  # (n,) m_i
    raw_centroid: NDArray[np.float64]  # (n, 2) M_i / m_i
    distinct: NDArray[np.intp] | None  # the sites' rows without coincident repeats (None: all)


def centroid_derivatives(
    result: Evaluation,
    density: Gaussian,
    mean_velocity: ArrayLike = (0.0, 0.0),
    boundary_velocity: BoundaryVelocity | None = None,
) -> CentroidDerivatives:
    """dc/dt and dc/dp of a CVT evaluation (module docstring).

    mean_velocity: the density's mean, m/s; boundary_velocity: the region's outline velocity at
    given points of it (e.g. ``polygon_velocity``), None for a region at rest.
    """
    n = result.points.shape[0]
    tess = result.tessellation
    partial = np.zeros((n, 2))
    if tess is None or n == 0:
        none = np.zeros(0, dtype=np.int64)
        return CentroidDerivatives(partial, (none, none, np.zeros(0)))
    rows = result.distinct if result.distinct is not None else np.arange(n)
    region_a, region_b = tess.edge_a[: tess.region_pieces], tess.edge_b[: tess.region_pieces]
    if boundary_velocity is not None and tess.region_pieces:
        both = boundary_velocity(np.concatenate([region_a, region_b]))  # one call for both ends
        outline_a, outline_b = both[: tess.region_pieces], both[tess.region_pieces :]
    else:
        outline_a = outline_b = np.zeros((tess.region_pieces, 2))
    partial_d, out_r, out_c, values = _derivatives_kernel(
        np.ascontiguousarray(tess.edge_a, dtype=np.float64),
        np.ascontiguousarray(tess.edge_b, dtype=np.float64),
        np.ascontiguousarray(tess.edge_owner, dtype=np.int64),
        int(tess.region_pieces),
        np.ascontiguousarray(outline_a, dtype=np.float64).reshape(-1, 2),
        np.ascontiguousarray(outline_b, dtype=np.float64).reshape(-1, 2),
        np.ascontiguousarray(tess.voronoi_a, dtype=np.float64).reshape(-1, 2),
        np.ascontiguousarray(tess.voronoi_b, dtype=np.float64).reshape(-1, 2),
        np.ascontiguousarray(tess.voronoi_left, dtype=np.int64),
        np.ascontiguousarray(tess.voronoi_right, dtype=np.int64),
        np.ascontiguousarray(tess.sites, dtype=np.float64),
        np.ascontiguousarray(result.raw_centroid[rows] - density.mean_array, dtype=np.float64),
        np.ascontiguousarray(result.mass[rows], dtype=np.float64),
        density.mean_array,
        density.sigma_array,
        np.asarray(mean_velocity, dtype=np.float64).reshape(2),
        np.ascontiguousarray(rows, dtype=np.int64),
    )
    partial[rows] = partial_d
    return CentroidDerivatives(partial, (out_r, out_c, values))
