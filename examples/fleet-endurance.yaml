# A 30-minute watch of a slowly moving flood by 8 UAVs of 10 min endurance, with a USV of 2 pads
# and 5 min charges as their base: gcs decides who goes home when (battery.policy: soc).
#   gcs run --fleet examples/fleet-endurance.yaml --mock
#   gcs run --fleet examples/fleet-endurance.yaml --mock --set battery.policy=naive   # to compare
#
# 8 UAVs but only 2 pads: the pads, not the batteries, limit the fleet. Each charge gives
# T_f = 60 Wh x (1 - 0.2) / 360 W = 480 s of flight and takes T_c = 0.8 x 300 s = 240 s, so two
# pads keep P T_f / T_c = 4 UAVs in the air on average; the rest wait, charged, on the boat.
# gcs prints that bound next to the mean it achieves (docs/battery.md).

region:                    # a flood of about 1.2 km by 0.9 km, drifting north-east slowly
  polygon: [[0, 0], [700, -80], [1200, 100], [1250, 600], [900, 950], [400, 900], [80, 700], [-60, 300]]
  vertex_speed: [0.0, 0.15]
  redraw_s: 60.0

density:
  sigma: [120.0, 120.0]

usv:
  start: [300.0, 300.0]
  velocity: [0.25, 0.15]   # 450 m east, 270 m north in 30 min: it stays well inside
  pads: 2                  # each charges one UAV; the others wait on the deck, first come first served
  charge_time_s: 300.0     # empty to full

controller:
  kind: fatii
  k: 2.0
  basis: {n: 5, period: 20.0}

disturbance:
  amplitude: 1.0
  omega: 0.3141592653589793  # gusts of period 20 s

battery:
  policy: soc
  capacity_wh: 60.0        # 10 min hovering at 360 W
  hover_w: 360.0
  drag: 0.002
  reserve: 0.2
  margin: 0.05
  min_airborne: 3
  early_soc: 0.6

transit:
  speed: 10.0
  land_radius: 2.0
  descent_rate: 2.0

run:
  duration: 1800.0
  rate_hz: 10.0            # k dt = 0.2
  seed: 3
  settle_s: 10.0

mock:
  substeps: 4

sim:
  vehicle: ideal
  climb_rate: 3.0
  descent_rate: 2.0

uav_defaults:
  max_speed: 12.0

uavs:
  - {id: uav1, start: [200, 200]}
  - {id: uav2, start: [400, 200]}
  - {id: uav3, start: [600, 250]}
  - {id: uav4, start: [200, 400]}
  - {id: uav5, start: [400, 420]}
  - {id: uav6, start: [600, 450]}
  - {id: uav7, start: [300, 600]}
  - {id: uav8, start: [500, 650]}
