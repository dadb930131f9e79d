"""Run ``num_envs`` copies of any PettingZoo ``ParallelEnv`` behind the batched interface.

Requirements on the wrapped env: ``possible_agents``; a ``Box`` action space per agent (actions in
[-1, 1] are rescaled affinely to ``[low, high]`` and clipped); ``Box`` observation spaces
(observations are flattened to float32 vectors). Copies step one after the other in Python, so
this is for correctness and convenience, not speed.

Seeds: ``reset(seed)`` resets copy ``k`` with a seed derived from ``(seed, k)`` by numpy's
``SeedSequence``; later automatic resets pass no seed, so each copy continues its own stream.

Episode ends: a copy ends when it has no live agents left, or after ``max_steps`` steps (then it
is truncated). ``terminated`` is True when every agent that finished in the last step terminated
and none was truncated. Agents that drop out early get zero observations and rewards until the
copy resets (their actions are ignored).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from cptmarl.envs._gym_spaces import BoxRescale, box_bounds, copy_seeds
from cptmarl.envs._util import check_num_envs, check_seed, entropy_seed, parse_device
from cptmarl.envs.base import Obs, StepResult, check_actions
from cptmarl.errors import UserError

_BOX_HINT = "the PettingZoo adapter needs Box action spaces (e.g. continuous_actions=True)"


class PettingZooVectorEnv:
    """``num_envs`` copies of ``env_fn()`` as one [`MultiAgentEnv`][cptmarl.envs.MultiAgentEnv]."""

    def __init__(
        self,
        env_fn: Callable[[], Any],
        num_envs: int = 1,
        device: str | torch.device = "cpu",
        seed: int | None = None,
        max_steps: int | None = None,
    ) -> None:
        self.num_envs = check_num_envs(num_envs)
        self.device = parse_device(device)
        self.envs = [env_fn() for _ in range(self.num_envs)]
        first = self.envs[0]
        self.agent_names = list(first.possible_agents)
        self.n_agents = len(self.agent_names)
        if self.n_agents == 0:
            raise UserError("the PettingZoo env has no possible_agents")
        if max_steps is None:
            max_steps = getattr(first, "max_cycles", None) or getattr(
                getattr(first, "unwrapped", None), "max_cycles", None
            )
        if max_steps is None:
            raise UserError(
                "pass max_steps (env_kwargs.max_steps for a pettingzoo: env): the PettingZoo "
                "env does not say its episode length (max_cycles)"
            )
        if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
            raise UserError(f"max_steps must be an integer >= 1, got {max_steps!r}")
        self.max_steps = int(max_steps)
        self._rescale = [
            BoxRescale(*box_bounds(first.action_space(a), f"agent {a!r}", _BOX_HINT))
            for a in self.agent_names
        ]
        self.action_dims = [r.dim for r in self._rescale]
        self.obs_dims = []
        for a in self.agent_names:
            shape = getattr(first.observation_space(a), "shape", None)
            if shape is None:
                raise UserError(f"agent {a!r}: observation space must be a Box")
            self.obs_dims.append(int(np.prod(shape)))
        self.seed = check_seed(seed) if seed is not None else entropy_seed()
        self._steps = np.zeros(self.num_envs, dtype=np.int64)
        self._obs_np = [np.zeros((self.num_envs, d), np.float32) for d in self.obs_dims]
        self._seeded = False

    def _write_obs(self, k: int, obs: dict[str, Any], out: list[np.ndarray]) -> None:
        for i, a in enumerate(self.agent_names):
            if a in obs:
                out[i][k] = np.asarray(obs[a], dtype=np.float32).reshape(-1)
            else:
                out[i][k] = 0.0

    def _to_torch(self, arrays: list[np.ndarray]) -> Obs:
        return [torch.from_numpy(x.copy()).to(self.device) for x in arrays]

    def _reset_copy(self, k: int, seed: int | None) -> None:
        obs, _ = self.envs[k].reset(seed=seed)
        self._write_obs(k, obs, self._obs_np)
        self._steps[k] = 0

    def reset(self, seed: int | None = None) -> Obs:
        if seed is not None:
            self.seed = check_seed(seed)
        if seed is not None or not self._seeded:
            seeds: list[int | None] = list(copy_seeds(self.seed, self.num_envs))
            self._seeded = True
        else:
            seeds = [None] * self.num_envs
        for k in range(self.num_envs):
            self._reset_copy(k, seeds[k])
        return self._to_torch(self._obs_np)

    def step(self, actions: Obs) -> StepResult:
        if not self._seeded:
            self.reset()
        check_actions(self, actions)
        scaled = [rescale(a) for rescale, a in zip(self._rescale, actions, strict=True)]
        rewards = np.zeros((self.num_envs, self.n_agents), np.float32)
        terminated = np.zeros(self.num_envs, bool)
        truncated = np.zeros(self.num_envs, bool)
        final_np = [x.copy() for x in self._obs_np]
        for k, env in enumerate(self.envs):
            live = set(env.agents)
            act = {a: scaled[i][k] for i, a in enumerate(self.agent_names) if a in live}
            obs, rew, term, trunc, _ = env.step(act)
            self._steps[k] += 1
            for i, a in enumerate(self.agent_names):
                rewards[k, i] = float(rew.get(a, 0.0))
            self._write_obs(k, obs, final_np)
            if not env.agents or self._steps[k] >= self.max_steps:
                ended = [a for a in live if term.get(a, False) or trunc.get(a, False)]
                any_trunc = any(trunc.get(a, False) for a in live)
                if env.agents or any_trunc or not ended:
                    truncated[k] = True
                else:
                    terminated[k] = True
                self._reset_copy(k, None)
            else:
                for i in range(self.n_agents):
                    self._obs_np[i][k] = final_np[i][k]
        info = {"final_obs": self._to_torch(final_np), "metrics": {}}
        return (
            self._to_torch(self._obs_np),
            torch.from_numpy(rewards).to(self.device),
            torch.from_numpy(terminated).to(self.device),
            torch.from_numpy(truncated).to(self.device),
            info,
        )

    def close(self) -> None:
        for env in self.envs:
            env.close()


def from_pettingzoo(
    env_fn: Callable[[], Any],
    num_envs: int,
    device: str | torch.device = "cpu",
    seed: int | None = None,
    max_steps: int | None = None,
) -> PettingZooVectorEnv:
    """Wrap a factory of PettingZoo ``ParallelEnv``\\ s (see ``PettingZooVectorEnv``)."""
    return PettingZooVectorEnv(env_fn, num_envs, device, seed, max_steps)
