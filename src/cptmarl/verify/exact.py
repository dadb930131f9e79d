"""Exact ε where [`cptmarl.theory`][cptmarl.theory] knows the best response.

* The auction, when every rival of the judged bidder follows a fixed linear rule (``bne`` or
  ``{linear: SLOPE}``, all with one slope): [`best_response`][cptmarl.theory.best_response]
  gives each value's best CPT value, and [`bid_cpt_value`][cptmarl.theory.bid_cpt_value] the
  value of the policy's own bid, both exact (float64). The ex-ante ε is their difference averaged
  with the grid's quadrature weights (the midpoint rule over U(0, v_max)), the same observations
  the grid method uses, so the two methods can be put side by side.
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from cptmarl.cpt import CPTParams, inverse_utility
from cptmarl.envs.base import ActionGrid

F64 = torch.float64


class ExactEpsilon(NamedTuple):
    """One (seed, agent) exact result; ex-ante floats and per-observation ``[K]`` tensors."""

    cpt_policy: float
    cpt_best: float
    epsilon: float
    epsilon_ce: float
    by_obs_epsilon: torch.Tensor
    by_obs_epsilon_ce: torch.Tensor
    best_action: torch.Tensor  # the best-response bid at each value
    policy_action: torch.Tensor  # the policy's bid at each value


def auction_rival_slope(rival_policies: list[object], n_bidders: int) -> float | None:
    """The common slope of rivals that all follow ``bne`` or ``{linear: SLOPE}``; None when some
    rival learns, follows another rule, or the slopes differ."""
    slopes = set()
    for spec in rival_policies:
        if spec == "bne":
            slopes.add((n_bidders - 1) / n_bidders)
        elif isinstance(spec, dict) and set(spec) == {"linear"}:
            slopes.add(float(spec["linear"]))
        else:
            return None
    return slopes.pop() if len(slopes) == 1 else None


def exact_auction_epsilon(
    grid: ActionGrid,
    policy_bids: torch.Tensor,
    params: CPTParams,
    n_opponents: int,
    rival_slope: float,
    v_max: float,
) -> ExactEpsilon:
    """Exact ε of a bidder whose bids at the grid's values are ``policy_bids`` ``[K]``, against
    ``n_opponents`` rivals bidding ``rival_slope * v`` (values U(0, v_max))."""
    from cptmarl.theory import best_response, bid_cpt_value

    values = grid.obs_values.to(F64)
    bids = policy_bids.to(F64).clamp(0.0, v_max)
    br = best_response(values, params, n_opponents, rival_slope, v_max)
    v_pol = bid_cpt_value(values, bids, params, n_opponents, rival_slope, v_max)
    v_best = torch.maximum(br.cpt_value, v_pol)  # the policy can only tie the optimum
    w = grid.weights.to(F64)
    eps_k = v_best - v_pol
    eps_ce_k = inverse_utility(v_best, params) - inverse_utility(v_pol, params)
    return ExactEpsilon(
        cpt_policy=float((v_pol * w).sum()),
        cpt_best=float((v_best * w).sum()),
        epsilon=float((eps_k * w).sum()),
        epsilon_ce=float((eps_ce_k * w).sum()),
        by_obs_epsilon=eps_k,
        by_obs_epsilon_ce=eps_ce_k,
        best_action=br.bid,
        policy_action=bids,
    )
