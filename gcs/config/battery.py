"""The batteries and their scheduler (``battery``), and the flight home (``transit``)."""

from __future__ import annotations

from collections import Counter
from typing import Annotated, Literal

from pydantic import Field, NonNegativeFloat, PositiveFloat, PositiveInt, field_validator, model_validator

from gcs.config.base import Speed, Strict, at_least
from gcs.config.limits import (
    MAX_CAPACITY_WH,
    MAX_DRAG,
    MAX_POWER_W,
    MAX_SCHEDULE_EVENTS,
    MAX_UAVS,
    MIN_CAPACITY_WH,
    MIN_POWER_W,
)


class ScheduledEvent(Strict):
    at: NonNegativeFloat = Field(description="time of the event, s")
    leave: PositiveInt | list[str] | None = Field(default=None, description="how many (or which) UAVs leave")
    return_: PositiveInt | None = Field(default=None, alias="return", description="how many UAVs are launched again")

    @field_validator("leave")
    @classmethod
    def _distinct(cls, v: int | list[str] | None) -> int | list[str] | None:
        if isinstance(v, list):
            if not v:
                raise ValueError("an empty list names no UAV")
            twice = [u for u, n in Counter(v).items() if n > 1]
            if twice:
                raise ValueError(f"UAV {twice[0]!r} is named more than once")
        return v

    @model_validator(mode="after")
    def _one_action(self) -> ScheduledEvent:
        if (self.leave is None) == (self.return_ is None):
            raise ValueError("each scheduled event needs exactly one of 'leave' or 'return'")
        return self


class BatteryConfig(Strict):
    policy: Literal["schedule", "soc", "naive"] = Field(
        default="schedule", description="schedule: the scripted events; soc: by energy; naive: at a fixed charge"
    )
    schedule: list[ScheduledEvent] = Field(default_factory=list, max_length=MAX_SCHEDULE_EVENTS)
    capacity_wh: Annotated[PositiveFloat, Field(le=MAX_CAPACITY_WH), at_least(MIN_CAPACITY_WH, "Wh")] = Field(
        default=60.0, description="energy of a full battery, Wh"
    )
    hover_w: Annotated[PositiveFloat, Field(le=MAX_POWER_W), at_least(MIN_POWER_W, "W")] = Field(
        default=360.0, description="power hovering, W (endurance = capacity / hover)"
    )
    drag: NonNegativeFloat = Field(default=0.002, le=MAX_DRAG, description="power grows by hover_w * drag * speed^2")
    reserve: float = Field(default=0.2, ge=0, lt=1, description="state of charge a UAV lands with")
    margin: float = Field(default=0.05, ge=0, lt=1, description="added to every energy estimate, of the capacity")
    min_airborne: int = Field(
        default=1, ge=0, le=MAX_UAVS, description="soc: covering UAVs never fewer than this, while feasible"
    )
    early_soc: float = Field(default=0.6, ge=0, le=1, description="soc: below this a UAV may go early to an idle pad")
    target_airborne: int | None = Field(
        default=None,
        ge=1,
        le=MAX_UAVS,
        description="soc: launch charged UAVs while fewer cover; default: what the pads sustain",
    )
    naive_threshold: float = Field(default=0.3, ge=0, le=1, description="naive: leave at this state of charge")
    start_soc: float = Field(default=1.0, gt=0, le=1, description="mock: state of charge at the start")


class TransitConfig(Strict):
    speed: Speed = Field(default=10.0, description="speed of a UAV flying to the USV, m/s")
    land_radius: PositiveFloat = Field(default=1.0, description="horizontal distance to the USV to start landing, m")
    descent_rate: Speed = Field(default=1.5, description="descent onto the USV under gcs's control, m/s")
    landing_timeout_s: PositiveFloat = Field(
        default=120.0, description="a landing not done this long after it began: an event, the UAV unavailable"
    )
