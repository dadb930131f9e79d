"""The casino's pre-committed CPT plan: a global search over contingent plans.

Many starting plans climb together by projected gradient ascent, the best few are finished by
coordinate ascent (see [`cptmarl.theory.casino`][]). The result is a lower bound of the
pre-committed optimum, without a certificate. All tensors are float64.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import torch

from cptmarl.cpt import CPTParams
from cptmarl.errors import UserError
from cptmarl.theory.casino_lottery import (
    F64,
    CasinoRules,
    casino_plan_value,
    casino_rules,
    finite_number,
    gain_tensor,
    node_gains,
    scalar_params,
    whole_number,
)
from cptmarl.theory.grid_search import maximise_on_unit_interval


class PrecommittedPlan(NamedTuple):
    """The best contingent plans from each start gain (float64)."""

    #: exposures ``[B, 2^T - 1]`` in the node order of
    #: [`casino_plan_lottery`][cptmarl.theory.casino_plan_lottery]
    theta: torch.Tensor
    #: the gain at each node (before its bet), ``[B, 2^T - 1]``
    node_gain: torch.Tensor
    #: CPT value of the plan's final gain as seen from round 0, ``[B]``
    cpt_value: torch.Tensor


#: Up to this many nodes (rounds <= 4) every all-or-nothing plan is tried to seed the ascent.
MAX_BINARY_NODES = 15


def _best_binary_plans(
    params: CPTParams, start_gains: torch.Tensor, rules: CasinoRules, k: int
) -> torch.Tensor:
    """The ``k`` best plans with every exposure 0 or 1, by exhaustive search, ``[B, k, nodes]``."""
    nodes = 2**rules.rounds - 1
    codes = torch.arange(2**nodes)
    plans = ((codes.unsqueeze(1) >> torch.arange(nodes)) & 1).to(F64)  # [2^nodes, nodes]
    k = min(k, len(plans))
    kw = dict(rounds=rules.rounds, p_win=rules.p_win, odds=rules.odds, stake=rules.stake)
    best = []
    for g in start_gains:  # one start gain at a time bounds the memory
        values = casino_plan_value(g, plans, params, **kw)
        best.append(plans[values.topk(k).indices])
    return torch.stack(best)


def _gradient_ascent(
    params: CPTParams,
    start_gains: torch.Tensor,
    plans: torch.Tensor,
    rules: dict[str, Any],
    steps: int,
    lr: float,
) -> torch.Tensor:
    """Projected Adam on every plan at once (``plans [B, S, nodes]``): joint moves of all
    exposures, which coordinate ascent cannot make; the step size anneals to 0 (cosine)."""
    x = plans.clone().requires_grad_(True)
    opt = torch.optim.Adam([x], lr=lr)
    with torch.inference_mode(False), torch.enable_grad():
        for k in range(steps):
            for group in opt.param_groups:
                group["lr"] = lr * 0.5 * (1 + math.cos(math.pi * k / steps))
            value = casino_plan_value(start_gains.unsqueeze(1), x, params, **rules)
            opt.zero_grad()
            (-value.sum()).backward()
            opt.step()
            with torch.no_grad():
                x.clamp_(0.0, 1.0)
    return x.detach()


def _coordinate_ascent(
    params: CPTParams,
    start_gains: torch.Tensor,
    plans: torch.Tensor,
    rules: dict[str, Any],
    grid: int,
    zoom_rounds: int,
    max_sweeps: int,
    sweep_tol: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Coordinate ascent of ``plans [R, nodes]`` (start gains ``[R]``): each sweep maximises the
    value over one node's exposure at a time (grid and zoom), until a sweep gains less than
    ``sweep_tol`` (relative). Returns ``(plans [R, nodes], values [R])``."""
    flat = plans.clone()
    nodes = flat.shape[1]
    value = casino_plan_value(start_gains, flat, params, **rules)
    active = torch.ones(len(flat), dtype=torch.bool)  # rows whose last sweep still gained
    for _ in range(max_sweeps):
        rows = active.nonzero().squeeze(1)
        before = value[rows]
        for j in range(nodes):

            def value_of(
                theta: torch.Tensor, j: int = j, rows: torch.Tensor = rows
            ) -> torch.Tensor:
                cand = flat[rows].unsqueeze(1).expand(-1, theta.shape[1], -1).clone()
                cand[..., j] = theta
                return casino_plan_value(start_gains[rows].unsqueeze(1), cand, params, **rules)

            theta, v = maximise_on_unit_interval(value_of, len(rows), grid, 3, zoom_rounds)
            keep = v > value[rows]  # move only on a strict gain (else the exposure stays)
            flat[rows, j] = torch.where(keep, theta, flat[rows, j])
            value[rows] = torch.where(keep, v, value[rows])
        gained = value[rows] - before > sweep_tol * before.abs().clamp_min(1.0)
        active[rows] = gained
        if not bool(gained.any()):
            break
    return flat, value


