"""The controller (``controller``, its ``basis``) and the mock's disturbance (``disturbance``)."""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import Field, NonNegativeFloat, PositiveFloat, PositiveInt, field_validator, model_validator

from gcs.config.base import ModelKind, Strict
from gcs.config.limits import (
    MAX_ACCEL_MS2,
    MAX_BASIS_AMPLITUDE,
    MAX_BASIS_FUNCTIONS,
    MAX_GAIN_PER_S,
    MAX_LATENCY_S,
    MAX_SPEED_MS,
)
from gcs.control import CONTROLLER_KINDS, PAPER_GAIN


class BasisConfig(Strict):
    n: PositiveInt = Field(
        default=5, le=MAX_BASIS_FUNCTIONS, description="number of Fourier functions (1, cos wt, sin wt, ...)"
    )
    period: PositiveFloat = Field(default=2.0, description="period of the base frequency, s")
    amplitude: PositiveFloat = Field(
        default=1.0, le=MAX_BASIS_AMPLITUDE, description="scale of every basis function (the paper: 1)"
    )


class ControllerConfig(Strict):
    kind: str = Field(
        default="fatii",
        description="fatii (eq. 11), proportional (u = -k e), tvd (TVD-C), fatii_ff, model_based (real autopilots)",
    )
    k: Annotated[PositiveFloat, Field(le=MAX_GAIN_PER_S)] | None = Field(
        default=None, description="the gain k, 1/s; default 40 (the paper's), for model_based each vehicle model's"
    )
    mass_gain: bool = Field(default=True, description="use k_i = k + m_i / 4 (Theorem 1) rather than k")
    basis: BasisConfig = BasisConfig()
    model: ModelKind = Field(
        default="auto",
        description="model_based: the vehicle model; auto: the UAV's profile, or over MAVLink if none its autopilot's",
    )
    accel: Annotated[PositiveFloat, Field(le=MAX_ACCEL_MS2)] | None = Field(
        default=None, description="model_based: the command's acceleration limit, m/s^2; default 0.9 x the vehicle's"
    )
    memory_s: PositiveFloat | None = Field(
        default=None, description="model_based: the disturbance estimate's memory, s; default two basis periods"
    )
    latency_s: Annotated[float, Field(ge=0.0, le=MAX_LATENCY_S)] = Field(
        default=0.0,
        description="model_based: the links' round trip it plans with (setpoint out, position back), s;"
        " gcs run measures it and says when it is off",
    )

    @field_validator("kind")
    @classmethod
    def _known_kind(cls, v: str) -> str:
        if v not in CONTROLLER_KINDS:
            raise ValueError(f"unknown controller kind {v!r}; known: {', '.join(CONTROLLER_KINDS)}")
        return v

    @model_validator(mode="after")
    def _paper_gain(self) -> ControllerConfig:
        if self.k is None and self.kind != "model_based":  # model_based's k comes from its models
            object.__setattr__(self, "k", PAPER_GAIN)
        return self


class DisturbanceConfig(Strict):
    amplitude: NonNegativeFloat = Field(default=0.0, le=MAX_SPEED_MS, description="A of xi = A [cos wt, sin wt], m/s")
    omega: float = Field(default=math.pi, description="w of xi, rad/s")
