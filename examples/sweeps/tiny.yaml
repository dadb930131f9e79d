# A smoke-test sweep (run by the test suite): 2 x 2 = 4 trials of the auction at a tiny budget.
# Run it with: cptmarl sweep examples/sweeps/tiny.yaml --out runs/sweep-tiny
name: tiny
description: Loss aversion and gain weighting of bidder 0 (tiny budget; numbers mean nothing).
base:
  base: auction-cpt          # a preset, with a few settings changed
  iterations: 3
  num_envs: 4
  steps_per_iteration: 1
  updates_per_iteration: 2
  batch_size: 8
  buffer_size: 64
  checkpoint_every: 1
  hidden: [16]
seeds: [0, 1]
grid:
  agents[0].lam: [1.0, 2.25]
  agents[0].gamma: [0.61, 1.0]
metrics:
  - reward/mean
  - bid_shading/cpt
evaluate: {episodes: 2}
retries: 1
