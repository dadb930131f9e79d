"""Exact ε in the casino: each self's one-step deviation gain along the policy's own tree.

CPT over a whole episode is not time-consistent (docs/verify.md): the self at round ``t`` with
gain ``g`` values the final gain from there, and later selves may undo its plan. The answer
CPT theory gives is the sophisticated policy, the equilibrium of the selves: no self gains by
changing its own exposure when every later self keeps the policy. So the exact counterpart of
"how far from the CPT answer" is, at each state ``(t, g)``,

    ε(t, g) = max_x V_t(g; x, π) - V_t(g; π(t, g), π),

the CPT value of the final gain when this self bets ``x`` and the later selves follow the
policy ``π``, best ``x`` minus the policy's own. It is 0 at every state exactly for the
sophisticated policy (``cptmarl.theory.casino_sophisticated_policy``), and it needs nothing but
the policy: the later selves' exposures are read from the policy's table, linearly
interpolated in the gain (the states a bet reaches lie between the table's gains).

The ex-ante figures average ε over the states of theory check T6's grid (every round, gains
-40..40 in steps of 5, equally weighted), the grid ``eval/policy.csv`` holds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import torch

from cptmarl.cpt import CPTParams, cpt_value_batched, inverse_utility
from cptmarl.theory.casino_lottery import casino_rules, leaf_probs
from cptmarl.verify.exact import ExactEpsilon

F64 = torch.float64


def interpolate_policy(table: torch.Tensor, gains: torch.Tensor, at: torch.Tensor) -> torch.Tensor:
    """Exposures of one round's table ``[G]`` (at increasing ``gains`` ``[G]``) at the gains
    ``at`` (any shape), linear between the table's gains and constant beyond its ends."""
    x = at.clamp(gains[0], gains[-1])
    hi = torch.searchsorted(gains, x.contiguous()).clamp(1, len(gains) - 1)
    lo = hi - 1
    g0, g1 = gains[lo], gains[hi]
    w = (x - g0) / (g1 - g0)
    return (table[lo] * (1 - w) + table[hi] * w).clamp(0.0, 1.0)


