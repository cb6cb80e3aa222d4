"""Bad input: every mistake exits 2 with one message naming the file, the key and the problem."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from gcs.cli import main
from gcs.config import ConfigError, load_fleet


def run_cli(args: list[str], capsys) -> tuple[int, str]:
    code = main(args)
    err = capsys.readouterr().err
    return code, err


def write(tmp_path: Path, text: str, name: str = "fleet.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


MINIMAL = """\
region:
  polygon: [[0, 0], [100, 0], [100, 100], [0, 100]]
uavs:
  - {id: a, start: [10, 10]}
  - {id: b, start: [90, 90]}
"""


def test_the_example_fleet_file_is_valid(fleet_file):
    config = load_fleet(fleet_file)
    assert len(config.uavs) == 8
    assert config.controller.kind == "fatii" and config.controller.k == 40
    assert config.density.sigma == [30.0, 30.0]


@pytest.mark.parametrize(
    ("override", "key", "words"),
    [
        ("region.polygon=[[0,0],[1,1]]", "region.polygon", "at least 3 vertices"),
        ("controller.k=-1", "controller.k", "greater than 0"),
        ("controller.kind=pid", "controller.kind", "unknown controller kind 'pid'"),
        ("controller.kk=3", "controller.kk", "unknown key 'kk'"),
        ("density.sigma=[0, 30]", "density.sigma", "greater than 0"),
        ("run.rate_hz=0", "run.rate_hz", "greater than 0"),
        ("battery.schedule=[{at: 30, leave: 3}]", "battery.schedule", "removes more UAVs (3) than the fleet has (2)"),
        ("controller.k=abc", "controller.k", "valid number"),
        ("uavs.1.id=a", "uavs", "duplicate UAV id 'a'"),
        ("run.duration=[1, 2]", "run.duration", "valid number"),
    ],
)
def test_a_bad_override_exits_2_naming_file_key_and_problem(tmp_path, capsys, override, key, words):
    path = write(tmp_path, MINIMAL)
    code, err = run_cli(["run", "--fleet", str(path), "--mock", "--set", override, "--quiet"], capsys)
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert str(path) in err and key in err and words in err


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("region: [1, 2\n", "YAML syntax error at line 2"),
        ("", "the file is empty"),
        ("- just\n- a list\n", "a fleet file is a mapping"),
        (
            MINIMAL.replace("polygon: [[0, 0], [100, 0], [100, 100], [0, 100]]", "polygon: [[0, 0], [1, 1]]"),
            "region.polygon",
        ),
        (MINIMAL + "controler: {k: 3}\n", "controler: unknown key 'controler'"),
        (MINIMAL.replace("id: b", "id: a"), "duplicate UAV id 'a'"),
        (MINIMAL + "density: {sigma: [30, 0]}\n", "density.sigma"),
        (MINIMAL + "controller: {k: forty}\n", "controller.k"),
        (MINIMAL + "battery: {schedule: [{at: 10, return: 1}]}\n", "returns more UAVs than have left"),
        (MINIMAL.replace("uavs:", "uavz:"), "unknown key 'uavz'"),
    ],
    ids=[
        "syntax",
        "empty",
        "not-a-mapping",
        "short-polygon",
        "unknown-key",
        "duplicate-id",
        "zero-sigma",
        "non-numeric",
        "over-return",
        "missing-uavs",
    ],
)
def test_a_bad_file_exits_2_with_one_message(tmp_path, capsys, text, words):
    path = write(tmp_path, text)
    code, err = run_cli(["run", "--fleet", str(path), "--mock", "--quiet"], capsys)
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert str(path) in err and words in err


def test_a_missing_file_exits_2(tmp_path, capsys):
    code, err = run_cli(["run", "--fleet", str(tmp_path / "nope.yaml"), "--mock"], capsys)
    assert code == 2 and "nope.yaml: no such file" in err


def test_a_mock_uav_without_a_start_is_named(tmp_path, capsys):
    path = write(tmp_path, MINIMAL.replace("{id: b, start: [90, 90]}", "{id: b}"))
    code, err = run_cli(["run", "--fleet", str(path), "--mock", "--quiet"], capsys)
    assert code == 2 and "uavs.1.start" in err


def test_overrides_set_values_by_dotted_path(tmp_path):
    path = write(tmp_path, MINIMAL)
    config = load_fleet(path, ["controller.k=10", "uavs.0.start=[5, 6]", "run.seed=3", "disturbance.amplitude=2.5"])
    assert config.controller.k == 10.0
    assert config.uavs[0].start == [5.0, 6.0]
    assert config.run.seed == 3 and config.disturbance.amplitude == 2.5
    with pytest.raises(ConfigError, match="expected KEY=VALUE"):
        load_fleet(path, ["controller.k"])


@pytest.mark.slow(seconds=2)
def test_bad_input_has_no_traceback_from_the_installed_command(tmp_path):
    path = write(tmp_path, "region: [1, 2\n")
    proc = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "run", "--fleet", str(path), "--mock"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and "YAML syntax error" in proc.stderr


@pytest.mark.parametrize(
    "example", sorted((Path(__file__).resolve().parents[1] / "examples").glob("*.yaml")), ids=lambda p: p.name
)
def test_every_example_fleet_file_is_valid(example):
    config = load_fleet(example)
    endpoints = [bool(u.endpoint) for u in config.uavs]
    assert all(endpoints) or not any(endpoints)  # a MAVLink fleet, or a mock-only one
    sysids = [(u.endpoint, config.uav_sysid(i)) for i, u in enumerate(config.uavs)]
    assert len(set(sysids)) == len(sysids)


def test_each_uav_takes_its_own_vehicle_profile_or_the_fleet_s(fleet_file):
    from gcs.vehicles.models import fleet_profiles

    config = load_fleet(fleet_file, ["sim.vehicle=arducopter", "uavs.2.vehicle=px4", "sim.climb_rate=3"])
    profiles = fleet_profiles(config)
    assert [p.name for p in profiles[:4]] == ["arducopter", "arducopter", "px4", "arducopter"]
    assert all(p.climb_rate == 3.0 for p in profiles)  # sim's overrides apply to every profile
    assert [p.name for p in fleet_profiles(load_fleet(fleet_file))] == ["ideal"] * 8  # fleet.yaml's


@pytest.mark.parametrize(
    ("override", "key", "words"),
    [
        ("sim.velocity_tau_s=0.6", "sim.velocity_tau_s", "sim.vehicle"),
        ("sim.brake_s=1.5", "sim.brake_s", "sim.vehicle"),
        ("mock.climb_rate=3", "mock.climb_rate", "sim.climb_rate"),
        ("sim.vehicle=arducoptr", "sim.vehicle", "'arducopter'"),
    ],
)
def test_keys_that_moved_to_the_vehicle_profiles_say_where(tmp_path, capsys, override, key, words):
    code, err = run_cli(["run", "--fleet", str(write(tmp_path, MINIMAL)), "--mock", "--set", override], capsys)
    assert code == 2
    assert f"{key}:" in err and words in err


def test_model_based_takes_its_gain_from_its_models_and_the_others_the_papers(tmp_path):
    path = write(tmp_path, MINIMAL)
    assert load_fleet(path).controller.k == 40
    assert load_fleet(path, ["controller.kind=model_based"]).controller.k is None
    assert load_fleet(path, ["controller.kind=model_based", "controller.k=2"]).controller.k == 2.0
    assert load_fleet(path, ["controller.k=null"]).controller.k == 40  # fatii: the paper's


def test_model_based_plans_with_the_profile_named_or_else_the_autopilots(tmp_path):
    path = write(tmp_path, MINIMAL + "  - {id: c, start: [50, 50], autopilot: px4}\n")
    plain = load_fleet(path)
    # Nothing named: the mock flies the ideal vehicle, a real fleet is modelled by its autopilot.
    assert [plain.uav_model(i, mavlink=False) for i in range(3)] == ["ideal"] * 3
    assert [plain.uav_model(i, mavlink=True) for i in range(3)] == ["arducopter", "arducopter", "px4"]
    named = load_fleet(path, ["sim.vehicle=arducopter", "uavs.1.vehicle=px4"])
    assert [named.uav_model(i, mavlink=True) for i in range(3)] == ["arducopter", "px4", "arducopter"]
    assert [named.uav_model(i, mavlink=False) for i in range(3)] == ["arducopter", "px4", "arducopter"]
    forced = load_fleet(path, ["controller.model=ideal"])
    assert [forced.uav_model(i, mavlink=True) for i in range(3)] == ["ideal"] * 3
    with pytest.raises(ConfigError, match=r"controller\.model"):
        load_fleet(path, ["controller.model=boat"])
