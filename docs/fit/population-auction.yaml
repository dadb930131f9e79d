# docs/fit.md, "Agents drawn from a population": six bidders, each drawn by share from the
# three types fitted to all of Bruhin et al.'s subjects (`cptmarl fit --format bruhin2010
# --data ../shared/data/bruhin2010 --weighting llo --errors per-subject --mixture 3
# --out runs/fit-mix-all`), bid against each other in the first-price auction.
# Run from the repository root; theory check T2's preset and schedule, every bidder learning.
base: theory-br-cpt
env_kwargs: {n_bidders: 6, v_max: 100, mode: competitive}
agents: {population: runs/fit-mix-all/params.json}
seeds: [0, 1, 2]
