"""What a run is made of, from its fleet file: the scheduler, the controller, the vehicles'
stopping models, the backend, and what the recording says of them.

The composition root: the one place that turns ``FleetConfig`` sections into the core's objects
(gcs.battery, gcs.control) and a backend (gcs.vehicles), so that nothing below needs to know the
fleet file.
"""

from __future__ import annotations

import json
import math
import os
import sys
from dataclasses import replace
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs import __version__
from gcs.battery import (
    BasePlan,
    ChargeModel,
    NaiveScheduler,
    PowerModel,
    Scheduler,
    ScheduleScheduler,
    SocScheduler,
)
from gcs.config import FleetConfig
from gcs.control import Controller, make_controller
from gcs.safety.fence import Fence
from gcs.vehicles.base import Backend
from gcs.vehicles.models import fleet_models


def display_available() -> bool:
    """Whether a viewer window could open here."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def default_rrd_path(config: FleetConfig, mock: bool) -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{stamp}-{'mock' if mock else 'mavlink'}-{config.controller.kind}.rrd"


def battery_base(config: FleetConfig) -> dict[str, Any]:
    """The numbers the covering bound needs (kept in the recording, for gcs inspect)."""
    b, u = config.battery, config.usv
    return {
        "policy": b.policy,
        "capacity_wh": b.capacity_wh,
        "hover_w": b.hover_w,
        "reserve": b.reserve,
        "charge_time_s": u.charge_time_s,
        "swap_time_s": u.swap_time_s,
        "pads": u.pads,
    }


def make_scheduler(config: FleetConfig) -> Scheduler:
    b, u = config.battery, config.usv
    plan = BasePlan(
        power=PowerModel(b.capacity_wh, b.hover_w, b.drag),
        charge=ChargeModel(u.charge_time_s, u.swap_time_s),
        pads=u.pads,
        reserve=b.reserve,
        margin=b.margin,
        transit_speed=config.transit.speed,
        descent_rate=config.transit.descent_rate,
    )
    if b.policy == "soc":
        return SocScheduler(plan, min_airborne=b.min_airborne, early_soc=b.early_soc, target_airborne=b.target_airborne)
    if b.policy == "naive":
        return NaiveScheduler(plan, threshold=b.naive_threshold)
    return ScheduleScheduler(b.schedule, plan)


def build_controller(config: FleetConfig, dt: float, mavlink: bool) -> Controller:
    """The fleet file's controller; model_based's vehicle models measured on the profiles' plant."""
    c = config.controller
    models = None
    if c.kind == "model_based":
        models = fleet_models(config, dt, mavlink)
        if c.latency_s > 0.0:  # what the vehicles do, seen through the links
            models = {uav: replace(m, response=m.response.delayed(c.latency_s)) for uav, m in models.items()}
    return make_controller(
        c.kind,
        c.k,
        c.basis.n,
        c.basis.period,
        mass_gain=c.mass_gain,
        basis_amplitude=c.basis.amplitude,
        dt=dt,
        models=models,
        accel=c.accel,
        memory_s=c.memory_s,
        coupling_m=min(config.density.sigma),
    )


def stopping_of(
    config: FleetConfig, dt: float, mavlink: bool
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Each UAV's response tail (n, L - 1: the share of a setpoint still to come m ticks on),
    acceleration limit (n,) and top speed (n,), for separation (gcs.safety.separation) and the commands'
    cap: from the vehicle model of its profile (what model_based plans with), delayed by
    ``controller.latency_s`` (the positions' age) as model_based's is."""
    models = fleet_models(config, dt, mavlink)
    latency = config.controller.latency_s
    tails = [
        (models[u.id].response.delayed(latency) if latency > 0.0 else models[u.id].response).tail for u in config.uavs
    ]
    tail = np.zeros((len(tails), max(1, max(t.size for t in tails))))
    for row, t in enumerate(tails):
        tail[row, : t.size] = t
    accel = np.array([models[u.id].accel for u in config.uavs], dtype=float)
    return tail, accel, np.array([models[u.id].top_speed for u in config.uavs], dtype=float)


def model_based_gains(config: FleetConfig, controller: Any, mavlink: bool) -> dict[str, dict[str, Any]]:
    """Per UAV: the vehicle model model_based plans with, its gain k (1/s) and its command's
    acceleration limit (m/s^2; None: none)."""
    out: dict[str, dict[str, Any]] = {}
    for i, uav in enumerate(config.uavs):
        accel = controller.command_accel(uav.id)
        out[uav.id] = {
            "model": config.uav_model(i, mavlink),
            "k": round(controller.gain(uav.id), 6),
            "accel": round(accel, 6) if math.isfinite(accel) else None,
        }
    return out


def make_backend(config: FleetConfig, mock: bool, source: str = "fleet file") -> Backend:
    if mock:
        from gcs.vehicles.mock import MockBackend

        return MockBackend(config, source)
    from gcs.vehicles.mavlink.backend import MavlinkBackend

    return MavlinkBackend(config, source)


def run_info(
    config: FleetConfig, mode: str, dt: float, fence: Fence | None, controller: Controller, mavlink: bool
) -> dict[str, Any]:
    """What the recording's ``run/info`` says of the run (what ``gcs inspect`` needs besides the ticks)."""
    c = config.controller
    info = {
        "mode": mode,
        "controller": c.kind,
        "uavs": [u.id for u in config.uavs],
        "dt": dt,
        "settle_s": config.run.settle_s,
        "arrival_m": config.run.arrival_m,
        "rate_hz": config.run.rate_hz,
        "seed": config.run.seed,
        "gcs_version": __version__,
        "battery_base": json.dumps(battery_base(config)),
        "min_separation_m": config.safety.min_separation_m,
    }
    if fence is not None:
        info["fence"] = json.dumps(fence.describe())
    if c.kind == "model_based":  # the gains its models chose: the fleet file may give none
        info["model_based"] = json.dumps(model_based_gains(config, controller, mavlink=mavlink))
    return info
