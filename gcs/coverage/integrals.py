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

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import erfc

# Gauss-Legendre pieces: at most this long (in sigma), with this many nodes. The far integrand
# exp(-r^2/2)/r^2 has poles at t = +-i h with |h| >= NEAR_RADIUS, so pieces of length 1 converge
# like (2 * 2 * NEAR_RADIUS)^(-2 * NODES): below 1e-16 relative for these values.
PIECE_LENGTH = 1.0
NODES = 10
NEAR_RADIUS = 2.0

_GL_X, _GL_W = np.polynomial.legendre.leggauss(NODES)
_SQRT2 = np.sqrt(2.0)
_INV_SQRT_2PI = 1.0 / np.sqrt(2.0 * np.pi)


@dataclass(frozen=True)
class StandardMoments:
    """Per-cell moments of the standard normal g(u) g(v).

    mass (n,), first (n, 2) = [int u, int v], second (n, 3) = [int u^2, int u v, int v^2].
    """

    mass: NDArray[np.float64]
    first: NDArray[np.float64]
    second: NDArray[np.float64]


def normal_pdf(t: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.exp(-0.5 * t * t) * _INV_SQRT_2PI


def normal_cdf_difference(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Phi(b) - Phi(a) for a <= b, without cancellation in the tails.

    Intervals lying mostly left of the mean are mirrored (Phi(b) - Phi(a) = Phi(-a) - Phi(-b)),
    so that a + b >= 0; then 0.5 (erfc(a / sqrt 2) - erfc(b / sqrt 2)) is a difference of upper
    tails (a >= 0) or of two numbers on either side of 1 (a < 0 < b): neither cancels.
    """
    mirror = a + b < 0.0
    lo = np.where(mirror, -b, a)
    hi = np.where(mirror, -a, b)
    return 0.5 * (erfc(lo / _SQRT2) - erfc(hi / _SQRT2))


def edge_geometry(
    a: NDArray[np.float64], b: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Direction d, signed distance h, and along-line coordinates tA, tB of edges A -> B."""
    ab = b - a
    length = np.hypot(ab[:, 0], ab[:, 1])
    d = ab / length[:, None]
    h = a[:, 0] * d[:, 1] - a[:, 1] * d[:, 0]
    ta = a[:, 0] * d[:, 0] + a[:, 1] * d[:, 1]
    return d, h, ta, ta + length


def _mass_terms(h: NDArray[np.float64], ta: NDArray[np.float64], tb: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per edge, the radial-flux form's pieces (module docstring): (E, 3) columns [the smooth
    integral, the angle subtended by its far pieces, how many of its pieces are near]."""
    length = tb - ta
    pieces = np.ceil(length * (1.0 / PIECE_LENGTH)).astype(np.intp)
    np.maximum(pieces, 1, out=pieces)
    split = pieces.size != int(pieces.sum())
    if not split:  # every edge is one piece (small cells): no bookkeeping
        t0, step, hp = ta, length, h
    else:
        edge_of_piece = np.repeat(np.arange(h.size), pieces)
        first = np.cumsum(pieces) - pieces
        k = np.arange(edge_of_piece.size) - first[edge_of_piece]
        step = (length / pieces)[edge_of_piece]
        t0 = ta[edge_of_piece] + k * step
        hp = h[edge_of_piece]
    t1 = t0 + step
    # A piece is near when it passes within NEAR_RADIUS of the mean: then the smooth form.
    closest = np.minimum(np.maximum(0.0, t0), t1)
    near = hp * hp + closest * closest < NEAR_RADIUS * NEAR_RADIUS

    half = 0.5 * step
    t = (t0 + half)[:, None] + half[:, None] * _GL_X
    r2 = hp[:, None] ** 2 + t * t + 1e-300  # + tiny: a node exactly on the mean gives the limit 1/2
    half_r2 = -0.5 * r2
    integrand = np.where(near[:, None], -np.expm1(half_r2), -np.exp(half_r2)) / r2
    piece_integral = (integrand @ _GL_W) * half * hp * (0.5 / np.pi)

    # The constant part of far pieces, done exactly: int h dt / (h^2 + t^2) = atan(t / h), the
    # angle the piece subtends at the mean (a far piece never contains the mean, so no branch
    # cut is crossed). arctan2 keeps h = 0 (a far piece on a line through the mean) at 0.
    angle = np.arctan2(step * hp, hp * hp + t0 * t1) * ~near  # = atan(t1/h) - atan(t0/h)
    terms = np.stack([piece_integral, angle, near], axis=1)
    return np.add.reduceat(terms, first, axis=0) if split else terms


def _cell_mass(integral: NDArray[np.float64], angle: NDArray[np.float64], near: NDArray[np.float64]):
    """A cell's mass from its edges' sums: with no near piece, the winding number is exact."""
    winding = angle * (0.5 / np.pi)
    return integral + np.where(near > 0, winding, np.rint(winding))


def cell_sums(owner: NDArray[np.intp], weights: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """Per-cell sums of each column of weights (E, k): an (n, k) array."""
    if n * owner.size <= 100_000:  # small: one matrix product beats k scatter-adds
        return (np.arange(n)[:, None] == owner[None, :]).astype(float) @ weights
    return np.stack([np.bincount(owner, weights=weights[:, c], minlength=n) for c in range(weights.shape[1])], axis=1)


def two_sided_sums(
    owner: NDArray[np.intp], right: NDArray[np.intp] | None, weights: NDArray[np.float64], n: int, unsigned: int = -1
) -> NDArray[np.float64]:
    """Per-cell sums of the edges' weights (E, k): added to the cell on each edge's left
    (``owner``) and subtracted from the one on its right (``right``, -1 for none), for which the
    edge runs the other way. Column ``unsigned`` (a count) is added to both."""
    if right is None:
        return cell_sums(owner, weights, n)
    two = right >= 0
    flipped = -weights[two]
    if unsigned >= 0:
        flipped[:, unsigned] = weights[two, unsigned]
    return cell_sums(np.concatenate([owner, right[two]]), np.concatenate([weights, flipped]), n)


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
    keep = np.any(a != b, axis=1)
    if not keep.all():
        a, b, owner = a[keep], b[keep], owner[keep]
        if right is not None:
            right = right[keep]
    if a.shape[0] == 0:
        return StandardMoments(np.zeros(n), np.zeros((n, 2)), np.zeros((n, 3)))
    d, h, ta, tb = edge_geometry(a, b)
    mass_terms = _mass_terms(h, ta, tb)

    gh = normal_pdf(h)
    line = gh * normal_cdf_difference(ta, tb)  # int_edge g(u) g(v) dt
    line_t = gh * (normal_pdf(ta) - normal_pdf(tb))  # int_edge t g(u) g(v) dt
    foot = a - ta[:, None] * d
    line_uv = foot * line[:, None] + d * line_t[:, None]  # int_edge (u, v) g g dt
    dx, dy = d[:, 0], d[:, 1]
    # Green's theorem (module docstring): int u = oint -g g dv, int v = oint g g du,
    # int u^2 = m + oint -u g g dv, int u v = oint -v g g dv, int v^2 = m + oint v g g du.
    terms = np.column_stack(
        [-dy * line, dx * line, -dy * line_uv[:, 0], -dy * line_uv[:, 1], dx * line_uv[:, 1], mass_terms]
    )
    sums = two_sided_sums(owner, right, terms, n, unsigned=7)  # one scatter for every moment
    mass = _cell_mass(sums[:, 5], sums[:, 6], sums[:, 7])
    second = sums[:, 2:5] + mass[:, None] * np.array([1.0, 0.0, 1.0])
    return StandardMoments(mass, sums[:, :2], second)
