"""The fleet file's limits. A fleet file may come from anywhere: every value that sizes memory or
time is bounded, far beyond any real mission, so that a typo or a hostile file is exit status 2
and one message, not a hang, a MemoryError or NaN in the summary. docs/fleet-file.md lists them
("Limits"). The flood outline's own limits are the GeoJSON conversion's (gcs.outline_limits).
"""

# The outline's limits are all the fleet file's too: named here with the rest.
from gcs.outline_limits import MAX_FRAME_VERTICES, MAX_REGION_VERTICES  # noqa: F401

MAX_FLEET_FILE_BYTES = 1 << 20  # the fleet file (fleet.yaml is 3 KB); a 50 MB one took 6.3 GB to load
MAX_YAML_NODES = 1_000_000  # values once YAML aliases are expanded: refuses "billion laughs"
MAX_YAML_DEPTH = 32  # nesting of mappings and lists (a fleet file nests 4 deep)
MAX_GEOJSON_BYTES = 16 << 20  # one GeoJSON file (MAX_REGION_VERTICES pretty-printed are ~7 MB)
MAX_GEOJSON_TOTAL_BYTES = 256 << 20  # all of region.frames' files together (parsing takes ~2 s per 16 MB)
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
