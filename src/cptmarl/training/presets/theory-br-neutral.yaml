# cptmarl preset (data). Keys name/description/paper_ref are metadata; the rest is a training config.
name: theory-br-neutral
description: 'Theory check T1′: a risk-neutral bidder learns its best response (v/2) to one Bayes-Nash bidder.'
paper_ref:
  table1_row: none (our theory check, not the paper's)
  figure: fig8 (ours)
  source: cptmarl theory check T1′; the theoretical curve is computed by cptmarl.theory
  provenance: {cpt_params: 'our choice: Tversky-Kahneman (1992) medians for CPT bidders', setup: 'our choice: as theory-br-cpt with a neutral learner'}
env: auction
env_kwargs: {n_bidders: 2, v_max: 100, mode: competitive}
variant: distributional
agents: [neutral, {policy: bne}]
critic_input: own
distribution: mixture
n_atoms: 8
preact_limit: 2.0
# critic-guided action search (docs/learner.md): the same setting in every theory preset
action_search: 16
# the actor waits 10 iterations for an informed critic: one that follows an untrained critic can
# collapse to a bid that never wins, where every return is 0 (docs/learner.md)
actor_warmup: 10
iterations: 100
# theory-br-cpt's rule: 2048 episodes an iteration, the last 200,000 kept, and the run's policy
# the average of its actor's bids over the last 40% of the iterations. With 64 envs and the last
# actor, 5 of 20 fresh seeds missed T1' (up to 2.16%); with the rule none did (0.40-1.01%;
# docs/theory-checks/seeds-10-29, "Four times the episodes")
num_envs: 256
steps_per_iteration: 8
updates_per_iteration: 100
batch_size: 256
buffer_size: 200000
average_actor_from: 0.6
average_actor_of: actions
lr_actor: 3.0e-4
lr_critic: 3.0e-4
hidden: [256, 256]
# one compiled graph per update and both cores: the 5-minute budget on 2 cores (docs/learner.md)
compile: true
threads: 2
sigma_start: 0.3
sigma_end: 0.05
seeds: [0, 1, 2, 3, 4]
