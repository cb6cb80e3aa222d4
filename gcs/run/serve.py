"""``gcs sim``: a fleet file's MAVLink mock vehicles (sim_backend) served on its endpoints.

``sim_spec`` is the one place a fleet file becomes the plain values the mock vehicles are built
from (``sim_backend.spec.SimSpec``): sim_backend never reads a fleet file.
"""

from __future__ import annotations

from collections.abc import Callable

from gcs.battery.energy import PowerModel
from gcs.battery.pads import ChargeModel
from gcs.config import FleetConfig, signing_key
from gcs.vehicles.models import fleet_profiles
from sim_backend.autopilots import Readiness
from sim_backend.faults import Faults
from sim_backend.server import serve
from sim_backend.spec import SimBoat, SimSpec, SimUav


def sim_spec(config: FleetConfig) -> SimSpec:
    """The mock vehicles of ``config``: every UAV on the plant (those with an endpoint served),
    the boat where ``usv.endpoint`` names one; the signing key as gcs uses it."""
    sim, usv, b = config.sim, config.usv, config.battery
    uavs = tuple(
        SimUav(
            id=uav.id,
            start=tuple(uav.start) if uav.start is not None else (5.0 * index, 0.0),
            profile=profile,
            endpoint=uav.endpoint or None,
            sysid=config.uav_sysid(index),
            autopilot=config.uav_autopilot(index),
            soc=uav.soc or b.start_soc,
        )
        for index, (uav, profile) in enumerate(zip(config.uavs, fleet_profiles(config), strict=True))
    )
    boat = None
    if usv.endpoint:
        boat = SimBoat(usv.endpoint, usv.sysid, tuple(usv.start), tuple(usv.velocity))
    return SimSpec(
        uavs=uavs,
        boat=boat,
        origin=(config.origin.lat, config.origin.lon, config.origin.alt),
        power=PowerModel(b.capacity_wh, b.hover_w, b.drag),
        charge=ChargeModel(usv.charge_time_s, usv.swap_time_s),
        pads=usv.pads,
        readiness=Readiness(sim.heartbeat_after_s, sim.arming_after_s, sim.gps_after_s),
        wind=(config.disturbance.amplitude, config.disturbance.omega),
        fast=sim.fast,
        physics_hz=sim.physics_hz,
        guided_timeout_s=sim.guided_timeout_s,
        offboard_loss_s=sim.offboard_loss_s,
        signing_key=signing_key(config),
        faults=sim.faults,
    )


def serve_fleet(
    config: FleetConfig,
    fast: bool,
    stop: Callable[[], bool],
    report: Callable[[str], None],
    faults: Faults | None = None,
) -> None:
    """Run the mock vehicles of ``config`` until ``stop()`` says so."""
    serve(sim_spec(config), fast=fast, stop=stop, report=report, faults=faults)
