"""Learning tests: the trained learner against theory (auction) and a baseline (spread).

Margins were measured over more seeds than the tests run (the numbers are in the docstrings);
the tests use the first seeds of those sets, so they test the same runs that were measured.
"""

from __future__ import annotations

import numpy as np
import pytest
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
    14.1 or more). Margin: better than random by at least 8 for every seed. Seeds 0 and 1 of
    those five train here (three cost the suite another 20-30 s).
    """
    env_kwargs = {"max_steps": 25, "reward": "distance"}
    config = load_config(
        dict(
            env="spread",
            env_kwargs=env_kwargs,
            variant="maddpg",
            seeds=[0, 1],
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


#: Margins of the slow theory tests, in bid units (v_max = 100), from the 5-seed preset runs of
#: the theory reproduction (docs/theory-checks/): see each test's docstring.
T2_BR_MARGIN = 1.5
T3_EQ_MARGIN = 2.75


def _theory_distance(run_dir, preset: str):
    """Per learning agent and seed: mean |bid - theory| and mean |bid - Bayes-Nash| over the
    check's value range (the theory curve of the preset's check, see theory_checks)."""
    from cptmarl.reproduction import stats
    from cptmarl.reproduction import theory_checks as tc

    run = stats.load_run(run_dir, name=preset)
    out = {}
    for agent in tc.learners(run):
        values, bids = tc._bids(run, agent)
        if preset.startswith("theory-sym"):
            curve = tc.equilibrium_curve(run, agent, values)
        else:
            curve = tc.best_response_curve(run, agent, values)
        out[agent] = (
            np.abs(bids - curve).mean(1),
            np.abs(bids - tc.bne_curve(run, values)).mean(1),
        )
    return out


def _train_theory(tmp_path, preset: str, seeds: list[int], **changes):
    mapping = {"base": preset, "seeds": seeds, "checkpoint_every": 100, **changes}
    run = train(load_config(mapping), tmp_path / preset, progress=False)
    evaluate(run, episodes=1)
    return run


@pytest.mark.slow
def test_cpt_bidder_learns_its_best_response_not_bayes_nash(tmp_path):
    """T2 with the preset's budget on two of its five seeds (about 4 minutes: marked slow).

    One TK92 bidder (distributional variant, mixture critic, its policy the average of its
    bids over the last 40% of the run) against one Bayes-Nash bidder: the CPT best response
    lies 1.4-6.1 below v/2 on v in [10, 60]. Measured with this config on 20 fresh seeds, 10-29
    (docs/theory-checks/seeds-10-29/tail-average/): mean |bid - BR| 0.39-1.43, none outside.
    Margin: T2's own tolerance, every seed within T2_BR_MARGIN (1.5) of the best response, and
    closer to it than to Bayes-Nash.
    """
    seeds = [0, 1]
    run = _train_theory(tmp_path, "theory-br-cpt", seeds)
    to_br, to_bne = _theory_distance(run, "theory-br-cpt")["bidder_0"]
    assert (to_br <= T2_BR_MARGIN).all(), to_br
    assert (to_bne > to_br).all(), (to_bne, to_br)


@pytest.mark.slow
def test_two_cpt_bidders_learn_the_symmetric_cpt_equilibrium(tmp_path):
    """T3 with the preset's budget on two of its seeds: two TK92 bidders in self-play.

    The symmetric CPT equilibrium lies 1.3-6.7 below v/2 on v in [10, 90]. Measured with this
    config (160 iterations, MLP 128-128, the average of the actors' actions over the second
    half), mean |bid - b(v)| per bidder on seeds 0-4 (the theory reproduction, 2 threads):
    0.86/1.23, 1.85/1.38, 1.15/1.64, 1.37/1.19, 1.49/0.74; with one thread (other float
    rounding) on seeds 5-9: 1.39/1.12, 2.61/1.07, 0.98/1.35, 1.69/1.45, 1.80/1.76, and on
    seeds 10-14: 1.39/0.73, 1.23/1.17, 1.69/2.11, 1.35/1.25, 1.08/0.93. Mean |bid - v/2| was
    4.3-7.4 in every case. This asserts what all fifteen seeds show, both bidders within
    T3_EQ_MARGIN (2.75) of b(v), and that on average they are closer to b(v) than to v/2, on
    seeds 0-1 (about 4 minutes: marked slow).
    """
    seeds = [0, 1]
    run = _train_theory(tmp_path, "theory-sym-cpt", seeds)
    distances = _theory_distance(run, "theory-sym-cpt")
    for agent, (to_eq, _) in distances.items():
        assert (to_eq <= T3_EQ_MARGIN).all(), (agent, to_eq)
    to_eq, to_bne = (np.mean([d[k] for d in distances.values()]) for k in (0, 1))
    assert to_eq < to_bne, (to_eq, to_bne)


@pytest.fixture(scope="module")
def six_bidder_run(tmp_path_factory):
    """``theory-br6-cpt`` on five fresh seeds, 30-34 (about 7 minutes)."""
    return _train_theory(tmp_path_factory.mktemp("br6"), "theory-br6-cpt", [30, 31, 32, 33, 34])


@pytest.mark.slow
def test_no_six_bidder_seed_collapses(six_bidder_run):
    """T2 with six bidders on five fresh seeds (marked slow), issue 43's test.

    Without the critic-only start and the critic-guided action search a seed could collapse to
    a bid of 1.8 at every value, which never wins against five Bayes-Nash bidders (52-55% of
    v_max from the best response; docs/learner.md, "Why single seeds fail"). The checked range
    [65, 90] is where the best response wins with probability >= 5%, so every seed's bid there
    must win with some probability. The least win probability of a seed's bids: at 150
    iterations (the preset now) 0.052-0.076 on seeds 10-29; at 100, 0.060-0.076 on seeds 30-34
    and 0.045-0.123 on seeds 10-29, where seed 21 collapsed after the critic-only start and was
    back by iteration 50 (docs/theory-checks/seeds-10-29/).
    """
    from cptmarl.reproduction import stats
    from cptmarl.reproduction import theory_checks as tc
    from cptmarl.theory.auction import win_probability

    data = stats.load_run(six_bidder_run, name="theory-br6-cpt")
    _, bids = tc._bids(data, "bidder_0")  # [seeds, values]
    wins = win_probability(torch.as_tensor(bids), 5, 5 / 6, 100.0)
    assert (wins.min(dim=1).values > 0.01).all(), wins.min(dim=1).values


@pytest.mark.slow
def test_every_six_bidder_seed_lands(six_bidder_run):
    """Issue 43's target: every seed within T2's per-seed tolerance. Passes since the preset
    trains 150 iterations (it was a strict xfail at 100: seeds 30-34 at 1.21, 2.20, 1.59, 0.92
    and 0.76% of v_max); on seeds 10-29 one seed of 20 misses, by 0.02 (seed 10, 1.52%;
    docs/theory-checks/seeds-10-29, "Six bidders: 150 iterations")."""
    to_br, _ = _theory_distance(six_bidder_run, "theory-br6-cpt")["bidder_0"]
    assert (to_br <= T2_BR_MARGIN).all(), to_br
