"""Simple Tag (paper §3.2): predators chase prey among obstacles, as a VMAS scenario of ours."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from vmas.simulator.core import Agent, Landmark, Sphere, World

from cptmarl.envs._util import (
    build_config,
    require_bool,
    require_choice,
    require_float,
    require_int,
)
from cptmarl.envs.render import Circle
from cptmarl.envs.vmas_scenario import (
    GREEN,
    GREY,
    PHYSICS,
    RED,
    SeededScenario,
    VmasTaskEnv,
    stacked_positions,
)


@dataclass(frozen=True)
class TagConfig:
    """Options of ``make_env("tag", ...)`` (defaults: the paper's 1 predator vs 1 prey)."""

    num_predators: int = 1
    num_prey: int = 1
    num_obstacles: int = 2
    #: Episode length; episodes end by truncation.
    max_steps: int = 100
    #: Reward per tag: +tag_reward to *every* predator for each predator–prey contact,
    #: -tag_reward to the prey touched (as in MPE).
    tag_reward: float = 10.0
    #: Add MPE's boundary penalty bound(x) (per coordinate) to the prey's reward.
    prey_boundary_penalty: bool = True
    # MPE's physical constants: the prey is smaller, accelerates harder and is faster.
    predator_size: float = 0.075
    prey_size: float = 0.05
    obstacle_size: float = 0.2
    predator_accel: float = 3.0
    prey_accel: float = 4.0
    predator_max_speed: float = 1.0
    prey_max_speed: float = 1.3
    #: Physics sub-steps per step (1 as in MPE; VMAS's own simple_tag uses 10).
    substeps: int = 1
    #: "batched": VMAS's World.step as a few batched tensor ops (cptmarl.envs.sphere_physics:
    #: the same numbers, faster; benchmarks/results/envs.md); "vmas": VMAS's own step.
    physics: str = "batched"

    def __post_init__(self) -> None:
        require_int("num_predators", self.num_predators, 1)
        require_int("num_prey", self.num_prey, 1)
        require_int("num_obstacles", self.num_obstacles, 0)
        require_int("max_steps", self.max_steps, 1)
        require_int("substeps", self.substeps, 1)
        require_choice("physics", self.physics, PHYSICS)
        require_float("tag_reward", self.tag_reward)
        require_bool("prey_boundary_penalty", self.prey_boundary_penalty)
        for name in (
            "predator_size",
            "prey_size",
            "obstacle_size",
            "predator_accel",
            "prey_accel",
            "predator_max_speed",
            "prey_max_speed",
        ):
            require_float(name, getattr(self, name), 0.0)


def boundary_penalty(x: torch.Tensor) -> torch.Tensor:
    """MPE's prey boundary penalty per coordinate, elementwise on ``|x|``.

    0 for |x| < 0.9, 10 (|x| - 0.9) for 0.9 <= |x| < 1, min(exp(2|x| - 2), 10) beyond.
    """
    a = x.abs()
    ramp = (a - 0.9) * 10.0
    outside = torch.clamp(torch.exp(2.0 * a - 2.0), max=10.0)
    return torch.where(a < 0.9, torch.zeros_like(a), torch.where(a < 1.0, ramp, outside))


class TagScenario(SeededScenario):
    """Predator–prey with static circular obstacles (MPE ``simple_tag``), without walls."""

    config_cls = TagConfig

    def _build(self, world: World) -> None:
        c: TagConfig = self.config
        for i in range(c.num_predators):
            world.add_agent(
                Agent(
                    name=f"predator_{i}",
                    collide=True,
                    shape=Sphere(radius=c.predator_size),
                    u_multiplier=c.predator_accel,
                    max_speed=c.predator_max_speed,
                    adversary=True,
                    color=RED,
                )
            )
        for i in range(c.num_prey):
            world.add_agent(
                Agent(
                    name=f"prey_{i}",
                    collide=True,
                    shape=Sphere(radius=c.prey_size),
                    u_multiplier=c.prey_accel,
                    max_speed=c.prey_max_speed,
                    adversary=False,
                    color=GREEN,
                )
            )
        for i in range(c.num_obstacles):
            world.add_landmark(
                Landmark(
                    name=f"obstacle_{i}",
                    collide=True,
                    movable=False,
                    shape=Sphere(radius=c.obstacle_size),
                    color=GREY,
                )
            )

    @property
    def predators(self) -> list[Agent]:
        return self.world.agents[: self.config.num_predators]

    @property
    def prey(self) -> list[Agent]:
        return self.world.agents[self.config.num_predators :]

    def _spawn_ranges(self) -> list[tuple[Any, float]]:
        # MPE: agents uniform in [-1, 1]^2, obstacles in [-0.9, 0.9]^2
        return [(a, 1.0) for a in self.world.agents] + [(lm, 0.9) for lm in self.world.landmarks]

    def tag_matrix(self) -> torch.Tensor:
        """``[B, num_predators, num_prey]`` bool: predator i touches prey j."""
        c: TagConfig = self.config
        d = torch.linalg.vector_norm(
            stacked_positions(self.predators).unsqueeze(2)
            - stacked_positions(self.prey).unsqueeze(1),
            dim=-1,
        )
        return d < (c.predator_size + c.prey_size)

    def rewards_and_metrics(self) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        c: TagConfig = self.config
        tags = self.tag_matrix().to(torch.float32)  # [B, P, Y]
        n_tags = tags.sum(dim=(1, 2))
        pred = (c.tag_reward * n_tags).unsqueeze(1).expand(-1, c.num_predators)
        prey = -c.tag_reward * tags.sum(dim=1)  # [B, Y]
        bound = boundary_penalty(stacked_positions(self.prey)).sum(dim=-1)  # [B, Y]
        if c.prey_boundary_penalty:
            prey = prey - bound
        rewards = torch.cat([pred, prey], dim=1)
        return rewards, {"tags": n_tags, "prey_boundary_penalty": bound.sum(dim=1)}

    def observation(self, agent: Agent) -> torch.Tensor:
        # MPE order: own vel, own pos, obstacle rel. pos, others' rel. pos, prey velocities
        parts = [agent.state.vel, agent.state.pos]
        parts += [lm.state.pos - agent.state.pos for lm in self.world.landmarks]
        others = [o for o in self.world.agents if o is not agent]
        parts += [o.state.pos - agent.state.pos for o in others]
        parts += [o.state.vel for o in others if not o.adversary]
        return torch.cat(parts, dim=-1)

    def circles(self, env_index: int, pos: dict[str, torch.Tensor] | None = None) -> list[Circle]:
        out = []
        for lm in self.world.landmarks:
            x, y = self._xy(lm, env_index, pos)
            out.append(Circle(x, y, lm.shape.radius, GREY))
        for a in self.world.agents:
            x, y = self._xy(a, env_index, pos)
            out.append(Circle(x, y, a.shape.radius, RED if a.adversary else GREEN))
        return out


def make_tag(num_envs: int = 1, device: Any = "cpu", seed: Any = None, **kwargs: Any):
    return VmasTaskEnv(
        TagScenario, build_config(TagConfig, kwargs, "tag"), num_envs, device, seed, "tag"
    )
