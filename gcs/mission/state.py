"""The mission's state that its stages share: one row per UAV, in fleet-file order.

Each stage keeps what only it needs; what several read or write is here. State that must follow a
UAV through reconfigurations (the controller's d_hat, the targets' history) is keyed by id where
it lives, not here.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gcs.config import FleetConfig


class MissionState:
    """Per-UAV arrays, indexed by each UAV's row."""

    __slots__ = ("caught_up", "cruise", "ids", "link_ok", "phase", "row", "since", "swing", "transit", "waypoint")

    def __init__(self, config: FleetConfig) -> None:
        self.ids = [u.id for u in config.uavs]
        self.row = {uav: i for i, uav in enumerate(self.ids)}
        n = len(self.ids)
        self.cruise = np.array([config.uav_altitude(i) for i in range(n)])  # each UAV's own altitude
        self.phase = np.full(n, -1)  # Phase codes; -1 until the first tick has seen the fleet
        self.since = np.zeros(n)  # when each UAV entered its phase
        self.waypoint = np.full((n, 2), np.nan)  # a returning UAV's target, flying to the USV
        self.caught_up = np.zeros(n, dtype=bool)  # its waypoint has reached the USV and rides on it
        self.transit = np.full(n, np.nan)  # the layer a UAV on its way home holds (NaN: its own altitude)
        self.swing = np.zeros(n)  # how far a landing UAV has strayed from the pad lately, m
        self.link_ok = np.ones(n, dtype=bool)  # heard, as the last tick saw it (a change is an event)

    def set_phase(self, row: int, phase: int, t: float) -> None:
        self.phase[row] = phase
        self.since[row] = t

    def __len__(self) -> int:
        return len(self.ids)


def altitude_shared(cruise: NDArray[np.float64], gap: float) -> NDArray[np.bool_]:
    """Whose altitude is another's too (within ``gap``): those fly home in a transit layer."""
    same = np.abs(cruise[:, None] - cruise[None, :]) < gap
    np.fill_diagonal(same, False)
    return same.any(axis=1)