def casino_precommitted_plan(
    params: CPTParams,
    start_gains: Any,
    *,
    rounds: int = 4,
    p_win: float = 0.48,
    odds: float = 1.0,
    stake: float = 10.0,
    init: torch.Tensor | None = None,
    random_starts: int = 256,
    binary_starts: int = 4,
    adam_steps: int = 300,
    adam_lr: float = 0.03,
    polish: int = 6,
    seed: int = 0,
    grid: int = 51,
    zoom_rounds: int = 3,
    max_sweeps: int = 30,
    sweep_tol: float = 1e-9,
    cross_rounds: int = 3,
) -> PrecommittedPlan:
    """The pre-committed optimum: the contingent plan that maximises the CPT value of ``G_T``
    as seen from round 0, for each start gain. A global search without a certificate (see the
    module docstring): the returned value is a lower bound of the optimum.

    The search: starting plans (never bet, always bet fully, ``init``, the ``binary_starts``
    best all-or-nothing plans by exhaustive search when ``rounds <= 4``, and ``random_starts``
    uniform random plans) all climb ``adam_steps`` steps of projected gradient ascent together;
    then the ``polish`` best plans per start gain (among the climbed ones and the unclimbed
    starts) are finished by coordinate ascent. Up to ``cross_rounds`` times, each start gain
    then tries the other start gains' best plans, and those that win there are finished too.

    Args:
        params: CPT parameters (one value each; any reference point).
        start_gains: ``G_0`` values, 1-D ``[B]`` (or a float).
        rounds, p_win, odds, stake: the rules.
        init: optional extra starting plans ``[B, 2^T - 1]`` (e.g. the sophisticated plan,
            [`SophisticatedCasino.plan`][cptmarl.theory.SophisticatedCasino.plan]); the result is
            then at least as good as them.
        random_starts, binary_starts, adam_steps, adam_lr, polish, seed: the search (``seed``
            seeds the random starts' own generator).
        grid, zoom_rounds, max_sweeps, sweep_tol: the coordinate ascent (one node's search:
            ``grid`` points and ``zoom_rounds`` 21-point zooms; a sweep that gains less than
            ``sweep_tol`` relative ends it).

    Returns:
        [`PrecommittedPlan`][cptmarl.theory.PrecommittedPlan]
        ``(theta [B, nodes], node_gain [B, nodes], cpt_value [B])``.
    """
    p = scalar_params(params)
    r = casino_rules(rounds, p_win, odds, stake)
    g0 = gain_tensor("start_gains", start_gains).reshape(-1)
    for name, value, low in (
        ("random_starts", random_starts, 0),
        ("binary_starts", binary_starts, 0),
        ("adam_steps", adam_steps, 0),
        ("polish", polish, 1),
        ("grid", grid, 3),
        ("zoom_rounds", zoom_rounds, 0),
        ("max_sweeps", max_sweeps, 1),
        ("cross_rounds", cross_rounds, 0),
    ):
        whole_number(name, value, low)
    for name, value in (("adam_lr", adam_lr), ("sweep_tol", sweep_tol)):
        if finite_number(name, value) <= 0:
            raise UserError(f"{name} must be a finite number > 0, got {value!r}")
    B, nodes = len(g0), 2**r.rounds - 1
    rules = dict(rounds=r.rounds, p_win=r.p_win, odds=r.odds, stake=r.stake)
    starts = [torch.zeros(B, 1, nodes, dtype=F64), torch.ones(B, 1, nodes, dtype=F64)]
    if init is not None:
        init = torch.as_tensor(init, dtype=F64)
        if init.shape != (B, nodes):
            raise UserError(f"init must have shape ({B}, {nodes}), got {tuple(init.shape)}")
        starts.append(init.clamp(0.0, 1.0).unsqueeze(1))
    if binary_starts and nodes <= MAX_BINARY_NODES:
        starts.append(_best_binary_plans(p, g0, r, binary_starts))
    gen = torch.Generator().manual_seed(int(seed))
    starts.append(torch.rand(B, random_starts, nodes, generator=gen, dtype=F64))
    plans = torch.cat(starts, dim=1)  # [B, S, nodes]
    with torch.no_grad():
        if adam_steps:
            climbed = _gradient_ascent(p, g0, plans, rules, adam_steps, float(adam_lr))
            plans = torch.cat([plans, climbed], dim=1)
        values = casino_plan_value(g0.unsqueeze(1), plans, p, **rules)  # [B, S]
        k = min(polish, plans.shape[1])
        best = values.topk(k, dim=1).indices  # [B, k]
        chosen = plans.gather(1, best.unsqueeze(-1).expand(-1, -1, nodes)).reshape(B * k, nodes)
        flat, value = _coordinate_ascent(
            p, g0.repeat_interleave(k), chosen, rules, grid, zoom_rounds, max_sweeps, sweep_tol
        )
        j = value.reshape(B, k).argmax(dim=1)
        theta = flat.reshape(B, k, nodes)[torch.arange(B), j]
        value = value.reshape(B, k)[torch.arange(B), j]
        # a plan found for one start gain may be better at a neighbouring one: try every
        # start gain's plan at every other, and finish the ones that win there
        for _ in range(B > 1 and cross_rounds):
            cross = casino_plan_value(g0.unsqueeze(1), theta.unsqueeze(0), p, **rules)  # [B, B]
            donor = cross.argmax(dim=1)
            gain = cross.gather(1, donor.unsqueeze(1)).squeeze(1) - value
            rows = (gain > sweep_tol * value.abs().clamp_min(1.0)).nonzero().squeeze(1)
            if len(rows) == 0:
                break
            f, v = _coordinate_ascent(
                p, g0[rows], theta[donor[rows]], rules, grid, zoom_rounds, max_sweeps, sweep_tol
            )
            theta[rows], value[rows] = f, v
    return PrecommittedPlan(theta, node_gains(g0, theta, **rules), value)
