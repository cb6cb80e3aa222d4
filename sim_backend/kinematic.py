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

from gcs.battery.energy import PowerModel
from gcs.battery.pads import ChargeModel
from sim_backend.boat import ChargingPads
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
    power: PowerModel = field(default_factory=PowerModel)
    charge: ChargeModel = field(default_factory=ChargeModel)
    soc: NDArray[np.float64] | None = None  # (n,) state of charge; full by default
    pads: int = 2  # the USV's charging pads
    t: float = 0.0
    phase: NDArray[np.int_] = field(init=False)
    command: NDArray[np.float64] = field(init=False)
    target_altitude: NDArray[np.float64] = field(init=False)
    velocity: NDArray[np.float64] = field(init=False)
    aboard: NDArray[np.bool_] = field(init=False)  # landing on, landed on or taking off from the USV
    on_pad: NDArray[np.bool_] = field(init=False)  # landed on one of its pads (and charging)
    _on_pad_s: NDArray[np.float64] = field(init=False)
    _pads: ChargingPads = field(init=False)

    def __post_init__(self) -> None:
        n = self.position.shape[0]
        self.soc = np.ones(n) if self.soc is None else np.array(self.soc, dtype=float)
        self.aboard = np.zeros(n, dtype=bool)
        self.on_pad = np.zeros(n, dtype=bool)
        self._on_pad_s = np.zeros(n)
        self._pads = ChargingPads(self.pads)
        self.position = np.array(self.position, dtype=float)
        self.target_altitude = np.array(self.altitude, dtype=float)
        self.altitude = np.array(self.altitude, dtype=float)
        self.phase = np.where(self.altitude > 0, FLYING, LANDED)
        self.aboard = self.phase == LANDED  # a UAV that starts on the ground starts on the USV
        self.command = np.zeros((n, 2))
        self.velocity = np.zeros((n, 2))

    def land(self, i: int, on_usv: bool = True) -> None:
        """Land on the USV (precision landing on a pad, riding on the boat), or where it is."""
        if self.phase[i] in (FLYING, TAKING_OFF):
            self.phase[i] = LANDING
            self.command[i] = 0.0
            self.aboard[i] = on_usv

    def takeoff(self, i: int, altitude: float) -> None:
        if self.phase[i] == LANDED and self.aboard[i]:  # from the USV; not from the water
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
            self._drain(dt, flying, np.zeros_like(flying))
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
        on_boat = (climbing | descending | (self.phase == LANDED)) & self.aboard
        self.position[on_boat] = pad  # the rest land, or sit, where they are

        self.phase[climbing & (self.altitude >= self.target_altitude)] = FLYING
        touched_down = descending & (self.altitude <= 0.0)
        self.phase[touched_down] = LANDED
        self.velocity = (self.position - before) / dt
        self._drain(dt, self.phase != LANDED, touched_down)
        self.t = t_end

    def _drain(self, dt: float, airborne: NDArray[np.bool_], touched_down: NDArray[np.bool_]) -> None:
        """Airborne UAVs spend energy (the fleet's power model); those on a pad charge."""
        speed = np.hypot(self.velocity[:, 0], self.velocity[:, 1])
        used = self.power.energy_wh(dt, speed) / self.power.capacity_wh
        self.soc = np.where(airborne, np.maximum(0.0, self.soc - used), self.soc)
        landed_aboard = self.aboard & ~airborne
        if landed_aboard.any() or self._pads.holders or self._pads.queue:
            self.on_pad = self._pads.allocate(landed_aboard, self.soc, touched_down)
        elif self.on_pad.any():  # the last one took off
            self.on_pad = np.zeros_like(self.on_pad)
        charging = self.on_pad
        self._on_pad_s = np.where(charging, self._on_pad_s + dt, 0.0)
        if not charging.any():
            return
        if self.charge.swap_time_s is not None:
            self.soc[charging & (self._on_pad_s >= self.charge.swap_time_s)] = 1.0
        else:
            self.soc[charging] = np.minimum(1.0, self.soc[charging] + dt / self.charge.charge_time_s)
