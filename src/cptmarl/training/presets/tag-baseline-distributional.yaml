# cptmarl preset (data). Keys name/description/paper_ref are metadata; the rest is a training config.
name: tag-baseline-distributional
description: 'Ours: Simple Tag, risk-neutral agents (the arms'' reference: only the risk attitude differs), with the distributional variant (F1-dist, F2-dist; Figure 11).'
paper_ref:
  table1_row: Simple Tag / Baseline (our distributional arm)
  figure: fig11 (ours; the paper's Figure 1 arms)
  source: Table 1 of Lalmohammed et al. (ICML 2025), as reproduced in the authors' public repository README
    (sheyanlalmohammed1/STAT-4830-CPT-MARL-project)
  provenance: {cpt_params: 'paper: Table 1 row is N/A (risk-neutral)', setup: 'our choice: the arm of tag-baseline (F1, F2) with the distributional variant (ours) instead of the paper''s maddpg; neutral agents of that variant, so that the arms differ only in their risk attitude; env, budget and seeds as tag-baseline (1 predator vs 1 prey, both neutral, 100 iterations); critic: the mixture of 8 weighted atoms (CRPS), compiled, the project''s fastest distributional setting (auction-cpt-distributional, the theory presets); critic_input own: Tag''s dynamics are deterministic given the joint action and the critic targets use noise-free target actors, so a central critic, which sees every observation and action, would predict a point mass and leave CPT nothing to weigh; with own, what the other side does (its exploration noise and its changing policy, as the replay holds them) and the velocities an agent does not observe stay random inside Z_i: the risk each agent faces; cpt_outcome episode (the default): the actor values CPT(G_t + gamma^t Z(o_t, a)), the episode''s discounted outcome from its start, as the paper''s Phi is over episode returns. Fixed before the first run of these presets, not tuned to any result'}
env: tag
env_kwargs: {num_predators: 1, num_prey: 1, num_obstacles: 2, max_steps: 100}
variant: distributional
critic_input: own
distribution: mixture
n_atoms: 8
cpt_outcome: episode
# one compiled graph per update
compile: true
agents: neutral
iterations: 100
num_envs: 10
steps_per_iteration: 100
updates_per_iteration: 100
batch_size: 128
seeds: [0, 1, 2, 3, 4]
