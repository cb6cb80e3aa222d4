# The controllers over 50 random floods, 3 disturbance amplitudes and 3 seeds, on the arducopter
# profile (fitted to ArduCopter SITL): docs/results.md.
#   gcs sweep examples/sweeps/floods-arducopter.yaml
#   gcs sweep report runs/floods-arducopter.parquet --out docs/figures/floods-arducopter
# The floods and seeds are those of floods-ideal.yaml. The gains are those tuned for ArduCopters
# (docs/sweeps.md: k = 1.18, basis period 38.2 s, amplitude 0.036), for every controller with a
# k; model_based, which takes its own from the profile's model, is floods-arducopter-model-based.yaml.
base: ../../fleet.yaml
set:
  run.duration: 30
  sim.vehicle: arducopter
  region.reshape.jitter_m: 40
  controller.k: 1.18
  controller.basis.period: 38.2
  controller.basis.amplitude: 0.036
seeds: 3
axes:
  controller.kind: [fatii, proportional, fatii_ff, tvd]
  region.reshape.seed: {range: [0, 49, 1]}
  disturbance.amplitude: [0, 5, 20]
out: ../../runs/floods-arducopter.parquet
