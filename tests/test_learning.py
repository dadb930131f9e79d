"""Learning tests: the trained learner against theory (auction) and a baseline (spread).

Margins were measured over more seeds than the tests run (the numbers are in the docstrings);
the tests use the first seeds of those sets, so they test the same runs that were measured.
"""

from __future__ import annotations

import torch

from cptmarl.envs import make_env
from cptmarl.envs.auction import bayes_nash_bid
from cptmarl.training.config import load_config
from cptmarl.training.evaluate import bid_function_rows, evaluate
from cptmarl.training.runner import Trainer, train


def test_two_risk_neutral_bidders_learn_the_bayes_nash_bid():
    """Two MADDPG bidders, v ~ U(0, 100): the Bayes-Nash bid is v/2.

    Measured over seeds 0-7 (16 bidders) with this config: the mean |b(v) - v/2| over
    v in [10, 90] was 1.1-3.2 (max 3.2) and the largest single deviation 5.7. Margin: mean
    deviation <= 5 and largest deviation <= 10 (the untrained policy is ~25 off). The small
    buffer keeps the opponents' bids in the replay recent: with a 200k buffer (all history)
    the bidders shade below v/2 (mean deviation -3 to -9 over 5 seeds).
    """
    seeds = [0, 1, 2]
    config = load_config(
        dict(
            env="auction",
            env_kwargs={"n_bidders": 2},
            variant="maddpg",
            seeds=seeds,
            iterations=150,
            num_envs=128,
            steps_per_iteration=1,
            updates_per_iteration=20,
            batch_size=256,
            sigma_start=0.5,
            sigma_end=0.05,
            lr_actor=1e-3,
            buffer_size=5000,
        )
    )
    trainer = Trainer(config)
    for _ in range(config.iterations):
        trainer.run_iteration()
    s = trainer.setup
    rows = bid_function_rows(s.learner, s.envs[0], seeds, s.agent_names)
    for seed in seeds:
        for agent in s.agent_names:
            pts = [
                r
                for r in rows
                if r["seed"] == seed and r["agent"] == agent and 10 <= r["value"] <= 90
            ]
            dev = torch.tensor([r["bid"] - bayes_nash_bid(r["value"], 2) for r in pts])
            assert dev.abs().mean() <= 5.0, (seed, agent, dev.abs().mean())
            assert dev.abs().max() <= 10.0, (seed, agent, dev.abs().max())


def random_policy_return(episodes: int, seed: int, env_kwargs: dict) -> float:
    """Mean team return per agent of uniform random actions in [-1, 1]."""
    env = make_env("spread", episodes, seed=seed, **env_kwargs)
    env.reset(seed=seed)
    g = torch.Generator().manual_seed(seed)
    total = torch.zeros(episodes, env.n_agents)
    for _ in range(env.max_steps):
        actions = [torch.rand(episodes, d, generator=g) * 2 - 1 for d in env.action_dims]
        _, rewards, *_ = env.step(actions)
        total += rewards
    return float(total.mean())


def test_trained_spread_team_beats_a_random_policy(tmp_path):
    """Simple Spread, 3 agents, standard MPE distance reward, 25-step episodes.

    Measured over seeds 0-4 with this config: noise-free trained return per agent -35.2 to
    -38.9 against -52.9 for uniform random actions on the same kind of episodes (a gap of
    14.1 or more). Margin: better than random by at least 8 for every seed.
    """
    env_kwargs = {"max_steps": 25, "reward": "distance"}
    config = load_config(
        dict(
            env="spread",
            env_kwargs=env_kwargs,
            variant="maddpg",
            seeds=[0, 1, 2],
            iterations=60,
            num_envs=16,
            steps_per_iteration=25,
            updates_per_iteration=50,
            batch_size=256,
            sigma_start=0.5,
            sigma_end=0.05,
            lr_actor=1e-3,
        )
    )
    run = train(config, tmp_path / "spread", progress=False)
    summary = evaluate(run, episodes=32)
    random_return = random_policy_return(32, 123, env_kwargs)
    for seed, result in summary["seeds"].items():
        trained = sum(result["return"].values()) / len(result["return"])
        assert trained >= random_return + 8.0, (seed, trained, random_return)
