# cptmarl preset (data). Keys name/description/paper_ref are metadata; the rest is a training config.
name: theory-sym-neutral
description: 'Theory check T1′: two risk-neutral bidders in self-play learn the Bayes-Nash bid v/2.'
paper_ref:
  table1_row: none (our theory check, not the paper's)
  figure: fig8 (ours)
  source: cptmarl theory check T1′; the theoretical curve is computed by cptmarl.theory
  provenance: {cpt_params: 'our choice: Tversky-Kahneman (1992) medians for CPT bidders', setup: 'our choice: as theory-sym-cpt with neutral bidders, but 64 envs and buffer 5000 (theory-sym-cpt has four times both)'}
env: auction
env_kwargs: {n_bidders: 2, v_max: 100, mode: competitive}
variant: distributional
agents: [neutral, neutral]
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
# 64 envs, not theory-sym-cpt's 256: on 20 fresh seeds none missed T1' at 64 (at most 1.43%),
# one did at 256 (seed 15, 1.51%; docs/theory-checks/seeds-10-29)
num_envs: 64
steps_per_iteration: 8
updates_per_iteration: 100
batch_size: 256
buffer_size: 5000  # self-play: keep the opponent's recent bids
lr_actor: 3.0e-4
lr_critic: 3.0e-4
hidden: [128, 128]
# one compiled graph per update and both cores: the 5-minute budget on 2 cores (docs/learner.md)
compile: true
threads: 2
sigma_start: 0.3
sigma_end: 0.05
seeds: [0, 1, 2, 3, 4]
