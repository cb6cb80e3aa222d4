"""The fleet file: its schema by section, loading, ``--set`` overrides, and ``ConfigError``.

Every mistake a user can make in a fleet file or an override becomes one ``ConfigError`` that
names the file, the dotted key and the problem; the CLI turns it into exit status 2.

- ``base``: ``ConfigError``, the strict base model and the value types; ``limits``: every bound.
- One module per part of the file: ``region`` (region, density), ``vehicles`` (uavs,
  uav_defaults, usv, sim, mock, origin), ``control`` (controller, disturbance), ``battery``
  (battery, transit), ``safety``, ``mavlink``; ``fleet``: the whole ``FleetConfig`` and the checks
  across sections.
- ``loading``: YAML within its limits, overrides, validation, the signing key.
- ``regions``: the fleet file's flood and fence built as the core's objects (their files read).

May import the core (for the names it validates against: controller kinds, vehicle profiles,
fault schedules) and pydantic/yaml; nothing of the mission, the vehicles or the outputs.
"""

from gcs.config.base import ConfigError
from gcs.config.battery import BatteryConfig, ScheduledEvent, TransitConfig
from gcs.config.control import BasisConfig, ControllerConfig, DisturbanceConfig
from gcs.config.fleet import FleetConfig, RunConfig, check_run_length, run_length_problem, sigma_problem
from gcs.config.limits import (
    MAX_FLEET_FILE_BYTES,
    MAX_FRAME_VERTICES,
    MAX_GEOJSON_BYTES,
    MAX_GEOJSON_TOTAL_BYTES,
    MAX_REGION_FRAMES,
    MAX_REGION_VERTICES,
    MAX_UAVS,
)
from gcs.config.loading import apply_override, dump_fleet, load_fleet, signing_key, validate
from gcs.config.mavlink import MavlinkConfig, SigningConfig
from gcs.config.region import DensityConfig, RegionConfig
from gcs.config.safety import FenceConfig, SafetyConfig
from gcs.config.vehicles import MockConfig, OriginConfig, SimConfig, UavConfig, UavDefaults, UsvConfig

__all__ = [
    "MAX_FLEET_FILE_BYTES",
    "MAX_FRAME_VERTICES",
    "MAX_GEOJSON_BYTES",
    "MAX_GEOJSON_TOTAL_BYTES",
    "MAX_REGION_FRAMES",
    "MAX_REGION_VERTICES",
    "MAX_UAVS",
    "BasisConfig",
    "BatteryConfig",
    "ConfigError",
    "ControllerConfig",
    "DensityConfig",
    "DisturbanceConfig",
    "FenceConfig",
    "FleetConfig",
    "MavlinkConfig",
    "MockConfig",
    "OriginConfig",
    "RegionConfig",
    "RunConfig",
    "SafetyConfig",
    "ScheduledEvent",
    "SigningConfig",
    "SimConfig",
    "TransitConfig",
    "UavConfig",
    "UavDefaults",
    "UsvConfig",
    "apply_override",
    "check_run_length",
    "dump_fleet",
    "load_fleet",
    "run_length_problem",
    "sigma_problem",
    "signing_key",
    "validate",
]
