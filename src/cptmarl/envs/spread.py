"""Simple Spread (paper §3.2): agents cover landmarks, as a VMAS scenario of ours."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from vmas.simulator.core import Agent, Landmark, Sphere, World

from cptmarl.envs._util import (
    build_config,
    require_choice,
    require_float,
    require_int,
)
from cptmarl.envs.render import Circle
from cptmarl.envs.vmas_scenario import (
    BLUE,
    GREY,
    LANDMARK,
    PHYSICS,
    SeededScenario,
    VmasTaskEnv,
    stacked_positions,
)

SPREAD_REWARDS = ("cover", "distance")


@dataclass(frozen=True)
class SpreadConfig:
    """Options of ``make_env("spread", ...)``."""

    n_agents: int = 3
    #: Number of landmarks M (None: M = n_agents).
    n_landmarks: int | None = None
    max_steps: int = 100
    #: "cover": r_i = #covered landmarks - collision_penalty * #collisions of agent i (paper);
    #: "distance": r_i = -sum_l min_j |p_j - l| - collision_penalty * #collisions of i (MPE).
    reward: str = "cover"
    #: A landmark is covered when some agent's centre is closer than d_cov to it.
    d_cov: float = 0.1
    #: Two agents collide when their distance is below d_coll (None: sum of their sizes).
    d_coll: float | None = None
    collision_penalty: float = 1.0
    agent_size: float = 0.15
    landmark_size: float = 0.05
    #: Force per unit action (MPE's default sensitivity 5.0).
    accel: float = 5.0
    #: Max speed (None: unlimited, as in MPE).
    max_speed: float | None = None
    substeps: int = 1
    #: "batched": VMAS's World.step as a few batched tensor ops (cptmarl.envs.sphere_physics:
    #: the same numbers, faster; benchmarks/results/envs.md); "vmas": VMAS's own step.
    physics: str = "batched"

    def __post_init__(self) -> None:
        require_int("n_agents", self.n_agents, 1)
        if self.n_landmarks is not None:
            require_int("n_landmarks", self.n_landmarks, 1)
        require_int("max_steps", self.max_steps, 1)
        require_int("substeps", self.substeps, 1)
        require_choice("physics", self.physics, PHYSICS)
        require_choice("reward", self.reward, SPREAD_REWARDS)
        require_float("d_cov", self.d_cov, 0.0)
        if self.d_coll is not None:
            require_float("d_coll", self.d_coll, 0.0, strict=False)
        require_float("collision_penalty", self.collision_penalty, 0.0, strict=False)
        require_float("agent_size", self.agent_size, 0.0)
        require_float("landmark_size", self.landmark_size, 0.0)
        require_float("accel", self.accel, 0.0)
        if self.max_speed is not None:
            require_float("max_speed", self.max_speed, 0.0)

    @property
    def num_landmarks(self) -> int:
        return self.n_agents if self.n_landmarks is None else self.n_landmarks

    @property
    def collision_distance(self) -> float:
        return 2 * self.agent_size if self.d_coll is None else float(self.d_coll)


class SpreadScenario(SeededScenario):
    """Cooperative navigation (MPE ``simple_spread``): N agents should cover M landmarks."""

    config_cls = SpreadConfig
    _pair_index: tuple[torch.Tensor, ...] | None = None

    def _build(self, world: World) -> None:
        c: SpreadConfig = self.config
        for i in range(c.n_agents):
            world.add_agent(
                Agent(
                    name=f"agent_{i}",
                    collide=True,
                    shape=Sphere(radius=c.agent_size),
                    u_multiplier=c.accel,
                    max_speed=c.max_speed,
                    color=BLUE,
                )
            )
        for i in range(c.num_landmarks):
            world.add_landmark(
                Landmark(
                    name=f"landmark_{i}",
                    collide=False,
                    shape=Sphere(radius=c.landmark_size),
                    color=LANDMARK,
                )
            )

    def _spawn_ranges(self) -> list[tuple[Any, float]]:
        return [(e, 1.0) for e in self.world.agents + self.world.landmarks]

    def rewards_and_metrics(self) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        c: SpreadConfig = self.config
        M = c.num_landmarks
        pos = stacked_positions(self.world.entities)  # [B, M + N, 2]: landmarks, then agents
        agents = pos[:, M:]
        # agent-to-entity distances, landmarks and agents in one go: [B, N, M + N]
        dist = torch.linalg.vector_norm(agents.unsqueeze(2) - pos.unsqueeze(1), dim=-1)
        nearest = dist[:, :, :M].min(dim=1).values  # [B, M]
        covered = (nearest < c.d_cov).to(torch.float32).sum(dim=1)  # [B]
        coll = (dist[:, :, M:] < c.collision_distance) & self._pairs(agents.device)[2]
        own = coll.to(torch.float32).sum(dim=2)  # [B, N]
        team = covered if c.reward == "cover" else -nearest.sum(dim=1)
        rewards = team.unsqueeze(1) - c.collision_penalty * own
        metrics = {
            "covered_landmarks": covered,
            "collisions": own.sum(dim=1) / 2.0,
            "landmark_distance": nearest.sum(dim=1),
        }
        return rewards, metrics

    def _pairs(self, device: torch.device) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(i [N, 1], j [N, N - 1], other [N, N])``: row i of ``j`` lists the agents other
        than i in order; ``other`` is True off the diagonal. Made once per device."""
        if self._pair_index is None or self._pair_index[0].device != device:
            N = self.config.n_agents
            j = torch.tensor([[j for j in range(N) if j != i] for i in range(N)], dtype=torch.long)
            other = ~torch.eye(N, dtype=torch.bool)
            self._pair_index = tuple(t.to(device) for t in (torch.arange(N).unsqueeze(1), j, other))
        return self._pair_index

    def observation(self, agent: Agent) -> torch.Tensor:
        # MPE order without the (always zero) communication channel
        parts = [agent.state.vel, agent.state.pos]
        parts += [lm.state.pos - agent.state.pos for lm in self.world.landmarks]
        parts += [o.state.pos - agent.state.pos for o in self.world.agents if o is not agent]
        return torch.cat(parts, dim=-1)

    def observations(self) -> list[torch.Tensor]:
        """``observation`` of every agent at once (the same numbers, a few ops per step)."""
        agents = stacked_positions(self.world.agents)  # [B, N, 2]
        vel = torch.stack([a.state.vel for a in self.world.agents], dim=1)
        marks = stacked_positions(self.world.landmarks)  # [B, M, 2]
        to_marks = marks.unsqueeze(1) - agents.unsqueeze(2)  # [B, N, M, 2]
        i, j, _ = self._pairs(agents.device)
        to_others = agents[:, j] - agents[:, i]  # [B, N, N - 1, 2]
        obs = torch.cat([vel, agents, to_marks.flatten(2), to_others.flatten(2)], dim=-1)
        return list(obs.unbind(1))

    def circles(self, env_index: int, pos: dict[str, torch.Tensor] | None = None) -> list[Circle]:
        c: SpreadConfig = self.config
        out = []
        for lm in self.world.landmarks:
            x, y = self._xy(lm, env_index, pos)
            out.append(Circle(x, y, c.d_cov, LANDMARK, alpha=0.35))
            out.append(Circle(x, y, c.landmark_size, GREY))
        for i, a in enumerate(self.world.agents):
            x, y = self._xy(a, env_index, pos)
            out.append(Circle(x, y, a.shape.radius, BLUE, label=str(i), alpha=0.8))
        return out


def make_spread(num_envs: int = 1, device: Any = "cpu", seed: Any = None, **kwargs: Any):
    return VmasTaskEnv(
        SpreadScenario,
        build_config(SpreadConfig, kwargs, "spread"),
        num_envs,
        device,
        seed,
        "spread",
    )
