"""Exact integrals of a Gaussian over polygons, by Green's theorem on the polygons' edges.

Everything here works in the density's standard coordinates u = (x - mean) / sigma, where the
density is g(u) g(v) with g the standard normal pdf. Each edge A -> B of a ring is described by

    d  = (B - A) / |B - A|        its direction
    h  = cross(A, d)              signed distance of its line from the mean (> 0: mean on the left)
    t  = (point) . d              the coordinate along the line, from tA = A.d to tB = B.d
    f  = A - tA d                 the foot of the perpendicular from the mean

so that along the edge u^2 + v^2 = h^2 + t^2. Rings must be oriented (exteriors
counter-clockwise, holes clockwise).

First and second moments have closed forms (erf/erfc): with the standard-normal cdf Phi,

    int_edge g(u) g(v) dt = g(h) [Phi(tB) - Phi(tA)]

and the moments follow from Green's theorem, e.g. int int u g g = oint -g g dv. The mass has no
elementary edge integral, so it is written as the flux of the radial field
F = (u, v) (1 - exp(-r^2/2)) / (2 pi r^2), whose divergence is the density:

    m = sum_edges h / (2 pi) int_tA^tB (1 - exp(-(h^2 + t^2)/2)) / (h^2 + t^2) dt.

That integrand is smooth (it is 1/2 at the mean), so Gauss-Legendre on pieces at most
``PIECE_LENGTH`` standard deviations long integrates it to rounding error. Far from the mean
(r >= ``NEAR_RADIUS``) the constant part is split off and integrated exactly (it is the angle the
edge subtends, /2 pi); a cell with no piece near the mean then gets the exact integer winding
number, so that far, light cells keep their relative accuracy instead of cancelling O(1) terms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

# Gauss-Legendre pieces: at most this long (in sigma), with this many nodes. The far integrand
# exp(-r^2/2)/r^2 has poles at t = +-i h with |h| >= NEAR_RADIUS, so pieces of length 1 converge
# like (2 * 2 * NEAR_RADIUS)^(-2 * NODES): below 1e-16 relative for these values.
PIECE_LENGTH = 1.0
NODES = 10
NEAR_RADIUS = 2.0

_GL_X, _GL_W = np.polynomial.legendre.leggauss(NODES)
_SQRT2 = math.sqrt(2.0)
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)


@dataclass(frozen=True)
class StandardMoments:
    """Per-cell moments of the standard normal g(u) g(v).

    mass (n,), first (n, 2) = [int u, int v], second (n, 3) = [int u^2, int u v, int v^2].
    """

    mass: NDArray[np.float64]
    first: NDArray[np.float64]
    second: NDArray[np.float64]


def normal_cdf_difference(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Phi(b) - Phi(a) for a <= b, elementwise, without cancellation in the tails (``_cdf_difference``)."""
    return _cdf_differences(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))


def standard_moments(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    owner: NDArray[np.intp],
    n: int,
    right: NDArray[np.intp] | None = None,
) -> StandardMoments:
    """Moments of g(u) g(v) over n cells, given their oriented ring edges A -> B.

    a, b: (E, 2) edge endpoints in standard coordinates; owner: (E,) index of the cell each
    edge belongs to (on its left). right: (E,) the cell on the right of an edge shared by two
    (-1 if none): it gets the edge's integrals with the opposite sign, so each shared edge is
    integrated once. Cells with no edges get zeros.
    """
    a = np.ascontiguousarray(a, dtype=np.float64)
    b = np.ascontiguousarray(b, dtype=np.float64)
    owner = np.ascontiguousarray(owner, dtype=np.int64)
    right = np.full(owner.size, -1, dtype=np.int64) if right is None else np.ascontiguousarray(right, dtype=np.int64)
    mass, first, second = _moments_kernel(a, b, owner, right, n)
    return StandardMoments(mass, first, second)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _cdf_difference(a: float, b: float) -> float:
    """Phi(b) - Phi(a) for a <= b, without cancellation in the tails.

    Intervals lying mostly left of the mean are mirrored (Phi(b) - Phi(a) = Phi(-a) - Phi(-b)),
    so that a + b >= 0; then 0.5 (erfc(a / sqrt 2) - erfc(b / sqrt 2)) is a difference of upper
    tails (a >= 0) or of two numbers on either side of 1 (a < 0 < b): neither cancels.
    """
    if a + b < 0.0:
        a, b = -b, -a
    return 0.5 * (math.erfc(a / _SQRT2) - math.erfc(b / _SQRT2))


