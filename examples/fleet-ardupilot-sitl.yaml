# Four ArduCopter SITL instances, flown by gcs (docs/sitl.md), their homes inside the flood:
#   sim_vehicle.py -v ArduCopter --count 4 --auto-sysid --no-mavproxy \
#       --custom-location=-35.3619091,149.1663302,584,0 --auto-offset-line 90,5
#   gcs run --fleet examples/fleet-ardupilot-sitl.yaml
# (or one instance each: arducopter --model quad --defaults copter.parm -I N \
#      --home -35.3619091,149.16633+0.0000550*N,584,0)
#
# Instance N listens on TCP 5760 + 10 N and has system id N + 1 (--auto-sysid); gcs connects to
# each directly. The homes are (100, 150), (105, 150), (110, 150) and (115, 150) m from the origin
# below (CMAC): in the flood, 5 m apart, on the USV's start; the `start` keys say the same for the
# in-process mock (--mock, where sim.vehicle gives them ArduCopter's measured response). The
# controller, model_based, plans with that response and chooses its gains from it (docs/sitl.md).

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
  ready_timeout_s: 240.0   # a fresh SITL waits about 40 s for its EKF to use GPS

origin: {lat: -35.363261, lon: 149.165230, alt: 584.0}   # SITL's CMAC home

sim:
  vehicle: arducopter      # --mock: the response fitted to ArduCopter SITL (docs/sitl.md)

uavs:
  - {id: uav1, start: [100, 150], autopilot: ardupilot, endpoint: "tcp:127.0.0.1:5760", sysid: 1}
  - {id: uav2, start: [105, 150], autopilot: ardupilot, endpoint: "tcp:127.0.0.1:5770", sysid: 2}
  - {id: uav3, start: [110, 150], autopilot: ardupilot, endpoint: "tcp:127.0.0.1:5780", sysid: 3}
  - {id: uav4, start: [115, 150], autopilot: ardupilot, endpoint: "tcp:127.0.0.1:5790", sysid: 4}
