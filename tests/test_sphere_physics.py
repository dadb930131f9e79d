"""The batched sphere physics (cptmarl.envs.sphere_physics) against VMAS's own World.step:
the same numbers, bit for bit, through whole episodes with contacts and auto-resets."""

from __future__ import annotations

import pytest
import torch
from vmas.simulator.core import Box, Landmark

from cptmarl.envs import make_env
from cptmarl.envs.sphere_physics import SpherePhysics, unsupported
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


def _assert_same_episodes(vmas, batched, steps: int = 250) -> None:
    """Step both envs with the same random actions (past two auto-resets at 100 steps per
    episode); observations, rewards, positions and velocities must be equal, bit for bit."""
    E = vmas.num_envs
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


@pytest.mark.parametrize("name,kwargs", CASES)
def test_batched_physics_equals_vmas_step_bit_for_bit(name, kwargs):
    vmas = make_env(name, 16, seed=3, physics="vmas", **kwargs)
    batched = make_env(name, 16, seed=3, physics="batched", **kwargs)
    assert vmas.physics is None and batched.physics is not None
    _assert_same_episodes(vmas, batched)


def test_contact_partners_that_are_not_a_suffix_of_the_entities():
    """Spread's partners are its agents, Tag's every entity (both a view of the stacked
    positions); with one obstacle of three not colliding they are gathered by index."""
    envs = [make_env("tag", 16, seed=3, physics=p, num_obstacles=3) for p in ("vmas", "batched")]
    for env in envs:
        env.world.landmarks[1]._collide = False  # VMAS has no setter
    envs[1].physics = SpherePhysics(envs[1].world)
    assert isinstance(envs[1].physics.partner_rows, torch.Tensor)
    _assert_same_episodes(*envs)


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
