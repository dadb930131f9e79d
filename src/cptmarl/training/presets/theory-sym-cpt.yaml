# cptmarl preset (data). Keys name/description/paper_ref are metadata; the rest is a training config.
name: theory-sym-cpt
description: 'Theory check T3: two TK92 bidders in self-play learn the symmetric CPT equilibrium.'
paper_ref:
  table1_row: none (our theory check, not the paper's)
  figure: fig8 (ours)
  source: cptmarl theory check T3; the theoretical curve is computed by cptmarl.theory
  provenance: {cpt_params: 'our choice: Tversky-Kahneman (1992) medians for CPT bidders', setup: 'our choice: distributional variant with a mixture critic (8 weighted atoms, CRPS), both bidders learn, critic on own value and bid; the policy is a network fitted to the actors'' actions over iterations 80-159 (average_actor_from: 0.5, average_actor_of: actions)'}
env: auction
env_kwargs: {n_bidders: 2, v_max: 100, mode: competitive}
variant: distributional
agents: [{alpha: 0.88, beta: 0.88, lam: 2.25, gamma: 0.61, delta: 0.69, weighting: tk}, {alpha: 0.88, beta: 0.88, lam: 2.25, gamma: 0.61, delta: 0.69, weighting: tk}]
critic_input: own
distribution: mixture
n_atoms: 8
preact_limit: 2.0
# critic-guided action search (docs/learner.md): the same setting in every theory preset
action_search: 16
# the actor waits 10 iterations for an informed critic: one that follows an untrained critic can
# collapse to a bid that never wins, where every return is 0 (docs/learner.md)
actor_warmup: 10
iterations: 160
# self-play: the learners circle the equilibrium; the run's policy is the average of their
# actions over its second half, fitted as one network (docs/learner.md, "Self-play")
average_actor_from: 0.5
average_actor_of: actions
# 2048 episodes an iteration, as theory-br-cpt; the buffer keeps the last 10 iterations, as it
# did at 64 envs (self-play: the opponent's recent bids). At 64 envs 3 of 20 fresh seeds missed
# T3 (up to 2.39%); at 256 none did (0.87-1.67%; docs/theory-checks/seeds-10-29)
num_envs: 256
steps_per_iteration: 8
updates_per_iteration: 100
batch_size: 256
buffer_size: 20000
lr_actor: 3.0e-4
lr_critic: 3.0e-4
hidden: [128, 128]
# one compiled graph per update and both cores: the 5-minute budget on 2 cores (docs/learner.md)
compile: true
threads: 2
sigma_start: 0.3
sigma_end: 0.05
seeds: [0, 1, 2, 3, 4]
