"""The casino's sophisticated CPT policy by backward induction over round and gain.

How it is computed (tables of the later selves' exposures, refined around kinks and jumps) is
described in [`cptmarl.theory.casino`][]. All tensors are float64.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import torch

from cptmarl.cpt import CPTParams, cpt_value_batched
from cptmarl.errors import UserError
from cptmarl.theory.casino_lottery import (
    F64,
    casino_rules,
    finite_number,
    gain_tensor,
    leaf_probs,
    scalar_params,
    whole_number,
)
from cptmarl.theory.grid_search import maximise_on_unit_interval, smallest_tied

#: Target number of float64 outcome entries per evaluation chunk (bounds memory to ~100 MB).
_CHUNK_ENTRIES = 1 << 21


class CasinoPolicy(NamedTuple):
    """The sophisticated policy on a grid of states (float64)."""

    #: exposures ``theta*[round, gain]``, ``[rounds, G]``
    theta: torch.Tensor
    #: CPT value of the final gain from each state under the sophisticated policy, ``[rounds, G]``
    cpt_value: torch.Tensor
    #: the gains of the columns, ``[G]``
    gains: torch.Tensor


class SophisticatedCasino:
    """The sophisticated CPT policy of the casino for one parameter set (module docstring).

    Construction tabulates the policy of rounds ``1 .. T-1`` over every gain reachable from
    ``gain_range`` (round ``s`` covers ``[low - s * stake, high + s * odds * stake]``); that takes
    about 2 s of CPU time for the defaults. Then
    [`theta`][cptmarl.theory.SophisticatedCasino.theta],
    [`value`][cptmarl.theory.SophisticatedCasino.value],
    [`final_lottery`][cptmarl.theory.SophisticatedCasino.final_lottery] and
    [`plan`][cptmarl.theory.SophisticatedCasino.plan] answer any round ``t`` and any gain in
    ``gain_range`` or reachable from it by round ``t``
    ([`reachable`][cptmarl.theory.SophisticatedCasino.reachable]).

    Args:
        params: CPT parameters (one value each; any reference point ``ref``).
        rounds, p_win, odds, stake: the rules (defaults: the ``casino`` env's).
        gain_range: ``(low, high)``, the gains the policy will be asked about at any round.
        gain_step: step of the later selves' gain tables.
        grid: grid points of each ``theta`` search over [0, 1] (ends included).
        candidates: local grid maxima refined per search (a best exposure can jump between
            branches; refining several keeps the global one).
        zoom_rounds: 21-point zooms per candidate, each 10-fold narrower.
        jump_tol: a table cell whose two ends differ by more than this is treated as a branch
            switch of the later self (see the module docstring).
        kink_tol, refine, refine_levels: the tables' refinement around kinks and jumps
            (module docstring): the finest cells are ``gain_step / refine**refine_levels``.
    """

    def __init__(
        self,
        params: CPTParams,
        *,
        rounds: int = 4,
        p_win: float = 0.48,
        odds: float = 1.0,
        stake: float = 10.0,
        gain_range: tuple[float, float] = (-40.0, 40.0),
        gain_step: float = 0.1,
        grid: int = 201,
        candidates: int = 3,
        zoom_rounds: int = 6,
        jump_tol: float = 0.02,
        kink_tol: float = 1e-6,
        refine: int = 8,
        refine_levels: int = 3,
    ) -> None:
        self.params = scalar_params(params)
        self.rules = casino_rules(rounds, p_win, odds, stake)
        try:
            low, high = (finite_number("gain_range", g) for g in gain_range)
        except (TypeError, ValueError):
            raise UserError(f"gain_range must be a pair (low, high), got {gain_range!r}") from None
        if low > high:
            raise UserError(f"gain_range must be (low, high) with low <= high, got {gain_range!r}")
        self.gain_range = (low, high)
        for name, value in (
            ("gain_step", gain_step),
            ("jump_tol", jump_tol),
            ("kink_tol", kink_tol),
        ):
            if finite_number(name, value) <= 0:
                raise UserError(f"{name} must be a finite number > 0, got {value!r}")
        self.gain_step, self.jump_tol, self.kink_tol = (
            float(gain_step),
            float(jump_tol),
            float(kink_tol),
        )
        self.grid = whole_number("grid", grid, 3)
        self.candidates = whole_number("candidates", candidates, 1)
        self.zoom_rounds = whole_number("zoom_rounds", zoom_rounds, 0)
        self.refine = whole_number("refine", refine, 2)
        self.refine_levels = whole_number("refine_levels", refine_levels, 0)
        T = self.rules.rounds
        self._probs = [leaf_probs(T - s, self.rules.p_win) for s in range(T + 1)]
        # tables of rounds 1 .. T-1: (gains [n] increasing, theta [n], jump cell [n - 1]),
        # built from the last round backwards (each needs the later ones)
        self._tables: dict[int, tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = {}
        with torch.no_grad():
            for s in range(T - 1, 0, -1):
                self._tables[s] = self._build_table(s)

    def table(self, round: int) -> tuple[torch.Tensor, torch.Tensor]:
        """The tabulated policy of a later self (``round`` in ``1 .. T-1``): ``(gains [n],
        theta [n])``, gains increasing (uniform step ``gain_step``, finer around kinks)."""
        if round not in self._tables:
            raise UserError(f"round must be in [1, {self.rules.rounds - 1}], got {round!r}")
        gains, theta, _ = self._tables[round]
        return gains.clone(), theta.clone()

    # ---------------------------------------------------------------- public
    def theta(self, round: int, gains: Any) -> torch.Tensor:
        """``theta*(round, G)``, float64 of the gains' shape (gains: see
        [`reachable`][cptmarl.theory.SophisticatedCasino.reachable])."""
        g = self._query(round, gains)
        with torch.no_grad():
            theta, _ = self._solve(round, g.reshape(-1))
        return theta.reshape(g.shape)

    def value(self, round: int, gains: Any) -> torch.Tensor:
        """CPT value (relative to ``params.ref``) of the final gain from ``(round, G)`` under
        the sophisticated policy, float64 of the gains' shape."""
        g = self._query(round, gains)
        with torch.no_grad():
            _, value = self._solve(round, g.reshape(-1))
        return value.reshape(g.shape)

    def final_lottery(self, round: int, gains: Any) -> tuple[torch.Tensor, torch.Tensor]:
        """The final-gain lottery from ``(round, G)`` under the sophisticated policy:
        ``(outcomes [..., 2^(T - round)], probs [2^(T - round)])`` (leaf order of
        [`leaf_probs`][cptmarl.theory.leaf_probs])."""
        g = self._query(round, gains)
        with torch.no_grad():
            theta, _ = self._solve(round, g.reshape(-1))
            outcomes = self._after(round, g.reshape(-1), theta)
        return outcomes.reshape(*g.shape, -1), self._probs[round]

    def plan(self, start_gains: Any) -> torch.Tensor:
        """The sophisticated policy written as a contingent plan from ``G_0``: exposures
        ``[..., 2^T - 1]`` in the node order of
        [`casino_plan_lottery`][cptmarl.theory.casino_plan_lottery] (each node's
        exposure solved at its exact gain)."""
        g = self._query(0, start_gains)
        T = self.rules.rounds
        gains = g.reshape(-1, 1)
        nodes = []
        with torch.no_grad():
            for t in range(T):
                theta, _ = self._solve(t, gains.reshape(-1))
                theta = theta.reshape(gains.shape)
                nodes.append(theta)
                bet = theta * self.rules.stake
                gains = torch.stack([gains + self.rules.odds * bet, gains - bet], -1).flatten(-2)
        return torch.cat(nodes, dim=-1).reshape(*g.shape, -1)

    # --------------------------------------------------------------- internals
    def _query(self, round: int, gains: Any) -> torch.Tensor:
        T = self.rules.rounds
        if isinstance(round, bool) or not isinstance(round, int) or not 0 <= round < T:
            raise UserError(f"round must be an integer in [0, {T - 1}], got {round!r}")
        g = gain_tensor("gains", gains)
        low, high = self.reachable(round)
        if bool(((g < low - 1e-9) | (g > high + 1e-9)).any()):
            raise UserError(
                f"gains at round {round} must lie in [{low:g}, {high:g}] (the solver's "
                f"gain_range and what it reaches by then), got {g.flatten().tolist()}"
            )
        return g

    def reachable(self, round: int) -> tuple[float, float]:
        """The gains a query may ask about at ``round``: ``gain_range`` and every gain it
        reaches by then, ``(low - round * stake, high + round * odds * stake)``."""
        low, high = self.gain_range
        return (low - round * self.rules.stake, high + round * self.rules.odds * self.rules.stake)

    def _solve(self, s: int, gains: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Best exposure of the self at round ``s`` for each of ``gains [N]``, and its value."""
        leaves = 2 ** (self.rules.rounds - s)
        per_state = (self.grid + 21 * (self.candidates + 1)) * leaves
        chunk = max(1, _CHUNK_ENTRIES // per_state)
        thetas, values = [], []
        for g in gains.split(chunk):

            def value_of(theta: torch.Tensor, g: torch.Tensor = g) -> torch.Tensor:
                outcomes = self._after(s, g.unsqueeze(1).expand_as(theta), theta)
                return cpt_value_batched(outcomes, self._probs[s], self.params)

            theta, value = maximise_on_unit_interval(
                value_of, len(g), self.grid, self.candidates, self.zoom_rounds
            )
            thetas.append(theta)
            values.append(value)
        return torch.cat(thetas), torch.cat(values)

    def _after(self, s: int, gains: torch.Tensor, theta: torch.Tensor) -> torch.Tensor:
        """Final gains ``[..., 2^(T-s)]`` when the round-``s`` self at ``gains`` bets ``theta``
        (same shape) and the later selves follow their tables."""
        bet = theta * self.rules.stake
        win = self._final(s + 1, gains + self.rules.odds * bet)
        lose = self._final(s + 1, gains - bet)
        return torch.cat([win, lose], dim=-1)

    def _final(self, s: int, gains: torch.Tensor) -> torch.Tensor:
        """Final gains ``[..., 2^(T-s)]`` from round ``s`` at ``gains`` under the tables."""
        if s == self.rules.rounds:
            return gains.unsqueeze(-1)
        return self._after(s, gains, self._lookup(s, gains))

    def _build_table(self, s: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The round-``s`` policy over ``[low - s * stake, high + s * odds * stake]``: a uniform
        grid of step ``gain_step``, then ``refine_levels`` times the cells around a kink or a
        jump (a point off the line through its neighbours by more than ``kink_tol``) split into
        ``refine`` (solved exactly there too), so that interpolation stays exact to about
        ``kink_tol`` where the policy is piecewise linear."""
        low, high = self.gain_range
        step = self.gain_step
        n_low = math.ceil(s * self.rules.stake / step - 1e-9)
        n_high = math.ceil(s * self.rules.odds * self.rules.stake / step - 1e-9)
        n = math.ceil((high - low) / step - 1e-9)
        gains = low + torch.arange(-n_low, n + n_high + 1, dtype=F64) * step
        theta, _ = self._solve(s, gains)
        sub = torch.arange(1, self.refine, dtype=F64) / self.refine  # interior split points
        for level in range(self.refine_levels):
            width = gains[1:] - gains[:-1]
            finest = width <= step / self.refine**level * (1 + 1e-9)
            cells = (_rough_cells(gains, theta, self.kink_tol) & finest).nonzero().squeeze(1)
            if len(cells) == 0:
                break
            new = (gains[cells].unsqueeze(1) + width[cells].unsqueeze(1) * sub).reshape(-1)
            new_theta, _ = self._solve(s, new)
            gains, order = torch.cat([gains, new]).sort()
            theta = torch.cat([theta, new_theta])[order]
        jump = (theta[1:] - theta[:-1]).abs() > self.jump_tol
        return gains, theta, jump

    def _lookup(self, s: int, gains: torch.Tensor) -> torch.Tensor:
        """The round-``s`` self's exposure at ``gains`` (any shape) from its table."""
        table_gains, table, jump = self._tables[s]
        flat = gains.reshape(-1)
        i = (torch.searchsorted(table_gains, flat, right=True) - 1).clamp(0, len(table) - 2)
        g_a, g_b = table_gains[i], table_gains[i + 1]
        frac = ((flat - g_a) / (g_b - g_a)).clamp(0.0, 1.0)
        a, b = table[i], table[i + 1]
        theta = a + frac * (b - a)
        switch = jump[i]
        if bool(switch.any()):
            # a branch switch inside the cell: the round-s self compares its two neighbours'
            # exposures (and their interpolation) at the exact gain
            g = flat[switch]
            cand = torch.stack([a[switch], b[switch], theta[switch]], dim=-1)  # [M, 3]
            outcomes = self._after(s, g.unsqueeze(-1).expand_as(cand), cand)
            values = cpt_value_batched(outcomes, self._probs[s], self.params)
            theta[switch] = smallest_tied(cand, values)[0]
        return theta.reshape(gains.shape)


def _rough_cells(gains: torch.Tensor, theta: torch.Tensor, tol: float) -> torch.Tensor:
    """Cells ``[n - 1]`` next to a table point that lies more than ``tol`` off the straight
    line through its two neighbours (a kink or a jump of the policy)."""
    x0, x1, x2 = gains[:-2], gains[1:-1], gains[2:]
    w = (x2 - x1) / (x2 - x0)
    off = (theta[1:-1] - (w * theta[:-2] + (1 - w) * theta[2:])).abs() > tol
    cells = torch.zeros(len(gains) - 1, dtype=torch.bool)
    cells[:-1] |= off
    cells[1:] |= off
    return cells


def casino_sophisticated_policy(
    params: CPTParams,
    gains: Any = None,
    *,
    rounds: int = 4,
    p_win: float = 0.48,
    odds: float = 1.0,
    stake: float = 10.0,
    **solver_options: Any,
) -> CasinoPolicy:
    """The sophisticated policy ``theta*[round, gain]`` on a grid of states.

    Args:
        params: CPT parameters (one value each; any reference point).
        gains: the gains of the grid, a 1-D sequence (default -40, -35, ..., 40: the grid of
            ``cptmarl evaluate``'s ``eval/policy.csv``).
        rounds, p_win, odds, stake: the rules.
        solver_options: options of [`SophisticatedCasino`][cptmarl.theory.SophisticatedCasino]
            (``gain_step``, ``grid``, ...); ``gain_range`` defaults to the span of ``gains``.

    Returns:
        [`CasinoPolicy`][cptmarl.theory.CasinoPolicy]
        ``(theta [rounds, G], cpt_value [rounds, G], gains [G])``.
    """
    g = gain_tensor("gains", range(-40, 41, 5) if gains is None else gains)
    if g.ndim != 1 or g.numel() == 0:
        raise UserError(f"gains must be a non-empty 1-D list, got shape {tuple(g.shape)}")
    solver_options.setdefault("gain_range", (float(g.min()), float(g.max())))
    solver = SophisticatedCasino(
        params, rounds=rounds, p_win=p_win, odds=odds, stake=stake, **solver_options
    )
    thetas, values = [], []
    with torch.no_grad():
        for t in range(solver.rules.rounds):
            theta, value = solver._solve(t, solver._query(t, g))
            thetas.append(theta)
            values.append(value)
    return CasinoPolicy(torch.stack(thetas), torch.stack(values), g)


def casino_sophisticated_theta(
    params: CPTParams,
    round: int,
    gain: float,
    *,
    rounds: int = 4,
    p_win: float = 0.48,
    odds: float = 1.0,
    stake: float = 10.0,
    **solver_options: Any,
) -> tuple[float, float]:
    """``(theta*, CPT value)`` of the sophisticated self at one state ``(round, gain)``
    (builds the later selves' tables around ``gain``; reuse a
    [`SophisticatedCasino`][cptmarl.theory.SophisticatedCasino]
    for many states)."""
    g = finite_number("gain", gain)
    solver_options.setdefault("gain_range", (g, g))
    solver = SophisticatedCasino(
        params, rounds=rounds, p_win=p_win, odds=odds, stake=stake, **solver_options
    )
    with torch.no_grad():
        theta, value = solver._solve(round, solver._query(round, torch.tensor([g], dtype=F64)))
    return float(theta), float(value)
