"""The linear response of a vehicle profile, measured on the plant, as the controller's model.

``model_based`` (gcs.control.model_based) plans with a vehicle's pulse response at the control
rate (gcs.control.response). For a profile it is measured here: one vehicle of that profile on
the plant (sim_backend.plant), hovering, given a setpoint step small enough that no limit of its
velocity loop (acceleration, jerk, tilt) is reached, its position read at every tick. Since the
profile is fitted to real SITL (ArduCopter's, PX4's), so is this model, the slow creep of PX4's
velocity integrator against SIH's linear drag included (``HORIZON_S``); and it holds on the real
vehicle as long as gcs's commands stay within the autopilot's acceleration limit, which
model_based's command shaping sees to.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from gcs.control.response import VehicleModel, VelocityResponse
from sim_backend.disturbance import RotatingWind
from sim_backend.plant import Law, VehiclePlant
from sim_backend.profiles import VehicleProfile

STEP_MPS = 0.01  # small: the shaper's jerk limit is not reached (it would be from about 0.1 m/s)
SETTLED = 1e-4  # the step's displacement per tick within this (relative) of the step: settled
# At most this long. PX4's velocity loop on SIH's linear drag settles slowly: its P alone holds 64 %
# of a step, the integrator brings the rest at about 0.15 /s, and a small step's velocity is within
# SETTLED only after 55 s (2.6 s of lag, most of it in that tail). Cut at 20 s, as it was, 1.6 % of
# the step was still to come, and the renormalised model missed the plant's small moves by 1.6
# times what tests/control/test_response.py allows.
HORIZON_S = 90.0


@lru_cache(maxsize=64)
def measure_response(profile: VehicleProfile, dt: float, physics_hz: float = 100.0) -> VelocityResponse:
    """The pulse response at control period dt of one vehicle of ``profile`` (exact for ``ideal``)."""
    if profile.ideal:
        return VelocityResponse.ideal(dt)
    plant = VehiclePlant(np.array([[0.0, 0.0, 10.0]]), [profile], RotatingWind(0.0, 0.0), physics_hz)
    plant.set_law(0, Law.VELOCITY)
    ticks = max(2, math.ceil(HORIZON_S / dt))
    step = np.array([STEP_MPS, 0.0, 0.0])
    x = [0.0]
    t = 0.0
    quiet = 0
    for _ in range(ticks):
        plant.command_velocity(0, step, t)
        plant.advance(t, dt, t)
        t += dt
        x.append(float(plant.position[0, 0]))
        per_tick = (x[-1] - x[-2]) / (dt * STEP_MPS)
        quiet = quiet + 1 if abs(per_tick - 1.0) < SETTLED else 0
        if quiet >= max(2, round(1.0 / dt)):  # settled for a second: the rest is ones
            break
    return VelocityResponse.from_step(dt, np.array(x), STEP_MPS, name=profile.name)


def vehicle_model(profile: VehicleProfile, dt: float) -> VehicleModel:
    """model_based's model of a vehicle of ``profile``: its response, and the acceleration it
    follows (the shaper's limit, or the tilt's where that is lower), and the fastest it flies.

    For PX4 (no shaper) that is the tilt's 9.8 m/s^2, of which a linear drag takes v m/s^2 at v
    m/s: the model's accel is the limit at rest. Half of it (what is left at half the top speed)
    was measured too (one UAV in the 2 m/s gusts, the step of coverage-loop.yaml): 3.9 mm instead
    of 7.9 mm of gust error, the step within 1 m at 16.4 s instead of 14.7 s; no reason to change."""
    return VehicleModel(
        measure_response(profile, dt), min(profile.accel_max, profile.lean_accel_max), profile.top_speed
    )


def model_error(profile: VehicleProfile, dt: float, amplitude: float, omega: float, periods: float = 4.0) -> float:
    """How far the profile's vehicle strays from its model while following a setpoint that turns
    at ``omega`` with ``amplitude`` m/s (the cancellation of a rotating wind): the largest
    difference, over the last half of ``periods`` turns, between the velocity the plant flies over
    each tick and the one the pulse response predicts (m/s). The setpoint starts from rest within
    the vehicle's acceleration limit, as model_based's shaping makes it."""
    model = vehicle_model(profile, dt)
    if profile.ideal:
        return 0.0
    plant = VehiclePlant(np.array([[0.0, 0.0, 10.0]]), [profile], RotatingWind(0.0, 0.0))
    plant.set_law(0, Law.VELOCITY)
    ticks = max(2, math.ceil(periods * 2.0 * math.pi / omega / dt))
    step = 0.9 * model.accel * dt
    u = np.zeros((ticks, 2))
    previous = np.zeros(2)
    for k in range(ticks):
        want = amplitude * np.array([math.cos(omega * k * dt), math.sin(omega * k * dt)])
        change = want - previous
        size = float(np.hypot(*change))
        previous = previous + (change * min(1.0, step / size) if size > 0 else 0.0)
        u[k] = previous
    x = [plant.position[0, :2].copy()]
    for k in range(ticks):
        plant.command_velocity(0, u[k], k * dt)
        plant.advance(k * dt, dt, k * dt)
        x.append(plant.position[0, :2].copy())
    flown = np.diff(np.array(x), axis=0) / dt
    g = model.response.pulse
    predicted = np.stack([np.convolve(u[:, axis], g)[:ticks] for axis in (0, 1)], axis=1)
    late = slice(ticks // 2, ticks)
    return float(np.hypot(*(flown[late] - predicted[late]).T).max())
