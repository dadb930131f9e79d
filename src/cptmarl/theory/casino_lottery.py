"""The casino's rules and the exact final-gain lottery of a contingent plan.

The setting and the node layout of a plan are described in [`cptmarl.theory.casino`][]; the
sophisticated solver ([`casino_sophisticated`][cptmarl.theory.casino_sophisticated]) and the
pre-committed search ([`casino_precommitted`][cptmarl.theory.casino_precommitted]) both value
plans with these functions. The validators raise a one-line
[`UserError`][cptmarl.errors.UserError]. All tensors are float64.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import torch

from cptmarl.cpt import NUMERIC_FIELDS, CPTParams, cpt_value_batched
from cptmarl.errors import UserError

F64 = torch.float64

#: Relative tolerance below which two CPT values count as equal (ties: smallest exposure).
TIE_RTOL = 1e-12


class CasinoRules(NamedTuple):
    """The casino's rules (see the module docstring); validated by ``casino_rules``."""

    rounds: int = 4
    p_win: float = 0.48
    odds: float = 1.0
    stake: float = 10.0


def casino_rules(
    rounds: Any = 4, p_win: Any = 0.48, odds: Any = 1.0, stake: Any = 10.0
) -> CasinoRules:
    """Validated [`CasinoRules`][cptmarl.theory.CasinoRules]; a bad value raises a one-line
    ``UserError``."""
    if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 1:
        raise UserError(f"rounds must be an integer >= 1, got {rounds!r}")
    if rounds > 10:
        raise UserError(
            f"rounds must be at most 10 for the exact casino theory (2^rounds outcomes), "
            f"got {rounds}"
        )
    p = finite_number("p_win", p_win)
    if not 0.0 < p < 1.0:
        raise UserError(f"p_win must lie strictly between 0 and 1, got {p_win!r}")
    for name, value in (("odds", odds), ("stake", stake)):
        if finite_number(name, value) <= 0:
            raise UserError(f"{name} must be a finite number > 0, got {value!r}")
    return CasinoRules(rounds, p, float(odds), float(stake))


def finite_number(name: str, value: Any) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if not ok or not math.isfinite(float(value)):
        raise UserError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def whole_number(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise UserError(f"{name} must be an integer >= {low}, got {value!r}")
    return value


def scalar_params(params: Any) -> CPTParams:
    """``params`` with every field a Python float (one value each), for fast broadcasting."""
    if not isinstance(params, CPTParams):
        raise UserError(f"params must be a CPTParams, got {type(params).__name__}")
    if not params.is_scalar:
        raise UserError("the casino theory needs CPT parameters holding one value each")
    changes = {
        name: float(getattr(params, name))
        for name in NUMERIC_FIELDS
        if isinstance(getattr(params, name), torch.Tensor)
    }
    return params.replace(validate=False, **changes) if changes else params


def gain_tensor(name: str, value: Any) -> torch.Tensor:
    try:
        g = torch.as_tensor(value, dtype=F64)
    except (TypeError, ValueError, RuntimeError):
        raise UserError(f"{name} must be numbers, got {value!r}") from None
    if not bool(torch.isfinite(g).all()):
        raise UserError(f"{name} must be finite, got {g.flatten().tolist()}")
    return g


def leaf_probs(rounds: int, p_win: float) -> torch.Tensor:
    """Probabilities of the ``2^rounds`` win/loss histories, float64 ``[2^rounds]``.

    Leaf ``k``'s binary digits, most significant first, are the rounds' outcomes (0 = win,
    1 = loss), so leaf 0 wins every round: the order of
    [`casino_plan_lottery`][cptmarl.theory.casino_plan_lottery].
    """
    probs = torch.ones(1, dtype=F64)
    for _ in range(rounds):
        probs = torch.stack([probs * p_win, probs * (1.0 - p_win)], dim=-1).reshape(-1)
    return probs


def casino_plan_lottery(
    start_gain: Any,
    plan: torch.Tensor,
    *,
    rounds: int = 4,
    p_win: float = 0.48,
    odds: float = 1.0,
    stake: float = 10.0,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The final-gain lottery of a contingent plan.

    Args:
        start_gain: ``G_0``, a float or a tensor ``[...]``.
        plan: exposures in [0, 1], ``[..., 2^rounds - 1]`` (broadcast against ``start_gain``),
            in breadth-first node order: node ``2^t - 1 + k`` is round ``t`` after history
            ``k`` (``t`` binary digits, most significant first, 0 = win, 1 = loss); its
            children are ``2^(t+1) - 1 + 2k`` (win) and ``... + 2k + 1`` (loss).
        rounds, p_win, odds, stake: the rules.

    Returns:
        ``(outcomes, probs)``: the final gains ``[..., 2^rounds]`` (leaf order of
        [`leaf_probs`][cptmarl.theory.leaf_probs]) and their probabilities ``[2^rounds]``.
    """
    r = casino_rules(rounds, p_win, odds, stake)
    plan = torch.as_tensor(plan, dtype=F64)
    n_nodes = 2**r.rounds - 1
    if plan.ndim == 0 or plan.shape[-1] != n_nodes:
        raise UserError(
            f"plan must have 2^rounds - 1 = {n_nodes} exposures on its last dim, got shape "
            f"{tuple(plan.shape)}"
        )
    g = gain_tensor("start_gain", start_gain)
    gains = g.unsqueeze(-1) + torch.zeros_like(plan[..., :1])  # [..., 1]
    for t in range(r.rounds):
        theta = plan[..., 2**t - 1 : 2 ** (t + 1) - 1]  # [..., 2^t]
        bet = theta * r.stake
        gains = torch.stack([gains + r.odds * bet, gains - bet], dim=-1).flatten(-2)
    return gains, leaf_probs(r.rounds, r.p_win)


def casino_plan_value(
    start_gain: Any,
    plan: torch.Tensor,
    params: CPTParams,
    *,
    rounds: int = 4,
    p_win: float = 0.48,
    odds: float = 1.0,
    stake: float = 10.0,
) -> torch.Tensor:
    """Exact CPT value (relative to ``params.ref``) of a plan's final gain, ``[...]``
    (differentiable in the plan; see [`casino_plan_lottery`][cptmarl.theory.casino_plan_lottery] for
    the layout)."""
    outcomes, probs = casino_plan_lottery(
        start_gain, plan, rounds=rounds, p_win=p_win, odds=odds, stake=stake
    )
    return cpt_value_batched(outcomes, probs, scalar_params(params))


def node_gains(
    start_gain: Any,
    plan: torch.Tensor,
    *,
    rounds: int = 4,
    p_win: float = 0.48,
    odds: float = 1.0,
    stake: float = 10.0,
) -> torch.Tensor:
    """The gain at each node of a plan (before that node's bet), ``[..., 2^rounds - 1]``."""
    r = casino_rules(rounds, p_win, odds, stake)
    plan = torch.as_tensor(plan, dtype=F64)
    gains = gain_tensor("start_gain", start_gain).unsqueeze(-1) + torch.zeros_like(plan[..., :1])
    out = []
    for t in range(r.rounds):
        out.append(gains)
        bet = plan[..., 2**t - 1 : 2 ** (t + 1) - 1] * r.stake
        gains = torch.stack([gains + r.odds * bet, gains - bet], dim=-1).flatten(-2)
    return torch.cat(out, dim=-1)
