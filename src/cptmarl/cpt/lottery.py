"""Exact CPT value of a discrete lottery, its decision weights and certainty equivalent.

For a lottery with distinct outcomes ``x_1 < ... < x_m`` and probabilities ``q_1 .. q_m``
(duplicates in the input are merged by adding their probabilities), the rank-dependent
decision weights are (relative to the reference point ``r = params.ref``, default 0; ``x = r``
counts as a gain, where ``u(0) = 0``):

    gains  x_i >= r:  pi_i = w+(P(X >= x_i)) - w+(P(X > x_i))     (ranked from the best down)
    losses x_j <  r:  pi_j = w-(P(X <= x_j)) - w-(P(X < x_j))     (ranked from the worst up)

and ``C = sum_i pi_i u(x_i - r)``, which is the Choquet integral
``int_0^inf w+(P(u(X - r) > z)) dz - int_0^inf w-(P(u(X - r) < -z)) dz``. The tail
probabilities of gains are suffix sums and those of losses prefix sums, so tiny tail
probabilities keep full relative precision. Everything is computed in float64; the parameters
must hold one value each.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import torch

from cptmarl.cpt.params import NUMERIC_FIELDS, CPTParams
from cptmarl.cpt.sorting import order_last
from cptmarl.cpt.utility import UTILITY_EPS, has_ref, inverse_utility, utility
from cptmarl.cpt.weighting import weight_gain, weight_loss
from cptmarl.errors import UserError

#: Allowed deviation of ``sum(probs)`` from 1.
PROB_SUM_TOL = 1e-9

ArrayLike = Sequence[float] | torch.Tensor


class DecisionWeights(NamedTuple):
    """Distinct outcomes in increasing order and their decision weights (float64, ``[m]``)."""

    outcomes: torch.Tensor
    weights: torch.Tensor


def _scalar_params(params: CPTParams) -> CPTParams:
    """The same parameters with float64 one-element tensors reshaped to 0-d."""
    if not params.is_scalar:
        raise UserError(
            "the exact lottery functions need parameters holding one value each; "
            "use cpt_estimate for stacked (batched) parameters"
        )
    changes = {}
    for name in NUMERIC_FIELDS:
        v = getattr(params, name)
        if isinstance(v, torch.Tensor):
            changes[name] = v.reshape(()).to(torch.float64)
    return params.replace(validate=False, **changes) if changes else params


def _to_1d(name: str, values: ArrayLike) -> torch.Tensor:
    try:
        t = torch.as_tensor(values, dtype=torch.float64)
    except (TypeError, ValueError, RuntimeError):
        raise UserError(f"{name} must be a list of numbers, got {values!r}") from None
    if t.ndim != 1:
        raise UserError(f"{name} must be one-dimensional, got shape {tuple(t.shape)}")
    return t


def _validate_lottery(outcomes: ArrayLike, probs: ArrayLike) -> tuple[torch.Tensor, torch.Tensor]:
    x = _to_1d("outcomes", outcomes)
    q = _to_1d("probs", probs)
    if x.numel() == 0:
        raise UserError("a lottery needs at least one outcome")
    if x.numel() != q.numel():
        raise UserError(
            f"outcomes and probs must have the same length, got {x.numel()} outcomes and "
            f"{q.numel()} probs"
        )
    if not bool(torch.isfinite(x).all()):
        raise UserError(f"outcomes must be finite, got {x.tolist()}")
    if not bool(torch.isfinite(q).all()) or bool((q < 0).any()):
        raise UserError(f"probs must be finite and >= 0, got {q.tolist()}")
    total = float(q.detach().sum())
    if abs(total - 1.0) > PROB_SUM_TOL:
        raise UserError(f"probs must sum to 1 (within {PROB_SUM_TOL:g}), they sum to {total!r}")
    return x, q / q.sum()


def _merge(x: torch.Tensor, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Distinct outcomes (sorted) and their total probabilities."""
    ux, inv = torch.unique(x, sorted=True, return_inverse=True)
    uq = torch.zeros_like(ux).index_add(0, inv, q)
    return ux, uq


def _weights(ux: torch.Tensor, uq: torch.Tensor, params: CPTParams) -> torch.Tensor:
    gain = (ux - params.ref if has_ref(params) else ux) >= 0
    return _sorted_decision_weights(uq, gain, params)


