"""cptmarl.theory: what CPT decision makers should do, computed exactly with :mod:`cptmarl.cpt`.

These are the curves that learned behaviour is checked against (issue 12, T2–T5):

- :func:`best_response`, :func:`bid_cpt_value`, :func:`win_probability`: a CPT bidder's best
  response in a first-price auction against opponents who bid ``slope * value``, with any
  reference point;
- :func:`symmetric_equilibrium`: the symmetric equilibrium of identical CPT bidders (ref 0);
- :func:`bayes_nash_bid`: the risk-neutral equilibrium ``(N - 1) v / N``.

The lottery env's optima (:mod:`cptmarl.envs.lottery`) are computed there, with the same
:mod:`cptmarl.cpt` functions. This layer imports only :mod:`cptmarl.cpt`.
"""

from cptmarl.theory.auction import (
    BestResponse,
    bayes_nash_bid,
    best_response,
    bid_cpt_value,
    symmetric_equilibrium,
    win_probability,
)

__all__ = [
    "BestResponse",
    "bayes_nash_bid",
    "best_response",
    "bid_cpt_value",
    "symmetric_equilibrium",
    "win_probability",
]
