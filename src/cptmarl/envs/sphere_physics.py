"""VMAS's ``World.step`` for worlds of spheres, as a handful of batched tensor ops.

VMAS steps a world entity by entity and pair by pair in Python: for Simple Spread with 3 agents
that is about a hundred small tensor ops per step, a quarter of a rollout's time at 10 copies.
``SpherePhysics`` does the same arithmetic on stacked ``[B, K, 2]`` positions and velocities
(``K`` entities): action forces, the soft contact forces of every colliding pair, drag, the
velocity update, the speed limit and the position update, for each substep.

It applies only to the worlds our scenarios build (``unsupported`` says why another one is
not): sphere entities, no joints, friction, gravity, action noise, action scripts or world bounds,
holonomic agents whose force is their action. Each force is VMAS's elementwise arithmetic in
VMAS's order, and an agent's contact forces are added in VMAS's order of pairs, so the results
are VMAS's bit for bit: ``tests/test_sphere_physics.py`` checks whole episodes with contacts
against ``World.step``. The entities' ``state.pos``/``state.vel`` stay the source of
truth, so resets, observations and rendering are unchanged. Not written: rotations (never
integrated) and the agents' ``action.u`` and ``state.force``, which no scenario of ours reads.
"""

from __future__ import annotations

import math

import torch
from vmas.simulator.core import Agent, Sphere, World
from vmas.simulator.dynamics.holonomic import Holonomic
from vmas.simulator.scenario import BaseScenario


def unsupported(world: World, scenario: BaseScenario) -> str | None:
    """Why ``SpherePhysics`` cannot step ``world`` exactly as VMAS would; None if it can."""
    if world._joints:
        return "the world has joints"
    if world._linear_friction or world._angular_friction:
        return "the world has friction"
    if bool((world._gravity != 0).any()):
        return "the world has gravity"
    if world._x_semidim is not None or world._y_semidim is not None:
        return "the world has bounds"
    if world.dim_c:
        return "the world has a communication channel"
    if type(scenario).process_action is not BaseScenario.process_action:
        return "the scenario processes actions itself"
    K, N = len(world.entities), len(world.agents)
    if [e.movable for e in world.entities] != [False] * (K - N) + [True] * N:
        return "its movable entities are not exactly its agents"
    for e in world.entities:
        if not isinstance(e.shape, Sphere):
            return f"{e.name} is not a sphere"
        if e.gravity is not None or e.linear_friction is not None:
            return f"{e.name} has its own gravity or friction"
        if e.v_range is not None:
            return f"{e.name} has a velocity range"
        if isinstance(e, Agent):
            if not isinstance(e.dynamics, Holonomic) or e.action_script is not None:
                return f"{e.name} is not a plain holonomic agent"
            if e.u_noise or e.max_f is not None or e.f_range is not None:
                return f"{e.name} has action noise or force limits"
    return None


