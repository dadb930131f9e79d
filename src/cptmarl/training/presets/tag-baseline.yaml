# cptmarl preset (data). Keys name/description/paper_ref are metadata; the rest is a training config.
name: tag-baseline
description: Simple Tag, risk-neutral MADDPG baseline (Figure 1).
paper_ref:
  table1_row: Simple Tag / Baseline
  figure: Figure 1
  source: Table 1 of Lalmohammed et al. (ICML 2025), as reproduced in the authors' public repository README
    (sheyanlalmohammed1/STAT-4830-CPT-MARL-project)
  provenance: {cpt_params: 'paper: Table 1 row is N/A (risk-neutral)', setup: 'our choice: 1 predator
      vs 1 prey as in the paper''s text; 100 iterations (paper range 100-200)'}
env: tag
env_kwargs: {num_predators: 1, num_prey: 1, num_obstacles: 2, max_steps: 100}
variant: maddpg
agents: neutral
iterations: 100
num_envs: 10
steps_per_iteration: 100
updates_per_iteration: 100
batch_size: 128
seeds: [0, 1, 2, 3, 4]
