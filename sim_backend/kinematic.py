"""The kinematic mock: p_i' = u_i + xi_i(t), eq. (1), for a fleet of UAVs and one USV.

Pure state and arithmetic, no I/O. The velocity command u_i is held over a control tick (as a
real setpoint is) and the plant is integrated with ``substeps`` midpoint steps per tick, finer
than the control rate. Landing and take-off are done by the vehicle itself, as an autopilot
would: a landing UAV descends onto the USV's pad and moves with it; a UAV taking off climbs
from the pad to its altitude and then flies on velocity commands again.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from sim_backend.disturbance import RotatingWind

LANDED, TAKING_OFF, FLYING, LANDING = 0, 1, 2, 3


@dataclass
class KinematicUsv:
    start: NDArray[np.float64]
    velocity: NDArray[np.float64]

    def position(self, t: float) -> NDArray[np.float64]:
        return self.start + self.velocity * t


@dataclass
class KinematicFleet:
    """State of n mock UAVs: positions (n, 2), altitudes, flight phases, held commands."""

    position: NDArray[np.float64]
    altitude: NDArray[np.float64]
    usv: KinematicUsv
    wind: RotatingWind
    substeps: int = 10
    climb_rate: float = 5.0
    descent_rate: float = 5.0
    t: float = 0.0
    phase: NDArray[np.int_] = field(init=False)
    command: NDArray[np.float64] = field(init=False)
    target_altitude: NDArray[np.float64] = field(init=False)
    velocity: NDArray[np.float64] = field(init=False)

    def __post_init__(self) -> None:
        n = self.position.shape[0]
        self.position = np.array(self.position, dtype=float)
        self.target_altitude = np.array(self.altitude, dtype=float)
        self.altitude = np.array(self.altitude, dtype=float)
        self.phase = np.where(self.altitude > 0, FLYING, LANDED)
        self.command = np.zeros((n, 2))
        self.velocity = np.zeros((n, 2))

    def land(self, i: int) -> None:
        if self.phase[i] in (FLYING, TAKING_OFF):
            self.phase[i] = LANDING
            self.command[i] = 0.0

    def takeoff(self, i: int, altitude: float) -> None:
        if self.phase[i] == LANDED:
            self.phase[i] = TAKING_OFF
            self.target_altitude[i] = altitude

    def advance(self, t_end: float) -> None:
        """Integrate from self.t to t_end with the commands held."""
        dt = t_end - self.t
        if dt <= 0:
            return
        h = dt / self.substeps
        midpoints = self.t + h * (np.arange(self.substeps) + 0.5)
        wind_drift = self.wind.at(midpoints).sum(axis=0) * h  # midpoint rule for int xi dt
        flying = self.phase == FLYING
        if flying.all():  # the usual tick: everyone on velocity commands
            step = self.command * dt + wind_drift
            self.position += step
            self.velocity = step / dt
            self.t = t_end
            return
        before = self.position.copy()
        self.position[flying] += self.command[flying] * dt + wind_drift

        # Vertical phases: the autopilot holds the UAV over the pad (it moves with the USV).
        pad = self.usv.position(t_end)
        climbing = self.phase == TAKING_OFF
        self.altitude[climbing] = np.minimum(
            self.altitude[climbing] + self.climb_rate * dt, self.target_altitude[climbing]
        )
        descending = self.phase == LANDING
        self.altitude[descending] = np.maximum(self.altitude[descending] - self.descent_rate * dt, 0.0)
        on_pad = climbing | descending | (self.phase == LANDED)
        self.position[on_pad] = pad

        self.phase[climbing & (self.altitude >= self.target_altitude)] = FLYING
        self.phase[descending & (self.altitude <= 0.0)] = LANDED
        self.velocity = (self.position - before) / dt
        self.t = t_end
