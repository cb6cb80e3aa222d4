"""The in-process mock of ``gcs run --mock``: a fleet of UAVs and one USV on the shared plant.

Pure state and arithmetic, no I/O. Each UAV moves by its vehicle profile (``sim_backend.plant``;
with the ``ideal`` profile exactly p_i' = u_i + xi_i, eq. (1)). The velocity command u_i is held
over a control tick, as a real setpoint is. Landing and take-off are done by the vehicle itself,
as an autopilot would: a landing UAV descends onto the USV's pad, holding over it (a precision
landing: its reference is the pad, which moves with the boat), and rides on the boat once
down; a UAV taking off climbs from the pad to its altitude and then flies on velocity commands.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from gcs.battery.energy import PowerModel
from gcs.battery.pads import ChargeModel
from sim_backend.boat import ChargingPads
from sim_backend.disturbance import FromMissionStart, RotatingWind
from sim_backend.plant import Law, VehiclePlant
from sim_backend.profiles import VehicleProfile

LANDED, TAKING_OFF, FLYING, LANDING = 0, 1, 2, 3
_GROUND, _VELOCITY, _CLIMB, _DESCEND = int(Law.GROUND), int(Law.VELOCITY), int(Law.CLIMB), int(Law.DESCEND)
_STOP = np.zeros(2)
# The flight phase of each motion law (HOLD and CRUISE do not occur in this mock).
_PHASE = np.array([LANDED, FLYING, FLYING, TAKING_OFF, LANDING, LANDED])


@dataclass
class KinematicUsv:
    start: NDArray[np.float64]
    velocity: NDArray[np.float64]
    epoch: float = 0.0  # when it sets off (the mission's start; later than 0 after a preflight)

    def position(self, t: float) -> NDArray[np.float64]:
        return self.start + self.velocity * max(t - self.epoch, 0.0)


class KinematicFleet:
    """n mock UAVs: positions (n, 2), altitudes, flight phases, held commands, batteries."""

    def __init__(
        self,
        position: NDArray[np.float64],
        altitude: NDArray[np.float64],
        usv: KinematicUsv,
        wind: RotatingWind | FromMissionStart,
        profiles: Sequence[VehicleProfile] | None = None,
        substeps: int = 10,
        physics_hz: float = 100.0,
        power: PowerModel | None = None,
        charge: ChargeModel | None = None,
        soc: NDArray[np.float64] | None = None,
        pads: int = 2,
        at_home: NDArray[np.bool_] | None = None,
    ) -> None:
        """``at_home``: UAVs that start on the ground where they are (not on the USV), to take
        off from there before the mission (their ``altitude`` is where they will climb to)."""
        position = np.array(position, dtype=float).reshape(-1, 2)
        altitude = np.array(altitude, dtype=float)
        self.home = np.zeros(position.shape[0], dtype=bool) if at_home is None else np.array(at_home, dtype=bool)
        n = position.shape[0]
        self.usv, self.wind, self.substeps = usv, wind, substeps
        self.power = power or PowerModel()
        self.charge = charge or ChargeModel()
        self.soc = np.ones(n) if soc is None else np.array(soc, dtype=float)
        self.t = 0.0
        start_z = np.where(self.home, 0.0, altitude)
        self.plant = VehiclePlant(np.column_stack([position, start_z]), profiles, wind, physics_hz)
        self.plant.target_altitude[:] = altitude
        for i in np.flatnonzero(start_z > 0):
            self.plant.set_law(int(i), Law.VELOCITY)
        # A UAV that starts on the ground starts on the USV, unless it starts at a home of its own.
        self.aboard = (self.plant.law == Law.GROUND) & ~self.home
        self.on_pad = np.zeros(n, dtype=bool)  # landed on one of its pads (and charging)
        self._on_pad_s = np.zeros(n)
        self._pads = ChargingPads(pads)
        self.velocity = np.zeros((n, 2))  # over the last step, as the ground sees it
        self._airborne = np.ones(n, dtype=bool)  # for the usual step, when all are on velocity commands
        self._sync()

    @property
    def altitude(self) -> NDArray[np.float64]:
        return self.plant.position[:, 2]

    def _sync(self) -> None:
        self.position = self.plant.position[:, :2]  # a view: the plant's positions are the mock's
        self.phase = _PHASE[self.plant.law]

    def send_many(
        self, rows: NDArray[np.intp], velocity: NDArray[np.float64], hold: tuple[float, float, float]
    ) -> None:
        """Horizontal velocity commands (m x 2) for the flying ones of ``rows``, each holding its
        altitude (``VehiclePlant.command_velocities``: gain, top climb, deadband)."""
        self.plant.command_velocities(rows, velocity, self.t, hold)

    def hold(self, i: int) -> None:
        if self.plant.law[i] == _VELOCITY:
            self.plant.command_velocity(i, _STOP, self.t)

    def land(self, i: int, on_usv: bool = True) -> None:
        """Land on the USV (precision landing on a pad, riding on the boat), or where it is."""
        if self.plant.law[i] in (Law.VELOCITY, Law.CLIMB):
            self.plant.set_law(i, Law.DESCEND)
            self.aboard[i] = on_usv
            self._sync()

    def takeoff(self, i: int, altitude: float) -> None:
        # From the USV, or the home it started at; not from the water.
        if self.plant.law[i] == Law.GROUND and (self.aboard[i] or self.home[i]):
            self.home[i] = False
            self.plant.target_altitude[i] = altitude
            self.plant.set_law(i, Law.CLIMB)
            self._sync()

    def advance(self, t_end: float) -> None:
        """Integrate from self.t to t_end with the commands held."""
        dt = t_end - self.t
        if dt <= 0:
            return
        plant = self.plant
        law = plant.law
        if not np.count_nonzero(law != _VELOCITY):  # the usual tick: everyone on velocity commands
            plant.advance(self.t, dt, self.t, self.substeps)
            self.velocity = plant.ground_velocity[:, :2].copy()
            self._drain(dt, self._airborne, plant.landed)
            self.t = t_end
            return
        before = plant.position[:, :2].copy()
        # Landing on or taking off from the boat: held over its pad as it moves.
        plant.onto_deck(self.aboard, self.usv.position(self.t), self.usv.velocity)
        plant.advance(self.t, dt, self.t, self.substeps)
        # Landed aboard: it rides on the boat; the rest sit, or land, where they are.
        plant.ride_deck(self.aboard, self.usv.position(t_end))
        climbing = law == _CLIMB
        if np.count_nonzero(climbing):  # (most of these ticks a UAV charges, none climbs)
            for i in np.flatnonzero(climbing & (plant.position[:, 2] >= plant.target_altitude - 1e-9)):
                plant.set_law(int(i), Law.VELOCITY)
        self._sync()
        self.velocity = (plant.position[:, :2] - before) / dt
        self._drain(dt, self.phase != LANDED, plant.landed)
        self.t = t_end

    def _drain(self, dt: float, airborne: NDArray[np.bool_], touched_down: NDArray[np.bool_]) -> None:
        """Airborne UAVs spend energy (the fleet's power model); those on a pad charge."""
        power = self.power
        landed_aboard = _spend(
            dt, self.velocity, airborne, self.aboard, self.soc, power.hover_w, power.drag, power.capacity_wh
        )
        if landed_aboard or self._pads.holders or self._pads.queue:
            self.on_pad = self._pads.allocate(self.aboard & ~airborne, self.soc, touched_down)
        elif np.count_nonzero(self.on_pad):  # the last one took off
            self.on_pad = np.zeros_like(self.on_pad)
        swap = self.charge.swap_time_s
        _charge(
            dt, self.on_pad, self._on_pad_s, self.soc, math.nan if swap is None else swap, self.charge.charge_time_s
        )


@numba.njit(cache=True, nogil=True)
def _spend(
    dt: float,
    velocity: NDArray[np.float64],
    airborne: NDArray[np.bool_],
    aboard: NDArray[np.bool_],
    soc: NDArray[np.float64],
    hover_w: float,
    drag: float,
    capacity_wh: float,
) -> bool:
    """Each airborne row spends PowerModel's P(v) = hover_w (1 + drag v^2) for dt (in place on
    ``soc``, not below 0); whether any row is landed aboard (for the pads). Compiled, as the
    plant: a dozen numpy calls on a few rows, every tick."""
    landed_aboard = False
    for i in range(soc.shape[0]):
        if airborne[i]:
            v = math.hypot(velocity[i, 0], velocity[i, 1])
            left = soc[i] - hover_w * (1.0 + drag * v * v) * dt / 3600.0 / capacity_wh
            soc[i] = 0.0 if left < 0.0 else left
        elif aboard[i]:
            landed_aboard = True
    return landed_aboard


@numba.njit(cache=True, nogil=True)
def _charge(
    dt: float,
    on_pad: NDArray[np.bool_],
    on_pad_s: NDArray[np.float64],
    soc: NDArray[np.float64],
    swap_time_s: float,
    charge_time_s: float,
) -> None:
    """Rows on a pad charge (in place): full after swap_time_s on it (a swap; NaN: none), else
    linearly over charge_time_s; ``on_pad_s`` is how long each has been on its pad."""
    for i in range(soc.shape[0]):
        if not on_pad[i]:
            on_pad_s[i] = 0.0
            continue
        on_pad_s[i] += dt
        if swap_time_s == swap_time_s:
            if on_pad_s[i] >= swap_time_s:
                soc[i] = 1.0
        else:
            soc[i] = min(1.0, soc[i] + dt / charge_time_s)
