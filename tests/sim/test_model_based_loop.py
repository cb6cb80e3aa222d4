"""model_based on the arducopter profile, the whole loop on the in-process mock.

The figures of the issue's goals are ``gcs bench controller``'s; these check the behaviour they
rest on: the disturbance cancelled down to the bound docs/sitl.md derives, a large step taken
without overshoot, and the SITL example flying it by default.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from gcs.bench.controller import STEP_FLEET, Case, fly
from gcs.config import load_fleet
from gcs.run import RunOptions, run_fleet
from gcs.run.build import build_controller
from sim_backend.profiles import profile
from sim_backend.response import model_error

ROOT = Path(__file__).resolve().parents[2]
GUST = 2.0  # m/s
OMEGA = 2 * math.pi / 10  # the gusts' period: 10 s


def one_uav(tmp_path: Path, kind: str) -> Path:
    fleet = {
        "region": {"polygon": [[-100, -100], [100, -100], [100, 100], [-100, 100]], "vertex_speed": [0.0, 0.0]},
        "density": {"sigma": [30.0, 30.0]},
        "usv": {"start": [0.0, 0.0], "velocity": [0.0, 0.0]},
        "controller": {"kind": kind, "basis": {"n": 5, "period": 10.0}},
        "disturbance": {"amplitude": GUST, "omega": OMEGA},
        "run": {"duration": 80.0, "rate_hz": 20.0, "settle_s": 30.0},
        "sim": {"vehicle": "arducopter"},
        "uav_defaults": {"max_speed": 10.0},
        "uavs": [{"id": "uav1", "start": [10.0, 5.0]}],
    }
    path = tmp_path / f"{kind}.yaml"
    path.write_text(yaml.safe_dump(fleet))
    return path


def late_errors(path: Path, overrides: list[str], after_s: float) -> np.ndarray:
    config = load_fleet(path, overrides)
    errors: list[float] = []

    def tick(record) -> None:
        if record.t >= after_s:
            errors.append(float(record.error[0]))

    run_fleet(config, RunOptions(mock=True, rrd=path.with_suffix(".rrd"), quiet=True), out=io.StringIO(), on_tick=tick)
    return np.array(errors)


@pytest.mark.slow(seconds=5)
def test_it_cancels_a_disturbance_in_its_basis_down_to_the_models_error_over_k(tmp_path):
    """docs/sitl.md: once the estimate has converged, what is left of the gust is the vehicle's
    departure from its model while cancelling it, delta; the feedback, seeing p' = u through the
    Smith prediction, holds the error it causes below delta / k."""
    path = one_uav(tmp_path, "model_based")
    config = load_fleet(path)
    dt = 1.0 / config.run.rate_hz
    k = build_controller(config, dt, mavlink=False).gain("uav1")
    bound = model_error(profile("arducopter"), dt, GUST, OMEGA) / k
    assert 0.0 < bound < 0.05
    errors = late_errors(path, [], after_s=50.0)
    assert errors.max() < bound
    # Without the estimate, the same gain leaves about |xi| / k of the gust.
    unaided = late_errors(path, ["controller.kind=proportional", f"controller.k={k}"], after_s=50.0)
    assert unaided.mean() > 0.5 * GUST / k > 20 * bound


@pytest.mark.slow(seconds=5)
def test_a_large_step_does_not_overshoot_an_acceleration_limited_vehicle():
    """coverage-loop.yaml from about 25 m, where on real SITL the proportional law overshot and
    swung for 55 s: within 1 m for good in 20 s, and never more than 20 % past the target."""
    result = fly(Case("model_based", STEP_FLEET, ("sim.vehicle=arducopter", "controller.kind=model_based",
                                                  "controller.k=null"), "step"))  # fmt: skip
    assert min(result["initial_error_m"]) > 20.0
    assert result["below_1m_from_s"] <= 20.0
    assert max(result["overshoot"]) <= 0.2
    baseline = fly(Case("p", STEP_FLEET, ("sim.vehicle=arducopter", "controller.kind=proportional"), "step"))
    assert max(baseline["overshoot"]) > 0.5  # the data's behaviour, which the profile reproduces


@pytest.mark.slow(seconds=5)
@pytest.mark.parametrize("example", ["fleet-ardupilot-sitl.yaml", "fleet-px4-sitl.yaml"])
def test_the_sitl_examples_fly_model_based_with_the_models_gains_and_settle(tmp_path, example):
    config = load_fleet(ROOT / "examples" / example)
    assert config.controller.kind == "model_based" and config.controller.k is None
    summary, status = run_fleet(config, RunOptions(mock=True, rrd=tmp_path / "run.rrd", quiet=True), out=io.StringIO())
    assert status == 0
    assert summary["tracking_error_m"]["settled_rms"] < 0.5
    kinds = [e["kind"] for e in summary["events"]]
    assert kinds.count("leave") == kinds.count("landed") == kinds.count("rejoin") == 2


def test_the_recording_says_which_gains_the_models_chose(tmp_path):
    import json

    from gcs.record.reader import read_run

    config = load_fleet(ROOT / "examples" / "fleet-ardupilot-sitl.yaml", ["run.duration=1"])
    rrd = tmp_path / "run.rrd"
    run_fleet(config, RunOptions(mock=True, rrd=rrd, quiet=True), out=io.StringIO())
    gains = json.loads(read_run(rrd).info["model_based"])
    assert set(gains) == {u.id for u in config.uavs}
    assert all(g["model"] == "arducopter" and 1.0 < g["k"] < 2.5 and g["accel"] > 2.0 for g in gains.values())
