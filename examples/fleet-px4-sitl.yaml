# Four PX4 SITL quads (SIH, PX4's built-in simulator: no Gazebo), flown by gcs (docs/sitl.md),
# each started with its home at its `start` in the flood:
#   gcs bench sitl --flight "px4 x4"      # starts them itself, flies, and compares with --mock
# or by hand, instance i in its own folder (east/north -> lat/lon around `origin`, docs/sitl.md):
#   PX4_GCS_PORT=14550 PX4_SYS_AUTOSTART=10040 PX4_SIM_MODEL=sihsim_quadx \
#   PX4_PARAM_SIH_LOC_LAT0=<lat> PX4_PARAM_SIH_LOC_LON0=<lon> px4 -i $i -d <px4>/etc < /dev/null
#   gcs run --fleet examples/fleet-px4-sitl.yaml
#
# Every instance sends its GCS link to UDP 14550 (one port for all: gcs tells them apart by
# system id, instance i being i + 1); the API link of instance i goes to 14540 + i (MAVSDK's).
# The origin is SIH's default home (Zurich). The `start` keys are where --mock puts them.

region:
  polygon: [[0, 60], [150, 20], [300, 70], [430, 140], [470, 300], [440, 450], [330, 520],
            [200, 500], [90, 430], [30, 330], [80, 240]]
  vertex_speed: [0.0, 1.5]
  redraw_s: 5.0

density:
  sigma: [30.0, 30.0]

usv:
  start: [100.0, 150.0]
  velocity: [2.0, 2.0]
  # endpoint: "tcp:127.0.0.1:5860"   # an ArduRover motorboat instance as the USV (docs/sitl.md)
  # sysid: 250

controller:
  kind: model_based        # plans with each UAV's vehicle model; its gains from the model (docs/sitl.md)
  basis:
    n: 5
    period: 10.0           # the gusts' period: the estimate's functions are 1, cos, sin of it and its double

disturbance:              # what a real velocity loop leaves of wind: slow gusts, 2 m/s
  amplitude: 2.0
  omega: 0.6283185307179586   # 2 pi / 10 s

battery:
  policy: schedule
  schedule:
    - {at: 30, leave: 2}
    - {at: 60, return: 2}

transit:
  speed: 5.0
  land_radius: 3.0         # the UAV keeps tracking the boat on the way down; gusts move it metres

run:
  duration: 100.0
  rate_hz: 20.0            # as fast as a real autopilot's velocity loop can use
  seed: 7
  settle_s: 20.0           # acceleration-limited vehicles take 10-15 s to reconfigure

uav_defaults:
  max_speed: 10.0          # ArduCopter's default WPNAV_SPEED, PX4's MPC_XY_VEL_MAX is 12

mavlink:
  telemetry_hz: 20.0
  link_timeout_s: 3.0
  ready_timeout_s: 240.0

origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}   # PX4 SITL's default home

sim:
  vehicle: px4             # --mock: the response fitted to PX4 SIH SITL (docs/sitl.md)

uavs:
  - {id: uav1, start: [100, 150], autopilot: px4, endpoint: "udpin:0.0.0.0:14550", sysid: 1}
  - {id: uav2, start: [105, 150], autopilot: px4, endpoint: "udpin:0.0.0.0:14550", sysid: 2}
  - {id: uav3, start: [110, 150], autopilot: px4, endpoint: "udpin:0.0.0.0:14550", sysid: 3}
  - {id: uav4, start: [115, 150], autopilot: px4, endpoint: "udpin:0.0.0.0:14550", sysid: 4}
