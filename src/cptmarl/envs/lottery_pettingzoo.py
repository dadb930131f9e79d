"""The risky-choice lottery as a PettingZoo ``ParallelEnv`` (one decision, numpy in/out).

Same rules as ``cptmarl.envs.lottery``: agent ``k`` faces case ``k``, observes the one-hot
vector of its case (``Box(0, 1, (n_cases,))``), acts with ``Box(-1, 1, (1,))``, takes exposure
``theta = (a + 1) / 2`` to its risky prospect ``X`` and receives ``theta X + (1 - theta) s``.
An episode is one decision: after ``step`` every agent is terminated and ``agents`` is empty
until the next ``reset``.

Needs the optional extra ``pettingzoo`` (``pip install cptmarl[pettingzoo]``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cptmarl.envs._pettingzoo_base import ScalarActionParallelEnv, exposure
from cptmarl.envs.lottery import LOTTERY_CASES, LotteryConfig


class LotteryParallelEnv(ScalarActionParallelEnv):
    """PettingZoo parallel risky-choice env; ``render_mode`` is None, "human" or "ansi"."""

    metadata = {"name": "cptmarl_lottery_v0", "render_modes": ["human", "ansi"]}

    def __init__(
        self, cases: tuple[str, ...] | list[str] | None = None, render_mode: str | None = None
    ) -> None:
        self.config = LotteryConfig() if cases is None else LotteryConfig(cases=tuple(cases))
        self.cases = [LOTTERY_CASES[c] for c in self.config.cases]
        n = len(self.cases)
        self._setup([c.name for c in self.cases], render_mode, 0.0, 1.0, (n,))
        self._eye = np.eye(n, dtype=np.float32)

    def _obs(self) -> dict[str, np.ndarray]:
        return {a: self._eye[i].copy() for i, a in enumerate(self.possible_agents)}

    def _reset(self) -> None:
        pass  # every episode is the same decision: nothing to draw before it

    def _step(self, actions: list[float]):
        draws = self._rng.random(len(self.cases))
        rewards, infos, last = {}, {}, {}
        for i, (a, c) in enumerate(zip(self.agents, self.cases, strict=True)):
            theta = exposure(actions[i])
            risky = c.x_win if draws[i] < c.p else c.x_lose
            rewards[a] = theta * risky + (1.0 - theta) * c.sure
            infos[a] = {"exposure": theta, "risky_outcome": risky}
            last[a] = (theta, risky, rewards[a])
        self._last = last
        return rewards, infos, True

    def _render_line(self) -> str:
        """The last decisions."""
        if self._last is None:
            return f"lottery: cases {', '.join(self.possible_agents)}, waiting for exposures"
        parts = [f"{a} theta={t:.2f} X={x:g} R={r:.2f}" for a, (t, x, r) in self._last.items()]
        return "lottery: " + "; ".join(parts)


def parallel_env(**kwargs: Any) -> LotteryParallelEnv:
    """PettingZoo-style constructor."""
    return LotteryParallelEnv(**kwargs)
