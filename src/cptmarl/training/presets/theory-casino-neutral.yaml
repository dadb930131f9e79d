# cptmarl preset (data). Keys name/description/paper_ref are metadata; the rest is a training config.
name: theory-casino-neutral
description: 'Theory check T6: a risk-neutral agent in the casino (4 rounds of unfair bets from G0 ~ U[-40, 40]); it should never bet.'
paper_ref:
  table1_row: none (our theory check, not the paper's)
  figure: fig10 (ours)
  source: cptmarl theory check T6; a risk-neutral agent never takes an unfair bet (theta = 0)
  provenance: {cpt_params: 'our choice: risk-neutral (the expected-value optimum: never bet, every bet loses 0.04 per unit staked)', setup: 'our choice: casino env defaults (4 rounds, stake 10, p_win 0.48, even odds), distributional variant valuing the episode outcome CPT(G_t + Z) (cpt_outcome: episode; G_t includes the endowment G0), gamma 1 (the outcome is the undiscounted final gain), 64-quantile critic on own observation (round, gain) and action, actors kept out of tanh saturation; the first settings tried (one exploratory 3-seed run before this preset was written), not tuned to the check; the same settings as theory-casino-cpt but the risk profile'}
env: casino
variant: distributional
agents: neutral
cpt_outcome: episode
gamma: 1.0
critic_input: own
distribution: quantile
n_quantiles: 64
preact_limit: 2.0
# no critic-guided action search: on 20 fresh seeds it made the neutral agent bet on 3 (it
# chases the critic's noise near an optimum at the end of the range; docs/theory-checks/seeds-10-29)
iterations: 100
# 256 episodes an iteration (4 rows each), the last 80,000 rows kept (about 78 iterations,
# as 64 envs kept with 20,000): at 64 envs seed 13 of 20 fresh seeds bet (mean theta 0.059),
# at 256 none did (at most 0.018; docs/theory-checks/seeds-10-29)
num_envs: 256
steps_per_iteration: 4
updates_per_iteration: 50
batch_size: 256
# one compiled graph per update, though compile: auto (from 8000 updates) would train these
# 5000 eagerly. benchmarks/results/compile.md, 5 seeds: break-even 6200 updates with an empty
# inductor cache (1300-1700 on an earlier host), so a first run loses a few seconds; 700 with a
# warm one (a rerun of this preset), which repays the compile several times over.
compile: true
buffer_size: 80000
hidden: [64, 64]
lr_actor: 1.0e-3
lr_critic: 1.0e-3
sigma_start: 1.0
sigma_end: 0.3
seeds: [0, 1, 2, 3, 4]
