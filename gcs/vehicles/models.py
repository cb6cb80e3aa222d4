"""What the fleet file says each vehicle is: the simulated vehicles' profiles (sim_backend.profiles)
and the models model_based plans with (sim_backend.response), per UAV.

The adapter between the fleet file and the simulated vehicles: sim_backend takes profiles and
plain values, and never reads a ``FleetConfig``.
"""

from __future__ import annotations

from gcs.config import FleetConfig
from gcs.control.response import VehicleModel
from sim_backend.profiles import VehicleProfile, profile
from sim_backend.response import vehicle_model


def fleet_profiles(config: FleetConfig, names: list[str] | None = None) -> list[VehicleProfile]:
    """Each UAV's profile (its own ``vehicle`` or ``sim.vehicle``, or ``names``), with the ``sim``
    overrides."""
    sim = config.sim
    changes: dict[str, float] = {}
    if sim.climb_rate is not None:
        changes["climb_rate"] = sim.climb_rate
    if sim.descent_rate is not None:  # the whole descent: fast and slow parts alike
        changes["descent_rate"] = changes["land_speed"] = sim.descent_rate
    if sim.max_speed is not None:
        changes["max_speed"] = sim.max_speed
    if names is None:
        names = [config.uav_vehicle(i) for i in range(len(config.uavs))]
    chosen = [profile(name) for name in names]
    return [p.replace(**changes) if changes else p for p in chosen]


def fleet_models(config: FleetConfig, dt: float, mavlink: bool) -> dict[str, VehicleModel]:
    """Each UAV's model, by id (``FleetConfig.uav_model`` says which profile)."""
    names = [config.uav_model(i, mavlink) for i in range(len(config.uavs))]
    return {uav.id: vehicle_model(p, dt) for uav, p in zip(config.uavs, fleet_profiles(config, names), strict=True)}
