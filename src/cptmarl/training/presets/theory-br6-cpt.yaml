# cptmarl preset (data). Keys name/description/paper_ref are metadata; the rest is a training config.
name: theory-br6-cpt
description: 'Theory check T2: a TK92 bidder learns its best response to five Bayes-Nash bidders (bid 5v/6).'
paper_ref:
  table1_row: none (our theory check, not the paper's)
  figure: fig8 (ours)
  source: cptmarl theory check T2; the theoretical curve is computed by cptmarl.theory
  provenance: {cpt_params: 'our choice: Tversky-Kahneman (1992) medians for CPT bidders', setup: 'our choice: as theory-br-cpt with 6 bidders; checked on v in [65, 90] where the best response wins with probability >= 5%'}
env: auction
env_kwargs: {n_bidders: 6, v_max: 100, mode: competitive}
variant: distributional
agents: [{alpha: 0.88, beta: 0.88, lam: 2.25, gamma: 0.61, delta: 0.69, weighting: tk}, {policy: bne}, {policy: bne}, {policy: bne}, {policy: bne}, {policy: bne}]
critic_input: own
distribution: mixture
n_atoms: 8
preact_limit: 2.0
# critic-guided action search (docs/learner.md): the same setting in every theory preset
action_search: 16
# the actor waits 10 iterations for an informed critic: one that follows an untrained critic can
# collapse to a bid that never wins, where every return is 0 (docs/learner.md)
actor_warmup: 10
# 150 iterations, not theory-br-cpt's 100: with six bidders a win is rare, and at 100 seeds still
# converging when the average began (and one that collapsed early and came back) kept their
# earlier bids: 4 of 20 fresh seeds outside T2 at 100, 1 of 20 (1.52%) at 150
# (docs/theory-checks/seeds-10-29, "Six bidders: 150 iterations")
iterations: 150
# 2048 episodes an iteration, the last 200,000 kept (about 98 iterations): single seeds missed T2
# by reading a flat optimum through a critic fitted to too few of them; in the auction an episode
# costs far less than an update, so the run's time barely moves (docs/learner.md, "Why single
# seeds fail")
num_envs: 256
steps_per_iteration: 8
updates_per_iteration: 100
batch_size: 256
buffer_size: 200000
# the run's policy is the average of its actors' bids over the last 40% of the iterations: the
# last actor wanders with its critic by a point or more of v_max between policies saved ten
# iterations apart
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
