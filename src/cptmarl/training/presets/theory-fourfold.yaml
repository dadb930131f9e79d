# cptmarl preset (data). Keys name/description/paper_ref are metadata; the rest is a training config.
name: theory-fourfold
description: 'Theory check T4: TK92 agents choose their exposure to five lotteries (the fourfold pattern and a mixed gamble).'
paper_ref:
  table1_row: none (our theory check, not the paper's)
  figure: fig9 (ours)
  source: cptmarl theory check T4; the CPT and expected-value optima are computed by cptmarl.envs.lottery
  provenance: {cpt_params: 'our choice: Tversky-Kahneman (1992) medians', setup: 'our choice: lottery env (one agent per case, exposure theta in [0, 1] to the prospect against a sure amount), distributional variant with a 64-quantile critic (a mixture critic of 8 weighted atoms with unit-mass CRPS steps before: with the critic-guided search it put the likely gain on the wrong side in 5 of seeds 0-29, the quantile critic in 1), actors kept out of tanh saturation, critic on own observation and action; critic lr 3e-3 (of 3e-4, 1e-3, 3e-3 tried on seeds 0-4, the only one with every case on the CPT side in every seed; held out on seeds 5-9: every case right in 4 of 5, gain_high wrong in seed 8)'}
env: lottery
variant: distributional
agents: {alpha: 0.88, beta: 0.88, lam: 2.25, gamma: 0.61, delta: 0.69, weighting: tk}
critic_input: own
# 64 quantiles, not the 8-atom mixture: the mixture smooths the likely gain's 5% outcome away at
# middle exposures and so misreads its CPT slope (seeds 2, 5, 6, 8 and 14 of 0-29 wrong there);
# the quantile critic put every case at the CPT corner on 29 of 30 seeds, and seed 29's likely
# gain at the wrong one (docs/theory-checks/seeds-10-29, "T4")
distribution: quantile
n_quantiles: 64
preact_limit: 2.0
# critic-guided action search (docs/learner.md): the same setting in every theory preset
action_search: 16
iterations: 100
num_envs: 64
steps_per_iteration: 4
updates_per_iteration: 50
batch_size: 256
# one compiled graph per update: 5000 updates repay its compile (benchmarks/results/compile.md:
# break-even 2700 updates with an empty inductor cache, 270 with a warm one; 1300-1700 cold on an
# earlier host); compile: auto would train 5000 updates eagerly, as it starts at 8000
compile: true
buffer_size: 20000
lr_actor: 1.0e-4
actor_warmup: 20
hidden: [64, 64]
lr_critic: 3.0e-3
sigma_start: 1.0
sigma_end: 0.5
seeds: [0, 1, 2, 3, 4]
