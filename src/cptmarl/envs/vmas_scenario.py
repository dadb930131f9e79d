"""The VMAS machinery our Simple Tag and Simple Spread scenarios share (paper §3.2).

VMAS (``vmas.simulator``) provides the batched physics: ``World`` with ``Agent``/``Landmark``
entities of ``Sphere`` shape, drag 0.25, dt 0.1, contact force 100 — the constants of the original
MPE. Our scenarios define the worlds, the initial positions, observations and rewards; the
wrapper ``VmasTaskEnv`` drives the world directly (``scenario.env_make_world``,
``scenario.env_process_action``, ``world.step``) and adds the batched interface of
``cptmarl.envs.base`` with same-step auto-reset. With ``physics: batched`` (the default) the
world is stepped by ``cptmarl.envs.sphere_physics`` instead, which gives the same numbers.

Randomness: the initial positions come from the environment's own CPU ``torch.Generator``s.
With ``seed`` a list of S seeds, the copies form S equal blocks (seed blocks), block k drawing
from its own generator seeded ``seed[k]``: block k then replays exactly what a separate env with
``num_envs / S`` copies and seed ``seed[k]`` would, while all blocks advance in one world step
(the trainer stacks a run's seeds this way). We do not use ``vmas.Environment``: its ``seed()``
calls ``torch.manual_seed``/``np.random.seed``, and every call swaps torch's global RNG state
with one saved on the *class* (shared by every VMAS environment in the process). Nothing in
``World.step`` draws random numbers.

Actions in [-1, 1]^2 are VMAS continuous actions with ``u_range = 1``; the force applied is
``action * accel`` (MPE's "sensitivity"/``accel``), stored as the agent's ``u_multiplier``. Agent
order (and the order of the observation/action lists) is the world's agent order: in Tag all
predators first, then all prey.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from vmas.simulator.core import Agent, World
from vmas.simulator.scenario import BaseScenario

from cptmarl.envs._util import (
    build_config,
    check_finite_actions,
    check_num_envs,
    check_seed,
    make_generator,
    parse_device,
)
from cptmarl.envs.base import Obs, StepResult, check_actions
from cptmarl.envs.render import Circle, draw_circles, save_png_array
from cptmarl.envs.sphere_physics import SpherePhysics, unsupported
from cptmarl.errors import UserError

# Colours of the drawn entities.
RED = (0.85, 0.25, 0.25)
GREEN = (0.30, 0.75, 0.35)
BLUE = (0.30, 0.45, 0.85)
GREY = (0.25, 0.25, 0.25)
LANDMARK = (0.55, 0.55, 0.55)

#: The ``physics`` option of our VMAS scenarios (see ``cptmarl.envs.sphere_physics``).
PHYSICS = ("batched", "vmas")


class SeededScenario(BaseScenario):
    """A VMAS scenario whose resets draw from given CPU ``torch.Generator``s, one per seed block.

    ``reset_world_at(env_index)`` accepts ``None`` (all copies), an ``int`` (one copy, as
    ``vmas.Environment.reset_at`` passes) or a ``[num_envs]`` bool mask.
    """

    config_cls: type = object

    def __init__(
        self,
        config: Any = None,
        generator: torch.Generator | Sequence[torch.Generator] | None = None,
    ) -> None:
        super().__init__()
        self.config = config if config is not None else self.config_cls()
        if generator is None:
            generator = make_generator(None)[0]
        self.generators = [generator] if isinstance(generator, torch.Generator) else generator
        self._cache: tuple[torch.Tensor, dict[str, torch.Tensor]] | None = None

    def make_world(self, batch_dim: int, device: torch.device, **kwargs: Any) -> World:
        if kwargs:  # options passed through vmas.make_env(scenario=..., **kwargs)
            self.config = build_config(self.config_cls, kwargs, type(self).__name__)
        world = World(batch_dim=batch_dim, device=device, substeps=self.config.substeps)
        self._build(world)
        return world

    def _build(self, world: World) -> None:
        raise NotImplementedError

    def _spawn_ranges(self) -> list[tuple[Any, float]]:
        """(entity, half-width of its uniform spawn square) in drawing order."""
        raise NotImplementedError

    def _uniform(self, n: int, half: float, block: int | None = None) -> torch.Tensor:
        """``n`` positions ~ U[-half, half]^2: ``n / blocks`` from each block's generator in
        block order (``block``: all ``n`` from that block's generator)."""
        dim = self.world.dim_p
        if block is not None:
            u = torch.rand((n, dim), generator=self.generators[block])
        else:
            per = n // len(self.generators)
            u = torch.cat([torch.rand((per, dim), generator=g) for g in self.generators])
        return (u * (2.0 * half) - half).to(self.world.device, non_blocking=True)

    def reset_world_at(self, env_index: Any = None) -> None:
        self._cache = None
        if env_index is None or isinstance(env_index, torch.Tensor):
            batch = self.world.batch_dim
            for entity, half in self._spawn_ranges():
                pos = self._uniform(batch, half)
                if env_index is None:
                    entity.state.pos = pos
                else:
                    mask = env_index.to(self.world.device).view(-1, 1)
                    entity.state.pos = torch.where(mask, pos, entity.state.pos)
        else:
            block = int(env_index) // (self.world.batch_dim // len(self.generators))
            for entity, half in self._spawn_ranges():
                pos = entity.state.pos.clone()
                pos[int(env_index)] = self._uniform(1, half, block)[0]
                entity.state.pos = pos

    def observations(self) -> list[torch.Tensor]:
        """Every agent's ``observation``, in agent order (a scenario may batch them)."""
        return [self.observation(a) for a in self.world.agents]

    # VMAS calls reward(agent) once per agent after each step: compute all at the first agent.
    def rewards_and_metrics(self) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        raise NotImplementedError

    def reward(self, agent: Agent) -> torch.Tensor:
        idx = self.world.agents.index(agent)
        if idx == 0 or self._cache is None:
            self._cache = self.rewards_and_metrics()
        return self._cache[0][:, idx]

    def info(self, agent: Agent) -> dict[str, torch.Tensor]:
        if self._cache is None:
            self._cache = self.rewards_and_metrics()
        return dict(self._cache[1])

    def circles(self, env_index: int, pos: dict[str, torch.Tensor] | None = None) -> list[Circle]:
        """Discs to draw for copy ``env_index``; ``pos`` maps entity names to ``[B, 2]``
        positions (default: the current state)."""
        raise NotImplementedError

    def positions(self) -> dict[str, torch.Tensor]:
        """A snapshot of every entity's position, by name."""
        return {e.name: e.state.pos.clone() for e in self.world.entities}

    def _xy(self, entity: Any, env_index: int, pos: dict[str, torch.Tensor] | None) -> list:
        p = entity.state.pos if pos is None else pos[entity.name]
        return p[env_index].tolist()


def stacked_positions(entities: list[Any]) -> torch.Tensor:
    """Stacked positions ``[B, len(entities), 2]``."""
    return torch.stack([e.state.pos for e in entities], dim=1)


class VmasTaskEnv:
    """Batched interface (``cptmarl.envs.base``) around one of our VMAS scenarios."""

    def __init__(
        self,
        scenario_cls: type[SeededScenario],
        config: Any,
        num_envs: int = 1,
        device: str | torch.device = "cpu",
        seed: int | Sequence[int] | None = None,
        name: str = "",
    ) -> None:
        self.name = name or scenario_cls.__name__
        self.config = config
        self.num_envs = check_num_envs(num_envs)
        self.device = parse_device(device)
        blocks = [seed] if seed is None or isinstance(seed, int) else list(seed)
        if not blocks or self.num_envs % len(blocks):
            raise UserError(
                f"num_envs {self.num_envs} must split evenly into {len(blocks)} seed blocks"
            )
        self.seed_blocks = len(blocks)
        made = [make_generator(b) for b in blocks]
        self.generators = [g for g, _ in made]
        self.seeds = [x for _, x in made]
        self.scenario = scenario_cls(config, self.generators)
        self.world = self.scenario.env_make_world(self.num_envs, self.device)
        self.agents: list[Agent] = list(self.world.agents)
        self.n_agents = len(self.agents)
        self.agent_names = [a.name for a in self.agents]
        self.action_dims = [a.action.action_size for a in self.agents]
        self.max_steps = int(config.max_steps)
        self.steps = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        self._final_pos: dict[str, torch.Tensor] | None = None
        self._final_steps = torch.zeros_like(self.steps)
        self.scenario.env_reset_world_at(None)
        self.obs_dims = [int(o.shape[1]) for o in self._obs()]
        # VMAS's World.step, batched over entities where the world allows it (same numbers)
        self.physics = None
        if getattr(config, "physics", "vmas") == "batched" and not unsupported(
            self.world, self.scenario
        ):
            self.physics = SpherePhysics(self.world)
            self._u_multiplier = torch.stack([a.action.u_multiplier_tensor for a in self.agents])

    def _obs(self) -> Obs:
        return [o.to(torch.float32) for o in self.scenario.observations()]

    @property
    def generator(self) -> torch.Generator:
        """The generator of the first (with one seed block: the only) block."""
        return self.generators[0]

    @property
    def seed(self) -> int:
        return self.seeds[0]

    def reset(self, seed: int | Sequence[int] | None = None) -> Obs:
        """Restart every copy; ``seed``: one seed, or one per seed block (None: go on drawing)."""
        if seed is not None:
            seeds = [seed] if isinstance(seed, int) else list(seed)
            if len(seeds) != self.seed_blocks:
                raise UserError(
                    f"reset needs {self.seed_blocks} seeds (one per block), got {seed!r}"
                )
            self.seeds = [check_seed(x) for x in seeds]
            for g, x in zip(self.generators, self.seeds, strict=True):
                g.manual_seed(x)
        self.scenario.env_reset_world_at(None)
        self.steps.zero_()
        return self._obs()

    def step(self, actions: Obs) -> StepResult:
        check_actions(self, actions)
        check_finite_actions(self.agent_names, actions)
        if self.physics is not None:
            u = torch.stack([a.detach().to(self.device, torch.float32) for a in actions], dim=1)
            self.scenario.pre_step()
            self.physics.step(u.clamp(-1.0, 1.0) * self._u_multiplier)
        else:
            for agent, act in zip(self.agents, actions, strict=True):
                u = act.detach().to(self.device, torch.float32).clamp(-1.0, 1.0)
                agent.action.u = u * agent.action.u_multiplier_tensor
                self.scenario.env_process_action(agent)
            self.scenario.pre_step()
            self.world.step()
        self.scenario.post_step()
        self.steps += 1
        self.scenario._cache = None
        rewards, metrics = self.scenario.rewards_and_metrics()
        obs = self._obs()
        truncated = self.steps >= self.max_steps
        terminated = torch.zeros_like(truncated)
        final_obs = obs
        if bool(truncated.any()):
            # keep the end state of the finished episodes for render_rgb(final=True)
            snap = self.scenario.positions()
            mask = truncated.view(-1, 1)
            if self._final_pos is None:
                self._final_pos = snap
            else:
                self._final_pos = {
                    k: torch.where(mask, v, self._final_pos[k]) for k, v in snap.items()
                }
            self._final_steps = torch.where(truncated, self.steps, self._final_steps)
            self.scenario.env_reset_world_at(truncated)
            self.steps = torch.where(truncated, torch.zeros_like(self.steps), self.steps)
            fresh = self._obs()
            mask = truncated.view(-1, 1)
            obs = [torch.where(mask, f, o) for f, o in zip(fresh, final_obs, strict=True)]
        info = {"final_obs": final_obs, "metrics": metrics}
        return obs, rewards, terminated, truncated, info

    # -- rendering ---------------------------------------------------------------------------
    def render_rgb(self, env_index: int = 0, size_px: int = 400, final: bool = False) -> np.ndarray:
        """Draw copy ``env_index`` with matplotlib (Agg); returns ``[H, W, 3]`` uint8.

        ``final=True`` draws the last state of the copy's most recently *finished* episode (the
        state just before its auto-reset) instead of the current one — e.g. the final frames of
        Simple Spread after a full evaluation episode.
        """
        if isinstance(env_index, bool) or not isinstance(env_index, int):
            raise UserError(f"env_index must be an integer, got {env_index!r}")
        if not 0 <= env_index < self.num_envs:
            raise UserError(f"env_index must be in [0, {self.num_envs}), got {env_index}")
        if final:
            if self._final_pos is None:
                raise UserError("render_rgb(final=True): no episode has finished yet")
            pos, step = self._final_pos, int(self._final_steps[env_index])
        else:
            pos, step = None, int(self.steps[env_index])
        return draw_circles(
            self.scenario.circles(env_index, pos),
            title=f"{self.name} step {step}",
            size_px=size_px,
        )

    def save_png(
        self, path: str | Path, env_index: int = 0, size_px: int = 400, final: bool = False
    ) -> Path:
        """Write ``render_rgb`` of copy ``env_index`` to ``path`` (PNG)."""
        return save_png_array(self.render_rgb(env_index, size_px, final), path)
