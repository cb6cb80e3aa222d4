"""The fleet file: its schema, loading, ``--set`` overrides, and ``ConfigError``.

Every mistake a user can make in a fleet file or an override becomes one ``ConfigError`` that
names the file, the dotted key and the problem; the CLI turns it into exit status 2.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    NonNegativeFloat,
    PositiveFloat,
    PositiveInt,
    ValidationError,
    field_validator,
    model_validator,
)

from gcs.control import CONTROLLER_KINDS, PAPER_GAIN
from sim_backend.profiles import PROFILE_NAMES


class ConfigError(Exception):
    """A user's mistake in a fleet file or an override: file, key and problem."""

    def __init__(self, source: str, key: str | None, problem: str) -> None:
        self.source, self.key, self.problem = source, key, problem
        where = f"{source}: {key}" if key else source
        super().__init__(f"{where}: {problem}")


Point = Annotated[list[float], Field(min_length=2, max_length=2)]
VehicleKind = Literal[PROFILE_NAMES]  # type: ignore[valid-type]
ModelKind = Literal[("auto", *PROFILE_NAMES)]  # type: ignore[valid-type]
AUTOPILOT_PROFILE = {"ardupilot": "arducopter", "px4": "px4"}  # what model_based assumes of a real one


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class RegionFrame(Strict):
    t: NonNegativeFloat = Field(description="mission time of this outline, s")
    geojson: str = Field(min_length=1, description="GeoJSON file of the outline (lon/lat), relative to the fleet file")


