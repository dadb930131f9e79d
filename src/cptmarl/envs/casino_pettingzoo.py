"""The casino as a PettingZoo ``ParallelEnv`` (one casino per agent, numpy in/out).

Same rules as ``cptmarl.envs.casino``: each agent ``player_<i>`` starts with its own
``G_0 ~ U[start_gain]`` and plays ``rounds`` bets; its action ``Box(-1, 1, (1,))`` sets the
exposure ``theta = (a + 1) / 2``, it stakes ``theta * stake`` and wins ``odds * theta * stake``
with probability ``p_win``, else loses the stake. The observation is
``[t / rounds, G_t / gain_scale]`` (bounded by ``cptmarl.envs.casino.max_abs_gain``).
After the last round every agent is terminated and ``agents`` is empty until the next
``reset``; ``infos[agent]["endowment"]`` (from ``reset``) is that agent's ``G_0``.

Needs the optional extra ``pettingzoo`` (``pip install cptmarl[pettingzoo]``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cptmarl.envs._pettingzoo_base import ScalarActionParallelEnv, exposure
from cptmarl.envs._util import build_config
from cptmarl.envs.casino import CasinoConfig, max_abs_gain


class CasinoParallelEnv(ScalarActionParallelEnv):
    """PettingZoo parallel casino; options as [`CasinoConfig`][cptmarl.envs.CasinoConfig],
    ``render_mode`` None, "human" or "ansi"."""

    metadata = {"name": "cptmarl_casino_v0", "render_modes": ["human", "ansi"]}

    def __init__(self, render_mode: str | None = None, **options: Any) -> None:
        self.config = build_config(CasinoConfig, options, "casino")
        n = self.config.n_agents
        # (a hair of slack: float rounding of G_t must never leave the box)
        bound = np.float32(max_abs_gain(self.config) / self.config.gain_scale * (1 + 1e-6))
        low = np.array([0.0, -bound], dtype=np.float32)
        high = np.array([1.0, bound], dtype=np.float32)
        self._setup([f"player_{i}" for i in range(n)], render_mode, low, high)
        self._round = 0
        self._start = np.zeros(n)
        self._gain = np.zeros(n)

    def _obs(self) -> dict[str, np.ndarray]:
        t = self._round / self.config.rounds
        return {
            a: np.array([t, self._gain[i] / self.config.gain_scale], dtype=np.float32)
            for i, a in enumerate(self.possible_agents)
        }

    def _reset(self) -> dict[str, dict]:
        low, high = self.config.start_gain
        self._start = low + (high - low) * self._rng.random(self.config.n_agents)
        self._gain = self._start.copy()
        self._round = 0
        return {a: {"endowment": float(self._start[i])} for i, a in enumerate(self.agents)}

    def _step(self, actions: list[float]):
        c = self.config
        draws = self._rng.random(c.n_agents)
        rewards, infos, last = {}, {}, []
        for i, a in enumerate(self.agents):
            theta = exposure(actions[i])
            won = bool(draws[i] < c.p_win)
            reward = theta * c.stake * (c.odds if won else -1.0)
            self._gain[i] += reward
            rewards[a] = reward
            infos[a] = {"exposure": theta, "won": won, "gain": float(self._gain[i])}
            last.append((theta, won))
        self._round += 1
        self._last = last
        return rewards, infos, self._round >= c.rounds

    def _render_line(self) -> str:
        """The last round."""
        parts = [f"round {self._round}/{self.config.rounds}"]
        for i, a in enumerate(self.possible_agents):
            bet = ""
            if self._last is not None:
                theta, won = self._last[i]
                bet = f" theta={theta:.2f} {'won' if won else 'lost'}"
            parts.append(f"{a}{bet} G={self._gain[i]:.2f}")
        return "casino: " + "; ".join(parts)


def parallel_env(**kwargs: Any) -> CasinoParallelEnv:
    """PettingZoo-style constructor (options as [`CasinoConfig`][cptmarl.envs.CasinoConfig])."""
    return CasinoParallelEnv(**kwargs)
