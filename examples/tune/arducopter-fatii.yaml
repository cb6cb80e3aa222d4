# FATII's gains for ArduCopters, tuned on the arducopter profile (fitted to ArduCopter SITL):
#   gcs tune examples/tune/arducopter-fatii.yaml
# The fleet is the SITL example's (four ArduCopters launched from the boat, 2 m/s gusts), flown
# on the in-process mock. The reference is FATII as it was hand-tuned for that fleet, k = 4 with
# the example's basis (docs/sitl.md: it limit-cycles on ArduCopter). Results: docs/sweeps.md.
base: ../fleet-ardupilot-sitl.yaml
set: {controller.kind: fatii}
params:
  controller.k: {low: 0.1, high: 10, log: true}
  controller.basis.period: {low: 2, high: 40}
  controller.basis.amplitude: {low: 0.02, high: 2, log: true}
objective: tracking_error_m.settled_rms
seeds: [0, 1, 2]                   # the floods (run.seed: the flood's random drift) each trial flies
held_out: [100, 101, 102]          # never tuned on: how good the best is on floods it has not seen
reference: {controller.k: 4}
trials: 100
storage: ../../runs/tune-arducopter-fatii.db
out: ../../runs/tune-arducopter-fatii-best.yaml
