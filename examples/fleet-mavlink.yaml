# The paper's case (fleet.yaml) flown over MAVLink, on MAVLink mock vehicles:
#   gcs sim --fleet examples/fleet-mavlink.yaml          # one terminal: the vehicles
#   gcs run --fleet examples/fleet-mavlink.yaml          # another: the fleet
#
# Same region, density, disturbance, gains and schedule as fleet.yaml. The vehicles respond to
# velocity setpoints ideally (no lag), so any difference from the in-process mock is what the
# MAVLink path itself adds. Half are ArduPilot Copter, half PX4; the four PX4 share one UDP
# endpoint as PX4 SITL instances share the GCS port, and are told apart by system id.
#
# Rates: k = 40 closes the loop in 25 ms, so the loop runs at 100 Hz and asks for positions at
# 100 Hz: a tick then sees a position at most 10 ms old and acts on it within 10 ms, a delay
# k T of about 0.4 rad, where 50 Hz would give 0.8 and visibly worse tracking.
#
# What follows is fleet.yaml's case (its own comments kept).
#
# From the paper: 8 UAVs; the flood polygon's vertices move with x and y speeds drawn from
# [0, 1.5] m/s and re-drawn as time goes; a Gaussian density, sigma 30 m, centred on the USV at
# (100 + 2t, 150 + 2t); FATII with k = 40 and N = 5 Fourier functions; the disturbance
# xi = 20 [cos(pi t), sin(pi t)] m/s; two UAVs leave at t = 30 s and come back at t = 60 s; 100 s.
#
# Our choices (the paper gives no numbers for them):
# - The polygon: a non-convex flood of about 16.7 hectares. Its vertices only move up and to the
#   right (speeds >= 0), slower than the USV (1.5 < 2 m/s per axis), so the lower-left edges can
#   never catch the boat; the upper-right edges start beyond the boat's last position
#   (300, 350) with 90 m or more to spare even if they never move. tests/test_scenario.py
#   checks that the USV stays inside for many seeds.
# - Start positions: spread over the lower half of the flood, away from the CVT, so that the
#   first seconds show the fleet converging (Fig. 3a).
# - Velocity redraws every 5 s; the basis period 2 s (w = pi) is the disturbance's own period.
# - A 60 m/s command cap: the disturbance alone needs 20 m/s to cancel, and the cap lets the
#   initial transient finish in about 2 s. The paper's kinematics have no cap at all.
# - Leaving UAVs fly to the USV at 10 m/s, land on it, and climb back at 10 m/s.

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
  k: 40.0
  mass_gain: true          # k_i = k + m_i / 4 (Theorem 1); m_i is about 0.1, so k_i ~ 40
  basis:
    n: 5
    period: 2.0

disturbance:
  amplitude: 20.0
  omega: 3.141592653589793

battery:
  policy: schedule
  schedule:
    - {at: 30, leave: 2}
    - {at: 60, return: 2}

transit:
  speed: 10.0
  land_radius: 1.0

run:
  duration: 100.0
  rate_hz: 100.0           # see Rates above
  seed: 7
  settle_s: 5.0

mock:
  substeps: 10

uav_defaults:
  max_speed: 60.0

mavlink:
  telemetry_hz: 100.0
  link_timeout_s: 3.0

origin: {lat: -35.363261, lon: 149.165230, alt: 584.0}   # ArduPilot SITL's home (CMAC)

sim:                       # the simulated vehicles (--mock, and the mock vehicles of `gcs sim`)
  vehicle: ideal           # p' = u: the paper's kinematics
  max_speed: 80.0          # above the 60 m/s command cap
  fast: true               # no 40 s wait for the EKF
  climb_rate: 10.0
  descent_rate: 5.0
  physics_hz: 400.0

uavs:
  - {id: uav1, start: [60, 100], autopilot: ardupilot, endpoint: "udpout:127.0.0.1:14561", sysid: 1}
  - {id: uav2, start: [130, 70], autopilot: ardupilot, endpoint: "udpout:127.0.0.1:14562", sysid: 2}
  - {id: uav3, start: [200, 90], autopilot: ardupilot, endpoint: "udpout:127.0.0.1:14563", sysid: 3}
  - {id: uav4, start: [270, 120], autopilot: ardupilot, endpoint: "udpout:127.0.0.1:14564", sysid: 4}
  - {id: uav5, start: [90, 190], autopilot: px4, endpoint: "udpin:127.0.0.1:14550", sysid: 5}
  - {id: uav6, start: [160, 230], autopilot: px4, endpoint: "udpin:127.0.0.1:14550", sysid: 6}
  - {id: uav7, start: [230, 200], autopilot: px4, endpoint: "udpin:127.0.0.1:14550", sysid: 7}
  - {id: uav8, start: [300, 180], autopilot: px4, endpoint: "udpin:127.0.0.1:14550", sysid: 8}
