# The paper's case on MAVLink mock vehicles that lag as real ones do:
#   gcs sim --fleet examples/fleet-mavlink-realistic.yaml          # the vehicles (add --fast to skip the EKF wait)
#   gcs run --fleet examples/fleet-mavlink-realistic.yaml          # the fleet
#
# The mock vehicles answer a velocity setpoint as the autopilots do: the ArduCopters with the
# response fitted to real ArduCopter SITL (sim.vehicle: arducopter), the PX4s with PX4's
# documented defaults (vehicle: px4); a 40 s wait for the EKF, 10 m climbed in about 9 s.
# Against that the paper's k = 40 would limit-cycle, and so does k = 4 (docs/sitl.md has the
# measurements). The region, density, USV and schedule are fleet.yaml's; the
# disturbance is what a real velocity loop leaves of wind (it rejects the steady part): gusts.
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
  kind: fatii
  k: 4.0                   # 1/s: what a velocity loop with a 0.6 s lag still follows (docs/sitl.md)
  mass_gain: true
  basis:
    n: 5
    period: 10.0           # the gusts' period
    amplitude: 0.3         # keeps beta's extra gain (3 a^2 = 0.27) from overdriving the lag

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
  settle_s: 20.0           # at 10 m/s and with the lag, a reconfiguration takes 10-15 s to settle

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
  - {id: uav1, start: [60, 100], autopilot: ardupilot, endpoint: "udpout:127.0.0.1:14661", sysid: 1}
  - {id: uav2, start: [130, 70], autopilot: ardupilot, endpoint: "udpout:127.0.0.1:14662", sysid: 2}
  - {id: uav3, start: [200, 90], autopilot: ardupilot, endpoint: "udpout:127.0.0.1:14663", sysid: 3}
  - {id: uav4, start: [270, 120], autopilot: ardupilot, endpoint: "udpout:127.0.0.1:14664", sysid: 4}
  - {id: uav5, start: [90, 190], autopilot: px4, endpoint: "udpin:127.0.0.1:14650", sysid: 5, vehicle: px4}
  - {id: uav6, start: [160, 230], autopilot: px4, endpoint: "udpin:127.0.0.1:14650", sysid: 6, vehicle: px4}
  - {id: uav7, start: [230, 200], autopilot: px4, endpoint: "udpin:127.0.0.1:14650", sysid: 7, vehicle: px4}
  - {id: uav8, start: [300, 180], autopilot: px4, endpoint: "udpin:127.0.0.1:14650", sysid: 8, vehicle: px4}
