# docs/fit.md, "A population in the casino": six players, each drawn by share from the three
# types fitted to all of Bruhin et al.'s subjects (`cptmarl fit --format bruhin2010 --data
# ../shared/data/bruhin2010 --weighting llo --errors per-subject --mixture 3 --out
# runs/fit-mix-all`), each in its own casino (theory check T6's rules and schedule).
# Run from the repository root. The draw (recorded in agents.json) holds every type.
base: theory-casino-cpt
env_kwargs: {n_agents: 6}
agents: {population: runs/fit-mix-all/params.json}
