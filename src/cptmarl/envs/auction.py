"""Vectorised first-price sealed-bid auction (paper §3.2), pure torch.

``num_envs`` auctions run in lockstep. At reset each of the ``n_bidders`` bidders draws a private
value ``v_i ~ U(0, v_max)`` from the environment's own generator. Bidder ``i`` observes
``v_i / v_max`` (shape ``[num_envs, 1]``, in [0, 1)) and acts with one number ``a_i`` in [-1, 1];
its bid is ``b_i = clip((a_i + 1) / 2 * v_max, 0, v_max)``. The highest bid wins and pays its bid;
ties are broken uniformly at random. Payoffs:

* ``mode="competitive"``: the winner gets ``v_w - b_w``, every loser 0;
* ``mode="cooperative"``: the sum of payoffs ``v_w - b_w`` is shared equally, every bidder gets
  ``(v_w - b_w) / n_bidders``.

Episodes are one step long: every step terminates and auto-resets (new values). The terminal
observation in ``info["final_obs"]`` is the observation the bidder acted on (nothing changes
before the auction closes); a learner must not bootstrap from it (``terminated`` is True).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch

from cptmarl.envs._util import (
    check_finite_actions,
    check_num_envs,
    check_seed,
    make_generator,
    parse_device,
    require_choice,
    require_float,
    require_int,
)
from cptmarl.envs.base import ActionGrid, Obs, StepResult, check_actions
from cptmarl.errors import UserError

AUCTION_MODES = ("competitive", "cooperative")


@dataclass(frozen=True)
class AuctionConfig:
    """Options of ``make_env("auction", ...)``."""

    #: Number of bidders N (the paper: 3 CPT + 3 risk-neutral = 6).
    n_bidders: int = 6
    #: Values are drawn from U(0, v_max); bids lie in [0, v_max].
    v_max: float = 100.0
    #: "competitive" (winner keeps v - b) or "cooperative" (v - b shared equally).
    mode: str = "competitive"

    def __post_init__(self) -> None:
        require_int("n_bidders", self.n_bidders, 2)
        require_float("v_max", self.v_max, 0.0)
        require_choice("mode", self.mode, AUCTION_MODES)


def bayes_nash_bid(v: Any, n_bidders: int) -> Any:
    """Risk-neutral symmetric Bayes–Nash bid ``(N-1) v / N`` for values ~ U(0, v_max)."""
    require_int("n_bidders", n_bidders, 2)
    return (n_bidders - 1) * v / n_bidders


def crra_bid(v: Any, n_bidders: int, r: float) -> Any:
    """Equilibrium bid ``(N-1) v / (N-1+r)`` of CRRA bidders with utility ``x**r`` (0 < r)."""
    require_int("n_bidders", n_bidders, 2)
    require_float("r", r, 0.0)
    return (n_bidders - 1) * v / (n_bidders - 1 + r)


def action_to_bid(action: torch.Tensor, v_max: float) -> torch.Tensor:
    """Map an action in [-1, 1] to a bid in [0, v_max] (values outside are clipped)."""
    return ((action + 1.0) * (0.5 * v_max)).clamp(0.0, v_max)


def bid_to_action(bid: torch.Tensor, v_max: float) -> torch.Tensor:
    """Inverse of ``action_to_bid`` on [0, v_max]."""
    return bid * (2.0 / v_max) - 1.0


def resolve_auction(
    values: torch.Tensor, bids: torch.Tensor, tie_keys: torch.Tensor, mode: str
) -> tuple[torch.Tensor, torch.Tensor]:
    """Outcome of first-price auctions; returns ``(rewards [B, N], winner [B])``.

    ``tie_keys`` are i.i.d. U(0, 1) numbers ``[B, N]``: among the bidders with the highest bid
    the one with the largest key wins, which picks each tied bidder with equal probability.
    """
    top = bids.max(dim=1, keepdim=True).values
    keys = torch.where(bids == top, tie_keys, torch.full_like(tie_keys, -1.0))
    winner = keys.argmax(dim=1)
    idx = winner.unsqueeze(1)
    surplus = values.gather(1, idx) - bids.gather(1, idx)  # [B, 1]
    if mode == "competitive":
        rewards = torch.zeros_like(values).scatter_(1, idx, surplus)
    else:
        rewards = (surplus / values.shape[1]).expand_as(values).clone()
    return rewards, winner


class FirstPriceAuctionEnv:
    """Batched first-price auction; implements
    [`cptmarl.envs.base.MultiAgentEnv`][cptmarl.envs.MultiAgentEnv]."""

    max_steps = 1
    one_shot = True  # every step is a whole auction: it terminates its episode

    def __init__(
        self,
        num_envs: int = 1,
        device: str | torch.device = "cpu",
        seed: int | None = None,
        config: AuctionConfig | None = None,
    ) -> None:
        self.config = config or AuctionConfig()
        self.num_envs = check_num_envs(num_envs)
        self.device = parse_device(device)
        self.n_agents = self.config.n_bidders
        self.agent_names = [f"bidder_{i}" for i in range(self.n_agents)]
        self.obs_dims = [1] * self.n_agents
        self.action_dims = [1] * self.n_agents
        self.v_max = float(self.config.v_max)
        self.mode = self.config.mode
        self.generator, self.seed = make_generator(seed)
        self.values = self._draw_values()

    # -- fixed policies -----------------------------------------------------------------------
    #: Rules a bidder can follow instead of learning (``agents: [{policy: bne}, ...]``).
    FIXED_POLICIES = ("bne", "linear")

    def fixed_policy(self, agent: int, spec: Any):
        """Bidder ``agent``'s rule: ``"bne"`` bids the risk-neutral Bayes-Nash ``(N-1) v / N``,
        ``{"linear": SLOPE}`` bids ``SLOPE * v`` (clipped to [0, v_max]).

        Returns a function of the bidder's observations ``[..., 1]`` (v / v_max) to its actions
        ``[..., 1]``.
        """
        name, arg = (spec, None) if isinstance(spec, str) else next(iter(dict(spec).items()))
        where = f"{self.agent_names[agent]}: policy {spec!r}"
        if name == "bne" and arg is None:
            slope = (self.n_agents - 1) / self.n_agents
        elif name == "linear":
            if isinstance(arg, bool) or not isinstance(arg, int | float) or not arg >= 0:
                raise UserError(f"{where}: linear needs a slope >= 0, e.g. {{linear: 0.5}}")
            slope = float(arg)
        else:
            raise UserError(
                f"{where} is unknown; the auction's fixed policies are bne and {{linear: SLOPE}}"
            )
        v_max = self.v_max

        def bid(obs: torch.Tensor) -> torch.Tensor:
            return bid_to_action((slope * v_max * obs[..., :1]).clamp(0.0, v_max), v_max)

        return bid

    # -- grid verification (cptmarl verify) ------------------------------------------------------
    def verify_grid(self, agent: int, n_obs: int = 100, n_actions: int = 201) -> ActionGrid:
        """Bidder ``agent``'s values at the midpoints of ``n_obs`` equal bins of [0, v_max]
        (the midpoint rule for U(0, v_max)) and ``n_actions`` bids evenly spaced on [0, v_max]
        (endpoints included: with the default 201, a step of v_max / 200)."""
        require_int("n_obs", n_obs, 1)
        require_int("n_actions", n_actions, 2)
        values = (torch.arange(n_obs, dtype=torch.float64) + 0.5) * (self.v_max / n_obs)
        bids = torch.linspace(0.0, self.v_max, n_actions, dtype=torch.float64)
        return ActionGrid(
            observations=(values / self.v_max).float().unsqueeze(1),
            weights=torch.full((n_obs,), 1.0 / n_obs, dtype=torch.float64),
            actions=bid_to_action(bids, self.v_max).float().unsqueeze(1),
            obs_label="value",
            obs_values=values,
            action_label="bid",
            action_values=bids,
        )

    def condition(self, agent: int, obs: torch.Tensor) -> Obs:
        """Set bidder ``agent``'s value in every copy to ``obs[:, 0] * v_max`` (draws nothing)."""
        if tuple(obs.shape) != (self.num_envs, 1):
            raise ValueError(f"condition: obs must be [{self.num_envs}, 1], got {tuple(obs.shape)}")
        self.values = self.values.clone()
        self.values[:, agent] = obs[:, 0].to(self.values) * self.v_max
        return self._obs()

    # -- randomness ---------------------------------------------------------------------------
    def _draw(self) -> torch.Tensor:
        u = torch.rand((self.num_envs, self.n_agents), generator=self.generator)
        return u.to(self.device, non_blocking=True)

    def _draw_values(self) -> torch.Tensor:
        return self._draw() * self.v_max

    # -- interface ------------------------------------------------------------------------------
    def _obs(self) -> Obs:
        scaled = self.values / self.v_max
        return [scaled[:, i : i + 1] for i in range(self.n_agents)]

    def reset(self, seed: int | None = None) -> Obs:
        if seed is not None:
            self.seed = check_seed(seed)
            self.generator.manual_seed(self.seed)
        self.values = self._draw_values()
        return self._obs()

    def step(self, actions: Obs) -> StepResult:
        check_actions(self, actions)
        check_finite_actions(self.agent_names, actions)
        acts = torch.cat([a.to(self.device, torch.float32) for a in actions], dim=1)
        bids = action_to_bid(acts, self.v_max)
        values = self.values
        final_obs = self._obs()
        rewards, winner = resolve_auction(values, bids, self._draw(), self.mode)
        idx = winner.unsqueeze(1)
        winning_bid = bids.gather(1, idx).squeeze(1)
        surplus = values.gather(1, idx).squeeze(1) - winning_bid
        # auto-reset: every auction ends after one step
        self.values = self._draw_values()
        obs = self._obs()
        terminated = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        truncated = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        info: dict[str, Any] = {
            "final_obs": final_obs,
            "values": values,
            "bids": bids,
            "winner": winner,
            "metrics": {"winning_bid": winning_bid, "winner_surplus": surplus},
        }
        return obs, rewards, terminated, truncated, info
