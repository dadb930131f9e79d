# The CPT bidders' bid shading over a loss-aversion (lambda) x gain-weighting (gamma) grid.
#
#   cptmarl sweep examples/sweeps/auction-lambda-gamma.yaml --out runs/sweeps/auction-lambda-gamma
#
# Result committed under docs/sweeps/auction-lambda-gamma/ (results.csv, summary.md, heatmaps).
# Bidders 0-2 are CPT (Table 1 auction row, lambda and gamma swept together), bidders 3-5
# risk-neutral; the budget is below the `quick` reproduction profile's auction budget (50 instead of
# 80 iterations of 8 envs x 25 auctions, 25 updates x batch 128, 3 seeds): ~8 minutes on 2
# shared cores for the 9 trials (461 s measured, see docs/sweeps/auction-lambda-gamma/).
#
# Variant: `cpt` (CPT-scaled actor step) for now. TODO(lead): switch `variant` to the
# distributional CPT variant once the CPT-agents issue adds it; the grid stays the same.
# With reference point 0 a bidder never faces a loss (win: v - b >= 0, lose: 0), so lambda is
# expected to matter only through bids above value; a `ref` parameter is being added to the CPT
# profiles, which makes losing a loss and gives lambda something to act on.
name: auction-lambda-gamma
description: >-
  First-price auction, 3 CPT vs 3 risk-neutral bidders: how the CPT bidders' bid shading
  (sum of bids over sum of values of the noise-free bid function) moves with lambda and gamma.
base:
  base: auction-cpt
  variant: cpt   # TODO(lead): the distributional variant
  iterations: 50
  num_envs: 8
  steps_per_iteration: 25
  updates_per_iteration: 25
  batch_size: 128
  buffer_size: 20000
  checkpoint_every: 10
seeds: [0, 1, 2]
grid:
  agents[0:3].lam: [1.0, 2.25, 4.0]
  agents[0:3].gamma: [0.4, 0.61, 1.0]
metrics:
  - bid_shading/cpt
  - bid_shading/neutral
  - reward/mean
evaluate: {episodes: 10}
retries: 1
