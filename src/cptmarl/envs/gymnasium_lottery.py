"""One risky bet as a single-agent Gymnasium env, ``cptmarl/Lottery-v0``.

The rules of one case of ``cptmarl.envs.lottery``: the agent chooses an exposure
``theta`` in [0, 1] (its action, ``Box(0, 1, (1,))``) to a risky prospect ``X`` (``x_win`` with
probability ``p``, else ``x_lose``) against a sure amount ``s``, and receives
``theta * X + (1 - theta) * s``. Every episode is this one decision: ``step`` terminates. The
observation is the constant ``[1.0]`` (``Box(0, 1, (1,))``); ``info`` holds the ``exposure``
and the ``risky_outcome`` drawn.

The optimal exposure is exact: ``cptmarl.envs.lottery.cpt_optimal_exposure`` for CPT
parameters, ``cptmarl.envs.lottery.ev_optimal_exposure`` for a risk-neutral agent (they lie
at opposite ends for every built-in case, see docs/envs.md), so a learner trained on it can be
checked against theory.

Importing this module registers the id with Gymnasium (``gymnasium.make("cptmarl/Lottery-v0",
case="gain_low")``); ``cptmarl train --env gymnasium:cptmarl/Lottery-v0`` registers it itself.
Needs gymnasium (the extra ``pettingzoo`` has it).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cptmarl.envs._gym_spaces import import_gymnasium
from cptmarl.envs.lottery import LOTTERY_CASES, LotteryCase, _case

gymnasium = import_gymnasium("cptmarl.envs.gymnasium_lottery")
from gymnasium import spaces  # noqa: E402  (after the check that gymnasium is installed)

#: The Gymnasium id this module registers.
LOTTERY_ID = "cptmarl/Lottery-v0"


class LotteryGymEnv(gymnasium.Env):
    """One case of the lottery (``cptmarl.envs.lottery.LOTTERY_CASES``) as a
    ``gymnasium.Env``; ``case`` is a case name or a ``LotteryCase``."""

    metadata = {"render_modes": []}

    def __init__(self, case: str | LotteryCase = "mixed") -> None:
        self.case = _case(case)
        self.observation_space = spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32)
        self.action_space = spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32)
        self._obs = np.ones(1, dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)  # seeds self.np_random
        return self._obs.copy(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        theta = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], 0.0, 1.0))
        c = self.case
        risky = c.x_win if self.np_random.random() < c.p else c.x_lose
        reward = theta * risky + (1.0 - theta) * c.sure
        info = {"exposure": theta, "risky_outcome": float(risky)}
        return self._obs.copy(), float(reward), True, False, info


def register() -> None:
    """Register ``LOTTERY_ID`` with Gymnasium (once; calling again does nothing)."""
    if LOTTERY_ID not in gymnasium.envs.registry:
        gymnasium.register(
            id=LOTTERY_ID,
            entry_point="cptmarl.envs.gymnasium_lottery:LotteryGymEnv",
            max_episode_steps=1,
            kwargs={"case": "mixed"},
        )


register()

__all__ = ["LOTTERY_CASES", "LOTTERY_ID", "LotteryGymEnv", "register"]
