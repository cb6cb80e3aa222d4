"""Controllers: each maps tracking errors to velocity commands, one row per UAV.

- ``basis``: the Fourier basis of eq. (7); ``fatii``: FATII, eq. (11); ``proportional``:
  u = -k e; ``tvd``: TVD-C and fatii_ff; ``model_based``: for vehicles whose velocity loop lags;
  ``response``: a vehicle's response to setpoints, as a model; ``saturation``, ``latency``.
- ``Controller`` (below): the interface the fleet manager calls; ``make_controller`` builds one.

Part of the core: imports numpy, scipy and numba, nothing else of gcs.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from gcs.control.basis import FourierBasis
from gcs.control.fatii import FatiiController
from gcs.control.model_based import ModelBasedController
from gcs.control.proportional import ProportionalController
from gcs.control.response import VehicleModel, VelocityResponse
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
        position: NDArray[np.float64] | None = None,
        covering: NDArray[np.bool_] | None = None,
    ) -> NDArray[np.float64]:
        """Velocity commands (m, 2) at time t for UAVs ``ids`` with errors e = p - c.

        ``feedforward`` (m, 2), if given, is the known velocity of a target that does not depend
        on the UAVs (a transit waypoint); it is added to the command. ``centroid_motion``
        (dc/dt and dc/dp) is given to controllers whose ``uses_centroid_motion`` is true.
        ``position`` (m, 2) the UAVs' positions and ``covering`` (m,) which of them are in the
        tessellation (the others are in transit), for controllers that learn from them.
        """
        ...

    def release(self, uav: str) -> None:
        """The UAV leaves closed-loop control (it lands); state that belongs to it is kept."""
        ...


CONTROLLER_KINDS = ("fatii", "proportional", "tvd", "fatii_ff", "model_based")
PAPER_GAIN = 40.0  # k of the paper's case: the default of every kind but model_based


def make_controller(
    kind: str,
    k: float | None,
    basis_n: int,
    basis_period: float,
    mass_gain: bool = True,
    basis_amplitude: float = 1.0,
    dt: float = 0.02,
    models: dict[str, VehicleModel] | None = None,
    accel: float | None = None,
    memory_s: float | None = None,
    coupling_m: float = 30.0,
) -> Controller:
    """The controller of ``kind``. k None: the paper's 40, or for model_based each vehicle
    model's own; ``dt``, ``models``, ``accel``, ``memory_s`` and ``coupling_m`` are model_based's."""
    if kind == "model_based":
        basis = FourierBasis(basis_n, basis_period, basis_amplitude)
        return ModelBasedController(basis, dt, models, k=k, accel=accel, memory_s=memory_s, coupling_m=coupling_m)
    k = PAPER_GAIN if k is None else k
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
    "PAPER_GAIN",
    "CentroidMotion",
    "Controller",
    "FatiiController",
    "FatiiFeedforwardController",
    "FourierBasis",
    "ModelBasedController",
    "ProportionalController",
    "TvdController",
    "VehicleModel",
    "VelocityResponse",
    "make_controller",
]
