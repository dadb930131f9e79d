# cptmarl preset (data). Keys name/description/paper_ref are metadata; the rest is a training config.
name: spread-baseline-distance
description: Simple Spread (3 agents, 3 landmarks), risk-neutral MADDPG baseline (Figure 2); trained on
  the distance reward.
paper_ref:
  table1_row: Simple Spread / Baseline
  figure: Figure 2
  source: Table 1 of Lalmohammed et al. (ICML 2025), as reproduced in the authors' public repository README
    (sheyanlalmohammed1/STAT-4830-CPT-MARL-project)
  provenance: {cpt_params: 'paper: Table 1 row is N/A (risk-neutral)', setup: 'our choice: cover (indicator)
      reward, as in the paper, 3 agents / 3 landmarks (MPE default); 100 iterations', reward: 'distance,
      as the authors'' public code trained Spread (MPE/VMAS: -sum over landmarks of the nearest agent''s
      distance - collisions); coverage at episode end is measured as in the indicator arms (d_cov = 0.1).
      The report''s first setting for Figures 2-3 and F3-F5'}
env: spread
env_kwargs: {n_agents: 3, n_landmarks: 3, reward: distance, max_steps: 100}
variant: maddpg
agents: neutral
iterations: 100
num_envs: 10
steps_per_iteration: 100
updates_per_iteration: 100
batch_size: 128
seeds: [0, 1, 2, 3, 4]
