"""Seed blocks: all seeds' VMAS copies in one world replay exactly what separate envs do."""

import pytest
import torch

from cptmarl.envs import make_env
from cptmarl.errors import UserError
from cptmarl.training.seed_envs import SeedEnvs

S, E = 3, 4


def _random_actions(env, g, n):
    return [torch.rand(n, d, generator=g) * 2 - 1 for d in env.action_dims]


@pytest.mark.parametrize(
    "name, kwargs",
    [("spread", {}), ("spread", {"reward": "distance", "n_agents": 2}), ("tag", {})],
)
def test_seed_blocks_equal_separate_envs_bitwise(name, kwargs):
    """Over 230 steps (two auto-resets at max_steps 100) and a reseeding reset."""
    blocked = make_env(name, S * E, seed=[10, 11, 12], **kwargs)
    separate = [make_env(name, E, seed=10 + k, **kwargs) for k in range(S)]
    assert blocked.seed_blocks == S and blocked.seeds == [10, 11, 12]
    g = torch.Generator().manual_seed(0)
    for t in range(230):
        if t == 150:  # reseed mid-episode
            obs_b = blocked.reset(seed=[5, 6, 7])
            obs_s = [env.reset(seed=5 + k) for k, env in enumerate(separate)]
            for k in range(S):
                for i in range(blocked.n_agents):
                    assert torch.equal(obs_b[i][k * E : (k + 1) * E], obs_s[k][i])
        acts = _random_actions(blocked, g, S * E)
        b = blocked.step(acts)
        for k, env in enumerate(separate):
            rows = slice(k * E, (k + 1) * E)
            s = env.step([a[rows] for a in acts])
            for i in range(blocked.n_agents):
                assert torch.equal(b[0][i][rows], s[0][i])
                assert torch.equal(b[4]["final_obs"][i][rows], s[4]["final_obs"][i])
            assert torch.equal(b[1][rows], s[1]) and torch.equal(b[3][rows], s[3])
            for m, v in s[4]["metrics"].items():
                assert torch.equal(b[4]["metrics"][m][rows], v), m


def test_one_copy_reset_draws_from_its_own_block():
    """vmas' reset_at(int) path: copy 5 is in block 1 and redraws from block 1's generator."""
    blocked = make_env("spread", S * E, seed=[1, 2, 3])
    alone = make_env("spread", E, seed=2)
    blocked.scenario.env_reset_world_at(5)
    alone.scenario.env_reset_world_at(1)
    for a, b in zip(blocked.world.entities, alone.world.entities, strict=True):
        assert torch.equal(a.state.pos[5], b.state.pos[1])


@pytest.mark.parametrize("name", ["spread", "auction"])
def test_seed_envs_batched_and_looped_give_the_same_steps(name):
    seeds = [7, 8, 9]
    fast = SeedEnvs(name, E, "cpu", seeds, {})
    slow = SeedEnvs(name, E, "cpu", seeds, {}, batch_seeds=False)
    assert fast.blocked == (name == "spread") and not slow.blocked
    assert torch.equal(fast.reset(seeds), slow.reset(seeds))
    g = torch.Generator().manual_seed(1)
    A = max(fast.action_dims)
    for _ in range(5):
        actions = torch.rand(S, fast.N, E, A, generator=g) * 2 - 1
        a, b = fast.step(actions), slow.step(actions)
        for x, y in zip(a[:5], b[:5], strict=True):
            assert x.shape == y.shape and torch.equal(x, y)
        assert a.metrics.keys() == b.metrics.keys()
        assert all(torch.equal(a.metrics[k], b.metrics[k]) for k in a.metrics)
    env, copy = fast.copy_of(2)
    assert (env, copy) == ((fast.envs[0], 2 * E) if fast.blocked else (fast.envs[2], 0))


def test_seed_block_errors_are_one_line():
    with pytest.raises(UserError, match="split evenly into 3 seed blocks"):
        make_env("spread", 4, seed=[1, 2, 3])
    env = make_env("spread", 6, seed=[1, 2, 3])
    with pytest.raises(UserError, match="reset needs 3 seeds"):
        env.reset(seed=4)
    with pytest.raises(UserError, match="seed must be an integer"):
        make_env("auction", 6, seed=[1, 2, 3])
