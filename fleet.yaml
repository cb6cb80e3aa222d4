# The paper's flood scenario (Guo, Bai, Svinin, Magid, Sec. IV and Fig. 3), on the kinematic mock:
#   gcs run --fleet fleet.yaml --mock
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
  rate_hz: 50.0            # k dt = 0.8 with the paper's k = 40: explicit Euler needs k dt < 2
  seed: 7
  settle_s: 5.0

mock:
  substeps: 10

sim:
  vehicle: ideal           # the paper's kinematics, p' = u (arducopter, px4: docs/sitl.md)
  climb_rate: 10.0
  descent_rate: 10.0

uav_defaults:
  max_speed: 60.0

uavs:
  - {id: uav1, start: [60, 100]}
  - {id: uav2, start: [130, 70]}
  - {id: uav3, start: [200, 90]}
  - {id: uav4, start: [270, 120]}
  - {id: uav5, start: [90, 190]}
  - {id: uav6, start: [160, 230]}
  - {id: uav7, start: [230, 200]}
  - {id: uav8, start: [300, 180]}
