"""What every section of the fleet file's schema is built from: ``ConfigError``, the strict
base model, and the value types with their limits."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, PositiveFloat

from gcs.config.limits import (
    MAX_ALTITUDE_M,
    MAX_COORDINATE_M,
    MAX_SIGMA_M,
    MAX_SPEED_MS,
    MIN_CHARGE_S,
    MIN_SIGMA_M,
)
from sim_backend.profiles import PROFILE_NAMES


class ConfigError(Exception):
    """A user's mistake in a fleet file or an override: file, key and problem."""

    def __init__(self, source: str, key: str | None, problem: str) -> None:
        self.source, self.key, self.problem = source, key, problem
        where = f"{source}: {key}" if key else source
        super().__init__(f"{where}: {problem}")


def at_least(low: float, unit: str) -> AfterValidator:
    """A lower limit with its own message (``gt=0`` keeps pydantic's for zero and below)."""

    def check(value: float) -> float:
        if value < low:
            raise ValueError(f"{value:g} {unit} is below the limit of {low:g} {unit}")
        return value

    return AfterValidator(check)


Coordinate = Annotated[float, Field(ge=-MAX_COORDINATE_M, le=MAX_COORDINATE_M)]
Point = Annotated[list[Coordinate], Field(min_length=2, max_length=2)]
SpeedComponent = Annotated[float, Field(ge=-MAX_SPEED_MS, le=MAX_SPEED_MS)]
Velocity = Annotated[list[SpeedComponent], Field(min_length=2, max_length=2)]
Speed = Annotated[PositiveFloat, Field(le=MAX_SPEED_MS)]
Altitude = Annotated[PositiveFloat, Field(le=MAX_ALTITUDE_M)]
Sigma = Annotated[PositiveFloat, Field(le=MAX_SIGMA_M), at_least(MIN_SIGMA_M, "m")]
ChargeTime = Annotated[PositiveFloat, at_least(MIN_CHARGE_S, "s")]
VehicleKind = Literal[PROFILE_NAMES]  # type: ignore[valid-type]
ModelKind = Literal[("auto", *PROFILE_NAMES)]  # type: ignore[valid-type]
AUTOPILOT_PROFILE = {"ardupilot": "arducopter", "px4": "px4"}  # what model_based assumes of a real one


class Strict(BaseModel):
    # allow_inf_nan: NaN or inf anywhere (list items too) is refused; NaN vertices crashed GEOS.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
