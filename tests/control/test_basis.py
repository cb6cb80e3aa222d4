"""The Fourier basis of eq. (7)."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.control.basis import FourierBasis


def test_psi_is_one_then_cosines_and_sines_of_the_harmonics():
    basis = FourierBasis(5, period=2.0)
    t = 0.3
    w = np.pi
    np.testing.assert_allclose(basis.psi(t), [1.0, np.cos(w * t), np.sin(w * t), np.cos(2 * w * t), np.sin(2 * w * t)])


@pytest.mark.parametrize("n", [1, 2, 5, 8])
def test_psi_dot_is_the_derivative_of_psi(n):
    basis = FourierBasis(n, period=1.7)
    t, h = 0.81, 1e-6
    numeric = (basis.psi(t + h) - basis.psi(t - h)) / (2 * h)
    np.testing.assert_allclose(basis.psi_dot(t), numeric, atol=1e-7)


def test_the_paper_basis_sums_to_three_squared():
    # sum_j psi_j^2 = 1 + 1 + 1 for N = 5: the extra gain beta adds on top of k (BRIEF).
    basis = FourierBasis(5, period=2.0)
    for t in (0.0, 0.37, 1.2):
        assert np.sum(basis.psi(t) ** 2) == pytest.approx(3.0)
