"""Separation and the fence (``safety``, docs/safety.md)."""

from __future__ import annotations

from pydantic import Field, NonNegativeFloat, model_validator

from gcs.config.base import Altitude, Strict
from gcs.config.limits import MAX_ALTITUDE_M, MAX_COORDINATE_M


class FenceConfig(Strict):
    """Where the fleet may fly: a polygon and an altitude band (docs/safety.md)."""

    enabled: bool = Field(default=True, description="hold every setpoint inside the fence; report who is outside")
    margin_m: NonNegativeFloat = Field(
        default=20.0, le=MAX_COORDINATE_M, description="the fence is the flood region grown by this much, m"
    )
    geojson: str | None = Field(
        default=None,
        min_length=1,
        description="a fixed fence polygon (GeoJSON, lon/lat) instead, relative to the fleet file",
    )
    min_altitude_m: NonNegativeFloat = Field(
        default=2.0, le=MAX_ALTITUDE_M, description="the altitude band's floor for flying UAVs, m"
    )
    max_altitude_m: Altitude | None = Field(
        default=None, description="the altitude band's ceiling, m (none: no ceiling)"
    )

    @model_validator(mode="after")
    def _band(self) -> FenceConfig:
        if self.max_altitude_m is not None and self.max_altitude_m <= self.min_altitude_m:
            raise ValueError(
                f"max_altitude_m: {self.max_altitude_m:g} m is not above min_altitude_m ({self.min_altitude_m:g} m)"
            )
        return self


class SafetyConfig(Strict):
    """Separation between the fleet's UAVs and the fence (docs/safety.md)."""

    min_separation_m: NonNegativeFloat = Field(
        default=5.0,
        le=1000.0,
        description="no two covering UAVs closer than this in the plane (0: not enforced)",
    )
    fence: FenceConfig = FenceConfig()
