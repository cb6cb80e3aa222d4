# The paper's case on a flood given as GeoJSON: three outlines surveyed at 0, 60 and 120 s
# (lon/lat around the fleet's origin, the later one with twice the vertices), interpolated in
# time as the flood's motion. Compare the controllers on it:
#   gcs run --fleet examples/fleet-geojson.yaml --mock --set controller.kind=fatii_ff
# (kinds: fatii, fatii_ff, tvd, proportional; docs/api.md for the region and the derivatives)

region:
  frames:
    - {t: 0, geojson: flood/outline-000s.geojson}
    - {t: 60, geojson: flood/outline-060s.geojson}
    - {t: 120, geojson: flood/outline-120s.geojson}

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
  duration: 120.0
  rate_hz: 50.0            # k dt = 0.8 with the paper's k = 40: explicit Euler needs k dt < 2
  seed: 7
  settle_s: 5.0

mock:
  substeps: 10

sim:
  vehicle: ideal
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