def _rank_probs(q: torch.Tensor, gain: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``P(X >= x_i)`` (gains) and ``P(X <= x_i)`` (losses) of outcomes sorted along the last
    dim, with probabilities ``q`` that sum to 1; zero where they do not apply (``gain``: the
    outcome is a gain).

    Each is the sum from its own end where that sum is at most 1/2, and 1 minus the sum from
    the other end above it. Why: TK92's ``w`` has infinite slope at 1, so a sum that should be 1
    but rounds to 1 - 1e-16 (ten probabilities of 0.1) would be off by 1e-8 after weighting.
    """
    zero = torch.zeros_like(q[..., :1])
    below = q.cumsum(-1)  # P(X <= x_i)
    above = q.flip(-1).cumsum(-1).flip(-1)  # P(X >= x_i)
    below_excl = torch.cat([zero, below[..., :-1]], dim=-1)  # P(X < x_i)
    above_excl = torch.cat([above[..., 1:], zero], dim=-1)  # P(X > x_i)
    ge = torch.where(gain, torch.where(above <= 0.5, above, 1.0 - below_excl), 0.0)
    le = torch.where(gain, 0.0, torch.where(below <= 0.5, below, 1.0 - above_excl))
    return ge, le


def _sorted_decision_weights(
    q: torch.Tensor, gain: torch.Tensor, params: CPTParams
) -> torch.Tensor:
    """Decision weights ``[..., m]`` of outcomes sorted along the last dim (see
    ``_rank_probs``): ``w+(P(X >= x_i)) - w+(P(X > x_i))`` for gains and
    ``w-(P(X <= x_i)) - w-(P(X < x_i))`` for losses.

    ``P(X > x_i) = P(X >= x_{i+1})`` and ``P(X < x_i) = P(X <= x_{i-1})``, and ``w(0) = 0``
    exactly, so each weighting runs once and the strict terms are its shifted values (half
    the elementwise work, the same numbers).
    """
    ge, le = _rank_probs(q, gain)
    w_ge, w_le = weight_gain(ge, params), weight_loss(le, params)
    zero = torch.zeros_like(w_ge[..., :1])
    w_gt = torch.cat([w_ge[..., 1:], zero], dim=-1)
    w_lt = torch.cat([zero, w_le[..., :-1]], dim=-1)
    return torch.where(gain, w_ge - w_gt, w_le - w_lt)


def decision_weights(outcomes: ArrayLike, probs: ArrayLike, params: CPTParams) -> DecisionWeights:
    """Rank-dependent decision weights of a discrete lottery (float64).

    Args:
        outcomes: ``[m]`` outcomes, any order, duplicates allowed (merged).
        probs: ``[m]`` probabilities, ``>= 0``, summing to 1 within 1e-9.
        params: one parameter set (fields floats or one-element tensors).

    Returns:
        [`DecisionWeights`][cptmarl.cpt.lottery.DecisionWeights] ``(outcomes [k], weights [k])``
        for the ``k`` distinct outcomes
        in increasing order. Gains' weights sum to ``w+(P(X >= ref))`` and losses' to
        ``w-(P(X < ref))``; they need not sum to 1.

    Raises:
        UserError: mismatched lengths, non-finite values, negative probabilities or a sum
            that is not 1, or non-scalar parameters.
    """
    params = _scalar_params(params)
    x, q = _validate_lottery(outcomes, probs)
    ux, uq = _merge(x, q)
    return DecisionWeights(ux, _weights(ux, uq, params))


def cpt_value_tensor(outcomes: ArrayLike, probs: ArrayLike, params: CPTParams) -> torch.Tensor:
    """[`cpt_value`][cptmarl.cpt.lottery.cpt_value] as a 0-d float64 tensor (differentiable in
    tensor parameters)."""
    params = _scalar_params(params)
    x, q = _validate_lottery(outcomes, probs)
    ux, uq = _merge(x, q)
    return (_weights(ux, uq, params) * utility(ux, params)).sum()


def cpt_value(outcomes: ArrayLike, probs: ArrayLike, params: CPTParams) -> float:
    """Exact CPT value ``C = sum_i pi_i u(x_i - ref)`` of a discrete lottery, in float64.

    Args:
        outcomes: ``[m]`` outcomes, any order, duplicates allowed.
        probs: ``[m]`` probabilities, ``>= 0``, summing to 1 within 1e-9.
        params: one parameter set.

    Returns:
        The CPT value (a Python float). See the module docstring for the convention.
    """
    return float(cpt_value_tensor(outcomes, probs, params).detach())


def certainty_equivalent(outcomes: ArrayLike, probs: ArrayLike, params: CPTParams) -> float:
    """The sure amount with the same CPT value: ``u(CE - ref) = C``, so
    ``CE = ref + u^{-1}(C)`` (float64, Python float)."""
    c = cpt_value_tensor(outcomes, probs, params).detach()
    return float(inverse_utility(c, _scalar_params(params)))


def cpt_value_batched(
    outcomes: torch.Tensor, probs: torch.Tensor, params: CPTParams, *, eps: float = UTILITY_EPS
) -> torch.Tensor:
    """Exact CPT values of many discrete lotteries at once (batched
    [`cpt_value_tensor`][cptmarl.cpt.lottery.cpt_value_tensor]).

    Args:
        outcomes: ``[..., m]`` outcomes of each lottery (last dim), any order, ties allowed.
        probs: ``[..., m]`` their probabilities (broadcast against ``outcomes``); each row must
            be >= 0 and sum to 1 (not checked here: this is the fast path, e.g. for a grid search
            over bids; use [`cpt_value`][cptmarl.cpt.lottery.cpt_value] for checked single
            lotteries).
        params: [`CPTParams`][cptmarl.cpt.CPTParams]; tensor fields broadcast against ``[..., 1]``
            (size 1 on the
            outcome dim), e.g. ``[G, 1]`` for outcomes ``[G, m]``.
        eps: the utility's linear region (see ``cptmarl.cpt.utility``).

    Returns:
        ``C`` of shape ``broadcast(outcomes, probs, params)[:-1]``, the dtype of the inputs;
        differentiable in the outcomes, the probabilities and every tensor parameter.

    The outcomes are sorted along the last dim; tied outcomes get per-position weights that add
    up to the tie's decision weight (the telescoping sums of
    [`decision_weights`][cptmarl.cpt.lottery.decision_weights]), so no
    merging is needed.
    """
    x = torch.as_tensor(outcomes)
    if not torch.is_floating_point(x):
        x = x.to(torch.get_default_dtype())
    q = torch.as_tensor(probs, dtype=x.dtype, device=x.device)
    x, q = torch.broadcast_tensors(x, q)
    if x.ndim == 0:
        raise UserError("cpt_value_batched needs outcomes with a last (outcome) dim")
    order = order_last(x.detach())  # (torch.sort of short rows is slow on the CPU)
    xs, qs = x.gather(-1, order), q.gather(-1, order)
    z = xs - params.ref if has_ref(params) else xs
    gain = z >= 0
    pi = _sorted_decision_weights(qs, gain, params)
    return (pi * utility(xs, params, eps=eps)).sum(-1)
