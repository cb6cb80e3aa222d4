"""Fleet files that crashed, hung or exhausted memory (issue 12, defect 11): each is now one
``ConfigError`` naming the file, the key and the problem, and exit status 2 from the CLI."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

import gcs.config as limits
from gcs.cli import main
from gcs.config import ConfigError, load_fleet

ROOT = Path(__file__).resolve().parents[1]
FLEET = ROOT / "fleet.yaml"
GEOJSON_FLEET = ROOT / "examples" / "fleet-geojson.yaml"
MINIMAL = """\
region:
  polygon: [[0, 0], [100, 0], [100, 100], [0, 100]]
uavs:
  - {id: a, start: [10, 10]}
  - {id: b, start: [90, 90]}
"""
UAVS = MINIMAL[MINIMAL.index("uavs:") :]
# A small ring near fleet.yaml's origin (ArduPilot SITL's CMAC), [lon, lat].
RING = [[149.1650, -35.3630], [149.1660, -35.3630], [149.1660, -35.3620], [149.1650, -35.3620], [149.1650, -35.3630]]


def write(tmp_path: Path, text: str, name: str = "fleet.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def refused(path: Path, overrides: list[str] = (), key: str | None = None, words: str = "") -> ConfigError:
    """Loading as the CLI does raises a ConfigError naming ``key`` and saying ``words``."""
    with pytest.raises(ConfigError) as err:
        load_fleet(path, list(overrides))
    assert str(path) in str(err.value) or err.value.source.startswith("--set")
    if key is not None:
        assert err.value.key == key, err.value
    assert words in err.value.problem, err.value
    return err.value


def geojson(tmp_path: Path, ring: list[list[float]], name: str = "flood.geojson") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps({"type": "Polygon", "coordinates": [ring]}))
    return path


def circle(n: int, radius_deg: float = 0.001) -> list[list[float]]:
    ring = [
        [149.165 + radius_deg * math.cos(2 * math.pi * k / n), -35.363 + radius_deg * math.sin(2 * math.pi * k / n)]
        for k in range(n)
    ]
    return [*ring, ring[0]]


# --- every fleet file of the repository still loads -------------------------------------------


@pytest.mark.parametrize(
    "path",
    [FLEET, *sorted((ROOT / "examples").glob("*.yaml")), *sorted((ROOT / "sim_backend" / "data").rglob("*.yaml"))],
    ids=lambda p: str(p.relative_to(ROOT)),
)
def test_every_fleet_file_of_the_repository_is_within_the_limits(path):
    config = load_fleet(path)
    assert limits.run_length_problem(config, config.run.duration) is None


# --- NaN and inf, anywhere --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("region.polygon=[[0, 0], [.nan, 0], [100, 100]]", "region.polygon.1.0"),
        ("region.polygon=[[0, 0], [100, .inf], [100, 100]]", "region.polygon.1.1"),
        ("usv.start=[.nan, 0]", "usv.start.0"),
        ("usv.velocity=[0, -.inf]", "usv.velocity.1"),
        ("uavs.1.start=[.nan, 5]", "uavs.1.start.0"),
        ("origin.alt=.nan", "origin.alt"),
        ("controller.k=nan", "controller.k"),
        ("controller.k=.inf", "controller.k"),
        ("density.sigma=[30, .inf]", "density.sigma.1"),
        ("run.duration=.inf", "run.duration"),
        ("disturbance.omega=.nan", "disturbance.omega"),
        ("battery.schedule=[{at: .nan, leave: 1}]", "battery.schedule.0.at"),
        ("transit.landing_timeout_s=.inf", "transit.landing_timeout_s"),
        ("mavlink.ready_timeout_s=inf", "mavlink.ready_timeout_s"),
    ],
)
def test_non_finite_numbers_are_refused_everywhere(tmp_path, override, key):
    refused(write(tmp_path, MINIMAL), [override], key, "finite number")


def test_a_nan_vertex_in_the_file_itself_is_named(tmp_path):
    path = write(tmp_path, MINIMAL.replace("[100, 0]", "[.nan, 0]"))
    refused(path, key="region.polygon.1.0", words="finite number")


# --- polygons that enclose nothing, or cross themselves ---------------------------------------


@pytest.mark.parametrize(
    ("polygon", "words"),
    [
        ("[[5, 5], [5, 5], [5, 5]]", "encloses no area"),
        ("[[0, 0], [50, 0], [100, 0]]", "encloses no area"),
        ("[[0, 0], [50, 0], [100, 0], [50, 0]]", "encloses no area"),
        ("[[0, 0], [100, 100], [100, 0], [0, 100]]", "cross or touch at (50, 50)"),
        ("[[0, 0], [100, 0], [100, 100], [50, 0], [0, 100]]", "cross or touch at (50, 0)"),
    ],
    ids=["identical", "collinear", "collinear-back", "bow-tie", "touching"],
)
def test_a_polygon_must_enclose_an_area_without_crossing_itself(tmp_path, polygon, words):
    refused(write(tmp_path, MINIMAL), [f"region.polygon={polygon}"], "region.polygon", words)


def test_a_closed_ring_and_a_repeated_vertex_are_still_polygons(tmp_path):
    path = write(tmp_path, MINIMAL)
    load_fleet(path, ["region.polygon=[[0, 0], [100, 0], [100, 100], [0, 100], [0, 0]]"])
    load_fleet(path, ["region.polygon=[[0, 0], [0, 0], [100, 0], [100, 100], [0, 100]]"])


@pytest.mark.slow(seconds=5)
def test_a_polygon_of_too_many_vertices_is_refused(tmp_path):
    # Counted before any geometry, so one vertex repeated (by a YAML alias: PyYAML parses ~100 KB/s) will do.
    vertices = "[&v [0, 0], " + ", ".join(["*v"] * limits.MAX_REGION_VERTICES) + "]"
    refused(write(tmp_path, MINIMAL), [f"region.polygon={vertices}"], "region.polygon", "limit of 100000")


# --- bounds on what sizes memory or time ------------------------------------------------------


@pytest.mark.parametrize(
    ("override", "key", "words"),
    [
        ("controller.k=1e308", "controller.k", "less than or equal to 10000"),
        ("controller.accel=1000", "controller.accel", "less than or equal to 100"),
        ("controller.basis.n=10000000", "controller.basis.n", "less than or equal to 101"),
        ("controller.basis.amplitude=1e6", "controller.basis.amplitude", "less than or equal to 100"),
        ("controller.basis.period=0.01", "controller.basis.period", "shorter than two control ticks"),
        ("controller.memory_s=0.001", "controller.memory_s", "shorter than a control tick"),
        ("run.duration=1e12", "run.duration", "less than or equal to 604800"),
        ("run.duration=600000", "run.duration", "more than the limit of 2,500,000"),
        ("run.rate_hz=1e9", "run.rate_hz", "less than or equal to 1000"),
        ("run.rate_hz=0.5", "run.rate_hz", "below the limit of 1 Hz"),
        ("run.seed=-1", "run.seed", "greater than or equal to 0"),
        ("region.redraw_s=1e-7", "region.redraw_s", "below the limit of 0.01 s"),
        ("density.sigma=[1e-300, 30]", "density.sigma.0", "below the limit of 0.001 m"),
        ("density.sigma=[30, 1e9]", "density.sigma.1", "less than or equal to 1000000"),
        ("density.sigma=[0.002, 30]", "density.sigma", "perimeter / sigma"),
        ("mock.substeps=100000", "mock.substeps", "less than or equal to 1000"),
        ("sim.physics_hz=1e9", "sim.physics_hz", "less than or equal to 10000"),
        ("mavlink.telemetry_hz=1e9", "mavlink.telemetry_hz", "less than or equal to 1000"),
        ("mavlink.command_retries=1000", "mavlink.command_retries", "less than or equal to 10"),
        ("usv.pads=1000000000", "usv.pads", "less than or equal to 1024"),
        ("usv.charge_time_s=1e-300", "usv.charge_time_s", "below the limit of 1 s"),
        ("usv.velocity=[1000, 0]", "usv.velocity.0", "less than or equal to 100"),
        ("usv.start=[1e300, 0]", "usv.start.0", "less than or equal to 10000000"),
        ("uav_defaults.max_speed=1e6", "uav_defaults.max_speed", "less than or equal to 100"),
        ("uavs.0.altitude=1e6", "uavs.0.altitude", "less than or equal to 10000"),
        ("transit.speed=1e6", "transit.speed", "less than or equal to 100"),
        ("region.vertex_speed=[0, 1e6]", "region.vertex_speed.1", "less than or equal to 100"),
        ("disturbance.amplitude=1e6", "disturbance.amplitude", "less than or equal to 100"),
        ("battery.capacity_wh=5e-324", "battery.capacity_wh", "below the limit of 0.01 Wh"),
        ("battery.hover_w=1e300", "battery.hover_w", "less than or equal to 1000000"),
        ("battery.drag=1e300", "battery.drag", "less than or equal to 1"),
        ("battery.target_airborne=100000", "battery.target_airborne", "less than or equal to 1024"),
        ("origin.alt=1e9", "origin.alt", "less than or equal to 10000"),
    ],
)
def test_values_that_size_memory_or_time_are_bounded(override, key, words):
    error = refused(FLEET, [override], key, words)
    assert error.source == f"{FLEET} (--set {override.partition('=')[0]})"


def test_the_length_of_the_run_is_bounded_in_ticks_and_in_samples(tmp_path):
    uavs = "".join(f"  - {{id: u{i}, start: [{10 + i}, 10]}}\n" for i in range(20))
    path = write(tmp_path, MINIMAL.split("uavs:")[0] + "uavs:\n" + uavs)
    load_fleet(path, ["run.duration=20000", "run.rate_hz=50"])  # 1e6 ticks x 20 UAVs: 2e7, the limit
    refused(path, ["run.duration=20002", "run.rate_hz=50"], "run.duration", "samples recorded")


def test_redraws_of_the_flood_are_bounded_in_number_and_in_vertices(tmp_path):
    path = write(tmp_path, MINIMAL)
    refused(path, ["run.duration=600000", "run.rate_hz=1", "region.redraw_s=0.1"], "region.redraw_s", "1,000,000")
    ring = [
        [round(500 * math.cos(2 * math.pi * k / 200), 6), round(500 * math.sin(2 * math.pi * k / 200), 6)]
        for k in range(200)
    ]
    refused(
        path,
        [f"region.polygon={json.dumps(ring)}", "run.duration=500000", "run.rate_hz=1", "region.redraw_s=1"],
        "region.redraw_s",
        "limit of 10,000,000",
    )


@pytest.mark.slow(seconds=6)
def test_too_many_uavs_schedule_events_or_frames(tmp_path):
    many = json.dumps([{"id": f"u{i}", "start": [1, 1]} for i in range(limits.MAX_UAVS + 1)])
    refused(write(tmp_path, MINIMAL), [f"uavs={many}"], "uavs", "at most 1024 items")
    events = json.dumps([{"at": i, "leave": 1} if i % 2 == 0 else {"at": i, "return": 1} for i in range(10_001)])
    refused(write(tmp_path, MINIMAL), [f"battery.schedule={events}"], "battery.schedule", "at most 10000 items")
    frames = json.dumps([{"t": i, "geojson": "nowhere.geojson"} for i in range(limits.MAX_REGION_FRAMES + 1)])
    refused(GEOJSON_FLEET, [f"region.frames={frames}"], "region.frames", "limit of 1000")


# --- scheduled leaves and sysids --------------------------------------------------------------


def test_a_leave_naming_a_uav_twice_none_or_an_unknown_one_is_refused():
    refused(FLEET, ["battery.schedule=[{at: 30, leave: [uav1, uav1]}]"], "battery.schedule.0.leave", "'uav1'")
    refused(FLEET, ["battery.schedule=[{at: 30, leave: []}]"], "battery.schedule.0.leave", "names no UAV")
    refused(FLEET, ["battery.schedule=[{at: 30, leave: [uav9]}]"], "battery.schedule", "unknown UAV 'uav9'")


def test_one_vehicle_per_sysid_on_each_endpoint():
    mavlink = ROOT / "examples" / "fleet-mavlink.yaml"  # uav5 to uav8 share udpin:127.0.0.1:14550
    refused(mavlink, ["uavs.5.sysid=5"], "uavs.5.sysid", "'uav6' and 'uav5' share endpoint udpin:127.0.0.1:14550")
    refused(mavlink, ["uavs.4.sysid=6", "uavs.5.sysid=null"], "uavs.5.sysid", "sysid 6")  # its row + 1, 6
    refused(mavlink, ["usv.endpoint=udpin:127.0.0.1:14550", "usv.sysid=7"], "usv.sysid", "the USV and UAV 'uav7'")
    load_fleet(mavlink, ["usv.endpoint=udpin:127.0.0.1:14550"])  # its own sysid, 250: fine
    load_fleet(mavlink, ["uavs.0.sysid=5"])  # the same sysid on another endpoint: fine


@pytest.mark.parametrize(
    ("endpoint", "words"),
    [
        ("foo://bar", "gcs flies udpin:, udpout: and tcp: endpoints"),
        ("udpin:127.0.0.1:99999", "HOST:PORT"),
        ("/dev/ttyUSB0", "gcs flies udpin:, udpout: and tcp: endpoints"),
        ("serial:/dev/ttyUSB0:57600", "gcs flies udpin:, udpout: and tcp: endpoints"),
    ],
)
def test_endpoints_gcs_cannot_fly_exit_2(tmp_path, capsys, endpoint, words):
    path = write(
        tmp_path, MINIMAL.replace("{id: a, start: [10, 10]}", f'{{id: a, start: [10, 10], endpoint: "{endpoint}"}}')
    )
    path.write_text(path.read_text().replace("  - {id: b, start: [90, 90]}\n", ""))
    code = main(["run", "--fleet", str(path), "--quiet", "--rrd", str(tmp_path / "run.rrd")])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert "uavs.0.endpoint" in err and words in err


# --- the fleet file and its YAML --------------------------------------------------------------


def test_a_fleet_file_above_the_size_limit_is_refused_before_parsing(tmp_path):
    path = write(tmp_path, MINIMAL + "# " + "x" * limits.MAX_FLEET_FILE_BYTES + "\n")
    refused(path, words="larger than the limit of 1 MiB")
    refused(Path("/dev/zero"), words="larger than the limit of 1 MiB")


def test_a_yaml_bomb_is_refused_without_expanding_it(tmp_path):
    levels = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, 9):
        levels.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]")  # 9^9 = 387 million strings
    path = write(tmp_path, "\n".join(levels) + "\n" + MINIMAL.replace("uavs:\n", "uavs: *a8\nx:\n"))
    started = time.perf_counter()
    refused(path, words="more values than the limit of 1,000,000 once its YAML aliases are expanded")
    assert time.perf_counter() - started < 20


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("region: &r {polygon: *r}\n" + UAVS, "nested deeper than the limit of 32"),
        ("region: " + "[" * 5000 + "\n" + UAVS, "nested too deep"),
        ("region: " + "[" * 40 + "]" * 40 + "\n" + UAVS, "nested deeper than the limit of 32"),
        (MINIMAL + "run: {duration: 2024-13-45}\n", "month must be in 1..12"),
        (MINIMAL + "run: {seed: 1" + "0" * 5000 + "}\n", "Exceeds the limit (4300 digits)"),
    ],
    ids=["contains-itself", "deep-flow", "deep", "bad-date", "huge-integer"],
)
@pytest.mark.slow(seconds=2)
def test_yaml_that_crashed_the_parser_or_pydantic_is_refused(tmp_path, text, words):
    refused(write(tmp_path, text), words=words)


@pytest.mark.parametrize(
    ("override", "words"),
    [
        ("uavs=&a [*a]", "nested deeper than the limit of 32"),
        ("run.seed=1" + "0" * 5000, "Exceeds the limit (4300 digits)"),
        ("run.duration=" + "[" * 5000, "nested too deep"),
        ("uavs.99999999999999999999.start=[1, 1]", "no list item 99999999999999999999"),
        ("uavs.\u00b2.start=[1, 1]", "no list item \u00b2"),
    ],
    ids=["contains-itself", "huge-integer", "deep", "huge-index", "unicode-digit"],
)
def test_overrides_that_crashed_are_refused(tmp_path, override, words):
    with pytest.raises(ConfigError) as err:
        load_fleet(write(tmp_path, MINIMAL), [override])
    assert words in str(err.value)


# --- GeoJSON files ----------------------------------------------------------------------------


def geojson_override(path: Path) -> list[str]:
    return ["region.polygon=null", f"region.geojson={path}"]


def test_a_geojson_that_is_not_a_regular_file_is_refused_without_reading_it(tmp_path):
    refused(FLEET, geojson_override(Path("/dev/zero")), "region.geojson", "not a regular file")
    fifo = tmp_path / "fifo.geojson"
    os.mkfifo(fifo)
    refused(FLEET, geojson_override(fifo), "region.geojson", "not a regular file")  # and does not wait for a writer
    refused(FLEET, geojson_override(tmp_path), "region.geojson", "is a directory")


def test_a_geojson_above_the_size_limit_is_refused(tmp_path):
    big = tmp_path / "big.geojson"
    with big.open("wb") as f:  # sparse: no disk used
        f.truncate(limits.MAX_GEOJSON_BYTES + 1)
    refused(FLEET, geojson_override(big), "region.geojson", "larger than the limit of 16 MiB")


def test_region_frames_files_are_bounded_together(tmp_path):
    frames = []
    for i in range(limits.MAX_GEOJSON_TOTAL_BYTES // limits.MAX_GEOJSON_BYTES + 1):
        path = tmp_path / f"f{i}.geojson"
        with path.open("wb") as f:
            f.truncate(limits.MAX_GEOJSON_BYTES)
        frames.append({"t": i, "geojson": str(path)})
    refused(GEOJSON_FLEET, [f"region.frames={json.dumps(frames)}"], "region.frames", "more than the limit of 256 MiB")


@pytest.mark.parametrize(
    ("content", "words"),
    [
        (
            json.dumps({"type": "Polygon", "coordinates": [[[149.165, -35.363], [float("nan"), -35.363], *RING[2:]]]}),
            "finite",
        ),
        (json.dumps({"type": "Polygon", "coordinates": [["abcd", "efgh", "ijkl", "mnop"]]}), "malformed coordinates"),
        ("[" * 100_000, "nested too deep"),
        ("1" + "0" * 5000, "not JSON"),
        (json.dumps({"type": "Polygon", "coordinates": [circle(limits.MAX_REGION_VERTICES + 1)]}), "limit of 100000"),
    ],
    ids=["nan", "strings", "deep", "huge-integer", "too-many-positions"],
)
def test_bad_geojson_content_is_explained(tmp_path, content, words):
    path = tmp_path / "flood.geojson"
    path.write_text(content)
    refused(FLEET, geojson_override(path), "region.geojson", words)


def test_a_multipolygon_with_a_self_intersecting_part_is_repaired_not_a_geos_crash(tmp_path):
    bow = [[149.165, -35.363], [149.166, -35.362], [149.166, -35.363], [149.165, -35.362], [149.165, -35.363]]
    path = tmp_path / "flood.geojson"
    path.write_text(json.dumps({"type": "MultiPolygon", "coordinates": [[bow], [RING]]}))
    config = load_fleet(FLEET, [*geojson_override(path), "density.sigma=[20, 20]"])
    assert config.region.geojson == str(path)


def test_an_interpolated_outline_of_too_many_vertices_is_refused(tmp_path):
    path = geojson(tmp_path, circle(limits.MAX_FRAME_VERTICES + 1))
    refused(GEOJSON_FLEET, [f"region.frames.1.geojson={path}"], "region.frames", "more than the limit of 10000")


def test_sigma_is_bounded_by_a_geojson_regions_perimeter():
    refused(GEOJSON_FLEET, ["density.sigma=[0.004, 30]"], "density.sigma", "perimeter / sigma")


# --- from the command line: exit 2, one line, no traceback, quickly ---------------------------


def gcs_run(args: list[str]) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, RERUN_ANALYTICS="0")
    return subprocess.run(
        [sys.executable, "-m", "gcs.cli", "run", "--mock", "--quiet", *args],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
        check=False,
    )


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--set", "run.duration=1e12"], "run.duration: Input should be less than or equal to 604800"),
        (["--duration", "1e12"], "(--duration 1e+12): run.duration: 1e+12 s is more than the limit"),
        (["--set", "controller.k=nan"], "controller.k: Input should be a finite number"),
        (["--set", "region.polygon=[[0, 0], [.nan, 0], [100, 100]]"], "region.polygon.1.0"),
        (["--set", "controller.basis.n=10000000"], "controller.basis.n"),
        (["--set", "region.polygon=null", "--set", "region.geojson=/dev/zero"], "not a regular file"),
    ],
    ids=["duration", "--duration", "nan-gain", "nan-vertex", "basis-n", "dev-zero"],
)
@pytest.mark.slow(seconds=3)
def test_the_cli_exits_2_quickly_without_a_traceback(tmp_path, args, words):
    started = time.perf_counter()
    proc = gcs_run(["--fleet", str(FLEET), "--rrd", str(tmp_path / "run.rrd"), *args])
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1
    assert str(FLEET) in proc.stderr and words in proc.stderr
    assert time.perf_counter() - started < 30
    assert not (tmp_path / "run.rrd").exists()


@pytest.mark.slow(seconds=5)
def test_the_cli_refuses_a_yaml_bomb_quickly(tmp_path):
    levels = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    levels += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 9)]
    path = write(tmp_path, "\n".join(levels) + "\n" + MINIMAL.replace("uavs:\n", "uavs: *a8\nx:\n"))
    proc = gcs_run(["--fleet", str(path)])
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "YAML aliases" in proc.stderr
