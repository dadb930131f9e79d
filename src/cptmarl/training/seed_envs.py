"""Every seed's env copies of a run, reset and stepped in the learner's stacked layout.

With a built-in VMAS env (``tag``, ``spread``) the S seeds' E copies are one env of S seed
blocks (``cptmarl.envs.vmas_scenario``), so a step is one batched call whatever S is. Any
other env is one object per seed, stepped in turn. Either way seed ``s``'s copies draw only
from that seed's generator, so both give the same numbers (``tests/test_seed_envs.py``).

Shapes: ``S`` seeds, ``N`` agents, ``E`` copies per seed, ``D`` the widest observation (others
are zero-padded), ``A`` the widest action.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import torch

from cptmarl.envs import make_env

#: Built-in envs whose factories take one seed per block of copies.
SEED_BLOCK_ENVS = ("tag", "spread")


class SeedStep(NamedTuple):
    obs: torch.Tensor  # [S, N, E, D] after auto-reset
    final_obs: torch.Tensor  # [S, N, E, D] before auto-reset
    rewards: torch.Tensor  # [S, E, N] float32
    terminated: torch.Tensor  # [S, E] bool
    truncated: torch.Tensor  # [S, E] bool
    metrics: dict[str, torch.Tensor]  # name -> [S, E]


def _pad(obs: Sequence[torch.Tensor], width: int) -> torch.Tensor:
    """Per-agent ``[B, d_i]`` observations -> ``[N, B, width]``."""
    pad = torch.nn.functional.pad
    return torch.stack(
        [o if o.shape[-1] == width else pad(o, (0, width - o.shape[-1])) for o in obs]
    )


class SeedEnvs:
    """``E`` copies of env ``name`` for each of ``seeds`` (env seeds, one per run seed).

    ``batch_seeds=False`` keeps one env object per seed even where seed blocks are possible
    (the reference the batched layout is tested against, and the benchmark's baseline).
    """

    def __init__(
        self,
        name: str,
        num_envs: int,
        device: torch.device | str,
        seeds: Sequence[int],
        env_kwargs: dict[str, Any],
        batch_seeds: bool = True,
    ) -> None:
        self.S, self.E = len(seeds), num_envs
        self.blocked = batch_seeds and name in SEED_BLOCK_ENVS and self.S > 1
        if self.blocked:
            self.envs = [make_env(name, self.S * num_envs, device, list(seeds), **env_kwargs)]
        else:
            self.envs = [make_env(name, num_envs, device, s, **env_kwargs) for s in seeds]
        first = self.envs[0]
        self.N = first.n_agents
        self.D = max(first.obs_dims)
        self.action_dims = list(first.action_dims)

    def copy_of(self, seed_index: int) -> tuple[Any, int]:
        """The env holding the first copy of seed ``seed_index``, and that copy's index in it."""
        if self.blocked:
            return self.envs[0], seed_index * self.E
        return self.envs[seed_index], 0

    def _stacked(self, per_env_obs: Sequence[Sequence[torch.Tensor]]) -> torch.Tensor:
        """Each env's per-agent observations -> ``[S, N, E, D]``."""
        if self.blocked:
            (obs,) = per_env_obs
            return _pad(obs, self.D).view(self.N, self.S, self.E, self.D).transpose(0, 1)
        return torch.stack([_pad(obs, self.D) for obs in per_env_obs])

    def _by_seed(self, per_env: Sequence[torch.Tensor]) -> torch.Tensor:
        """Each env's ``[B, ...]`` tensor -> ``[S, E, ...]``."""
        if self.blocked:
            (x,) = per_env
            return x.view(self.S, self.E, *x.shape[1:])
        return torch.stack(list(per_env))

    def reset(self, seeds: Sequence[int]) -> torch.Tensor:
        """Restart every copy, seed ``s``'s from ``seeds[s]``; observations ``[S, N, E, D]``."""
        if self.blocked:
            return self._stacked([self.envs[0].reset(seed=list(seeds))])
        return self._stacked([env.reset(seed=s) for env, s in zip(self.envs, seeds, strict=True)])

    def endowment(self) -> torch.Tensor | None:
        """``[S, E, N]``: each copy's endowment in its current episode (the envs' optional
        ``endowment()``, see ``cptmarl.envs.base``); None for envs that report none."""
        if not callable(getattr(self.envs[0], "endowment", None)):
            return None
        return self._by_seed([env.endowment() for env in self.envs]).to(torch.float32)

    def step(self, actions: torch.Tensor) -> SeedStep:
        """One step of every copy; ``actions`` ``[S, N, E, A]`` (padded entries ignored)."""
        if self.blocked:
            flat = actions.transpose(0, 1).reshape(self.N, self.S * self.E, -1)
            per_env = [[flat[i, :, :d] for i, d in enumerate(self.action_dims)]]
        else:
            per_env = [
                [actions[s, i, :, :d] for i, d in enumerate(self.action_dims)]
                for s in range(self.S)
            ]
        results = [env.step(a) for env, a in zip(self.envs, per_env, strict=True)]
        metrics = {
            name: self._by_seed([r[4]["metrics"][name] for r in results]).to(torch.float32)
            for name in results[0][4].get("metrics", {})
        }
        obs = self._stacked([r[0] for r in results])
        # Without an episode end the envs hand back the same observations twice: stack them once.
        same = all(r[4]["final_obs"] is r[0] for r in results)
        return SeedStep(
            obs,
            obs if same else self._stacked([r[4]["final_obs"] for r in results]),
            self._by_seed([r[1] for r in results]).to(torch.float32),
            self._by_seed([r[2] for r in results]),
            self._by_seed([r[3] for r in results]),
            metrics,
        )
