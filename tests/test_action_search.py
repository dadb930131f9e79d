"""Critic-guided action search (cptmarl.agents.action_search): its pieces, and the failure it
exists for, an actor in a region where its critic is flat."""

from __future__ import annotations

import math

import pytest
import torch

from cptmarl.agents.action_search import (
    best_candidate,
    draw_search,
    pull_loss,
    search_candidates,
)
from cptmarl.agents.distributional import DistributionalCPTMADDPG
from cptmarl.agents.maddpg import LearnerSpec
from cptmarl.agents.replay import Batch
from cptmarl.agents.risk import build_profiles
from cptmarl.errors import UserError
from cptmarl.training.agent_profiles import parse_agents
from cptmarl.training.config import build_config


def test_candidates_start_with_the_actors_action_and_stay_in_range():
    gens = [torch.Generator().manual_seed(s) for s in (0, 1)]
    draws = draw_search(gens, rows=5, candidates=7, action_dim=2, device="cpu")
    assert draws.uniform.shape == (2, 5, 4, 2) and draws.normal.shape == (2, 5, 3, 2)
    mu = torch.full((2, 3, 5, 2), 0.99)
    cands = search_candidates(mu, draws, sigma=0.5)
    assert cands.shape == (2, 3, 5, 8, 2)
    assert torch.equal(cands[..., 0, :], mu)
    assert cands.abs().max() <= 1.0
    # each seed's draws come from its own generator
    again = draw_search([torch.Generator().manual_seed(1)], 5, 7, 2, "cpu")
    assert torch.equal(again.uniform[0], draws.uniform[1])


def test_best_candidate_and_the_pull_act_only_where_a_candidate_wins():
    cands = torch.tensor([[[[[0.0], [0.5], [-0.5]], [[0.2], [0.9], [0.1]]]]])  # [1, 1, 2, 3, 1]
    values = torch.tensor([[[[1.0, 3.0, 2.0], [5.0, 4.0, 0.0]]]])  # row 0: candidate 1 wins
    best, gain = best_candidate(cands, values)
    assert best.flatten().tolist() == pytest.approx([0.5, 0.2])
    assert gain.flatten().tolist() == [2.0, 0.0]
    mu = torch.tensor([[[[0.0], [0.2]]]])
    assert pull_loss(mu, best, gain).item() == pytest.approx(0.25 / 2)


def _step_learner(search: int):
    """A one-agent, one-shot problem with a flat region: reward 1 for actions above 0.5 and 0
    below, the actor started at -0.9. A deterministic actor's gradient is 0 there, as for a
    bidder collapsed to a bid that never wins against five Bayes-Nash bidders."""
    spec = LearnerSpec(
        n_seeds=2,
        obs_dims=(1,),
        action_dims=(1,),
        variant="distributional",
        hidden=(32, 32),
        lr_actor=1e-3,
        lr_critic=3e-3,
        distribution="mixture",
        n_atoms=2,
        bootstrap=False,
        action_search=search,
        action_search_rows=16,
    )
    risks = parse_agents("neutral", ["agent_0"])
    profiles = build_profiles(risks, 2, torch.ones(1, 1))
    gens = [torch.Generator().manual_seed(s) for s in (0, 1)]
    learner = DistributionalCPTMADDPG(spec, profiles, gens)
    with torch.no_grad():
        learner.actor.weights[-1].zero_()
        learner.actor.biases[-1].fill_(math.atanh(-0.9))
    return learner


def _batch(gen: torch.Generator, rows: int = 128) -> Batch:
    obs = torch.rand(2, rows, 1, 1, generator=gen)
    actions = torch.rand(2, rows, 1, 1, generator=gen) * 2 - 1  # the whole range was explored
    rewards = (actions[..., 0] > 0.5).float()
    ones = torch.ones(2, rows, dtype=torch.bool)
    return Batch(obs, actions, rewards, obs, ones, ones, rewards)


@pytest.mark.parametrize("search", [0, 8])
def test_an_actor_in_a_flat_region_leaves_it_only_with_the_search(search):
    learner = _step_learner(search)
    data, draws = (
        torch.Generator().manual_seed(0),
        [torch.Generator().manual_seed(s) for s in (0, 1)],
    )
    for _ in range(150):  # the critic learns the step from data over the whole range
        learner.update(_batch(data), train_actor=False)
    for _ in range(150):
        found = draw_search(draws, 16, 8, 1, "cpu") if search else None
        learner.update(_batch(data), search=found)
    obs = torch.rand(2, 1, 64, 1, generator=data)
    actions = learner.act(obs)  # [S, N, B, A]
    if search:
        assert actions.min() > 0.5, actions.min()
    else:
        # it drifts along the fitted critic's small slopes, nowhere near the step
        assert actions.max() < 0.0, actions.max()


def test_bad_search_settings_are_one_line_errors():
    with pytest.raises(UserError, match="action_search must be an integer >= 0"):
        build_config({"action_search": -1})
    with pytest.raises(UserError, match="action_search_sigma must be a number > 0"):
        build_config({"action_search": 4, "action_search_sigma": 0})
    with pytest.raises(UserError, match="action_search_rows must be an integer >= 1"):
        build_config({"action_search": 4, "action_search_rows": 0})
