"""The environment of docs/envs.md ("Bring your own environment"), ready to train:

    cptmarl train --env examples.my_env:make --iterations 20 --out runs/match

(run from the repository root: cptmarl puts the current directory on ``sys.path`` when it
imports an env by path). Two agents are paid for matching a hidden target; episodes last
``max_steps`` steps.
"""

from __future__ import annotations

import os

import torch

from cptmarl.envs.base import check_actions


class MatchTarget:
    def __init__(self, num_envs: int, seed: int = 0, device: str = "cpu", max_steps: int = 10):
        self.num_envs, self.n_agents = num_envs, 2
        self.agent_names = ["a", "b"]
        self.obs_dims, self.action_dims = [1, 1], [1, 1]
        self.device, self.max_steps = torch.device(device), max_steps
        self.gen = torch.Generator().manual_seed(seed)  # own generator, never the global one
        self.t = torch.zeros(num_envs, dtype=torch.long)
        self.target = self._draw()

    def _draw(self):
        return (torch.rand(self.num_envs, 1, generator=self.gen) * 2 - 1).to(self.device)

    def _obs(self):
        return [self.target.clone(), -self.target]

    def reset(self, seed=None):
        if seed is not None:
            self.gen.manual_seed(seed)
        self.target, self.t = self._draw(), torch.zeros_like(self.t)
        return self._obs()

    def step(self, actions):
        check_actions(self, actions)
        signs = (1, -1)  # agent "a" should output the target, agent "b" its negative
        err = [(a - s * self.target).abs().squeeze(1) for a, s in zip(actions, signs, strict=True)]
        rewards = -torch.stack(err, dim=1)
        self.t += 1
        truncated = (self.t >= self.max_steps).to(self.device)
        terminated = torch.zeros_like(truncated)
        final_obs = self._obs()
        fresh = self._draw()  # same-step auto-reset
        self.target = torch.where(truncated.unsqueeze(1), fresh, self.target)
        self.t = torch.where(truncated.cpu(), torch.zeros_like(self.t), self.t)
        info = {"final_obs": final_obs, "metrics": {"error": rewards.sum(1).neg()}}
        return self._obs(), rewards, terminated, truncated, info


def make(num_envs: int, device: str = "cpu", seed: int | None = None, max_steps: int = 10):
    """The factory cptmarl calls: ``make(num_envs=, device=, seed=, **env_kwargs)``."""
    if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
        from cptmarl.errors import UserError

        raise UserError(f"max_steps must be an integer >= 1, got {max_steps!r}")
    seed = int.from_bytes(os.urandom(8), "little") >> 2 if seed is None else seed
    return MatchTarget(num_envs, seed=seed, device=device, max_steps=max_steps)
