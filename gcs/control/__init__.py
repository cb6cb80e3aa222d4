"""Controllers: each maps tracking errors to velocity commands, one row per UAV."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from gcs.control.basis import FourierBasis
from gcs.control.fatii import FatiiController
from gcs.control.proportional import ProportionalController
from gcs.control.tvd import CentroidMotion, FatiiFeedforwardController, TvdController


class Controller(Protocol):
    kind: str

    def step(
        self,
        t: float,
        dt: float,
        ids: Sequence[str],
        e: NDArray[np.float64],
        c_dot: NDArray[np.float64],
        mass: NDArray[np.float64],
        max_speed: NDArray[np.float64],
        feedforward: NDArray[np.float64] | None = None,
        centroid_motion: CentroidMotion | None = None,
    ) -> NDArray[np.float64]:
        """Velocity commands (m, 2) at time t for UAVs ``ids`` with errors e = p - c.

        ``feedforward`` (m, 2), if given, is the known velocity of a target that does not depend
        on the UAVs (a transit waypoint); it is added to the command. ``centroid_motion``
        (dc/dt and dc/dp) is given to controllers whose ``uses_centroid_motion`` is true.
        """
        ...

    def release(self, uav: str) -> None:
        """The UAV leaves closed-loop control (it lands); state that belongs to it is kept."""
        ...


CONTROLLER_KINDS = ("fatii", "proportional", "tvd", "fatii_ff")


def make_controller(
    kind: str, k: float, basis_n: int, basis_period: float, mass_gain: bool = True, basis_amplitude: float = 1.0
) -> Controller:
    if kind == "fatii":
        return FatiiController(k, FourierBasis(basis_n, basis_period, basis_amplitude), mass_gain=mass_gain)
    if kind == "proportional":
        return ProportionalController(k)
    if kind == "tvd":
        return TvdController(k)
    if kind == "fatii_ff":
        return FatiiFeedforwardController(k, FourierBasis(basis_n, basis_period, basis_amplitude), mass_gain=mass_gain)
    raise ValueError(f"unknown controller kind {kind!r}; known: {', '.join(CONTROLLER_KINDS)}")


__all__ = [
    "CONTROLLER_KINDS",
    "CentroidMotion",
    "Controller",
    "FatiiController",
    "FatiiFeedforwardController",
    "FourierBasis",
    "ProportionalController",
    "TvdController",
    "make_controller",
]
