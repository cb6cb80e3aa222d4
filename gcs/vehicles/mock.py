"""The built-in kinematic mock as a backend: ``gcs run --mock``.

An adapter only: the plant is ``sim_backend.kinematic``; this maps it onto the ``Vehicle``
interface. Time is simulated, so ``advance_to`` integrates instead of waiting.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gcs.battery.energy import PowerModel
from gcs.battery.pads import ChargeModel
from gcs.config import ConfigError, FleetConfig
from gcs.vehicles.base import Backend, FleetTelemetry, Flight, UavTelemetry, UsvTelemetry, Vehicle
from sim_backend.disturbance import RotatingWind
from sim_backend.kinematic import FLYING, LANDED, LANDING, TAKING_OFF, KinematicFleet, KinematicUsv
from sim_backend.profiles import fleet_profiles

HANDOVER_ALT_M = 1.5  # as MavlinkTimings.final_descent_m

# The plant's phase codes are the interface's Flight codes, so arrays pass through unchanged.
assert (LANDED, TAKING_OFF, FLYING, LANDING) == (Flight.LANDED, Flight.TAKING_OFF, Flight.FLYING, Flight.LANDING)


ALTITUDE_GAIN = 1.0  # 1/s: the altitude hold's climb per metre off the UAV's altitude
MAX_HOLD_CLIMB = 2.0  # m/s, as the MAVLink adapter's hold
ALTITUDE_DEADBAND_M = 1e-6  # closer than this is at its altitude (a climb ends within 1e-9)


class MockVehicle(Vehicle):
    def __init__(self, fleet: KinematicFleet, index: int, uav_id: str) -> None:
        self._fleet, self._i, self.id = fleet, index, uav_id

    def telemetry(self) -> UavTelemetry:
        f, i = self._fleet, self._i
        return UavTelemetry(
            id=self.id,
            position=f.position[i].copy(),
            velocity=f.velocity[i].copy(),
            altitude=float(f.altitude[i]),
            flight=Flight(int(f.phase[i])),
            battery=float(f.soc[i]),
        )

    def send_velocity(self, velocity: NDArray[np.float64]) -> None:
        f, i = self._fleet, self._i
        gap = float(f.plant.target_altitude[i] - f.altitude[i])
        if abs(gap) > ALTITUDE_DEADBAND_M:  # back to its altitude, as GUIDED and OFFBOARD hold it
            climb = min(MAX_HOLD_CLIMB, max(-MAX_HOLD_CLIMB, ALTITUDE_GAIN * gap))
            velocity = np.array([velocity[0], velocity[1], climb])
        f.send(i, velocity)

    def land(self) -> None:
        self._fleet.land(self._i)

    def land_here(self) -> None:
        self._fleet.land(self._i, on_usv=False)

    def takeoff(self, altitude: float) -> None:
        self._fleet.takeoff(self._i, altitude)

    def hold(self) -> None:
        self._fleet.hold(self._i)


class MockBackend(Backend):
    mode = "mock"

    def __init__(self, config: FleetConfig, source: str = "fleet file") -> None:
        starts = []
        for index, uav in enumerate(config.uavs):
            if uav.start is None:
                raise ConfigError(source, f"uavs.{index}.start", f"the mock needs a start position for {uav.id!r}")
            starts.append(uav.start)
        self._usv = KinematicUsv(np.array(config.usv.start, dtype=float), np.array(config.usv.velocity, dtype=float))
        self._fleet = KinematicFleet(
            position=np.array(starts, dtype=float),
            altitude=np.array([config.uav_altitude(i) for i in range(len(config.uavs))]),
            usv=self._usv,
            wind=RotatingWind(config.disturbance.amplitude, config.disturbance.omega),
            # Down at the descent rate to the hand-over height, then slowly: the way gcs brings a
            # MAVLink UAV down before its LAND mode takes the last metres (gcs/vehicles/mavlink).
            profiles=[p.replace(land_alt_low=HANDOVER_ALT_M) for p in fleet_profiles(config)],
            substeps=config.mock.substeps,
            physics_hz=config.sim.physics_hz,
            power=PowerModel(config.battery.capacity_wh, config.battery.hover_w, config.battery.drag),
            charge=ChargeModel(config.usv.charge_time_s, config.usv.swap_time_s),
            soc=np.array([u.soc or config.battery.start_soc for u in config.uavs]),
            pads=config.usv.pads,
        )
        self.vehicles = {uav.id: MockVehicle(self._fleet, i, uav.id) for i, uav in enumerate(config.uavs)}

    def telemetry(self) -> FleetTelemetry:
        f = self._fleet
        n = f.position.shape[0]
        return FleetTelemetry(
            position=f.position.copy(),
            velocity=f.velocity.copy(),
            altitude=f.altitude.copy(),
            flight=f.phase.copy(),
            battery=f.soc.copy(),
            link_ok=np.ones(n, dtype=bool),
        )

    def usv(self) -> UsvTelemetry:
        return UsvTelemetry(self._usv.position(self._fleet.t), self._usv.velocity.copy())

    def advance_to(self, t: float) -> None:
        self._fleet.advance(t)
