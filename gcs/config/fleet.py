"""The whole fleet file (``FleetConfig``): its sections, the checks that relate two of them, and
the limits on a run's length."""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import Field, NonNegativeFloat, PositiveFloat, field_validator, model_validator

from gcs.config.base import AUTOPILOT_PROFILE, ConfigError, Strict, at_least
from gcs.config.battery import BatteryConfig, TransitConfig
from gcs.config.control import ControllerConfig, DisturbanceConfig
from gcs.config.limits import (
    MAX_DURATION_S,
    MAX_PERIMETER_PER_SIGMA,
    MAX_RATE_HZ,
    MAX_REGION_DRAWN_VERTICES,
    MAX_REGION_DRAWS,
    MAX_SEED,
    MAX_TICKS,
    MAX_UAV_TICKS,
    MAX_UAVS,
    MIN_RATE_HZ,
)
from gcs.config.mavlink import MavlinkConfig
from gcs.config.region import DensityConfig, RegionConfig
from gcs.config.safety import SafetyConfig
from gcs.config.vehicles import MockConfig, OriginConfig, SimConfig, UavConfig, UavDefaults, UsvConfig


class RunConfig(Strict):
    duration: PositiveFloat = Field(default=100.0, le=MAX_DURATION_S, description="simulated or flown seconds")
    rate_hz: Annotated[PositiveFloat, Field(le=MAX_RATE_HZ), at_least(MIN_RATE_HZ, "Hz")] = Field(
        default=50.0, description="control rate, Hz"
    )
    seed: int = Field(default=0, ge=0, le=MAX_SEED, description="seed of every random draw (region motion)")
    settle_s: NonNegativeFloat = Field(default=5.0, description="seconds left out of 'settled' after each change")
    arrival_m: PositiveFloat = Field(
        default=5.0, description="a UAV's errors count as settled once it has first come this close to its centroid"
    )


class FleetConfig(Strict):
    region: RegionConfig
    density: DensityConfig = DensityConfig()
    usv: UsvConfig = UsvConfig()
    controller: ControllerConfig = ControllerConfig()
    disturbance: DisturbanceConfig = DisturbanceConfig()
    battery: BatteryConfig = BatteryConfig()
    transit: TransitConfig = TransitConfig()
    run: RunConfig = RunConfig()
    mock: MockConfig = MockConfig()
    uav_defaults: UavDefaults = UavDefaults()
    origin: OriginConfig = OriginConfig()
    mavlink: MavlinkConfig = MavlinkConfig()
    sim: SimConfig = SimConfig()
    safety: SafetyConfig = SafetyConfig()
    uavs: list[UavConfig] = Field(min_length=1, max_length=MAX_UAVS)

    @field_validator("uavs")
    @classmethod
    def _unique_ids(cls, v: list[UavConfig]) -> list[UavConfig]:
        seen: set[str] = set()
        for uav in v:
            if uav.id in seen:
                raise ValueError(f"duplicate UAV id {uav.id!r}")
            seen.add(uav.id)
        return v

    @model_validator(mode="after")
    def _schedule_fits_fleet(self) -> FleetConfig:
        ids = {u.id for u in self.uavs}
        away = 0
        for event in sorted(self.battery.schedule, key=lambda ev: ev.at):
            if isinstance(event.leave, list):
                unknown = [u for u in event.leave if u not in ids]
                if unknown:
                    raise ValueError(f"battery.schedule: event at t={event.at}: unknown UAV {unknown[0]!r}")
                away += len(event.leave)
            elif event.leave is not None:
                away += event.leave
            else:
                away -= event.return_ or 0
            if away > len(self.uavs):
                raise ValueError(
                    f"battery.schedule: event at t={event.at} removes more UAVs ({away})"
                    f" than the fleet has ({len(self.uavs)})"
                )
            if away < 0:
                raise ValueError(f"battery.schedule: event at t={event.at} returns more UAVs than have left")
        return self

    @model_validator(mode="after")
    def _altitudes_in_band(self) -> FleetConfig:
        """Every UAV is bound to an altitude inside the fence's band: none is sent out of it."""
        fence = self.safety.fence
        if not fence.enabled:
            return self
        for index in range(len(self.uavs)):
            altitude = self.uav_altitude(index)
            low, high = fence.min_altitude_m, fence.max_altitude_m
            if altitude < low or (high is not None and altitude > high):
                band = f"{low:g}-{high:g} m" if high is not None else f"above {low:g} m"
                raise ValueError(
                    f"uavs.{index}.altitude: {self.uavs[index].id!r} flies at {altitude:g} m, outside the fence's"
                    f" altitude band ({band}, safety.fence)"
                )
        return self

    @model_validator(mode="after")
    def _one_vehicle_per_sysid(self) -> FleetConfig:
        """Over MAVLink a sysid names one vehicle on its endpoint: two would answer as one."""
        seen: dict[tuple[str, int], str] = {}
        for index, uav in enumerate(self.uavs):
            if not uav.endpoint:
                continue
            link = (uav.endpoint, self.uav_sysid(index))
            if link in seen:
                raise ValueError(
                    f"uavs.{index}.sysid: {uav.id!r} and {seen[link]!r} share endpoint {link[0]} and sysid {link[1]}"
                )
            seen[link] = uav.id
        boat = (self.usv.endpoint or "", self.usv.sysid)
        if boat in seen:
            raise ValueError(f"usv.sysid: the USV and UAV {seen[boat]!r} share endpoint {boat[0]} and sysid {boat[1]}")
        return self

    @model_validator(mode="after")
    def _sized_for_the_run(self) -> FleetConfig:
        """The limits that relate two keys (module LIMITS)."""
        found = run_length_problem(self, self.run.duration)
        if found is not None:
            raise ValueError(f"{found[0]}: {found[1]}")
        dt = 1.0 / self.run.rate_hz
        basis = self.controller.basis
        if basis.period < 2.0 * dt:  # not even its base frequency can be sampled at the control rate
            raise ValueError(
                f"controller.basis.period: {basis.period:g} s is shorter than two control ticks"
                f" ({2.0 * dt:g} s at run.rate_hz {self.run.rate_hz:g})"
            )
        memory = self.controller.memory_s
        if memory is not None and memory < dt:  # the estimate would forget each sample within its tick
            raise ValueError(
                f"controller.memory_s: {memory:g} s is shorter than a control tick ({dt:g} s at run.rate_hz"
                f" {self.run.rate_hz:g})"
            )
        if self.region.polygon is not None:
            import shapely

            found = sigma_problem(self, shapely.Polygon(self.region.polygon).length)
            if found is not None:
                raise ValueError(f"density.sigma: {found}")
        return self

    def uav_altitude(self, index: int) -> float:
        uav = self.uavs[index]
        if uav.altitude is not None:
            return uav.altitude
        if self.uav_defaults.altitude is not None:
            return self.uav_defaults.altitude
        return 10.0 + 3.0 * index  # distinct altitudes, a few metres apart

    def uav_sysid(self, index: int) -> int:
        uav = self.uavs[index]
        return uav.sysid if uav.sysid is not None else index + 1

    def uav_autopilot(self, index: int) -> str:
        uav = self.uavs[index]
        return uav.autopilot or self.uav_defaults.autopilot

    def uav_vehicle(self, index: int) -> str:
        """The vehicle profile's name of UAV ``index`` (its own, or the fleet's ``sim.vehicle``)."""
        return self.uavs[index].vehicle or self.sim.vehicle

    def uav_model(self, index: int, mavlink: bool) -> str:
        """The profile model_based plans UAV ``index`` with: ``controller.model``, or for auto the
        UAV's vehicle profile where the fleet file names one (its own ``vehicle`` or
        ``sim.vehicle``), else over MAVLink its autopilot's (ardupilot: arducopter, px4: px4) and
        on the mock the ideal vehicle it flies."""
        if self.controller.model != "auto":
            return self.controller.model
        named = self.uavs[index].vehicle is not None or "vehicle" in self.sim.model_fields_set
        if named or not mavlink:
            return self.uav_vehicle(index)
        return AUTOPILOT_PROFILE[self.uav_autopilot(index)]

    def uav_max_speed(self, index: int) -> float:
        uav = self.uavs[index]
        return uav.max_speed if uav.max_speed is not None else self.uav_defaults.max_speed


