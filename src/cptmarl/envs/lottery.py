"""Risky choice: one decision per episode whose CPT-optimal action is known exactly.

Each agent faces one fixed *case*: a risky prospect ``X`` (two outcomes, ``x_win`` with
probability ``p`` and ``x_lose`` otherwise) and a sure amount ``s``. Its action ``a`` in [-1, 1]
sets an exposure ``theta = (a + 1) / 2`` in [0, 1], and it receives

    R = theta * X + (1 - theta) * s,

so ``theta = 0`` takes the sure amount, ``theta = 1`` the prospect, and values in between a mix.
``R`` is itself a two-outcome lottery (``case_lottery``), so the CPT value of every action
is exact ([`cptmarl.cpt.cpt_value_batched`][]), and so are the optima:

* ``ev_optimal_exposure``: ``E[R]`` is linear in ``theta``, so a risk-neutral agent takes
  ``theta = 1`` when ``E[X] > s`` and ``theta = 0`` otherwise;
* ``cpt_optimal_exposure``: the global maximiser of ``CPT(R(theta))`` for any parameters.

The five cases (``LOTTERY_CASES``) are the fourfold pattern of risk attitudes (gains and
losses × high and low probability) and a mixed gamble with a positive expected value. In each,
``s`` lies between ``E[X]`` and the TK92 certainty equivalent of ``X``, so the expected-value
optimum and the TK92 optimum lie at opposite ends of [0, 1] (docs/envs.md has the table).

Agent ``k`` always faces case ``k``: the agents are independent decision makers. Agent ``k``
observes the one-hot vector of its case (float32 ``[num_envs, n_cases]``, constant). Episodes
are one step: every step terminates and auto-resets; ``info["final_obs"]`` is the same
observation (do not bootstrap from it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import torch

from cptmarl.cpt import CPTParams, cpt_value_batched
from cptmarl.envs._util import (
    check_finite_actions,
    check_num_envs,
    check_seed,
    make_generator,
    parse_device,
)
from cptmarl.envs.base import ActionGrid, Obs, StepResult, check_actions
from cptmarl.errors import UserError


class LotteryCase(NamedTuple):
    """A risky prospect ``X = {x_win: p, x_lose: 1 - p}`` against a sure amount ``sure``."""

    name: str
    x_win: float
    x_lose: float
    p: float
    sure: float
    description: str

    @property
    def expected_value(self) -> float:
        """``E[X]``."""
        return self.p * self.x_win + (1.0 - self.p) * self.x_lose


#: The built-in cases, in agent order. ``sure`` lies a quarter of the way from E[X] to the TK92
#: certainty equivalent of X (gain_high: E 95, CE 76.9; gain_low: 5, 10.0; loss_high: -95,
#: -83.1; loss_low: -6.9, -10.7), so the EV and TK92 optima are at opposite ends, and TK92's
#: preference is strong: |dCPT/dtheta| >= 1.38 away from the optimum (at the midpoint between
#: E[X] and CE it fell to 0.58, and small critic errors then flipped a learner's direction).
#: mixed keeps the classic sure 0 (accept or reject the coin). Under TK92 each case's
#: CPT(theta) has one local maximum, so gradient ascent cannot be trapped; loss_low's small
#: loss of 2 is why (with 0 there, u's infinite slope at 0 made theta = 1 a second, local
#: maximum, and learners that reached it early stayed there).
LOTTERY_CASES: dict[str, LotteryCase] = {
    c.name: c
    for c in (
        LotteryCase("gain_high", 100.0, 0.0, 0.95, 90.5, "likely gain: CPT takes the sure 90.5"),
        LotteryCase("gain_low", 100.0, 0.0, 0.05, 6.25, "long shot: CPT gambles, EV takes 6.25"),
        LotteryCase("loss_high", -100.0, 0.0, 0.95, -92.0, "likely loss: CPT gambles"),
        LotteryCase("loss_low", -100.0, -2.0, 0.05, -7.8, "unlikely loss: CPT insures"),
        LotteryCase("mixed", 110.0, -100.0, 0.5, 0.0, "+110/-100 coin: loss aversion rejects"),
    )
}


def _case(case: str | LotteryCase) -> LotteryCase:
    if isinstance(case, LotteryCase):
        return case
    if case not in LOTTERY_CASES:
        raise UserError(f"unknown lottery case {case!r}; choose from {', '.join(LOTTERY_CASES)}")
    return LOTTERY_CASES[case]


def action_to_exposure(action: torch.Tensor) -> torch.Tensor:
    """``theta = (a + 1) / 2``, clipped to [0, 1]."""
    return ((action + 1.0) * 0.5).clamp(0.0, 1.0)


def exposure_to_action(theta: Any) -> Any:
    """Inverse of ``action_to_exposure`` on [0, 1]."""
    return theta * 2.0 - 1.0


def case_lottery(case: str | LotteryCase, theta: Any) -> tuple[torch.Tensor, torch.Tensor]:
    """The lottery ``R = theta X + (1 - theta) s`` of a case at exposure ``theta``.

    Args:
        case: a case name (see ``LOTTERY_CASES``) or a ``LotteryCase``.
        theta: exposure(s) in [0, 1], a float or a tensor of any shape ``[...]``.

    Returns:
        ``(outcomes, probs)``, float64 tensors of shape ``[..., 2]`` (win first).
    """
    c = _case(case)
    t = torch.as_tensor(theta, dtype=torch.float64)
    outcomes = torch.stack([t * c.x_win + (1 - t) * c.sure, t * c.x_lose + (1 - t) * c.sure], -1)
    probs = torch.tensor([c.p, 1.0 - c.p], dtype=torch.float64).expand_as(outcomes)
    return outcomes, probs


def exposure_cpt_value(case: str | LotteryCase, theta: Any, params: CPTParams) -> torch.Tensor:
    """Exact CPT value of the case's lottery at exposure(s) ``theta`` (float64, theta's shape)."""
    outcomes, probs = case_lottery(case, theta)
    return cpt_value_batched(outcomes, probs, params)


def ev_optimal_exposure(case: str | LotteryCase) -> float:
    """Exposure that maximises ``E[R] = s + theta (E[X] - s)``: 1 if ``E[X] > s``, else 0."""
    c = _case(case)
    return 1.0 if c.expected_value > c.sure else 0.0


def cpt_optimal_exposure(
    case: str | LotteryCase, params: CPTParams, *, grid: int = 2001, rounds: int = 6
) -> float:
    """Global maximiser of ``CPT(theta X + (1 - theta) s)`` over ``theta`` in [0, 1].

    A grid search (``grid`` points, both ends included), then ``rounds`` of 21-point zooms
    around each of the three best local grid maxima (each round shrinks the bracket 10-fold):
    exact to about ``1e-9`` in ``theta``, far below the 1e-4 the checks need. Where two
    exposures are equally good, the smaller is returned.

    Args:
        case: a case name or ``LotteryCase``.
        params: one CPT parameter set (any reference point).

    Returns:
        The optimal exposure (float).
    """
    if not params.is_scalar:
        raise UserError("cpt_optimal_exposure needs parameters holding one value each")
    theta = torch.linspace(0.0, 1.0, grid, dtype=torch.float64)
    vals = exposure_cpt_value(case, theta, params)
    pad = torch.full((1,), -math.inf, dtype=torch.float64)
    is_max = (vals >= torch.cat([pad, vals[:-1]])) & (vals >= torch.cat([vals[1:], pad]))
    score = torch.where(is_max, vals, torch.full_like(vals, -math.inf))
    top = score.topk(min(3, grid)).indices
    best_t, best_v = theta[top], vals[top]
    step = 1.0 / (grid - 1)
    lo, hi = (best_t - step).clamp_min(0.0), (best_t + step).clamp_max(1.0)
    u = torch.linspace(0.0, 1.0, 21, dtype=torch.float64)
    for _ in range(rounds):
        pts = lo.unsqueeze(1) + (hi - lo).unsqueeze(1) * u  # [3, 21]
        pv = exposure_cpt_value(case, pts, params)
        j = pv.argmax(dim=1, keepdim=True)
        cand_t, cand_v = pts.gather(1, j).squeeze(1), pv.gather(1, j).squeeze(1)
        better = cand_v > best_v
        best_t, best_v = torch.where(better, cand_t, best_t), torch.where(better, cand_v, best_v)
        width = (hi - lo) / 20
        lo, hi = (best_t - width).clamp_min(0.0), (best_t + width).clamp_max(1.0)
    top_v = best_v.max()
    return float(best_t[best_v == top_v].min())


@dataclass(frozen=True)
class LotteryConfig:
    """Options of ``make_env("lottery", ...)``."""

    #: Case names, one agent each, in this order (default: all five built-in cases).
    cases: tuple[str, ...] = tuple(LOTTERY_CASES)

    def __post_init__(self) -> None:
        cases = self.cases
        if isinstance(cases, str) or not isinstance(cases, list | tuple) or not cases:
            raise UserError(
                f"cases must be a non-empty list of case names ({', '.join(LOTTERY_CASES)}), "
                f"got {cases!r}"
            )
        for c in cases:
            _case(c)
        if len(set(cases)) != len(cases):
            raise UserError(f"cases must not repeat a case, got {list(cases)}")
        object.__setattr__(self, "cases", tuple(cases))


class LotteryEnv:
    """Batched risky-choice env; implements
    [`cptmarl.envs.base.MultiAgentEnv`][cptmarl.envs.MultiAgentEnv]."""

    max_steps = 1
    one_shot = True  # every step is a whole choice: it terminates its episode

    def __init__(
        self,
        num_envs: int = 1,
        device: str | torch.device = "cpu",
        seed: int | None = None,
        config: LotteryConfig | None = None,
    ) -> None:
        self.config = config or LotteryConfig()
        self.num_envs = check_num_envs(num_envs)
        self.device = parse_device(device)
        self.cases = [LOTTERY_CASES[name] for name in self.config.cases]
        self.n_agents = len(self.cases)
        self.agent_names = [c.name for c in self.cases]
        self.obs_dims = [self.n_agents] * self.n_agents
        self.action_dims = [1] * self.n_agents
        self.generator, self.seed = make_generator(seed)

        def row(field: str) -> torch.Tensor:
            vals = [getattr(c, field) for c in self.cases]
            return torch.tensor(vals, dtype=torch.float32, device=self.device)

        self._x_win, self._x_lose = row("x_win"), row("x_lose")
        self._p_cpu = torch.tensor([c.p for c in self.cases], dtype=torch.float32)
        self._sure = row("sure")
        eye = torch.eye(self.n_agents, device=self.device)
        self._obs_rows = [eye[i].expand(self.num_envs, -1).contiguous() for i in range(len(eye))]

    def _obs(self) -> Obs:
        return [o.clone() for o in self._obs_rows]

    def reset(self, seed: int | None = None) -> Obs:
        if seed is not None:
            self.seed = check_seed(seed)
            self.generator.manual_seed(self.seed)
        return self._obs()

    # -- grid verification (cptmarl verify) ------------------------------------------------------
    def verify_grid(self, agent: int, n_obs: int = 1, n_actions: int = 201) -> ActionGrid:
        """Agent ``agent`` has one observation (its case) and ``n_actions`` exposures evenly
        spaced on [0, 1] (``n_obs`` is ignored: there is nothing else to condition on)."""
        if isinstance(n_actions, bool) or not isinstance(n_actions, int) or n_actions < 2:
            raise UserError(f"n_actions must be an integer >= 2, got {n_actions!r}")
        theta = torch.linspace(0.0, 1.0, n_actions, dtype=torch.float64)
        return ActionGrid(
            observations=self._obs_rows[agent][:1].cpu(),
            weights=torch.ones(1, dtype=torch.float64),
            actions=exposure_to_action(theta).float().unsqueeze(1),
            obs_label="case",
            obs_values=torch.tensor([float(agent)], dtype=torch.float64),
            action_label="exposure",
            action_values=theta,
        )

    def condition(self, agent: int, obs: torch.Tensor) -> Obs:
        """Every copy shows agent ``agent`` its one case already: nothing to set."""
        return self._obs()

    def step(self, actions: Obs) -> StepResult:
        check_actions(self, actions)
        check_finite_actions(self.agent_names, actions)
        acts = torch.cat([a.to(self.device, torch.float32) for a in actions], dim=1)
        theta = action_to_exposure(acts)  # [num_envs, n_agents]
        draw = torch.rand((self.num_envs, self.n_agents), generator=self.generator)
        win = (draw < self._p_cpu).to(self.device, non_blocking=True)
        risky = torch.where(win, self._x_win, self._x_lose)
        rewards = theta * risky + (1.0 - theta) * self._sure
        terminated = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        truncated = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        info: dict[str, Any] = {
            "final_obs": self._obs(),
            "exposure": theta,
            "risky_outcome": risky,
            "metrics": {f"exposure_{c.name}": theta[:, i] for i, c in enumerate(self.cases)},
        }
        return self._obs(), rewards, terminated, truncated, info
