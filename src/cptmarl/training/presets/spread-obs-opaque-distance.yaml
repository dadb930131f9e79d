# cptmarl preset (data). Keys name/description/paper_ref are metadata; the rest is a training config.
name: spread-obs-opaque-distance
description: Risk-seeking + risk-averse agent pair that does NOT see each other's utilities (plain CPT
  actor scaling; the opaque reference of Figure 3); trained on the distance reward.
paper_ref:
  table1_row: Simple Spread / Observability CPT rows (RS agent, RA agent), without the observability critic
  figure: Figure 3
  source: Table 1 of Lalmohammed et al. (ICML 2025), as reproduced in the authors' public repository README
    (sheyanlalmohammed1/STAT-4830-CPT-MARL-project)
  provenance: {cpt_params: paper (agent parameters), setup: 'our choice: the opaque reference runs the
      same two agents with variant cpt; 100 iterations', reward: 'distance, as the authors'' public code
      trained Spread (MPE/VMAS: -sum over landmarks of the nearest agent''s distance - collisions); coverage
      at episode end is measured as in the indicator arms (d_cov = 0.1). The report''s first setting for
      Figures 2-3 and F3-F5'}
env: spread
env_kwargs: {n_agents: 2, n_landmarks: 2, reward: distance, max_steps: 100}
variant: cpt
agents:
- {alpha: 0.7, beta: 0.7, lam: 0.8, gamma: 0.61, delta: 0.69, weighting: tk, w_plus_const: 0.8, w_minus_const: 0.2}
- {alpha: 0.65, beta: 0.65, lam: 2.8, gamma: 0.61, delta: 0.69, weighting: tk, w_plus_const: 0.25, w_minus_const: 0.75}
iterations: 100
num_envs: 10
steps_per_iteration: 100
updates_per_iteration: 100
batch_size: 128
seeds: [0, 1, 2, 3, 4]
