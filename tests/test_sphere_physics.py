"""The batched sphere physics (cptmarl.envs.sphere_physics) against VMAS's own World.step:
the same numbers, bit for bit, through whole episodes with contacts and auto-resets."""

from __future__ import annotations

import pytest
import torch
from vmas.simulator.core import Box, Landmark

from cptmarl.envs import make_env
from cptmarl.envs.sphere_physics import unsupported
from cptmarl.errors import UserError

torch.set_num_threads(1)

CASES = [
    ("spread", {}),
    ("spread", {"n_agents": 5, "max_speed": 0.7, "agent_size": 0.25}),
    ("tag", {}),
    ("tag", {"num_predators": 3, "num_prey": 2, "substeps": 3}),
]


def _contacts(env) -> int:
    """Copies in which some agent overlaps another collidable entity (VMAS pushes them apart)."""
    world, hits = env.world, torch.zeros(env.num_envs, dtype=torch.bool)
    for a in world.agents:
        for e in world.entities:
            if e is not a and e.collide:
                dist = torch.linalg.vector_norm(a.state.pos - e.state.pos, dim=-1)
                hits |= dist < a.shape.radius + e.shape.radius
    return int(hits.sum())


@pytest.mark.parametrize("name,kwargs", CASES)
def test_batched_physics_equals_vmas_step_bit_for_bit(name, kwargs):
    E, steps = 16, 250  # past two auto-resets (episodes of 100 steps)
    vmas = make_env(name, E, seed=3, physics="vmas", **kwargs)
    batched = make_env(name, E, seed=3, physics="batched", **kwargs)
    assert vmas.physics is None and batched.physics is not None
    gen = torch.Generator().manual_seed(0)
    contacts = 0
    for _ in range(steps):
        actions = [torch.rand(E, 2, generator=gen) * 2.4 - 1.2 for _ in range(vmas.n_agents)]
        a, b = vmas.step(actions), batched.step(actions)
        for x, y in zip(a[0] + [a[1]], b[0] + [b[1]], strict=True):  # observations, rewards
            assert torch.equal(x, y)
        for ea, eb in zip(vmas.world.entities, batched.world.entities, strict=True):
            assert torch.equal(ea.state.pos, eb.state.pos)
            assert torch.equal(ea.state.vel, eb.state.vel)
        contacts += _contacts(vmas)
    assert contacts > 50  # the contact forces were exercised, not only free flight


def test_worlds_outside_the_batched_subset_keep_vmas_step():
    env = make_env("spread", 2, seed=0)
    assert unsupported(env.world, env.scenario) is None
    env.world._linear_friction = 0.1
    assert unsupported(env.world, env.scenario) == "the world has friction"
    env.world._linear_friction = 0.0
    env.world.add_landmark(Landmark(name="wall", shape=Box(length=1.0, width=0.1)))
    assert unsupported(env.world, env.scenario) == "wall is not a sphere"


def test_physics_option_is_checked():
    with pytest.raises(UserError, match="physics must be one of 'batched', 'vmas', got 'fast'"):
        make_env("tag", 1, seed=0, physics="fast")
