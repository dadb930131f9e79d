# cptmarl preset (data). Keys name/description/paper_ref are metadata; the rest is a training config.
name: spread-dynamic
description: Adaptive CPT parameters (Table 1 'Dynamic'), starting values per agent (Figure 4).
paper_ref:
  table1_row: Simple Spread / Dynamic (Agent 1, Agent 2)
  figure: Figure 4
  source: Table 1 of Lalmohammed et al. (ICML 2025), as reproduced in the authors' public repository README
    (sheyanlalmohammed1/STAT-4830-CPT-MARL-project)
  provenance: {cpt_params: paper (initial values), setup: 'our choice: visibility all; 200 iterations
      (paper range 100-200) so that adaptation (frozen 20, then every 10) runs long'}
env: spread
env_kwargs: {n_agents: 2, n_landmarks: 2, reward: cover, max_steps: 100}
variant: dynamic
agents:
- {alpha: 0.7, beta: 0.7, lam: 2.5, gamma: 0.61, delta: 0.69, weighting: tk, w_plus_const: 0.8, w_minus_const: 0.2}
- {alpha: 0.65, beta: 0.65, lam: 2.8, gamma: 0.61, delta: 0.69, weighting: tk, w_plus_const: 0.8, w_minus_const: 0.2}
visibility: all
iterations: 200
num_envs: 10
steps_per_iteration: 100
updates_per_iteration: 100
batch_size: 128
seeds: [0, 1, 2, 3, 4]