class RegionConfig(Strict):
    polygon: list[Point] | None = Field(default=None, description="vertices [x, y] in metres, ENU, of D(0)")
    geojson: str | None = Field(
        default=None, description="the flood as a GeoJSON file (lon/lat, holes allowed), relative to the fleet file"
    )
    frames: list[RegionFrame] | None = Field(
        default=None, description="timed GeoJSON outlines, interpolated in time as the flood's motion"
    )
    vertex_speed: Point = Field(default=[0.0, 1.5], description="[min, max] m/s of each vertex's x and y speed")
    redraw_s: PositiveFloat = Field(default=5.0, description="how long each drawn vertex velocity lasts, s")

    @field_validator("polygon")
    @classmethod
    def _at_least_three(cls, v: list[list[float]] | None) -> list[list[float]] | None:
        if v is not None and len(v) < 3:
            raise ValueError(f"a polygon needs at least 3 vertices, got {len(v)}")
        return v

    @model_validator(mode="after")
    def _one_source(self) -> RegionConfig:
        given = [k for k in ("polygon", "geojson", "frames") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(
                "region: give exactly one of polygon, geojson or frames"
                + (f" (got {', '.join(given)})" if given else "")
            )
        if self.frames is not None and not self.frames:
            raise ValueError("region.frames: at least one outline")
        return self

    @field_validator("vertex_speed")
    @classmethod
    def _ordered(cls, v: list[float]) -> list[float]:
        if v[0] > v[1]:
            raise ValueError(f"[min, max] must have min <= max, got {v}")
        return v


class DensityConfig(Strict):
    sigma: Annotated[list[PositiveFloat], Field(min_length=2, max_length=2)] = Field(
        default=[30.0, 30.0], description="[sigma_x, sigma_y] m of the Gaussian centred on the USV"
    )


class UsvConfig(Strict):
    start: Point = Field(default=[0.0, 0.0], description="mock USV start [x, y] m")
    velocity: Point = Field(default=[0.0, 0.0], description="mock USV constant velocity [vx, vy] m/s")
    endpoint: str | None = Field(default=None, description="MAVLink boat: its telemetry is the density's centre")
    sysid: int = Field(default=250, ge=1, le=255, description="the boat's MAVLink system id")
    pads: PositiveInt = Field(default=2, description="landing pads, each charging one UAV")
    charge_time_s: PositiveFloat = Field(default=300.0, description="a charge from empty to full on a pad, s")
    swap_time_s: PositiveFloat | None = Field(default=None, description="a battery swap instead: full after this, s")


class BasisConfig(Strict):
    n: PositiveInt = Field(default=5, description="number of Fourier functions (1, cos wt, sin wt, ...)")
    period: PositiveFloat = Field(default=2.0, description="period of the base frequency, s")
    amplitude: PositiveFloat = Field(default=1.0, description="scale of every basis function (the paper: 1)")


class ControllerConfig(Strict):
    kind: str = Field(
        default="fatii",
        description="fatii (eq. 11), proportional (u = -k e), tvd (TVD-C), fatii_ff, model_based (real autopilots)",
    )
    k: PositiveFloat | None = Field(
        default=None, description="the gain k, 1/s; default 40 (the paper's), for model_based each vehicle model's"
    )
    mass_gain: bool = Field(default=True, description="use k_i = k + m_i / 4 (Theorem 1) rather than k")
    basis: BasisConfig = BasisConfig()
    model: ModelKind = Field(
        default="auto",
        description="model_based: the vehicle model; auto: the UAV's profile, or over MAVLink if none its autopilot's",
    )
    accel: PositiveFloat | None = Field(
        default=None, description="model_based: the command's acceleration limit, m/s^2; default 0.7 x the vehicle's"
    )
    memory_s: PositiveFloat | None = Field(
        default=None, description="model_based: the disturbance estimate's memory, s; default two basis periods"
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
    amplitude: NonNegativeFloat = Field(default=0.0, description="A of xi = A [cos wt, sin wt], m/s")
    omega: float = Field(default=math.pi, description="w of xi, rad/s")


class ScheduledEvent(Strict):
    at: NonNegativeFloat = Field(description="time of the event, s")
    leave: PositiveInt | list[str] | None = Field(default=None, description="how many (or which) UAVs leave")
    return_: PositiveInt | None = Field(default=None, alias="return", description="how many UAVs are launched again")

    @model_validator(mode="after")
    def _one_action(self) -> ScheduledEvent:
        if (self.leave is None) == (self.return_ is None):
            raise ValueError("each scheduled event needs exactly one of 'leave' or 'return'")
        return self


class BatteryConfig(Strict):
    policy: Literal["schedule", "soc", "naive"] = Field(
        default="schedule", description="schedule: the scripted events; soc: by energy; naive: at a fixed charge"
    )
    schedule: list[ScheduledEvent] = Field(default_factory=list)
    capacity_wh: PositiveFloat = Field(default=60.0, description="energy of a full battery, Wh")
    hover_w: PositiveFloat = Field(default=360.0, description="power hovering, W (endurance = capacity / hover)")
    drag: NonNegativeFloat = Field(default=0.002, description="power grows by hover_w * drag * speed^2")
    reserve: float = Field(default=0.2, ge=0, lt=1, description="state of charge a UAV lands with")
    margin: float = Field(default=0.05, ge=0, lt=1, description="added to every energy estimate, of the capacity")
    min_airborne: int = Field(default=1, ge=0, description="soc: covering UAVs never fewer than this, while feasible")
    early_soc: float = Field(default=0.6, ge=0, le=1, description="soc: below this a UAV may go early to an idle pad")
    target_airborne: int | None = Field(
        default=None, ge=1, description="soc: launch charged UAVs while fewer cover; default: what the pads sustain"
    )
    naive_threshold: float = Field(default=0.3, ge=0, le=1, description="naive: leave at this state of charge")
    start_soc: float = Field(default=1.0, gt=0, le=1, description="mock: state of charge at the start")


class TransitConfig(Strict):
    speed: PositiveFloat = Field(default=10.0, description="speed of a UAV flying to the USV, m/s")
    land_radius: PositiveFloat = Field(default=1.0, description="horizontal distance to the USV to start landing, m")
    descent_rate: PositiveFloat = Field(default=1.5, description="descent onto the USV under gcs's control, m/s")
    landing_timeout_s: PositiveFloat = Field(
        default=120.0, description="a landing not done this long after it began: an event, the UAV unavailable"
    )


class RunConfig(Strict):
    duration: PositiveFloat = Field(default=100.0, description="simulated or flown seconds")
    rate_hz: PositiveFloat = Field(default=50.0, description="control rate, Hz")
    seed: int = Field(default=0, description="seed of every random draw (region motion)")
    settle_s: NonNegativeFloat = Field(default=5.0, description="seconds left out of 'settled' after each change")
    arrival_m: PositiveFloat = Field(
        default=5.0, description="a UAV's errors count as settled once it has first come this close to its centroid"
    )


class MockConfig(Strict):
    substeps: PositiveInt = Field(
        default=10, description="midpoint steps per control tick for the wind of ideal vehicles"
    )

    @model_validator(mode="before")
    @classmethod
    def _moved(cls, data: Any) -> Any:
        if isinstance(data, dict):
            for key in ("climb_rate", "descent_rate"):
                if key in data:
                    raise ValueError(f"mock.{key}: moved to sim.{key} (both mocks share one plant now)")
        return data


class OriginConfig(Strict):
    """The shared frame's origin: ENU metres are measured from here (WGS-84)."""

    lat: float = Field(default=-35.363261, ge=-90, le=90, description="latitude, degrees")
    lon: float = Field(default=149.165230, ge=-180, le=180, description="longitude, degrees")
    alt: float = Field(default=584.0, description="altitude above mean sea level, m")


class MavlinkConfig(Strict):
    telemetry_hz: PositiveFloat = Field(default=20.0, description="GLOBAL_POSITION_INT rate asked of each vehicle, Hz")
    link_timeout_s: PositiveFloat = Field(default=3.0, description="silent this long: the UAV is lost")
    command_timeout_s: PositiveFloat = Field(default=1.0, description="wait for a COMMAND_ACK, then resend")
    command_retries: int = Field(default=3, ge=0, description="resends of an unacknowledged command")
    ready_timeout_s: PositiveFloat = Field(default=180.0, description="give up if the fleet is not airborne by then")
    stream_before_offboard_s: NonNegativeFloat = Field(
        default=1.0, description="PX4: stream setpoints this long before asking for OFFBOARD"
    )


class SimConfig(Strict):
    """How the simulated vehicles behave, in ``gcs run --mock`` and in ``gcs sim`` alike."""

    @model_validator(mode="before")
    @classmethod
    def _replaced(cls, data: Any) -> Any:
        if isinstance(data, dict):
            for key in ("velocity_tau_s", "dead_time_s", "brake_s"):
                if key in data:
                    raise ValueError(
                        f"sim.{key}: replaced by sim.vehicle (ideal, arducopter or px4), a response fitted to"
                        " measurements (docs/sitl.md)"
                    )
        return data

    vehicle: VehicleKind = Field(
        default="ideal",
        description="vehicle profile: ideal (p' = u), arducopter (fitted to SITL), px4 (PX4 defaults, not measured)",
    )
    max_speed: PositiveFloat | None = Field(
        default=None, description="the vehicles' own speed limit, m/s; default: the profile's"
    )
    physics_hz: PositiveFloat = Field(
        default=100.0, description="integration rate of vehicles with a profile's dynamics"
    )
    heartbeat_after_s: NonNegativeFloat = Field(default=1.0, description="silence after start")
    arming_after_s: NonNegativeFloat = Field(default=20.0, description="arming refused before this")
    gps_after_s: NonNegativeFloat = Field(default=39.0, description="no position (and no GUIDED) before this")
    fast: bool = Field(default=False, description="shorten the three waits above to a second, for tests")
    climb_rate: PositiveFloat | None = Field(default=None, description="take-off climb, m/s; default: the profile's")
    descent_rate: PositiveFloat | None = Field(default=None, description="LAND descent, m/s; default: the profile's")
    guided_timeout_s: PositiveFloat = Field(default=3.0, description="ArduPilot: no setpoint this long, then brake")
    offboard_loss_s: PositiveFloat = Field(default=1.0, description="PX4: no setpoint this long, then failsafe to Hold")


class UavDefaults(Strict):
    altitude: PositiveFloat | None = Field(default=None, description="flight altitude, m; default 10 + 3 * index")
    max_speed: PositiveFloat = Field(default=15.0, description="command speed cap, m/s")
    autopilot: Literal["ardupilot", "px4"] = "ardupilot"


class UavConfig(Strict):
    id: str = Field(min_length=1)
    start: Point | None = Field(default=None, description="mock start [x, y] m")
    endpoint: str | None = Field(default=None, description="MAVLink connection string (udpin:, udpout:, tcp:)")
    sysid: int | None = Field(default=None, ge=1, le=254, description="MAVLink system id; default: row + 1")
    autopilot: Literal["ardupilot", "px4"] | None = None
    altitude: PositiveFloat | None = None
    max_speed: PositiveFloat | None = None
    vehicle: VehicleKind | None = Field(default=None, description="this UAV's vehicle profile; default: sim.vehicle")
    soc: float | None = Field(default=None, gt=0, le=1, description="mock: state of charge at the start")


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
    uavs: list[UavConfig] = Field(min_length=1)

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


# ---------------------------------------------------------------------------------------------
# Loading and overrides


def _read_yaml(path: Path) -> Any:
    source = str(path)
    if not path.exists():
        raise ConfigError(source, None, "no such file")
    if path.is_dir():
        raise ConfigError(source, None, "is a directory, not a fleet file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(source, None, f"cannot be read: {exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(source, None, f"YAML syntax error at {where}{problem}") from None
    if data is None:
        raise ConfigError(source, None, "the file is empty")
    if not isinstance(data, dict):
        raise ConfigError(source, None, f"a fleet file is a mapping of keys, got a {type(data).__name__}")
    return data


def _parse_override(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError("--set", text, "expected KEY=VALUE, e.g. --set controller.k=10")
    try:
        return key, yaml.safe_load(value)
    except yaml.YAMLError as exc:
        raise ConfigError("--set", key, f"the value is not valid YAML: {getattr(exc, 'problem', exc)}") from None


def apply_override(data: dict[str, Any], key: str, value: Any, source: str) -> None:
    """Set ``data[a][b]... = value`` for the dotted key a.b..., creating mappings on the way."""
    parts = key.split(".")
    node: Any = data
    for depth, part in enumerate(parts[:-1]):
        here = ".".join(parts[: depth + 1])
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ConfigError(source, key, f"{here}: no list item {part}")
            node = node[int(part)]
        else:
            if node.get(part) is None:
                node[part] = {}
            node = node[part]
        if not isinstance(node, dict | list):
            raise ConfigError(source, key, f"{here} is a value, not a section")
    last = parts[-1]
    if isinstance(node, list):
        if not last.isdigit() or int(last) >= len(node):
            raise ConfigError(source, key, f"no list item {last}")
        node[int(last)] = value
    else:
        node[last] = value


def _dotted(loc: Sequence[Any]) -> str:
    return ".".join(str(p) for p in loc if not (isinstance(p, str) and p.startswith("function-")))


def _explain(error: dict[str, Any]) -> tuple[str, str]:
    loc = [p for p in error.get("loc", ()) if p not in ("int", "list[str]", "constrained-int", "list[constrained-str]")]
    key = _dotted(loc)
    kind = error.get("type", "")
    given = error.get("input")
    msg = str(error.get("msg", "invalid value"))
    msg = msg.removeprefix("Value error, ")
    head = msg.split(": ", 1)[0] if ": " in msg else ""
    if head and " " not in head and (not key or head.startswith(key + ".")):
        key, msg = msg.split(": ", 1)  # a check over a section names its own key first
    if kind == "extra_forbidden":
        return key, f"unknown key {str(loc[-1])!r}"
    if kind == "missing":
        return key, "required key is missing"
    if given is not None and kind not in ("value_error",) and not isinstance(given, dict | list):
        msg = f"{msg} (got {given!r})"
    return key, msg


def validate(data: dict[str, Any], source: str, overrides: Sequence[str] = ()) -> FleetConfig:
    try:
        return FleetConfig.model_validate(data)
    except ValidationError as exc:
        errors = exc.errors(include_url=False)
        # A misspelt key usually explains the missing one: report unknown keys first. Unions
        # report one error per alternative; the first alternative's message is the clearest.
        errors.sort(key=lambda err: err.get("type") != "extra_forbidden")
        key, problem = _explain(errors[0])
        for override in overrides:  # name the --set that put the bad value there
            if key == override or key.startswith(override + ".") or override.startswith(key + "."):
                source = f"{source} (--set {override})"
                break
        raise ConfigError(source, key or None, problem) from None


def load_fleet(path: str | Path, overrides: Sequence[str] = ()) -> FleetConfig:
    """Read, override and validate a fleet file; every problem is a ``ConfigError``."""
    path = Path(path)
    data = _read_yaml(path)
    keys = []
    for text in overrides:
        key, value = _parse_override(text)
        apply_override(data, key, value, f"{path} (--set {key})")
        keys.append(key)
    _resolve_region_files(data, path.parent)
    config = validate(data, str(path), keys)
    if config.region.polygon is None:  # GeoJSON outlines: read and checked now, not mid-run
        from gcs.regions import build_region

        build_region(config, config.run.duration, str(path))
    return config


def _resolve_region_files(data: dict[str, Any], base: Path) -> None:
    """GeoJSON paths in the region section are relative to the fleet file's directory."""
    region = data.get("region")
    if not isinstance(region, dict):
        return
    if isinstance(region.get("geojson"), str):
        region["geojson"] = str(base / Path(region["geojson"]).expanduser())
    for item in region.get("frames") or []:
        if isinstance(item, dict) and isinstance(item.get("geojson"), str):
            item["geojson"] = str(base / Path(item["geojson"]).expanduser())


def dump_fleet(config: FleetConfig) -> str:
    """The effective configuration as YAML (what a run actually used)."""
    return yaml.safe_dump(config.model_dump(mode="json", by_alias=True), sort_keys=False)
