"""cptmarl.theory: what CPT decision makers should do, computed exactly with [`cptmarl.cpt`][].

These are the curves that learned behaviour is checked against (issue 12, T2–T5):

- [`best_response`][cptmarl.theory.best_response], [`bid_cpt_value`][cptmarl.theory.bid_cpt_value],
  [`win_probability`][cptmarl.theory.win_probability]: a CPT bidder's best response in a first-price
  auction against opponents who bid ``slope * value``, with any reference point;
- [`symmetric_equilibrium`][cptmarl.theory.symmetric_equilibrium]: the symmetric equilibrium of
  identical CPT bidders (ref 0);
- [`bayes_nash_bid`][cptmarl.theory.bayes_nash_bid]: the risk-neutral equilibrium ``(N - 1) v / N``;
- the casino (``cptmarl.theory.casino``, issue 23):
  [`SophisticatedCasino`][cptmarl.theory.SophisticatedCasino],
  [`casino_sophisticated_policy`][cptmarl.theory.casino_sophisticated_policy] and
  [`casino_sophisticated_theta`][cptmarl.theory.casino_sophisticated_theta] (the sophisticated
  policy by backward induction),
  [`casino_precommitted_plan`][cptmarl.theory.casino_precommitted_plan] (the best plan as seen from
  the start), [`casino_plan_lottery`][cptmarl.theory.casino_plan_lottery] and
  [`casino_plan_value`][cptmarl.theory.casino_plan_value] (a plan's final gain).

The lottery env's optima (``cptmarl.envs.lottery``) are computed there, with the same
[`cptmarl.cpt`][] functions. This layer imports only [`cptmarl.cpt`][].
"""

from cptmarl.theory.auction import (
    BestResponse,
    bayes_nash_bid,
    best_response,
    bid_cpt_value,
    symmetric_equilibrium,
    win_probability,
)
from cptmarl.theory.casino import (
    CasinoPolicy,
    CasinoRules,
    PrecommittedPlan,
    SophisticatedCasino,
    casino_plan_lottery,
    casino_plan_value,
    casino_precommitted_plan,
    casino_rules,
    casino_sophisticated_policy,
    casino_sophisticated_theta,
    leaf_probs,
    node_gains,
)

__all__ = [
    "BestResponse",
    "CasinoPolicy",
    "CasinoRules",
    "PrecommittedPlan",
    "SophisticatedCasino",
    "bayes_nash_bid",
    "best_response",
    "bid_cpt_value",
    "casino_plan_lottery",
    "casino_plan_value",
    "casino_precommitted_plan",
    "casino_rules",
    "casino_sophisticated_policy",
    "casino_sophisticated_theta",
    "leaf_probs",
    "node_gains",
    "symmetric_equilibrium",
    "win_probability",
]