def deviation_values(
    theta: torch.Tensor,
    gains: torch.Tensor,
    params: CPTParams,
    *,
    rounds: int,
    p_win: float,
    odds: float,
    stake: float,
    candidates: int = 401,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """At every state of the policy's table: the CPT value of keeping the policy, the best
    value over this self's exposures with the later selves on the policy, and that best
    exposure.

    Args:
        theta: the policy's exposures ``[rounds, G]`` at the gains ``gains`` ``[G]``
            (increasing; the endowment included, as the env shows it).
        params: the judge's CPT parameters (relative to ``params.ref``).
        rounds, p_win, odds, stake: the casino's rules.
        candidates: exposures tried per state, evenly over [0, 1] (the policy's own is added).

    Returns: ``(v_policy, v_best, best_theta)``, float64 ``[rounds, G]`` each,
    ``v_best >= v_policy``.
    """
    r = casino_rules(rounds, p_win, odds, stake)
    theta, gains = theta.to(F64), gains.to(F64)
    grid = torch.linspace(0.0, 1.0, candidates, dtype=F64)
    v_policy = torch.empty(r.rounds, len(gains), dtype=F64)
    v_best, best_theta = torch.empty_like(v_policy), torch.empty_like(v_policy)
    for t in range(r.rounds):
        # this self's exposure: the policy's own first, then the candidates  [G, 1 + C]
        first = torch.cat([theta[t].unsqueeze(-1), grid.expand(len(gains), -1)], dim=-1)
        outcome = gains.unsqueeze(-1).expand_as(first).unsqueeze(-1)  # [G, 1 + C, 1]
        bet = first.unsqueeze(-1)
        for s in range(t, r.rounds):
            if s > t:  # the later selves keep the policy, at whatever gain they reach
                bet = interpolate_policy(theta[s], gains, outcome)
            stake_s = bet * r.stake
            outcome = torch.stack([outcome + r.odds * stake_s, outcome - stake_s], -1).flatten(-2)
        values = cpt_value_batched(outcome, leaf_probs(r.rounds - t, r.p_win), params)
        v_policy[t] = values[:, 0]
        top = values.argmax(-1)
        v_best[t] = values.gather(-1, top.unsqueeze(-1)).squeeze(-1)
        best_theta[t] = first.gather(-1, top.unsqueeze(-1)).squeeze(-1)
    return v_policy, v_best, best_theta


def exact_casino_epsilon(
    theta: torch.Tensor,
    gains: torch.Tensor,
    params: CPTParams,
    *,
    rounds: int,
    p_win: float,
    odds: float,
    stake: float,
) -> ExactEpsilon:
    """Exact ε of a casino policy whose exposures on the grid ``rounds x gains`` are
    ``theta`` ``[rounds, G]``: the deviation gains of
    ``deviation_values``, averaged over the grid's
    states (per-state tensors ``[rounds * G]``, round-major)."""
    v_pol, v_best, best = deviation_values(
        theta, gains, params, rounds=rounds, p_win=p_win, odds=odds, stake=stake
    )
    eps = (v_best - v_pol).flatten()
    eps_ce = (inverse_utility(v_best, params) - inverse_utility(v_pol, params)).flatten()
    return ExactEpsilon(
        cpt_policy=float(v_pol.mean()),
        cpt_best=float(v_best.mean()),
        epsilon=float(eps.mean()),
        epsilon_ce=float(eps_ce.mean()),
        by_obs_epsilon=eps,
        by_obs_epsilon_ce=eps_ce,
        best_action=best.flatten(),
        policy_action=theta.to(F64).flatten(),
    )


def episode_epsilon_mean_judge(
    exposure: Callable[[int, torch.Tensor], torch.Tensor],
    start_gain: tuple[float, float],
    *,
    rounds: int,
    p_win: float,
    odds: float,
    stake: float,
    gamma: float = 1.0,
    exposures: tuple[float, float] = (0.0, 1.0),
    n_start: int = 401,
) -> torch.Tensor:
    """Exact whole-episode ε of a casino policy judged by the mean: the number ``--method
    learned`` estimates (from below).

    Expected value is time-consistent, so the best plan from the start bets the same at every
    state: the most exposure allowed when a bet gains on average (``p_win * (1 + odds) > 1``),
    the least otherwise. The policy's shortfall is then, exactly,

        ε = E_{G_0} E_π [ sum_t gamma^t * stake * e * (theta* - theta_t(G_t)) ],
        e = p_win * (1 + odds) - 1,

    over the binomial tree of every start gain (each branch enumerated), with ``G_0`` uniform
    on ``start_gain`` (midpoint rule on ``n_start`` gains; one gain when both ends agree).

    Args:
        exposure: ``exposure(t, gains)``: the policy's exposures at round ``t`` and the gains
            ``gains`` ``[S, K]`` (``S`` seeds; ``[1, K]`` at round 0), ``[S, K]``.
        start_gain: ``(low, high)`` of ``G_0``.
        exposures: ``(least, most)`` the best plan may bet: ``(0, 1)`` is the game's own range;
            a narrower one is the range a family of actors can reach (``actor_exposures``),
            against which a policy just outside it scores a small negative ε.

    Returns: ε per seed, float64 ``[S]`` (money units: for the mean, ε is its own CE).
    """
    low, high = start_gain
    k = 1 if high == low else n_start
    gains = (low + (high - low) * (torch.arange(k, dtype=F64) + 0.5) / k).unsqueeze(0)
    prob = torch.full((k,), 1.0 / k, dtype=F64)
    edge = p_win * (1.0 + odds) - 1.0
    best = exposures[1] if edge > 0 else exposures[0]
    eps = torch.zeros(1, dtype=F64)
    for t in range(rounds):
        theta = exposure(t, gains).to(F64).clamp(0.0, 1.0)  # [S, K]
        eps = eps + (gamma**t * stake * edge * (best - theta) * prob).sum(-1)
        gains = torch.cat([gains + odds * stake * theta, gains - stake * theta], dim=-1)
        prob = torch.cat([prob * p_win, prob * (1.0 - p_win)])
    return eps


def actor_exposures(preact_limit: float | None) -> tuple[float, float]:
    """The exposures an actor reaches at its ``preact_limit``: ``(1 ± tanh(L)) / 2`` (the whole
    [0, 1] without a limit). The limit is a penalty, not a wall, so an actor may end slightly
    beyond it."""
    if preact_limit is None:
        return (0.0, 1.0)
    half = math.tanh(float(preact_limit)) / 2.0
    return (0.5 - half, 0.5 + half)


def learner_exposure(learner: Any, agent: int, rounds: int, gain_scale: float):
    """``exposure(t, gains)`` of ``episode_epsilon_mean_judge`` from a learner's noise-free
    actors (every seed stacked), each state shown as the casino shows it."""
    from cptmarl.envs.casino import action_to_exposure

    def exposure(t: int, gains: torch.Tensor) -> torch.Tensor:
        g = gains.expand(learner.S, -1).to(learner.device, torch.float32)
        state = torch.stack([torch.full_like(g, t / rounds), g / gain_scale], dim=-1)
        obs = torch.nn.functional.pad(state, (0, learner.D - 2)).unsqueeze(1)
        with torch.no_grad():
            action = learner.act(obs.expand(-1, learner.N, -1, -1), 0.0)
        return action_to_exposure(action[:, agent, :, 0]).to("cpu", F64)

    return exposure
