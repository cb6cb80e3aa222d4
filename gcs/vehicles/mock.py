"""The built-in kinematic mock as a backend: ``gcs run --mock``.

An adapter only: the plant is ``sim_backend.kinematic``; this maps it onto the ``Vehicle``
interface. Time is simulated, so ``advance_to`` integrates instead of waiting.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from gcs.battery.energy import PowerModel
from gcs.battery.pads import ChargeModel
from gcs.config import ConfigError, FleetConfig
from gcs.safety.takeoff import clear_to_climb, move_out_velocity, spot_group, way_out
from gcs.vehicles.base import Backend, FleetTelemetry, Flight, PreflightError, UavTelemetry, UsvTelemetry, Vehicle
from gcs.vehicles.models import fleet_profiles
from sim_backend.disturbance import FromMissionStart, RotatingWind
from sim_backend.kinematic import FLYING, LANDED, LANDING, TAKING_OFF, KinematicFleet, KinematicUsv

HANDOVER_ALT_M = 1.5  # as MavlinkTimings.final_descent_m

# The plant's phase codes are the interface's Flight codes, so arrays pass through unchanged.
assert (LANDED, TAKING_OFF, FLYING, LANDING) == (Flight.LANDED, Flight.TAKING_OFF, Flight.FLYING, Flight.LANDING)


PREFLIGHT_STEP_S = 0.02  # the mock's preflight steps (simulated)
ALTITUDE_GAIN = 1.0  # 1/s: the altitude hold's climb per metre off the UAV's altitude
MAX_HOLD_CLIMB = 2.0  # m/s, as the MAVLink adapter's hold
ALTITUDE_DEADBAND_M = 1e-6  # closer than this is at its altitude (a climb ends within 1e-9)
# Back to its altitude, as GUIDED and OFFBOARD hold it, with every velocity command.
HOLD = (ALTITUDE_GAIN, MAX_HOLD_CLIMB, ALTITUDE_DEADBAND_M)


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
        self._fleet.send_many(np.array([self._i], dtype=np.intp), np.asarray(velocity, dtype=float)[None, :2], HOLD)

    def hold_altitude(self, altitude: float) -> None:
        self._fleet.plant.target_altitude[self._i] = altitude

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
        self.config = config
        position = np.array(starts, dtype=float)
        bound = np.array([config.uav_altitude(i) for i in range(len(config.uavs))])
        # UAVs that share their spot and their layer cannot start in the air there: they start on
        # the ground (a home) and take off in turns before the mission (gcs.safety.takeoff).
        separation = config.safety.min_separation_m
        seen = np.ones(len(starts), dtype=bool)
        self._groups = [spot_group(i, position, seen, bound, separation) for i in range(len(starts))]
        at_home = np.array([separation > 0.0 and len(group) > 1 for group in self._groups])
        self._offset = 0.0  # plant time at the mission's start: the preflight's length
        # The paper's disturbance is the mission's: none while the preflight takes them up.
        self._wind = FromMissionStart(RotatingWind(config.disturbance.amplitude, config.disturbance.omega))
        self._fleet = KinematicFleet(
            position=position,
            altitude=bound,
            at_home=at_home,
            usv=self._usv,
            wind=self._wind,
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
        self._row = {uav.id: i for i, uav in enumerate(config.uavs)}
        self._sent_to: list[str] = []  # the UAVs of the last send_velocities, and their rows
        self._sent_rows = np.zeros(0, dtype=np.intp)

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

    def send_velocities(self, uavs: Sequence[str], velocities: NDArray[np.float64]) -> None:
        """As each vehicle's send_velocity (its altitude held the same way), for all at once."""
        if self._sent_to != uavs:  # most ticks: the same UAVs as the last
            self._sent_to = list(uavs)
            self._sent_rows = np.array([self._row[uav] for uav in uavs], dtype=np.intp)
        self._fleet.send_many(self._sent_rows, velocities, HOLD)

    def usv(self) -> UsvTelemetry:
        return UsvTelemetry(self._usv.position(self._fleet.t), self._usv.velocity.copy())

    def advance_to(self, t: float) -> None:
        self._fleet.advance(t + self._offset)

    def preflight(
        self,
        altitudes: dict[str, float],
        timeout_s: float,
        report: Callable[[str], None],
        stop: Callable[[], bool],
        show: Callable[[dict[str, str]], None] | None = None,
    ) -> None:
        """UAVs that start on the ground (sharing a spot and a layer) take off in turns, each
        moving off the spot once up (gcs.safety.takeoff), in simulated time; the boat waits for the
        mission to start."""
        f = self._fleet
        waiting = f.home.copy()
        if not waiting.any():
            return
        self._wind.epoch = math.inf  # calm until the mission starts
        ids = list(self.vehicles)
        bound = np.array([altitudes[uav] for uav in ids])
        separation = self.config.safety.min_separation_m
        told = ~waiting
        seen = np.ones(len(ids), dtype=bool)
        moving: dict[int, tuple[NDArray[np.float64], NDArray[np.float64], float]] = {}
        start = f.t
        while True:
            flying, grounded = f.phase == FLYING, f.phase == LANDED
            for i in np.flatnonzero(waiting):
                if clear_to_climb(int(i), f.position, seen, bound, told, flying, grounded, f.altitude, separation):
                    f.takeoff(int(i), float(bound[i]))
                    told[i], waiting[i] = True, False
                    report(f"{ids[i]}: taking off to {bound[i]:g} m")
                    way = way_out(int(i), self._groups[i], separation)
                    if way is not None:
                        moving[int(i)] = (f.position[i].copy(), way[0], way[1])
            for i in np.flatnonzero(f.phase == FLYING):
                velocity, done = move_out_velocity(f.position[i], moving.get(int(i)))
                if done:
                    moving.pop(int(i), None)
                self.vehicles[ids[i]].send_velocity(velocity)
            if not waiting.any() and (f.phase == FLYING).all():
                break
            if stop():
                return
            if f.t - start > timeout_s:
                raise PreflightError(
                    f"the UAVs sharing a start spot were not all up within {timeout_s:g} s (simulated)"
                )
            f.advance(f.t + PREFLIGHT_STEP_S)
        # Mission time 0 is now: the boat sets off from its start, the disturbance begins.
        self._offset = f.t
        self._usv.epoch = self._wind.epoch = f.t
