"""The vehicles: the UAVs (``uavs``, ``uav_defaults``), the USV (``usv``), the simulated ones
(``sim``, ``mock``) and the shared frame's origin (``origin``)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, NonNegativeFloat, PositiveFloat, PositiveInt, model_validator

from gcs.config.base import Altitude, ChargeTime, Point, Speed, Strict, VehicleKind, Velocity
from gcs.config.limits import MAX_ALTITUDE_M, MAX_PHYSICS_HZ, MAX_SUBSTEPS, MAX_UAVS, MIN_ORIGIN_ALT_M
from sim_backend.faults import Faults


class UsvConfig(Strict):
    start: Point = Field(default=[0.0, 0.0], description="mock USV start [x, y] m")
    velocity: Velocity = Field(default=[0.0, 0.0], description="mock USV constant velocity [vx, vy] m/s")
    endpoint: str | None = Field(default=None, description="MAVLink boat: its telemetry is the density's centre")
    sysid: int = Field(default=250, ge=1, le=255, description="the boat's MAVLink system id")
    pads: PositiveInt = Field(default=2, le=MAX_UAVS, description="landing pads, each charging one UAV")
    charge_time_s: ChargeTime = Field(default=300.0, description="a charge from empty to full on a pad, s")
    swap_time_s: ChargeTime | None = Field(default=None, description="a battery swap instead: full after this, s")


class UavDefaults(Strict):
    altitude: Altitude | None = Field(default=None, description="flight altitude, m; default 10 + 3 * index")
    max_speed: Speed = Field(default=15.0, description="command speed cap, m/s")
    autopilot: Literal["ardupilot", "px4"] = "ardupilot"


class UavConfig(Strict):
    id: str = Field(min_length=1)
    start: Point | None = Field(default=None, description="mock start [x, y] m")
    endpoint: str | None = Field(default=None, description="MAVLink connection string (udpin:, udpout:, tcp:)")
    sysid: int | None = Field(default=None, ge=1, le=254, description="MAVLink system id; default: row + 1")
    autopilot: Literal["ardupilot", "px4"] | None = None
    altitude: Altitude | None = None
    max_speed: Speed | None = None
    vehicle: VehicleKind | None = Field(default=None, description="this UAV's vehicle profile; default: sim.vehicle")
    soc: float | None = Field(default=None, gt=0, le=1, description="mock: state of charge at the start")


class SimConfig(Strict):
    """How the simulated vehicles behave, in ``gcs run --mock`` and in ``gcs sim`` alike."""

    @model_validator(mode="before")
    @classmethod
    def _replaced(cls, data: Any) -> Any:
        if isinstance(data, dict):
            for key in ("velocity_tau_s", "dead_time_s", "brake_s"):
                if key in data:
                    raise ValueError(
                        f"sim.{key}: replaced by sim.vehicle (ideal, arducopter or px4), a response fitted to"
                        " measurements (docs/sitl.md)"
                    )
        return data

    vehicle: VehicleKind = Field(
        default="ideal",
        description="vehicle profile: ideal (p' = u), arducopter (fitted to SITL), px4 (fitted to PX4 SIH SITL)",
    )
    max_speed: Speed | None = Field(
        default=None, description="the vehicles' own speed limit, m/s; default: the profile's"
    )
    physics_hz: PositiveFloat = Field(
        default=100.0, le=MAX_PHYSICS_HZ, description="integration rate of vehicles with a profile's dynamics"
    )
    heartbeat_after_s: NonNegativeFloat = Field(default=1.0, description="silence after start")
    arming_after_s: NonNegativeFloat = Field(default=20.0, description="arming refused before this")
    gps_after_s: NonNegativeFloat = Field(default=39.0, description="no position (and no GUIDED) before this")
    fast: bool = Field(default=False, description="shorten the three waits above to a second, for tests")
    climb_rate: Speed | None = Field(default=None, description="take-off climb, m/s; default: the profile's")
    descent_rate: Speed | None = Field(default=None, description="LAND descent, m/s; default: the profile's")
    guided_timeout_s: PositiveFloat = Field(default=3.0, description="ArduPilot: no setpoint this long, then brake")
    offboard_loss_s: PositiveFloat = Field(default=1.0, description="PX4: no setpoint this long, then failsafe to Hold")
    faults: Faults | None = Field(
        default=None, description="gcs sim: faults injected on its links and vehicles (docs/reliability.md)"
    )


class MockConfig(Strict):
    substeps: PositiveInt = Field(
        default=10, le=MAX_SUBSTEPS, description="midpoint steps per control tick for the wind of ideal vehicles"
    )

    @model_validator(mode="before")
    @classmethod
    def _moved(cls, data: Any) -> Any:
        if isinstance(data, dict):
            for key in ("climb_rate", "descent_rate"):
                if key in data:
                    raise ValueError(f"mock.{key}: moved to sim.{key} (both mocks share one plant now)")
        return data


class OriginConfig(Strict):
    """The shared frame's origin: ENU metres are measured from here (WGS-84)."""

    lat: float = Field(default=-35.363261, ge=-90, le=90, description="latitude, degrees")
    lon: float = Field(default=149.165230, ge=-180, le=180, description="longitude, degrees")
    alt: float = Field(
        default=584.0, ge=MIN_ORIGIN_ALT_M, le=MAX_ALTITUDE_M, description="altitude above mean sea level, m"
    )