class SpherePhysics:
    """One ``World.step`` of a supported world (see ``unsupported``), batched over entities.

    Entity ``k`` is ``world.entities[k]`` (VMAS's order: landmarks, then agents); the agents are
    the movable entities, the last ``N``; an agent's ``P`` contact partners are the entities it
    may collide with (a pair too far apart gets exactly zero force, as VMAS's per-step proximity
    test would give).
    """

    def __init__(self, world: World) -> None:
        self.entities = list(world.entities)
        self.agents = list(world.agents)
        dev, f32 = world.device, torch.float32
        K, N = len(self.entities), len(self.agents)
        self.first_agent = K - N

        def column(values: list[float]) -> torch.Tensor:  # [N, 1], broadcast over [B, N, 2]
            return torch.tensor(values, dtype=f32, device=dev).view(N, 1)

        drag = [world._drag if a.drag is None else a.drag for a in self.agents]
        self.keep_vel = column([1 - d for d in drag])
        self.mass = column([a.mass for a in self.agents])
        self.max_speed = column(
            [math.inf if a.max_speed is None else a.max_speed for a in self.agents]
        )
        self.limited = any(a.max_speed is not None for a in self.agents)
        # VMAS's collides() without its proximity test; its "one of the two moves" holds, as
        # every agent moves (see unsupported)
        pairs = [
            [a is not b and a.collides(b) and b.collides(a) for b in self.entities]
            for a in self.agents
        ]
        # contact partners: the entities some agent collides with, in entity order (Spread:
        # the agents alone; Tag: obstacles and agents). Only entities from `lo` on are stacked.
        partners = [k for k in range(K) if any(row[k] for row in pairs)]
        self.any_pairs = bool(partners)
        self.partner_rows: slice | torch.Tensor  # rows of the stacked entities
        if not partners:
            self.lo, self.partner_rows = self.first_agent, slice(0, 0)
        elif partners == list(range(partners[0], K)):  # a suffix: a view, no gather
            self.lo = min(partners[0], self.first_agent)
            self.partner_rows = slice(partners[0] - self.lo, None)
        else:
            self.lo, self.partner_rows = 0, torch.tensor(partners, device=dev)
        # float32 radii summed in float32, as VMAS does (torch.tensor(r_a) + torch.tensor(r_b));
        # -inf where a pair does not collide, so that its force is masked off below
        radius = torch.tensor([e.shape.radius for e in self.entities], dtype=f32, device=dev)
        dist_min = radius[self.first_agent :].view(N, 1) + radius[partners].view(1, -1)
        collide = torch.tensor(pairs, device=dev)[:, partners]  # [N, P]
        self.dist_min = torch.where(collide, dist_min, -math.inf)
        self.sub_dt, self.substeps = world._sub_dt, world._substeps
        self.contact_force, self.margin = world._collision_force, world._contact_margin
        self._zero = torch.tensor(0.0, dtype=f32, device=dev)

    def _contact_forces(self, agent_pos: torch.Tensor, partner_pos: torch.Tensor) -> torch.Tensor:
        """Force ``[B, N, P, 2]`` on agent i from its contact with partner j: VMAS's
        ``_get_constraint_forces`` for a repulsive pair, from either side (``-f`` of the pair
        (j, i) is exactly ``f`` of (i, j), since ``delta`` only changes sign)."""
        delta = agent_pos.unsqueeze(2) - partner_pos.unsqueeze(1)  # pos_i - pos_j
        dist = torch.linalg.vector_norm(delta, dim=-1)  # [B, N, P]
        k = self.margin
        penetration = torch.logaddexp(self._zero, (self.dist_min - dist) / k) * k
        force = (
            self.contact_force * delta / torch.where(dist > 0, dist, 1e-8).unsqueeze(-1)
        ) * penetration.unsqueeze(-1)
        on = (dist >= 1e-6) & (dist <= self.dist_min)
        return torch.where(on.unsqueeze(-1), force, 0.0)

    def step(self, actions: torch.Tensor) -> None:
        """Advance the world by one step; ``actions`` ``[B, N, 2]``: the agents' forces (the
        ``action.u`` VMAS would use, already scaled), in ``world.agents`` order."""
        pos = torch.stack([e.state.pos for e in self.entities[self.lo :]], dim=1)  # [B, K - lo, 2]
        vel = torch.stack([a.state.vel for a in self.agents], dim=1)  # [B, N, 2]
        fixed = self.first_agent - self.lo  # the stacked entities before the agents
        agent_pos = pos[:, fixed:]
        for substep in range(self.substeps):
            force = actions
            if self.any_pairs:
                # VMAS adds agent i's pair forces in entity order (a pair that cannot collide
                # adds nothing there, and exactly zero here)
                contact = self._contact_forces(agent_pos, pos[:, self.partner_rows])
                for j in range(contact.shape[2]):
                    force = force + contact[:, :, j]
            if substep == 0:
                vel = vel * self.keep_vel
            vel = vel + (force / self.mass) * self.sub_dt
            if self.limited:
                norm = torch.linalg.vector_norm(vel, dim=-1, keepdim=True)
                vel = torch.where(norm > self.max_speed, (vel / norm) * self.max_speed, vel)
            agent_pos = agent_pos + vel * self.sub_dt
            if substep + 1 < self.substeps:
                pos = torch.cat([pos[:, :fixed], agent_pos], dim=1)
        for i, a in enumerate(self.agents):
            a.state.pos = agent_pos[:, i]
            a.state.vel = vel[:, i]
