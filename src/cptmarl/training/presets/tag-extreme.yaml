# cptmarl preset (data). Keys name/description/paper_ref are metadata; the rest is a training config.
name: tag-extreme
description: Simple Tag, extreme CPT (risk-averse) for predator and prey (Figure 1).
paper_ref:
  table1_row: Simple Tag / Extreme CPT (risk-averse)
  figure: Figure 1
  source: Table 1 of Lalmohammed et al. (ICML 2025), as reproduced in the authors' public repository README
    (sheyanlalmohammed1/STAT-4830-CPT-MARL-project)
  provenance: {cpt_params: paper, setup: 'our choice: every agent carries the row''s parameters; 100 iterations'}
env: tag
env_kwargs: {num_predators: 1, num_prey: 1, num_obstacles: 2, max_steps: 100}
variant: cpt
agents: {alpha: 0.88, beta: 0.88, lam: 2.25, gamma: 0.61, delta: 0.69, weighting: tk, w_plus_const: 0.2,
  w_minus_const: 0.8}
iterations: 100
num_envs: 10
steps_per_iteration: 100
updates_per_iteration: 100
batch_size: 128
seeds: [0, 1, 2, 3, 4]
