# cptmarl preset (data). Keys name/description/paper_ref are metadata; the rest is a training config.
name: spread-moderate-distance-distributional
description: 'Ours: Simple Spread, moderate CPT for all agents (Table 1 labels the row risk-averse), distance reward, with the distributional variant (F3-dist, F4-dist; Figure 11).'
paper_ref:
  table1_row: Simple Spread / Moderate CPT (risk-averse) (our distributional arm)
  figure: fig11 (ours; the paper's Figure 2 arms)
  source: Table 1 of Lalmohammed et al. (ICML 2025), as reproduced in the authors' public repository README
    (sheyanlalmohammed1/STAT-4830-CPT-MARL-project)
  provenance: {cpt_params: paper, setup: 'our choice: the arm of spread-moderate-distance (F3, F4) with the distributional variant (ours) instead of the paper''s cpt variant; env, reward, budget and seeds as spread-moderate-distance (3 agents / 3 landmarks, all agents carry the row''s parameters, 100 iterations); critic: the mixture of 8 weighted atoms (CRPS), compiled, the project''s fastest distributional setting (auction-cpt-distributional, the theory presets); critic_input own: Spread''s dynamics are deterministic given the joint action and the critic targets use noise-free target actors, so a central critic, which sees every observation and action, would predict a point mass and leave CPT nothing to weigh; with own, what the teammates do (their exploration noise and changing policies, as the replay holds them) and their velocities, which an agent does not observe, stay random inside Z_i: the risk each agent faces; cpt_outcome episode (the default): the actor values CPT(G_t + gamma^t Z(o_t, a)), the episode''s discounted outcome from its start, as the paper''s Phi is over episode returns. Fixed before the first run of these presets, not tuned to any result', reward: 'distance, as the authors'' public code trained Spread (MPE/VMAS: -sum over landmarks of the nearest agent''s distance - collisions); coverage at episode end is measured as in the indicator arms (d_cov = 0.1)'}
env: spread
env_kwargs: {n_agents: 3, n_landmarks: 3, reward: distance, max_steps: 100}
variant: distributional
critic_input: own
distribution: mixture
n_atoms: 8
cpt_outcome: episode
# one compiled graph per update
compile: true
agents: {alpha: 0.88, beta: 0.88, lam: 2.25, gamma: 0.61, delta: 0.69, weighting: tk, w_plus_const: 0.2,
  w_minus_const: 0.8}
iterations: 100
num_envs: 10
steps_per_iteration: 100
updates_per_iteration: 100
batch_size: 128
seeds: [0, 1, 2, 3, 4]
