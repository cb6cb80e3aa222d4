"""What a fleet of MAVLink mock vehicles is, as plain values: the vehicles, the boat, the frame,
the batteries, the wind, how fast they get ready, the signing key and the faults.

``gcs sim`` builds one from a fleet file (gcs.run.serve.sim_spec); sim_backend itself never
reads a fleet file.
"""

from __future__ import annotations

from dataclasses import dataclass

from gcs.battery.energy import PowerModel
from gcs.battery.pads import ChargeModel
from sim_backend.autopilots import Readiness
from sim_backend.faults import Faults
from sim_backend.profiles import VehicleProfile


@dataclass(frozen=True)
class SimUav:
    id: str
    start: tuple[float, float]  # on the ground here, ENU m
    profile: VehicleProfile
    endpoint: str | None  # the gcs connection string it is served on (None: on the plant, not served)
    sysid: int
    autopilot: str  # "ardupilot" or "px4": the personality it answers with
    soc: float  # its battery's state of charge at the start


@dataclass(frozen=True)
class SimBoat:
    endpoint: str
    sysid: int
    start: tuple[float, float]
    velocity: tuple[float, float]  # it cruises at this, m/s


@dataclass(frozen=True)
class SimSpec:
    uavs: tuple[SimUav, ...]
    boat: SimBoat | None
    origin: tuple[float, float, float]  # latitude, longitude (degrees), altitude AMSL (m) of ENU's origin
    power: PowerModel
    charge: ChargeModel
    pads: int
    readiness: Readiness  # when each answers, may arm, has a position (fast: a second at most)
    wind: tuple[float, float] = (0.0, 0.0)  # amplitude (m/s) and omega (rad/s) of the rotating wind
    fast: bool = False
    physics_hz: float = 100.0
    guided_timeout_s: float = 3.0  # ArduPilot: no setpoint this long, then brake
    offboard_loss_s: float = 1.0  # PX4: no setpoint this long, then Hold
    signing_key: bytes | None = None
    faults: Faults | None = None