def run_length_problem(config: FleetConfig, duration: float) -> tuple[str, str] | None:
    """(key, problem) if flying ``config`` for ``duration`` s (run.duration or ``--duration``)
    would exceed a limit on the run's length, else None: its buffers grow with it."""
    if not duration <= MAX_DURATION_S:
        return "run.duration", f"{duration:g} s is more than the limit of {MAX_DURATION_S:g} s (7 days)"
    rate = config.run.rate_hz
    ticks = max(1, round(duration * rate))  # as the runner counts them
    if ticks > MAX_TICKS:
        return "run.duration", (
            f"{duration:g} s at run.rate_hz {rate:g} is {ticks:,} control ticks, more than the limit of {MAX_TICKS:,}"
        )
    samples = ticks * len(config.uavs)
    if samples > MAX_UAV_TICKS:
        return "run.duration", (
            f"{ticks:,} ticks of {len(config.uavs)} UAVs are {samples:,} samples recorded,"
            f" more than the limit of {MAX_UAV_TICKS:,}"
        )
    region = config.region
    if region.polygon is not None:  # MovingPolygon draws every vertex velocity up front
        draws = math.ceil((duration + region.redraw_s) / region.redraw_s) + 1
        if draws > MAX_REGION_DRAWS:
            return "region.redraw_s", (
                f"{region.redraw_s:g} s over {duration:g} s is {draws:,} velocity draws, more than the limit of"
                f" {MAX_REGION_DRAWS:,}"
            )
        drawn = draws * len(region.polygon)
        if drawn > MAX_REGION_DRAWN_VERTICES:
            return "region.redraw_s", (
                f"{draws:,} velocity draws of {len(region.polygon):,} vertices are {drawn:,}, more than the limit"
                f" of {MAX_REGION_DRAWN_VERTICES:,}"
            )
    return None


def sigma_problem(config: FleetConfig, perimeter: float) -> str | None:
    """What is wrong with density.sigma for a region of this perimeter (m), or None: the coverage
    integrals cut every edge into sigma-long pieces, each tick (sigma 1e-5 m asked for 24 GB)."""
    sigma = min(config.density.sigma)
    if perimeter / sigma > MAX_PERIMETER_PER_SIGMA:
        return (
            f"{sigma:g} m is too small for a region of perimeter {perimeter:.6g} m: perimeter / sigma"
            f" {perimeter / sigma:.3g} is more than the limit of {MAX_PERIMETER_PER_SIGMA:g}"
            f" (sigma >= {perimeter / MAX_PERIMETER_PER_SIGMA:.3g} m)"
        )
    return None


def check_run_length(config: FleetConfig, duration: float, source: str) -> None:
    """``ConfigError`` if ``config`` cannot be flown for ``duration`` s (``gcs run --duration``)."""
    found = run_length_problem(config, duration)
    if found is not None:
        raise ConfigError(source, *found)
