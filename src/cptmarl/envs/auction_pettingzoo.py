"""The first-price auction as a PettingZoo ``ParallelEnv`` (one auction, numpy in/out).

Same rules as ``cptmarl.envs.auction``: bidder ``i`` observes ``[v_i / v_max]`` (float32,
``Box(0, 1, (1,))``), acts with ``Box(-1, 1, (1,))``, bids ``(a + 1) / 2 * v_max``; the highest
bid wins and pays its bid, ties are broken uniformly at random. An episode is one auction: after
``step`` every bidder is terminated and ``agents`` is empty until the next ``reset``.

Needs the optional extra ``pettingzoo`` (``pip install cptmarl[pettingzoo]``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from cptmarl.envs._pettingzoo_base import ScalarActionParallelEnv
from cptmarl.envs.auction import AuctionConfig, action_to_bid, resolve_auction


class FirstPriceAuctionParallelEnv(ScalarActionParallelEnv):
    """PettingZoo parallel first-price auction; ``render_mode`` is None, "human" or "ansi"."""

    metadata = {"name": "cptmarl_first_price_auction_v0", "render_modes": ["human", "ansi"]}

    def __init__(
        self,
        n_bidders: int = 6,
        v_max: float = 100.0,
        mode: str = "competitive",
        render_mode: str | None = None,
    ) -> None:
        self.config = AuctionConfig(n_bidders=n_bidders, v_max=v_max, mode=mode)
        self._setup([f"bidder_{i}" for i in range(n_bidders)], render_mode, 0.0, 1.0, (1,))
        self._values = np.zeros(n_bidders)

    def _obs(self) -> dict[str, np.ndarray]:
        scaled = (self._values / self.config.v_max).astype(np.float32)
        return {a: scaled[i : i + 1].copy() for i, a in enumerate(self.possible_agents)}

    def _reset(self) -> None:
        self._values = self._rng.random(len(self.agents)) * self.config.v_max

    def _step(self, actions: list[float]):
        n = len(self.possible_agents)
        acts = np.array(actions)
        values = torch.as_tensor(self._values, dtype=torch.float64).view(1, n)
        bids = action_to_bid(
            torch.as_tensor(acts, dtype=torch.float64).view(1, n), self.config.v_max
        )
        keys = torch.as_tensor(self._rng.random(n), dtype=torch.float64).view(1, n)
        rewards_t, winner_t = resolve_auction(values, bids, keys, self.config.mode)
        winner = int(winner_t[0])
        rewards = {a: float(rewards_t[0, i]) for i, a in enumerate(self.agents)}
        bid_list = bids[0].tolist()
        infos = {
            a: {"value": float(self._values[i]), "bid": bid_list[i], "winner": winner == i}
            for i, a in enumerate(self.agents)
        }
        self._last = {"values": self._values.tolist(), "bids": bid_list, "winner": winner}
        return rewards, infos, True

    def _render_line(self) -> str:
        """The current/last auction."""
        if self._last is None:
            vals = ", ".join(f"{v:.1f}" for v in self._values)
            line = f"auction: values [{vals}], waiting for bids"
        else:
            vals = ", ".join(f"{v:.1f}" for v in self._last["values"])
            bids = ", ".join(f"{b:.1f}" for b in self._last["bids"])
            w = self._last["winner"]
            line = (
                f"auction: values [{vals}] bids [{bids}] -> {self.possible_agents[w]} "
                f"wins, pays {self._last['bids'][w]:.2f}"
            )
        return line


def parallel_env(**kwargs: Any) -> FirstPriceAuctionParallelEnv:
    """PettingZoo-style constructor."""
    return FirstPriceAuctionParallelEnv(**kwargs)
