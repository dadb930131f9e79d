# cptmarl preset (data). Keys name/description/paper_ref are metadata; the rest is a training config.
name: auction-cpt-distributional
description: 'Ours: auction-cpt (3 TK92 + 3 neutral bidders) with the distributional variant, an extra arm for F7 and F8 (Figures 5, 6).'
paper_ref:
  table1_row: Auction / CPT Agents + Non-CPT Agents (our distributional arm)
  figure: Figures 5 and 6
  source: Table 1 of Lalmohammed et al. (ICML 2025), as reproduced in the authors' public repository README
    (sheyanlalmohammed1/STAT-4830-CPT-MARL-project)
  provenance: {cpt_params: paper, setup: 'our choice: the distributional variant with the mixture critic the theory checks use (8 weighted atoms, CRPS; critic on own value and bid) instead of the paper''s; paper: 3 CPT vs 3 risk-neutral, v ~ U(0,100), 200 iterations,
      42 updates x batch 256; our choice: competitive mode, constant weights 1.0 (Table 1 N/A)'}
env: auction
env_kwargs: {n_bidders: 6, v_max: 100, mode: competitive}
variant: distributional
critic_input: own
# the mixture critic of the theory presets (T1-T5): cheaper per update than 64 quantiles
# (chosen when quantile critics could not yet be compiled)
distribution: mixture
n_atoms: 8
agents:
- {alpha: 0.88, beta: 0.88, lam: 2.25, gamma: 0.61, delta: 0.69, weighting: tk}
- {alpha: 0.88, beta: 0.88, lam: 2.25, gamma: 0.61, delta: 0.69, weighting: tk}
- {alpha: 0.88, beta: 0.88, lam: 2.25, gamma: 0.61, delta: 0.69, weighting: tk}
- neutral
- neutral
- neutral
iterations: 200
num_envs: 10
steps_per_iteration: 100
updates_per_iteration: 42
batch_size: 256
# one compiled graph per update: 9 instead of 23 minutes for 5 seeds on one thread (alone)
compile: true
seeds: [0, 1, 2, 3, 4]
