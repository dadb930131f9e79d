"""Critic layouts that scale: pooled inputs, one shared network, heterogeneous CPT agents."""

from __future__ import annotations

import copy

import pytest
import torch

from cptmarl.agents.critic_layout import CRITIC_LAYOUTS, CriticLayout
from cptmarl.agents.distributional import atoms_value
from cptmarl.errors import UserError
from cptmarl.training.config import CRITIC_LAYOUTS as CONFIG_LAYOUTS
from cptmarl.training.config import load_config
from cptmarl.training.runner import Trainer

S, B, N, D, A = 2, 5, 4, 3, 2


def _tensors(seed=0):
    g = torch.Generator().manual_seed(seed)
    obs = torch.rand(S, B, N, D, generator=g)
    others = torch.rand(S, B, N, A, generator=g)
    own = torch.rand(S, N, B, A, generator=g)
    return obs, own, others


def test_the_config_offers_the_layouts_the_learner_has():
    assert CONFIG_LAYOUTS == CRITIC_LAYOUTS


def test_pooled_input_is_own_observation_and_action_then_the_others_means():
    obs, own, others = _tensors()
    layout = CriticLayout("pooled", range(N), [D] * N, [A] * N, central=True)
    inp = layout.inputs(obs, own, others)
    assert inp.shape == (S, N, B, 2 * (D + A)) and layout.width == 2 * (D + A)
    for i in range(N):
        rest = [j for j in range(N) if j != i]
        want = torch.cat(
            [obs[:, :, i], own[:, i], obs[:, :, rest].mean(2), others[:, :, rest].mean(2)], -1
        )
        torch.testing.assert_close(inp[:, i], want)


def test_shared_central_input_is_the_joint_one_with_the_own_action_and_an_agent_id():
    obs, own, others = _tensors(1)
    owners = [1, 3]  # e.g. the learners among fixed agents
    layout = CriticLayout("shared", owners, [D] * N, [A] * N, central=True)
    inp = layout.inputs(obs, own[:, owners], others)
    assert layout.groups(S) == S and inp.shape == (S, 2, B, N * (D + A) + N)
    for l, i in enumerate(owners):
        mixed = others.clone()
        mixed[:, :, i] = own[:, i]
        want = torch.cat(
            [obs.flatten(-2), mixed.flatten(-2), torch.eye(N)[i].expand(S, B, N)], dim=-1
        )
        assert torch.equal(inp[:, l], want)


