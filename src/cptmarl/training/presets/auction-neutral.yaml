# cptmarl preset (data). Keys name/description/paper_ref are metadata; the rest is a training config.
name: auction-neutral
description: 'First-price auction with 6 risk-neutral bidders: the Bayes-Nash reference (bid (N-1)v/N)
  for Figure 5 and the theory check.'
paper_ref:
  table1_row: Auction / Non-CPT Agents (all six)
  figure: Figure 5 and theory check
  source: Table 1 of Lalmohammed et al. (ICML 2025), as reproduced in the authors' public repository README
    (sheyanlalmohammed1/STAT-4830-CPT-MARL-project)
  provenance: {cpt_params: 'paper: Table 1 row is N/A (risk-neutral)', setup: 'our choice: all-neutral
      control with the auction budget'}
env: auction
env_kwargs: {n_bidders: 6, v_max: 100, mode: competitive}
variant: maddpg
agents: neutral
iterations: 200
num_envs: 10
steps_per_iteration: 100
updates_per_iteration: 42
batch_size: 256
seeds: [0, 1, 2, 3, 4]
