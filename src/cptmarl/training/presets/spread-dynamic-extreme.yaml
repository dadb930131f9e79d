# cptmarl preset (data). Keys name/description/paper_ref are metadata; the rest is a training config.
name: spread-dynamic-extreme
description: Adaptive CPT parameters (Table 1 'Dynamic Extreme') (Figure 4).
paper_ref:
  table1_row: Simple Spread / Dynamic Extreme (Agent 1, Agent 2)
  figure: Figure 4
  source: Table 1 of Lalmohammed et al. (ICML 2025), as reproduced in the authors' public repository README
    (sheyanlalmohammed1/STAT-4830-CPT-MARL-project)
  provenance: {cpt_params: paper (initial values), setup: 'our choice: visibility all; 200 iterations'}
env: spread
env_kwargs: {n_agents: 2, n_landmarks: 2, reward: cover, max_steps: 100}
variant: dynamic
agents:
- {alpha: 1.2, beta: 1.2, lam: 1.2, gamma: 0.5, delta: 0.69, weighting: tk, w_plus_const: 0.2, w_minus_const: 0.8}
- {alpha: 0.3, beta: 0.3, lam: 1.5, gamma: 0.5, delta: 0.69, weighting: tk, w_plus_const: 0.2, w_minus_const: 0.8}
visibility: all
iterations: 200
num_envs: 10
steps_per_iteration: 100
updates_per_iteration: 100
batch_size: 128
seeds: [0, 1, 2, 3, 4]
