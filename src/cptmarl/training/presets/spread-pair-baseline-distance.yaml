# cptmarl preset (data). Keys name/description/paper_ref are metadata; the rest is a training config.
name: spread-pair-baseline-distance
description: Simple Spread with 2 agents / 2 landmarks, risk-neutral baseline for the observability
  experiment (Figure 3); trained on the distance reward.
paper_ref:
  table1_row: '(none: reference for the two-agent rows)'
  figure: Figure 3
  source: Table 1 of Lalmohammed et al. (ICML 2025), as reproduced in the authors' public repository README
    (sheyanlalmohammed1/STAT-4830-CPT-MARL-project)
  provenance: {cpt_params: 'our choice: not a Table 1 row', setup: 'our choice: Table 1 gives two agents
      for the observability and dynamic rows, so these experiments use 2 agents / 2 landmarks and get
      their own risk-neutral reference', reward: 'distance, as the authors'' public code trained Spread
      (MPE/VMAS: -sum over landmarks of the nearest agent''s distance - collisions); coverage at episode
      end is measured as in the indicator arms (d_cov = 0.1). The report''s first setting for Figures
      2-3 and F3-F5'}
env: spread
env_kwargs: {n_agents: 2, n_landmarks: 2, reward: distance, max_steps: 100}
variant: maddpg
agents: neutral
iterations: 100
num_envs: 10
steps_per_iteration: 100
updates_per_iteration: 100
batch_size: 128
seeds: [0, 1, 2, 3, 4]
