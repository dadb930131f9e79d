"""Simple Tag and Simple Spread (VMAS scenarios): reward rules on hand-built states,
observations, auto-reset, rendering."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from cptmarl.envs import make_env
from cptmarl.envs.spread import SpreadScenario
from cptmarl.envs.tag import boundary_penalty

torch.set_num_threads(1)


def _place(entity, env, xy):
    pos = torch.tensor(xy, dtype=torch.float32).reshape(1, 2).expand(env.num_envs, 2).clone()
    entity.state.pos = pos
    entity.state.vel = torch.zeros_like(pos)


def _tag_env(**kw):
    env = make_env("tag", 1, seed=0, **kw)
    w = env.world
    for i, lm in enumerate(w.landmarks):  # park obstacles far away
        _place(lm, env, (5.0 + i, 5.0))
    return env, w


# -- Tag ----------------------------------------------------------------------------------------


def test_tag_rewards_a_tag():
    env, w = _tag_env()
    pred, prey = w.agents
    _place(pred, env, (0.0, 0.0))
    _place(prey, env, (0.1, 0.0))  # 0.1 < 0.075 + 0.05
    rew, metrics = env.scenario.rewards_and_metrics()
    assert rew.tolist() == [[10.0, -10.0]]
    assert metrics["tags"].tolist() == [1.0]


def test_tag_no_tag():
    env, w = _tag_env()
    pred, prey = w.agents
    _place(pred, env, (0.0, 0.0))
    _place(prey, env, (0.13, 0.0))  # just beyond 0.125
    rew, metrics = env.scenario.rewards_and_metrics()
    assert rew.tolist() == [[0.0, 0.0]]
    assert metrics["tags"].tolist() == [0.0]


def test_tag_every_predator_is_paid_for_every_tag():
    env, w = _tag_env(num_predators=3, num_prey=2)
    p0, p1, p2, y0, y1 = w.agents
    _place(y0, env, (0.0, 0.0))
    _place(p0, env, (0.1, 0.0))
    _place(p1, env, (-0.1, 0.0))
    _place(y1, env, (0.5, 0.5))
    _place(p2, env, (0.5, 0.6))
    rew, metrics = env.scenario.rewards_and_metrics()
    assert metrics["tags"].tolist() == [3.0]
    assert rew.tolist() == [[30.0, 30.0, 30.0, -20.0, -10.0]]


@pytest.mark.parametrize(
    ("x", "expected"),
    [(0.0, 0.0), (0.85, 0.0), (-0.85, 0.0), (0.95, 0.5), (-0.95, 0.5), (1.2, math.exp(0.4))],
)
def test_boundary_penalty_values(x, expected):
    assert boundary_penalty(torch.tensor([x])).item() == pytest.approx(expected, rel=1e-5)
    assert boundary_penalty(torch.tensor([3.0])).item() == 10.0  # capped


@pytest.mark.parametrize(
    ("xy", "penalty"),
    [((0.85, 0.0), 0.0), ((0.95, -0.85), 0.5), ((1.2, 0.95), math.exp(0.4) + 0.5)],
)
def test_prey_pays_boundary_penalty(xy, penalty):
    env, w = _tag_env()
    pred, prey = w.agents
    _place(pred, env, (-0.5, -0.5))
    _place(prey, env, xy)
    rew, metrics = env.scenario.rewards_and_metrics()
    assert rew[0, 0].item() == 0.0
    assert rew[0, 1].item() == pytest.approx(-penalty, rel=1e-5, abs=1e-6)
    assert metrics["prey_boundary_penalty"][0].item() == pytest.approx(penalty, rel=1e-5)
    env2, w2 = _tag_env(prey_boundary_penalty=False)
    _place(w2.agents[0], env2, (-0.5, -0.5))
    _place(w2.agents[1], env2, xy)
    assert env2.scenario.rewards_and_metrics()[0][0, 1].item() == 0.0


def test_tag_observation_layout():
    env = make_env("tag", 2, seed=1)  # 1 predator, 1 prey, 2 obstacles
    assert env.agent_names == ["predator_0", "prey_0"]
    assert env.obs_dims == [12, 10] and env.action_dims == [2, 2]
    obs, *_ = env.step([torch.ones(2, 2), -torch.ones(2, 2)])
    pred, prey = env.world.agents
    lm = env.world.landmarks
    o = obs[0]
    assert torch.equal(o[:, 0:2], pred.state.vel) and torch.equal(o[:, 2:4], pred.state.pos)
    assert torch.allclose(o[:, 4:6], lm[0].state.pos - pred.state.pos)
    assert torch.allclose(o[:, 8:10], prey.state.pos - pred.state.pos)
    assert torch.equal(o[:, 10:12], prey.state.vel)  # predators see the prey's velocity
    assert torch.allclose(obs[1][:, 8:10], pred.state.pos - prey.state.pos)
    assert make_env("tag", 1, num_predators=3, num_prey=1).obs_dims == [16, 16, 16, 14]  # MPE


def test_tag_prey_is_faster():
    env = make_env("tag", 1, seed=0, num_obstacles=0)
    _place(env.world.agents[0], env, (-0.5, 0.0))
    _place(env.world.agents[1], env, (0.5, 0.0))
    for _ in range(30):
        env.step([torch.tensor([[1.0, 0.0]]), torch.tensor([[1.0, 0.0]])])
    v_pred = env.world.agents[0].state.vel.norm().item()
    v_prey = env.world.agents[1].state.vel.norm().item()
    assert v_pred == pytest.approx(1.0, abs=1e-4) and v_prey == pytest.approx(1.3, abs=1e-4)


# -- Spread -------------------------------------------------------------------------------------


def _spread_env(**kw):
    env = make_env("spread", 1, seed=0, **kw)
    return env, env.world


def test_spread_covered_landmark_and_collision():
    env, w = _spread_env()
    a0, a1, a2 = w.agents
    l0, l1, l2 = w.landmarks
    _place(a0, env, (0.0, 0.0))
    _place(l0, env, (0.05, 0.0))  # covered (0.05 < 0.1)
    _place(l1, env, (-0.7, 0.7))  # not covered
    _place(l2, env, (0.8, 0.8))
    _place(a1, env, (0.8, -0.8))
    _place(a2, env, (0.8, -0.55))  # 0.25 < 0.3 = sum of sizes: a1 and a2 collide
    rew, metrics = env.scenario.rewards_and_metrics()
    assert metrics["covered_landmarks"].tolist() == [1.0]
    assert metrics["collisions"].tolist() == [1.0]
    assert rew.tolist() == [[1.0, 0.0, 0.0]]
    # the standard MPE distance reward on the same state
    env.scenario.config = type(env.config)(reward="distance")
    rew_d, m = env.scenario.rewards_and_metrics()
    agents = [(0.0, 0.0), (0.8, -0.8), (0.8, -0.55)]
    d = sum(min(math.dist(lm, a) for a in agents) for lm in [(0.05, 0.0), (-0.7, 0.7), (0.8, 0.8)])
    assert m["landmark_distance"].item() == pytest.approx(d, rel=1e-5)
    assert rew_d[0].tolist() == pytest.approx([-d, -d - 1, -d - 1], rel=1e-5)


def test_spread_all_covered_no_collision():
    env, w = _spread_env(d_cov=0.2)
    for i, (a, lm) in enumerate(zip(w.agents, w.landmarks, strict=True)):
        _place(a, env, (-0.8 + 0.8 * i, 0.0))
        _place(lm, env, (-0.8 + 0.8 * i + 0.15, 0.0))  # within d_cov=0.2 only
    rew, metrics = env.scenario.rewards_and_metrics()
    assert metrics["covered_landmarks"].tolist() == [3.0]
    assert rew.tolist() == [[3.0, 3.0, 3.0]]


def test_spread_custom_collision_distance_and_landmarks():
    env, w = _spread_env(n_agents=2, n_landmarks=4, d_coll=0.1, collision_penalty=2.0)
    assert env.obs_dims == [4 + 8 + 2, 4 + 8 + 2]
    _place(w.agents[0], env, (0.0, 0.0))
    _place(w.agents[1], env, (0.2, 0.0))  # 0.2 > 0.1: no collision under the custom d_coll
    for i, lm in enumerate(w.landmarks):
        _place(lm, env, (-0.9, -0.9 + 0.3 * i))
    rew, metrics = env.scenario.rewards_and_metrics()
    assert rew.tolist() == [[0.0, 0.0]] and metrics["collisions"].item() == 0.0
    _place(w.agents[1], env, (0.05, 0.0))
    rew, metrics = env.scenario.rewards_and_metrics()
    assert rew.tolist() == [[-2.0, -2.0]] and metrics["collisions"].item() == 1.0


def test_spread_observation_layout():
    env = make_env("spread", 3, seed=2)
    assert env.obs_dims == [14, 14, 14]
    obs = env.reset()
    a0, a1, a2 = env.world.agents
    o = obs[0]
    assert torch.equal(o[:, 2:4], a0.state.pos)
    assert torch.allclose(o[:, 4:6], env.world.landmarks[0].state.pos - a0.state.pos)
    assert torch.allclose(o[:, 10:12], a1.state.pos - a0.state.pos)
    assert torch.allclose(o[:, 12:14], a2.state.pos - a0.state.pos)
    assert (o[:, 0:2] == 0).all()  # at rest after reset


# -- Auto-reset --------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["tag", "spread"])
def test_truncation_and_same_step_auto_reset(name):
    env = make_env(name, 4, seed=3, max_steps=3)
    env.reset()
    acts = [torch.full((4, d), 0.7) for d in env.action_dims]
    for t in range(1, 4):
        obs, rew, term, trunc, info = env.step(acts)
        assert not term.any()
        if t < 3:
            assert not trunc.any()
            assert all(torch.equal(f, o) for f, o in zip(info["final_obs"], obs, strict=True))
    assert trunc.all()
    # final_obs is the moving end state, obs the fresh start (agents at rest)
    assert all((f[:, 0:2] != 0).any() for f in info["final_obs"])
    assert all((o[:, 0:2] == 0).all() for o in obs)
    assert all(torch.equal(o, n) for o, n in zip(obs, env._obs(), strict=True))
    assert env.steps.tolist() == [0, 0, 0, 0]


def test_partial_auto_reset_leaves_other_copies_alone():
    env = make_env("spread", 3, seed=4, max_steps=5)
    env.reset()
    env.steps[1] = 4  # copy 1 ends at the next step, the others do not
    acts = [torch.full((3, 2), 0.5)] * 3
    obs, _, _, trunc, info = env.step(acts)
    assert trunc.tolist() == [False, True, False]
    for f, o in zip(info["final_obs"], obs, strict=True):
        assert torch.equal(f[[0, 2]], o[[0, 2]])
        assert not torch.equal(f[1], o[1])
        assert (o[1, 0:2] == 0).all()
    assert env.steps.tolist() == [1, 0, 1]


# -- Rendering / VMAS compatibility -------------------------------------------------------------


@pytest.mark.parametrize("name", ["tag", "spread"])
def test_render_rgb_and_png(name, tmp_path):
    env = make_env(name, 2, seed=0)
    img = env.render_rgb(env_index=1)
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.shape[0] > 100 and img.std() > 0
    path = env.save_png(tmp_path / "frame.png", env_index=0)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_render_final_frame_after_auto_reset():
    env = make_env("spread", 2, seed=0, max_steps=3)
    with pytest.raises(Exception, match="no episode has finished"):
        env.render_rgb(final=True)
    for _ in range(3):
        env.step([torch.full((2, 2), 1.0)] * 3)
    end = env.render_rgb(env_index=1, final=True)
    start = env.render_rgb(env_index=1)
    assert end.shape == start.shape and not np.array_equal(end, start)
    # the snapshot holds the pre-reset positions: equal to final_obs's own-position entries
    env2 = make_env("spread", 2, seed=0, max_steps=3)
    for _ in range(3):
        *_, info = env2.step([torch.full((2, 2), 1.0)] * 3)
    for i, a in enumerate(env2.world.agents):
        assert torch.equal(env2._final_pos[a.name], info["final_obs"][i][:, 2:4])


def test_scenario_also_runs_under_vmas_environment():
    from vmas import make_env as vmas_make_env

    env = vmas_make_env(SpreadScenario(), num_envs=2, continuous_actions=True, seed=0, n_agents=2)
    obs = env.reset()
    assert len(obs) == 2 and obs[0].shape == (2, 4 + 4 + 2)
    obs, rews, dones, infos = env.step([torch.zeros(2, 2)] * 2)
    assert rews[0].shape == (2,) and "covered_landmarks" in infos[0]
    env.reset_at(1)


@pytest.mark.parametrize("kw", [{}, {"n_agents": 1}, {"n_agents": 4, "n_landmarks": 2}])
def test_spread_batched_observations_equal_per_agent_ones(kw):
    env = make_env("spread", 5, seed=1, **kw)
    env.step([torch.rand(5, 2) * 2 - 1 for _ in env.agents])
    batched = env.scenario.observations()
    for obs, agent in zip(batched, env.agents, strict=True):
        assert torch.equal(obs, env.scenario.observation(agent))
