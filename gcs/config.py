"""The fleet file: its schema, loading, ``--set`` overrides, and ``ConfigError``.

Every mistake a user can make in a fleet file or an override becomes one ``ConfigError`` that
names the file, the dotted key and the problem; the CLI turns it into exit status 2.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    AfterValidator,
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
from sim_backend.faults import Faults
from sim_backend.profiles import PROFILE_NAMES

# ---------------------------------------------------------------------------------------------
# Limits. A fleet file may come from anywhere: every value that sizes memory or time is bounded,
# far beyond any real mission, so that a typo or a hostile file is exit status 2 and one message,
# not a hang, a MemoryError or NaN in the summary. docs/fleet-file.md lists them ("Limits").

MAX_FLEET_FILE_BYTES = 1 << 20  # the fleet file (fleet.yaml is 3 KB); a 50 MB one took 6.3 GB to load
MAX_YAML_NODES = 1_000_000  # values once YAML aliases are expanded: refuses "billion laughs"
MAX_YAML_DEPTH = 32  # nesting of mappings and lists (a fleet file nests 4 deep)
MAX_GEOJSON_BYTES = 16 << 20  # one GeoJSON file (MAX_REGION_VERTICES pretty-printed are ~7 MB)
MAX_GEOJSON_TOTAL_BYTES = 256 << 20  # all of region.frames' files together (parsing takes ~2 s per 16 MB)
MAX_REGION_VERTICES = 100_000  # the flood's outline (all of region.frames' together): every tick clips to it
MAX_FRAME_VERTICES = 10_000  # one outline of region.frames: pairing two outlines costs their product
MAX_REGION_FRAMES = 1_000  # outlines in region.frames
MAX_COORDINATE_M = 1e7  # |x| and |y| of a position: 10 000 km from the origin is off the planet's frame
MAX_SPEED_MS = 100.0  # every speed and velocity component: vehicles, boat, flood vertices, wind
MAX_ALTITUDE_M = 10_000.0  # flight altitudes, and origin.alt above mean sea level
MIN_ORIGIN_ALT_M = -1_000.0  # origin.alt: below the lowest land
MIN_SIGMA_M, MAX_SIGMA_M = 1e-3, 1e6  # density.sigma; at 1e-300 the summary held NaN
MAX_PERIMETER_PER_SIGMA = 1e5  # the coverage integrals split every edge into sigma-long pieces
MAX_GAIN_PER_S = 1e4  # controller.k (the paper's is 40)
MAX_ACCEL_MS2 = 100.0  # controller.accel, 10 g
MAX_LATENCY_S = 5.0  # controller.latency_s: a loop that slow is not flown through a model
MAX_BASIS_FUNCTIONS = 101  # controller.basis.n: 50 harmonics (n = 1e7 took 4 to 6 GB and hung)
MAX_BASIS_AMPLITUDE = 100.0  # controller.basis.amplitude (the paper's is 1)
MIN_RATE_HZ, MAX_RATE_HZ = 1.0, 1_000.0  # run.rate_hz: slower, no autopilot holds a setpoint; 1e9 hung
MAX_DURATION_S = 7 * 24 * 3600.0  # run.duration, a week
MAX_TICKS = 2_500_000  # run.duration x run.rate_hz: 13.9 h at 50 Hz (the recording grows ~2 KB a tick)
MAX_UAV_TICKS = 20_000_000  # ticks x UAVs: the recording's size, and rerun-sdk's memory that grows with it
MIN_REDRAW_S = 0.01  # region.redraw_s
MAX_REGION_DRAWS = 1_000_000  # run.duration / region.redraw_s: all the vertex velocities are drawn up front
MAX_REGION_DRAWN_VERTICES = 10_000_000  # draws x vertices (32 bytes each; 1e-7 s took 20 GB)
MAX_SUBSTEPS = 1_000  # mock.substeps per control tick
MAX_PHYSICS_HZ = 10_000.0  # sim.physics_hz: a Python step per vehicle each 1 / physics_hz
MAX_TELEMETRY_HZ = 1_000.0  # mavlink.telemetry_hz
MAX_UAVS = 1_024  # uavs (four MAVLink networks' worth of sysids); also usv.pads, battery.*_airborne
MAX_SCHEDULE_EVENTS = 10_000  # battery.schedule
MAX_SEED = 2**63 - 1  # run.seed (non-negative: numpy refuses negative seeds)
MAX_COMMAND_RETRIES = 10  # mavlink.command_retries: each waits twice as long as the last
MIN_CAPACITY_WH, MAX_CAPACITY_WH = 0.01, 1e5  # battery.capacity_wh
MIN_POWER_W, MAX_POWER_W = 1.0, 1e6  # battery.hover_w
MAX_DRAG = 1.0  # battery.drag, 1 / (m/s)^2 (0.002: +20 % at 10 m/s)
MIN_CHARGE_S = 1.0  # usv.charge_time_s, usv.swap_time_s


def _at_least(low: float, unit: str) -> AfterValidator:
    """A lower limit with its own message (``gt=0`` keeps pydantic's for zero and below)."""

    def check(value: float) -> float:
        if value < low:
            raise ValueError(f"{value:g} {unit} is below the limit of {low:g} {unit}")
        return value

    return AfterValidator(check)


class ConfigError(Exception):
    """A user's mistake in a fleet file or an override: file, key and problem."""

    def __init__(self, source: str, key: str | None, problem: str) -> None:
        self.source, self.key, self.problem = source, key, problem
        where = f"{source}: {key}" if key else source
        super().__init__(f"{where}: {problem}")


Coordinate = Annotated[float, Field(ge=-MAX_COORDINATE_M, le=MAX_COORDINATE_M)]
Point = Annotated[list[Coordinate], Field(min_length=2, max_length=2)]
SpeedComponent = Annotated[float, Field(ge=-MAX_SPEED_MS, le=MAX_SPEED_MS)]
Velocity = Annotated[list[SpeedComponent], Field(min_length=2, max_length=2)]
Speed = Annotated[PositiveFloat, Field(le=MAX_SPEED_MS)]
Altitude = Annotated[PositiveFloat, Field(le=MAX_ALTITUDE_M)]
Sigma = Annotated[PositiveFloat, Field(le=MAX_SIGMA_M), _at_least(MIN_SIGMA_M, "m")]
ChargeTime = Annotated[PositiveFloat, _at_least(MIN_CHARGE_S, "s")]
VehicleKind = Literal[PROFILE_NAMES]  # type: ignore[valid-type]
ModelKind = Literal[("auto", *PROFILE_NAMES)]  # type: ignore[valid-type]
AUTOPILOT_PROFILE = {"ardupilot": "arducopter", "px4": "px4"}  # what model_based assumes of a real one


class Strict(BaseModel):
    # allow_inf_nan: NaN or inf anywhere (list items too) is refused; NaN vertices crashed GEOS.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class RegionFrame(Strict):
    t: NonNegativeFloat = Field(description="mission time of this outline, s")
    geojson: str = Field(min_length=1, description="GeoJSON file of the outline (lon/lat), relative to the fleet file")


class RegionReshape(Strict):
    seed: int = Field(ge=0, le=MAX_SEED, description="seed of the draw: one seed, one flood")
    jitter_m: NonNegativeFloat = Field(
        default=25.0, le=MAX_COORDINATE_M, description="each vertex moved by at most this much, m"
    )


class RegionConfig(Strict):
    polygon: list[Point] | None = Field(default=None, description="vertices [x, y] in metres, ENU, of D(0)")
    reshape: RegionReshape | None = Field(
        default=None,
        description="another flood of the same kind: every vertex of polygon moved at random, within jitter_m",
    )
    geojson: str | None = Field(
        default=None, description="the flood as a GeoJSON file (lon/lat, holes allowed), relative to the fleet file"
    )
    frames: list[RegionFrame] | None = Field(
        default=None, description="timed GeoJSON outlines, interpolated in time as the flood's motion"
    )
    vertex_speed: Velocity = Field(default=[0.0, 1.5], description="[min, max] m/s of each vertex's x and y speed")
    redraw_s: Annotated[PositiveFloat, _at_least(MIN_REDRAW_S, "s")] = Field(
        default=5.0, description="how long each drawn vertex velocity lasts, s"
    )

    @field_validator("polygon")
    @classmethod
    def _simple_polygon(cls, v: list[list[float]] | None) -> list[list[float]] | None:
        if v is None:
            return v
        if len(v) < 3:
            raise ValueError(f"a polygon needs at least 3 vertices, got {len(v)}")
        if len(v) > MAX_REGION_VERTICES:
            raise ValueError(f"{len(v)} vertices is more than the limit of {MAX_REGION_VERTICES}")
        import shapely  # here, not above: `gcs --version` and `gcs inspect` import this module too

        polygon = shapely.Polygon(v)
        reason = shapely.is_valid_reason(polygon)  # "Valid Geometry", or e.g. "Self-intersection[x y]"
        area = polygon.area if reason == "Valid Geometry" else shapely.make_valid(polygon).area
        if not area > 1e-9 * polygon.length**2:  # what is left is a line or a point
            raise ValueError("the polygon encloses no area (its vertices are identical or collinear)")
        if reason != "Valid Geometry":  # at t = 0: a mistake (later, the flood's motion is repaired)
            what, _, at = reason.partition("[")
            where = f" at ({', '.join(at.rstrip(']').split())})" if at else ""
            raise ValueError(f"the polygon's edges cross or touch{where} ({what}): give its vertices in order")
        return v

    @field_validator("frames")
    @classmethod
    def _few_frames(cls, v: list[RegionFrame] | None) -> list[RegionFrame] | None:
        if v is not None and len(v) > MAX_REGION_FRAMES:
            raise ValueError(f"{len(v)} outlines is more than the limit of {MAX_REGION_FRAMES}")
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
        if self.reshape is not None and self.polygon is None:
            raise ValueError("region.reshape moves the vertices of region.polygon: give polygon, not geojson or frames")
        return self

    @field_validator("vertex_speed")
    @classmethod
    def _ordered(cls, v: list[float]) -> list[float]:
        if v[0] > v[1]:
            raise ValueError(f"[min, max] must have min <= max, got {v}")
        return v


class DensityConfig(Strict):
    sigma: Annotated[list[Sigma], Field(min_length=2, max_length=2)] = Field(
        default=[30.0, 30.0], description="[sigma_x, sigma_y] m of the Gaussian centred on the USV"
    )


class UsvConfig(Strict):
    start: Point = Field(default=[0.0, 0.0], description="mock USV start [x, y] m")
    velocity: Velocity = Field(default=[0.0, 0.0], description="mock USV constant velocity [vx, vy] m/s")
    endpoint: str | None = Field(default=None, description="MAVLink boat: its telemetry is the density's centre")
    sysid: int = Field(default=250, ge=1, le=255, description="the boat's MAVLink system id")
    pads: PositiveInt = Field(default=2, le=MAX_UAVS, description="landing pads, each charging one UAV")
    charge_time_s: ChargeTime = Field(default=300.0, description="a charge from empty to full on a pad, s")
    swap_time_s: ChargeTime | None = Field(default=None, description="a battery swap instead: full after this, s")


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
    capacity_wh: Annotated[PositiveFloat, Field(le=MAX_CAPACITY_WH), _at_least(MIN_CAPACITY_WH, "Wh")] = Field(
        default=60.0, description="energy of a full battery, Wh"
    )
    hover_w: Annotated[PositiveFloat, Field(le=MAX_POWER_W), _at_least(MIN_POWER_W, "W")] = Field(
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


class RunConfig(Strict):
    duration: PositiveFloat = Field(default=100.0, le=MAX_DURATION_S, description="simulated or flown seconds")
    rate_hz: Annotated[PositiveFloat, Field(le=MAX_RATE_HZ), _at_least(MIN_RATE_HZ, "Hz")] = Field(
        default=50.0, description="control rate, Hz"
    )
    seed: int = Field(default=0, ge=0, le=MAX_SEED, description="seed of every random draw (region motion)")
    settle_s: NonNegativeFloat = Field(default=5.0, description="seconds left out of 'settled' after each change")
    arrival_m: PositiveFloat = Field(
        default=5.0, description="a UAV's errors count as settled once it has first come this close to its centroid"
    )


class MockConfig(Strict):
    substeps: PositiveInt = Field(
        default=10, le=MAX_SUBSTEPS, description="midpoint steps per control tick for the wind of ideal vehicles"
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
    alt: float = Field(
        default=584.0, ge=MIN_ORIGIN_ALT_M, le=MAX_ALTITUDE_M, description="altitude above mean sea level, m"
    )


SIGNING_ENV = "GCS_SIGNING_KEY"  # the key's environment variable when the fleet file names none
MAX_KEY_FILE_BYTES = 4096  # a signing key file (a passphrase or 64 hex digits)


class SigningConfig(Strict):
    """MAVLink 2 signing (docs/safety.md). The key itself is never in the fleet file, the
    recording, the summary or a log: only where it is."""

    key_file: str | None = Field(
        default=None,
        description="file holding the key: 64 hex digits, or a passphrase whose SHA-256 is the key (as MAVProxy's)",
    )
    key_env: str | None = Field(default=None, description=f"environment variable holding it (default {SIGNING_ENV})")

    @model_validator(mode="after")
    def _one_source(self) -> SigningConfig:
        if self.key_file is not None and self.key_env is not None:
            raise ValueError("give the signing key by key_file or by key_env, not both")
        return self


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


class MavlinkConfig(Strict):
    telemetry_hz: PositiveFloat = Field(
        default=20.0, le=MAX_TELEMETRY_HZ, description="GLOBAL_POSITION_INT rate asked of each vehicle, Hz"
    )
    link_timeout_s: PositiveFloat = Field(default=3.0, description="silent this long: the UAV is lost")
    command_timeout_s: PositiveFloat = Field(default=1.0, description="wait for a COMMAND_ACK, then resend")
    command_retries: int = Field(
        default=3, ge=0, le=MAX_COMMAND_RETRIES, description="resends of an unacknowledged command"
    )
    ready_timeout_s: PositiveFloat = Field(default=180.0, description="give up if the fleet is not airborne by then")
    stream_before_offboard_s: NonNegativeFloat = Field(
        default=1.0, description="PX4: stream setpoints this long before asking for OFFBOARD"
    )
    signing: SigningConfig = SigningConfig()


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
    max_speed: Speed | None = Field(
        default=None, description="the vehicles' own speed limit, m/s; default: the profile's"
    )
    physics_hz: PositiveFloat = Field(
        default=100.0, le=MAX_PHYSICS_HZ, description="integration rate of vehicles with a profile's dynamics"
    )
    heartbeat_after_s: NonNegativeFloat = Field(default=1.0, description="silence after start")
    arming_after_s: NonNegativeFloat = Field(default=20.0, description="arming refused before this")
    gps_after_s: NonNegativeFloat = Field(default=39.0, description="no position (and no GUIDED) before this")
    fast: bool = Field(default=False, description="shorten the three waits above to a second, for tests")
    climb_rate: Speed | None = Field(default=None, description="take-off climb, m/s; default: the profile's")
    descent_rate: Speed | None = Field(default=None, description="LAND descent, m/s; default: the profile's")
    guided_timeout_s: PositiveFloat = Field(default=3.0, description="ArduPilot: no setpoint this long, then brake")
    offboard_loss_s: PositiveFloat = Field(default=1.0, description="PX4: no setpoint this long, then failsafe to Hold")
    faults: Faults | None = Field(
        default=None, description="gcs sim: faults injected on its links and vehicles (docs/reliability.md)"
    )


class UavDefaults(Strict):
    altitude: Altitude | None = Field(default=None, description="flight altitude, m; default 10 + 3 * index")
    max_speed: Speed = Field(default=15.0, description="command speed cap, m/s")
    autopilot: Literal["ardupilot", "px4"] = "ardupilot"


class UavConfig(Strict):
    id: str = Field(min_length=1)
    start: Point | None = Field(default=None, description="mock start [x, y] m")
    endpoint: str | None = Field(default=None, description="MAVLink connection string (udpin:, udpout:, tcp:)")
    sysid: int | None = Field(default=None, ge=1, le=254, description="MAVLink system id; default: row + 1")
    autopilot: Literal["ardupilot", "px4"] | None = None
    altitude: Altitude | None = None
    max_speed: Speed | None = None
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
    safety: SafetyConfig = SafetyConfig()
    uavs: list[UavConfig] = Field(min_length=1, max_length=MAX_UAVS)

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

    @model_validator(mode="after")
    def _altitudes_in_band(self) -> FleetConfig:
        """Every UAV is bound to an altitude inside the fence's band: none is sent out of it."""
        fence = self.safety.fence
        if not fence.enabled:
            return self
        for index in range(len(self.uavs)):
            altitude = self.uav_altitude(index)
            low, high = fence.min_altitude_m, fence.max_altitude_m
            if altitude < low or (high is not None and altitude > high):
                band = f"{low:g}-{high:g} m" if high is not None else f"above {low:g} m"
                raise ValueError(
                    f"uavs.{index}.altitude: {self.uavs[index].id!r} flies at {altitude:g} m, outside the fence's"
                    f" altitude band ({band}, safety.fence)"
                )
        return self

    @model_validator(mode="after")
    def _one_vehicle_per_sysid(self) -> FleetConfig:
        """Over MAVLink a sysid names one vehicle on its endpoint: two would answer as one."""
        seen: dict[tuple[str, int], str] = {}
        for index, uav in enumerate(self.uavs):
            if not uav.endpoint:
                continue
            link = (uav.endpoint, self.uav_sysid(index))
            if link in seen:
                raise ValueError(
                    f"uavs.{index}.sysid: {uav.id!r} and {seen[link]!r} share endpoint {link[0]} and sysid {link[1]}"
                )
            seen[link] = uav.id
        boat = (self.usv.endpoint or "", self.usv.sysid)
        if boat in seen:
            raise ValueError(f"usv.sysid: the USV and UAV {seen[boat]!r} share endpoint {boat[0]} and sysid {boat[1]}")
        return self

    @model_validator(mode="after")
    def _sized_for_the_run(self) -> FleetConfig:
        """The limits that relate two keys (module LIMITS)."""
        found = run_length_problem(self, self.run.duration)
        if found is not None:
            raise ValueError(f"{found[0]}: {found[1]}")
        dt = 1.0 / self.run.rate_hz
        basis = self.controller.basis
        if basis.period < 2.0 * dt:  # not even its base frequency can be sampled at the control rate
            raise ValueError(
                f"controller.basis.period: {basis.period:g} s is shorter than two control ticks"
                f" ({2.0 * dt:g} s at run.rate_hz {self.run.rate_hz:g})"
            )
        memory = self.controller.memory_s
        if memory is not None and memory < dt:  # the estimate would forget each sample within its tick
            raise ValueError(
                f"controller.memory_s: {memory:g} s is shorter than a control tick ({dt:g} s at run.rate_hz"
                f" {self.run.rate_hz:g})"
            )
        if self.region.polygon is not None:
            import shapely

            found = sigma_problem(self, shapely.Polygon(self.region.polygon).length)
            if found is not None:
                raise ValueError(f"density.sigma: {found}")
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


def run_length_problem(config: FleetConfig, duration: float) -> tuple[str, str] | None:
    """(key, problem) if flying ``config`` for ``duration`` s (run.duration or ``--duration``)
    would exceed a limit on the run's length, else None: its buffers grow with it."""
    if not duration <= MAX_DURATION_S:
        return "run.duration", f"{duration:g} s is more than the limit of {MAX_DURATION_S:g} s (7 days)"
    rate = config.run.rate_hz
    ticks = max(1, round(duration * rate))  # as the runner counts them
    if ticks > MAX_TICKS:
        return "run.duration", (
            f"{duration:g} s at run.rate_hz {rate:g} is {ticks:,} control ticks, more than the limit of {MAX_TICKS:,}"
        )
    samples = ticks * len(config.uavs)
    if samples > MAX_UAV_TICKS:
        return "run.duration", (
            f"{ticks:,} ticks of {len(config.uavs)} UAVs are {samples:,} samples recorded,"
            f" more than the limit of {MAX_UAV_TICKS:,}"
        )
    region = config.region
    if region.polygon is not None:  # MovingPolygon draws every vertex velocity up front
        draws = math.ceil((duration + region.redraw_s) / region.redraw_s) + 1
        if draws > MAX_REGION_DRAWS:
            return "region.redraw_s", (
                f"{region.redraw_s:g} s over {duration:g} s is {draws:,} velocity draws, more than the limit of"
                f" {MAX_REGION_DRAWS:,}"
            )
        drawn = draws * len(region.polygon)
        if drawn > MAX_REGION_DRAWN_VERTICES:
            return "region.redraw_s", (
                f"{draws:,} velocity draws of {len(region.polygon):,} vertices are {drawn:,}, more than the limit"
                f" of {MAX_REGION_DRAWN_VERTICES:,}"
            )
    return None


def sigma_problem(config: FleetConfig, perimeter: float) -> str | None:
    """What is wrong with density.sigma for a region of this perimeter (m), or None: the coverage
    integrals cut every edge into sigma-long pieces, each tick (sigma 1e-5 m asked for 24 GB)."""
    sigma = min(config.density.sigma)
    if perimeter / sigma > MAX_PERIMETER_PER_SIGMA:
        return (
            f"{sigma:g} m is too small for a region of perimeter {perimeter:.6g} m: perimeter / sigma"
            f" {perimeter / sigma:.3g} is more than the limit of {MAX_PERIMETER_PER_SIGMA:g}"
            f" (sigma >= {perimeter / MAX_PERIMETER_PER_SIGMA:.3g} m)"
        )
    return None


def check_run_length(config: FleetConfig, duration: float, source: str) -> None:
    """``ConfigError`` if ``config`` cannot be flown for ``duration`` s (``gcs run --duration``)."""
    found = run_length_problem(config, duration)
    if found is not None:
        raise ConfigError(source, *found)


# ---------------------------------------------------------------------------------------------
# Loading and overrides


def _read_yaml(path: Path) -> Any:
    source = str(path)
    if not path.exists():
        raise ConfigError(source, None, "no such file")
    if path.is_dir():
        raise ConfigError(source, None, "is a directory, not a fleet file")
    try:  # at most one byte past the limit, whatever it is (a pipe, /dev/zero)
        with path.open("rb") as stream:
            raw = stream.read(MAX_FLEET_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(source, None, f"cannot be read: {exc}") from None
    if len(raw) > MAX_FLEET_FILE_BYTES:
        raise ConfigError(source, None, f"larger than the limit of {MAX_FLEET_FILE_BYTES >> 20} MiB for a fleet file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(source, None, f"cannot be read: {exc}") from None
    data = _parse_yaml(text, source, None)
    if data is None:
        raise ConfigError(source, None, "the file is empty")
    if not isinstance(data, dict):
        raise ConfigError(source, None, f"a fleet file is a mapping of keys, got a {type(data).__name__}")
    _check_size(data, source, None, 0)
    return data


def _parse_yaml(text: str, source: str, key: str | None) -> Any:
    """yaml.safe_load, every failure a ``ConfigError``; ``key``: the override's, if it is one."""
    value = "the value is not valid YAML: " if key is not None else "not valid YAML: "
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        if key is not None:  # an override's value: one line, no position to give
            raise ConfigError(source, key, f"{value}{getattr(exc, 'problem', exc)}") from None
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(source, None, f"YAML syntax error at {where}{problem}") from None
    except RecursionError:
        raise ConfigError(source, key, f"{value}nested too deep (the limit is {MAX_YAML_DEPTH} levels)") from None
    except (ValueError, OverflowError) as exc:  # a date like 2024-13-45, an integer of 5000 digits
        raise ConfigError(source, key, f"{value}a value that cannot be converted: {str(exc).split(';')[0]}") from None


def _check_size(data: Any, source: str, key: str | None, depth: int) -> None:
    """Refuse data that would take pydantic unbounded time: counted as if every YAML alias
    were a copy (safe_load shares them, validation would not), so a "billion laughs" or a
    structure that contains itself stops here, after MAX_YAML_NODES values at most."""
    stack = [(data, depth)]
    count = 0
    while stack:
        node, level = stack.pop()
        count += 1
        if count > MAX_YAML_NODES:
            raise ConfigError(
                source, key, f"more values than the limit of {MAX_YAML_NODES:,} once its YAML aliases are expanded"
            )
        if isinstance(node, dict | list) and level >= MAX_YAML_DEPTH:
            raise ConfigError(
                source, key, f"mappings and lists nested deeper than the limit of {MAX_YAML_DEPTH} levels"
            )
        if isinstance(node, dict):
            stack.extend((v, level + 1) for v in node.values())
        elif isinstance(node, list):
            stack.extend((v, level + 1) for v in node)


def _parse_override(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError("--set", text, "expected KEY=VALUE, e.g. --set controller.k=10")
    parsed = _parse_yaml(value, "--set", key)
    _check_size(parsed, "--set", key, key.count(".") + 1)
    return key, parsed


def _list_index(part: str, items: list[Any]) -> int | None:
    """The list item a key part names (plain decimal digits, in range), or None."""
    if not (part.isascii() and part.isdigit()) or len(part) > 9 or int(part) >= len(items):
        return None
    return int(part)


def apply_override(data: dict[str, Any], key: str, value: Any, source: str) -> None:
    """Set ``data[a][b]... = value`` for the dotted key a.b..., creating mappings on the way."""
    parts = key.split(".")
    node: Any = data
    for depth, part in enumerate(parts[:-1]):
        here = ".".join(parts[: depth + 1])
        if isinstance(node, list):
            index = _list_index(part, node)
            if index is None:
                raise ConfigError(source, key, f"{here}: no list item {part}")
            node = node[index]
        else:
            if node.get(part) is None:
                node[part] = {}
            node = node[part]
        if not isinstance(node, dict | list):
            raise ConfigError(source, key, f"{here} is a value, not a section")
    last = parts[-1]
    if isinstance(node, list):
        index = _list_index(last, node)
        if index is None:
            raise ConfigError(source, key, f"no list item {last}")
        node[index] = value
    else:
        node[last] = value


def _dotted(loc: Sequence[Any]) -> str:
    return ".".join(str(p) for p in loc if not (isinstance(p, str) and p.startswith("function-")))


# What pydantic puts in an error's location to say which alternative of a union failed.
_UNION_TAGS = ("int", "float", "list[str]", "constrained-int", "constrained-float", "list[constrained-str]")


def _explain(error: dict[str, Any]) -> tuple[str, str]:
    loc = [p for p in error.get("loc", ()) if p not in _UNION_TAGS]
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


def _blame(source: str, key: str, overrides: Sequence[str]) -> str:
    """The source, naming the ``--set`` that put the bad value at ``key`` if one did."""
    for override in overrides:
        if key == override or key.startswith(override + ".") or override.startswith(key + "."):
            return f"{source} (--set {override})"
    return source


def validate(data: dict[str, Any], source: str, overrides: Sequence[str] = ()) -> FleetConfig:
    try:
        return FleetConfig.model_validate(data)
    except ValidationError as exc:
        errors = exc.errors(include_url=False)
        # A misspelt key usually explains the missing one: report unknown keys first. Unions
        # report one error per alternative; the first alternative's message is the clearest.
        errors.sort(key=lambda err: err.get("type") != "extra_forbidden")
        key, problem = _explain(errors[0])
        raise ConfigError(_blame(source, key, overrides), key or None, problem) from None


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
    signing_key(config, _blame(str(path), "mavlink.signing", keys))  # a key that cannot be read: now
    if config.safety.fence.enabled and config.safety.fence.geojson is not None:  # read and checked now
        from gcs.regions import build_fence

        build_fence(config, _blame(str(path), "safety.fence.geojson", keys))
    if config.region.polygon is None:  # GeoJSON outlines: read and checked now, not mid-run
        from gcs.regions import build_region

        source = _blame(str(path), "region.geojson" if config.region.geojson else "region.frames", keys)
        _check_region_files(config, source)
        motion = build_region(config, config.run.duration, source)
        times = [0.0] + [frame.t for frame in config.region.frames or []]
        problem = sigma_problem(config, max(motion.polygon_at(t)[0].length for t in times))
        if problem is not None:
            raise ConfigError(_blame(str(path), "density.sigma", keys), "density.sigma", problem)
    reshape = config.region.reshape
    if reshape is not None and config.region.polygon is not None:  # a flood that cannot be drawn: now
        import numpy as np  # here, not above: `gcs --version` imports this module too

        from gcs.regions import reshaped_polygon

        vertices = np.array(config.region.polygon, dtype=float)
        reshaped_polygon(vertices, reshape.jitter_m, reshape.seed, _blame(str(path), "region.reshape", keys))
    return config


def signing_key(config: FleetConfig, source: str = "fleet file") -> bytes | None:
    """The MAVLink 2 signing key, or None (signing off): from ``mavlink.signing.key_file``, the
    variable ``mavlink.signing.key_env`` names, or else GCS_SIGNING_KEY if set. 64 hex digits are
    the key itself; any other text is a passphrase, and its SHA-256 the key (MAVProxy's rule).
    A key that cannot be read is a ConfigError naming where it was looked for (never the key)."""
    signing = config.mavlink.signing
    if signing.key_file is not None:
        key = "mavlink.signing.key_file"
        path = Path(signing.key_file)
        try:
            if not path.is_file():
                raise ConfigError(source, key, f"{path}: no such file")
            with path.open("rb") as stream:
                raw = stream.read(MAX_KEY_FILE_BYTES + 1)
        except OSError as exc:
            raise ConfigError(source, key, f"{path}: cannot be read ({exc.strerror or exc})") from None
        if len(raw) > MAX_KEY_FILE_BYTES:
            raise ConfigError(source, key, f"{path}: larger than {MAX_KEY_FILE_BYTES} bytes: not a key file")
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise ConfigError(source, key, f"{path}: not text (64 hex digits, or a passphrase)") from None
    else:
        import os

        name = signing.key_env or SIGNING_ENV
        text = os.environ.get(name, "")
        if not text:
            if signing.key_env is None:
                return None
            raise ConfigError(source, "mavlink.signing.key_env", f"the environment variable {name} is not set")
        key = "mavlink.signing.key_env"
    text = text.strip()
    if not text:
        raise ConfigError(source, key, "the signing key is empty")
    if len(text) == 64 and all(c in "0123456789abcdefABCDEF" for c in text):
        return bytes.fromhex(text)
    import hashlib

    return hashlib.sha256(text.encode("utf-8")).digest()


def _check_region_files(config: FleetConfig, source: str) -> None:
    """region.frames' files together within MAX_GEOJSON_TOTAL_BYTES (each file's own limit, and
    what is not a regular file, are for the reader: gcs.coverage.geojson)."""
    total = 0
    for frame in config.region.frames or []:
        try:
            total += Path(frame.geojson).stat().st_size  # a device's is 0: the reader refuses it
        except (OSError, ValueError):  # missing, or a NUL in the path: reported by the reader
            continue
    if total > MAX_GEOJSON_TOTAL_BYTES:
        raise ConfigError(
            source,
            "region.frames",
            f"the outlines' files are {total / 2**20:.0f} MiB together, more than the limit of"
            f" {MAX_GEOJSON_TOTAL_BYTES >> 20} MiB",
        )


def _resolve_region_files(data: dict[str, Any], base: Path) -> None:
    """GeoJSON paths in the region section and the fence's (and the signing key's file) are
    relative to the fleet file's directory."""
    signing = data.get("mavlink", {}).get("signing") if isinstance(data.get("mavlink"), dict) else None
    if isinstance(signing, dict) and isinstance(signing.get("key_file"), str):
        signing["key_file"] = str(base / Path(signing["key_file"]).expanduser())
    safety = data.get("safety")
    fence = safety.get("fence") if isinstance(safety, dict) else None
    if isinstance(fence, dict) and isinstance(fence.get("geojson"), str):
        fence["geojson"] = str(base / Path(fence["geojson"]).expanduser())
    region = data.get("region")
    if not isinstance(region, dict):
        return
    if isinstance(region.get("geojson"), str):
        region["geojson"] = str(base / Path(region["geojson"]).expanduser())
    frames = region.get("frames")
    for item in frames if isinstance(frames, list) else []:  # anything else: the schema says what is wrong
        if isinstance(item, dict) and isinstance(item.get("geojson"), str):
            item["geojson"] = str(base / Path(item["geojson"]).expanduser())


def dump_fleet(config: FleetConfig) -> str:
    """The effective configuration as YAML (what a run actually used)."""
    return yaml.safe_dump(config.model_dump(mode="json", by_alias=True), sort_keys=False)
