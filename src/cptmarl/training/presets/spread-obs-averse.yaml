# cptmarl preset (data). Keys name/description/paper_ref are metadata; the rest is a training config.
name: spread-obs-averse
description: Two risk-averse agents that see each other's utilities (observability critic, Figure 3).
paper_ref:
  table1_row: Simple Spread / Observability CPT (Seeing - RA Agent), both agents
  figure: Figure 3
  source: Table 1 of Lalmohammed et al. (ICML 2025), as reproduced in the authors' public repository README
    (sheyanlalmohammed1/STAT-4830-CPT-MARL-project)
  provenance: {cpt_params: paper (RA row used for both agents), setup: 'our choice: the pair is two copies
      of the RA row; visibility all; 100 iterations', reward: 'indicator, as the paper''s text defines
      it (covered landmarks - collisions, a landmark covered within d_cov = 0.1); the report''s second
      setting (the -distance preset is the first)'}
env: spread
env_kwargs: {n_agents: 2, n_landmarks: 2, reward: cover, max_steps: 100}
variant: observability
agents:
- {alpha: 0.65, beta: 0.65, lam: 2.8, gamma: 0.61, delta: 0.69, weighting: tk, w_plus_const: 0.25, w_minus_const: 0.75}
- {alpha: 0.65, beta: 0.65, lam: 2.8, gamma: 0.61, delta: 0.69, weighting: tk, w_plus_const: 0.25, w_minus_const: 0.75}
visibility: all
iterations: 100
num_envs: 10
steps_per_iteration: 100
updates_per_iteration: 100
batch_size: 128
seeds: [0, 1, 2, 3, 4]
