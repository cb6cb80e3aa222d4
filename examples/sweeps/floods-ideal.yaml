# The controllers over 50 random floods, 3 disturbance amplitudes and 3 seeds, on the paper's
# vehicles (p' = u): docs/results.md. With floods-arducopter.yaml, the sweep of that page:
#   gcs sweep examples/sweeps/floods-ideal.yaml
#   gcs sweep report runs/floods-ideal.parquet --out docs/figures/floods-ideal
# A flood is region.reshape.seed: the paper's polygon with every vertex moved at random by up to
# 40 m (docs/fleet-file.md); a seed (run.seed) is the random drift of its vertices as it moves.
# The paper's gains for every controller (k = 40; FATII's basis: 5 functions, period 2 s).
base: ../../fleet.yaml
set: {run.duration: 30, sim.vehicle: ideal, region.reshape.jitter_m: 40}
seeds: 3
axes:
  controller.kind: [fatii, fatii_ff, model_based, tvd, proportional]
  region.reshape.seed: {range: [0, 49, 1]}
  disturbance.amplitude: [0, 5, 20]
out: ../../runs/floods-ideal.parquet
