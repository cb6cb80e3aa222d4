# model_based over the floods of floods-arducopter.yaml, with the gains of its own model of the
# arducopter profile (controller.k unset): docs/results.md.
#   gcs sweep examples/sweeps/floods-arducopter-model-based.yaml
base: ../../fleet.yaml
set:
  run.duration: 30
  sim.vehicle: arducopter
  region.reshape.jitter_m: 40
  controller.kind: model_based
  controller.k: null
seeds: 3
axes:
  region.reshape.seed: {range: [0, 49, 1]}
  disturbance.amplitude: [0, 5, 20]
out: ../../runs/floods-arducopter-model-based.parquet
