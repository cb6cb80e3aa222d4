"""The density phi(x, t) of the paper: a normalised, axis-aligned bivariate normal, eq. (17)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray


class Gaussian:
    """Normalised bivariate normal density with independent axes, eq. (17).

    phi(x) = 1 / (2 pi sx sy) * exp(-((x - mx)^2 / sx^2 + (y - my)^2 / sy^2) / 2)

    Its integral over the whole plane is 1, so the mass of a Voronoi cell is the
    probability content of the cell (small: about 0.1 for the paper's 8 UAVs).
    """

    __slots__ = ("mean", "mean_array", "sigma", "sigma_array")

    def __init__(self, mean: ArrayLike, sigma: ArrayLike | float) -> None:
        # Built every tick (the density moves with the USV): plain floats, few numpy calls.
        mx, my = np.asarray(mean, dtype=float).reshape(2).tolist()
        sigma_list = np.asarray(sigma, dtype=float).reshape(-1).tolist()
        sx, sy = (sigma_list[0], sigma_list[-1]) if len(sigma_list) in (1, 2) else (math.nan, math.nan)
        if not (math.isfinite(mx) and math.isfinite(my)):
            raise ValueError(f"Gaussian mean must be finite, got {[mx, my]}")
        if not (math.isfinite(sx) and math.isfinite(sy) and sx > 0 and sy > 0):
            raise ValueError(f"Gaussian sigma must be one or two positive numbers, got {np.asarray(sigma).tolist()}")
        self.mean: tuple[float, float] = (mx, my)
        self.sigma: tuple[float, float] = (sx, sy)
        self.mean_array: NDArray[np.float64] = np.array(self.mean)
        self.sigma_array: NDArray[np.float64] = np.array(self.sigma)

    def centred_at(self, mean: NDArray[np.float64]) -> Gaussian:
        """The same density centred at ``mean`` (2,): its sigma was checked when it was built
        (the fleet manager moves it to the USV every tick)."""
        mx, my = float(mean[0]), float(mean[1])
        if not (math.isfinite(mx) and math.isfinite(my)):
            raise ValueError(f"Gaussian mean must be finite, got {[mx, my]}")
        moved = Gaussian.__new__(Gaussian)
        moved.mean, moved.sigma, moved.sigma_array = (mx, my), self.sigma, self.sigma_array
        moved.mean_array = np.array(moved.mean)
        return moved

    def __repr__(self) -> str:
        return f"Gaussian(mean={self.mean}, sigma={self.sigma})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Gaussian) and (self.mean, self.sigma) == (other.mean, other.sigma)

    def __hash__(self) -> int:
        return hash((self.mean, self.sigma))

    def standardize(self, xy: ArrayLike) -> NDArray[np.float64]:
        """Map metres to the density's standard coordinates u = (x - mean) / sigma."""
        return (np.asarray(xy, dtype=float) - self.mean_array) / self.sigma_array

    def pdf(self, xy: ArrayLike) -> NDArray[np.float64]:
        """phi at points xy (..., 2), eq. (17)."""
        u = self.standardize(xy)
        sx, sy = self.sigma
        return np.exp(-0.5 * np.sum(u * u, axis=-1)) / (2.0 * np.pi * sx * sy)
