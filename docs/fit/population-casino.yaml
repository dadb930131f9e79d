# docs/fit.md, "A population in the casino": one player of each of the three types fitted to all
# of Bruhin et al.'s subjects (`cptmarl fit --format bruhin2010 --data ../shared/data/bruhin2010
# --weighting llo --errors per-subject --mixture 3 --out runs/fit-mix-all`), each in its own
# casino (theory check T6's rules and schedule). Run from the repository root.
base: theory-casino-cpt
env_kwargs: {n_agents: 3}
agents:
  - {population: runs/fit-mix-all/params.json, type: 1}
  - {population: runs/fit-mix-all/params.json, type: 2}
  - {population: runs/fit-mix-all/params.json, type: 3}
