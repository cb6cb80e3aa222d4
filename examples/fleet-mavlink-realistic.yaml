# The paper's flood on MAVLink mock vehicles that answer as real ones do, in 2 m/s gusts:
#   gcs sim --fleet examples/fleet-mavlink-realistic.yaml          # the vehicles (add --fast to skip the EKF wait)
#   gcs run --fleet examples/fleet-mavlink-realistic.yaml          # the fleet
#
# The ArduCopters answer a velocity setpoint with the response fitted to real ArduCopter SITL
# (sim.vehicle: arducopter), the PX4s with the profile fitted to PX4 SIH (vehicle: px4); a 40 s wait
# for the EKF, 10 m climbed in about 9 s. The region, density, USV and schedule are fleet.yaml's;
# the UAVs start where a boat-launched fleet does, at their homes 5 m apart at the USV's start
# (as the SITL examples' homes). The disturbance is what a real velocity loop leaves of wind (it
# rejects the steady part): gusts. On these vehicles the paper's FATII limit-cycles (k = 40, and
# k = 4 too); model_based plans with each vehicle's model and chooses its gains from it
# (docs/sitl.md has the design and the measurements, `gcs bench controller` the figures).
#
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

origin: {lat: -35.363261, lon: 149.165230, alt: 584.0}   # ArduPilot SITL's home (CMAC)

sim:                       # vehicles that answer setpoints as the autopilots do (docs/sitl.md)
  vehicle: arducopter      # fitted to ArduCopter SITL; the PX4 UAVs below take the px4 profile
  fast: false

uavs:
  - {id: uav1, start: [100, 150], autopilot: ardupilot, endpoint: "udpout:127.0.0.1:14661", sysid: 1}
  - {id: uav2, start: [105, 150], autopilot: ardupilot, endpoint: "udpout:127.0.0.1:14662", sysid: 2}
  - {id: uav3, start: [110, 150], autopilot: ardupilot, endpoint: "udpout:127.0.0.1:14663", sysid: 3}
  - {id: uav4, start: [115, 150], autopilot: ardupilot, endpoint: "udpout:127.0.0.1:14664", sysid: 4}
  - {id: uav5, start: [120, 150], autopilot: px4, endpoint: "udpin:127.0.0.1:14650", sysid: 5, vehicle: px4}
  - {id: uav6, start: [125, 150], autopilot: px4, endpoint: "udpin:127.0.0.1:14650", sysid: 6, vehicle: px4}
  - {id: uav7, start: [130, 150], autopilot: px4, endpoint: "udpin:127.0.0.1:14650", sysid: 7, vehicle: px4}
  - {id: uav8, start: [135, 150], autopilot: px4, endpoint: "udpin:127.0.0.1:14650", sysid: 8, vehicle: px4}
