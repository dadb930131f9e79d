"""cptmarl.verify: how far each learned agent is from its CPT best response, in any game.

- [`verify_run`][cptmarl.verify.run.verify_run]: a finished run's ε table (``cptmarl verify``);
  [`verify_reproduction`][cptmarl.verify.run.verify_reproduction]: every run of a reproduction;
- [`grid_epsilon`][cptmarl.verify.grid.grid_epsilon]: grid best responses in one-shot games, on
  common random numbers, selected and scored on independent sample sets;
- [`exact_auction_epsilon`][cptmarl.verify.exact.exact_auction_epsilon]: the auction against
  linear rivals, from [`cptmarl.theory`][cptmarl.theory];
- [`exact_casino_epsilon`][cptmarl.verify.exact_casino.exact_casino_epsilon]: the casino, each
  self's one-step deviation gain with the later selves on the policy;
- [`learned_epsilon`][cptmarl.verify.learned.learned_epsilon]: best responses trained against
  the frozen other agents (any env; a lower bound);
- [`read_epsilon`][cptmarl.verify.report.read_epsilon]: a verified run's ``epsilon.csv`` back,
  per agent.

docs/verify.md explains what ε means for CPT agents and how each method estimates it.
"""

from cptmarl.verify.exact import ExactEpsilon, exact_auction_epsilon
from cptmarl.verify.exact_casino import exact_casino_epsilon
from cptmarl.verify.grid import GridEpsilon, grid_epsilon
from cptmarl.verify.report import read_epsilon
from cptmarl.verify.run import METHODS, verify_reproduction, verify_run

__all__ = [
    "METHODS",
    "ExactEpsilon",
    "GridEpsilon",
    "exact_auction_epsilon",
    "exact_casino_epsilon",
    "grid_epsilon",
    "read_epsilon",
    "verify_reproduction",
    "verify_run",
]