@numba.vectorize(cache=True)
def _cdf_differences(a, b):
    return _cdf_difference(a, b)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _moments_kernel(a, b, owner, right, n):
    """standard_moments' arithmetic, one edge at a time (the module docstring's formulas), compiled:
    at the paper's n = 8 a cell's edges are a few dozen, where numpy's per-call cost dominates."""
    sums = np.zeros((n, 8))  # per cell: int u, int v, u^2, uv, v^2 line terms; smooth mass, far angle, near pieces
    terms = np.zeros(8)
    for e in range(a.shape[0]):
        ax, ay, bx, by = a[e, 0], a[e, 1], b[e, 0], b[e, 1]
        if ax == bx and ay == by:
            continue
        length = math.hypot(bx - ax, by - ay)
        dx, dy = (bx - ax) / length, (by - ay) / length
        h = ax * dy - ay * dx
        ta = ax * dx + ay * dy
        tb = ta + length
        # The mass: the radial-flux form on Gauss-Legendre pieces, far pieces' constant part exact.
        pieces = max(1, math.ceil(length / PIECE_LENGTH))
        step = length / pieces
        half = 0.5 * step
        smooth = angle = near_count = 0.0
        for k in range(pieces):
            t0 = ta + k * step
            t1 = t0 + step
            closest = min(max(0.0, t0), t1)
            near = h * h + closest * closest < NEAR_RADIUS * NEAR_RADIUS
            piece = 0.0
            for node in range(NODES):
                t = t0 + half + half * _GL_X[node]
                r2 = h * h + t * t + 1e-300  # + tiny: a node exactly on the mean gives the limit 1/2
                value = -math.expm1(-0.5 * r2) if near else -math.exp(-0.5 * r2)
                piece += _GL_W[node] * value / r2
            smooth += piece * half * h * (0.5 / math.pi)
            if near:
                near_count += 1.0
            else:
                angle += math.atan2(step * h, h * h + t0 * t1)  # = atan(t1/h) - atan(t0/h)
        gh = math.exp(-0.5 * h * h) * _INV_SQRT_2PI
        line = gh * _cdf_difference(ta, tb)  # int_edge g(u) g(v) dt
        line_t = gh * (math.exp(-0.5 * ta * ta) - math.exp(-0.5 * tb * tb)) * _INV_SQRT_2PI  # int t g g dt
        fx, fy = ax - ta * dx, ay - ta * dy  # the foot of the perpendicular from the mean
        line_u, line_v = fx * line + dx * line_t, fy * line + dy * line_t
        # Green's theorem: int u = oint -g g dv, int v = oint g g du, int u^2 = m + oint -u g g dv,
        # int u v = oint -v g g dv, int v^2 = m + oint v g g du.
        terms[0], terms[1], terms[2], terms[3], terms[4] = (
            -dy * line,
            dx * line,
            -dy * line_u,
            -dy * line_v,
            dx * line_v,
        )
        terms[5], terms[6], terms[7] = smooth, angle, near_count
        i, j = owner[e], right[e]
        for c in range(8):
            sums[i, c] += terms[c]
        if j >= 0:  # the cell on the right: the edge runs the other way (its near count adds)
            for c in range(7):
                sums[j, c] -= terms[c]
            sums[j, 7] += terms[7]
    mass = np.empty(n)
    first = np.empty((n, 2))
    second = np.empty((n, 3))
    for i in range(n):
        winding = sums[i, 6] * (0.5 / math.pi)
        # With no near piece the cell's far angles add up to an exact winding number.
        mass[i] = sums[i, 5] + (winding if sums[i, 7] > 0 else np.rint(winding))
        first[i, 0], first[i, 1] = sums[i, 0], sums[i, 1]
        second[i, 0], second[i, 1], second[i, 2] = sums[i, 2] + mass[i], sums[i, 3], sums[i, 4] + mass[i]
    return mass, first, second
