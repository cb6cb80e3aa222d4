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

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from gcs.coverage.density import Gaussian
from gcs.coverage.integrals import edge_geometry, normal_cdf_difference, normal_pdf

if TYPE_CHECKING:
    from gcs.coverage.cvt import CVTResult

BoundaryVelocity = Callable[[NDArray[np.float64]], NDArray[np.float64]]


@dataclass(frozen=True)
class SegmentMoments:
    """Closed-form line integrals of phi along straight segments, in metres relative to the mean.

    Along a segment, x - mean = y0 + t ed with t the standard-normal coordinate along its line;
    int_seg phi(x) F(t) ds = k int_tA^tB F(t) g(t) dt, and t0, t1, t2 are those integrals for
    F = 1, t, t^2. ``normal`` is the unit normal to the right of a -> b (outward, for a cell on
    the left).
    """

    k: NDArray[np.float64]
    t0: NDArray[np.float64]
    t1: NDArray[np.float64]
    t2: NDArray[np.float64]
    ta: NDArray[np.float64]
    tb: NDArray[np.float64]
    y0: NDArray[np.float64]
    ed: NDArray[np.float64]
    normal: NDArray[np.float64]

    def weighted(
        self, origin: NDArray[np.float64], alpha: NDArray[np.float64], beta: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """int_seg phi (x - origin) (alpha + beta t) ds, (S, 2); origin relative to the mean."""
        y = self.y0 - origin
        w0 = alpha * self.t0 + beta * self.t1
        w1 = alpha * self.t1 + beta * self.t2
        return self.k[:, None] * (y * w0[:, None] + self.ed * w1[:, None])

    def outer(self, c: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.float64]:
        """int_seg phi (x - c)(x - q)^T ds, (S, 2, 2); c and q relative to the mean."""
        yc, yq, ed = self.y0 - c, self.y0 - q, self.ed
        out = yc[:, :, None] * yq[:, None, :] * self.t0[:, None, None]
        out += (yc[:, :, None] * ed[:, None, :] + ed[:, :, None] * yq[:, None, :]) * self.t1[:, None, None]
        out += ed[:, :, None] * ed[:, None, :] * self.t2[:, None, None]
        return self.k[:, None, None] * out


def segment_moments(a: NDArray[np.float64], b: NDArray[np.float64], density: Gaussian) -> SegmentMoments:
    """The moments of phi along segments a -> b (metres, none of zero length)."""
    sigma = density.sigma_array
    d, h, ta, tb = edge_geometry(density.standardize(a), density.standardize(b))
    ed = d * sigma  # dx/dt
    speed = np.hypot(ed[:, 0], ed[:, 1])
    foot = density.standardize(a) - ta[:, None] * d
    ga, gb = normal_pdf(ta), normal_pdf(tb)
    t0 = normal_cdf_difference(ta, tb)
    unit = ed / speed[:, None]
    return SegmentMoments(
        k=speed * normal_pdf(h) / (sigma[0] * sigma[1]),
        t0=t0,
        t1=ga - gb,
        t2=t0 + ta * ga - tb * gb,
        ta=ta,
        tb=tb,
        y0=foot * sigma,
        ed=ed,
        normal=np.stack([unit[:, 1], -unit[:, 0]], axis=1),
    )


@dataclass(frozen=True)
class CentroidDerivatives:
    """dc/dt (n, 2) and dc/dp (2n x 2n, sparse; row 2i + a is c_i's axis a, column 2j + b p_j's).

    ``total(p_dot)`` is the centroids' total time derivative for UAV velocities p_dot.
    """

    partial: NDArray[np.float64]
    jacobian: sp.csr_matrix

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


def centroid_derivatives(
    result: CVTResult,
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
        return CentroidDerivatives(partial, sp.csr_matrix((2 * n, 2 * n)))
    rows = result.distinct if result.distinct is not None else np.arange(n)
    d = tess.sites.shape[0]
    mass = result.mass[rows]
    inv_m = np.divide(1.0, mass, out=np.zeros(d), where=mass > 0)
    mean = density.mean_array
    c = result.raw_centroid[rows] - mean
    p = tess.sites - mean
    mu_dot = np.asarray(mean_velocity, dtype=float).reshape(2)

    # dc/dt: the region's outline and the density's motion, over every boundary segment.
    keep = np.any(tess.edge_a != tess.edge_b, axis=1)
    on_region = np.arange(keep.size) < tess.region_pieces
    a, b, owner, on_region = tess.edge_a[keep], tess.edge_b[keep], tess.edge_owner[keep], on_region[keep]
    seg = segment_moments(a, b, density)
    vn_a = np.full(a.shape[0], -(seg.normal @ mu_dot))
    vn_b = vn_a.copy()
    if boundary_velocity is not None and on_region.any():
        vn_a[on_region] += np.sum(boundary_velocity(a[on_region]) * seg.normal[on_region], axis=1)
        vn_b[on_region] += np.sum(boundary_velocity(b[on_region]) * seg.normal[on_region], axis=1)
    beta = (vn_b - vn_a) / (seg.tb - seg.ta)
    alpha = vn_a - beta * seg.ta
    flux = seg.weighted(c[owner], alpha, beta)
    moved = np.stack([np.bincount(owner, weights=flux[:, k], minlength=d) for k in (0, 1)], axis=1)
    partial_d = np.where(mass[:, None] > 0, mu_dot + inv_m[:, None] * moved, 0.0)

    # dc/dp: each Voronoi edge moves with the two sites it separates.
    vkeep = np.any(tess.voronoi_a != tess.voronoi_b, axis=1)
    i, j = tess.voronoi_left[vkeep], tess.voronoi_right[vkeep]
    vseg = segment_moments(tess.voronoi_a[vkeep], tess.voronoi_b[vkeep], density)
    gap = np.hypot(*(tess.sites[j] - tess.sites[i]).T)
    si, sj = inv_m[i] / gap, inv_m[j] / gap
    blocks = [
        (i, j, -si[:, None, None] * vseg.outer(c[i], p[j])),
        (i, i, si[:, None, None] * vseg.outer(c[i], p[i])),
        (j, i, -sj[:, None, None] * vseg.outer(c[j], p[i])),
        (j, j, sj[:, None, None] * vseg.outer(c[j], p[j])),
    ]
    out_rows, out_cols, values = [], [], []
    for r, col, block in blocks:
        for ax in (0, 1):
            for bx in (0, 1):
                out_rows.append(2 * rows[r] + ax)
                out_cols.append(2 * rows[col] + bx)
                values.append(block[:, ax, bx])
    jacobian = sp.coo_matrix(
        (np.concatenate(values), (np.concatenate(out_rows), np.concatenate(out_cols))), shape=(2 * n, 2 * n)
    ).tocsr()
    partial[rows] = partial_d
    return CentroidDerivatives(partial, jacobian)