@pytest.mark.parametrize("owners", [list(range(N)), [1, 3]])
@pytest.mark.parametrize("hidden", [(), (16,), (16, 8)])
def test_the_shared_pooled_critic_factors_its_first_layer_to_the_same_values(owners, hidden):
    """The factored first layer (the others' sum taken once per row) gives the values and the
    gradients of the plain input's MLP, to rounding."""
    from cptmarl.agents.networks import StackedMLP

    obs, own, others = _tensors(2)
    layout = CriticLayout("shared_pooled", owners, [D] * N, [A] * N, central=True)
    critic = StackedMLP(S, layout.width, hidden, 3, generators=None)
    own_l = own[:, owners].clone().requires_grad_(True)
    got = layout.values(critic, obs, own_l, others)
    inp = layout.inputs(obs, own_l, others)
    want = critic(inp.reshape(S, -1, layout.width)).view(got.shape)
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)
    g_got = torch.autograd.grad(got.square().sum(), [own_l, *critic.parameters()])
    g_want = torch.autograd.grad(want.square().sum(), [own_l, *critic.parameters()])
    for a, b in zip(g_got, g_want, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("n_agents", [3, 12, 24])
def test_pooled_layouts_grow_quadratically_where_the_paper_critic_grows_cubically(n_agents):
    """First-layer weights over all critics of a seed, Spread's observation size 4N + 2."""
    d = 4 * n_agents + 2
    widths = {
        name: CriticLayout(name, range(n_agents), [d] * n_agents, [5] * n_agents, True)
        for name in CRITIC_LAYOUTS[1:]
    }
    paper = n_agents * n_agents * (d + 5)  # N critics of width N (D + A)
    pooled = n_agents * widths["pooled"].width
    shared_pooled = widths["shared_pooled"].width  # one network, evaluated N times per row
    assert pooled == n_agents * 2 * (d + 5) and shared_pooled == 2 * (d + 5) + n_agents
    assert paper / pooled == pytest.approx(n_agents / 2)


def _spread(layout: str, variant: str, agents, **kw):
    base = dict(
        env="spread",
        env_kwargs={"max_steps": 8, "n_agents": 3},
        variant=variant,
        agents=agents,
        iterations=2,
        num_envs=3,
        steps_per_iteration=8,
        updates_per_iteration=2,
        batch_size=16,
        hidden=[16],
        seeds=[0, 1],
        critic_layout=layout,
        compile=False,
        distribution="quantile",
        n_quantiles=8,
    )
    base.update(kw)
    return load_config(base)


@pytest.mark.parametrize("layout", CRITIC_LAYOUTS)
def test_heterogeneous_cpt_agents_each_value_their_own_profile_in_every_layout(layout):
    """One team of a TK92 agent, a neutral one and a loss-averse one: the actor objective of
    each is its own profile applied to its critic's atoms, also where the critic is shared."""
    agents = [
        "tk92",
        "neutral",
        {"alpha": 0.9, "beta": 0.9, "lam": 3.0, "gamma": 0.6, "delta": 0.7},
    ]
    t = Trainer(_spread(layout, "distributional", agents))
    t.run_iteration()
    learner = t.setup.learner
    batch = t.buffer.sample(16, t.replay_gens)
    actor_before = copy.deepcopy(learner.actor)
    out = learner.update(batch)
    obs, actions = batch.obs.transpose(1, 2), batch.actions.transpose(1, 2)
    with torch.no_grad():
        mu = learner._policy(actor_before, obs)
        atoms, _ = learner._dist(learner.critic, obs, mu, actions)  # the stepped critic
        want = atoms_value(atoms, learner.profiles.params, learner.profiles.is_cpt)
        if learner.spec.cpt_outcome == "episode":
            gain = batch.gain.transpose(1, 2)
            want = atoms_value(
                atoms,
                learner.profiles.params,
                learner.profiles.is_cpt,
                gain,
                batch.gain_discount.unsqueeze(1),
            )
    torch.testing.assert_close(out["phi"], want.mean(-1))
    # the profiles tell the agents apart: TK92's value is not the neutral mean of its atoms
    assert not torch.allclose(want[:, 0], atoms[:, 0].mean(-1))
    assert torch.allclose(want[:, 1], atoms[:, 1].mean(-1))


@pytest.mark.parametrize("variant", ["maddpg", "cpt", "observability", "dynamic"])
@pytest.mark.parametrize("layout", CRITIC_LAYOUTS[1:])
def test_every_variant_trains_in_every_layout(variant, layout):
    t = Trainer(_spread(layout, variant, ["tk92", "neutral", "tk92"]))
    for _ in range(2):
        rows = t.run_iteration()
    assert all(torch.isfinite(torch.tensor(r["loss/critic/agent_0"])) for r in rows)
    n_nets = S if layout.startswith("shared") else S * 3
    assert t.setup.learner.critic.weights[0].shape[0] == n_nets


def test_a_shared_critic_tells_agents_apart_by_their_id():
    t = Trainer(_spread("shared_pooled", "maddpg", "neutral"))
    t.run_iteration()
    learner, batch = t.setup.learner, t.buffer.sample(16, t.replay_gens)
    same = batch.obs[:, :, :1].expand_as(batch.obs).contiguous()  # every agent sees agent 0's
    acts = batch.actions[:, :, :1].expand_as(batch.actions).contiguous()
    q = learner.layout.values(learner.critic, same, acts.transpose(1, 2), acts)
    assert not torch.allclose(q[:, 0], q[:, 1])  # same inputs, other id, other value


def test_layouts_that_pool_or_share_refuse_agents_of_different_sizes():
    config = load_config(
        dict(env="tag", variant="maddpg", critic_layout="pooled", iterations=1, num_envs=2)
    )
    with pytest.raises(UserError, match="critic_layout pooled needs agents of equal"):
        Trainer(config)


def test_an_unknown_layout_is_a_one_line_error():
    with pytest.raises(UserError, match="critic_layout must be one of default, pooled, shared"):
        _spread("attention", "maddpg", "neutral")
