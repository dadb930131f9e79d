"""The casino's exact whole-episode ε for a mean judge, and `--method learned` against it."""

from __future__ import annotations

import math

import pytest
import torch

from cptmarl.verify.exact_casino import (
    actor_exposures,
    episode_epsilon_mean_judge,
    learner_exposure,
)

RULES = {"rounds": 3, "p_win": 0.48, "odds": 1.0, "stake": 10.0}


def _constant(theta: float, seeds: int = 1):
    return lambda t, gains: torch.full((seeds, gains.shape[-1]), theta, dtype=torch.float64)


def _by_recursion(policy, g0: float, rounds, p_win, odds, stake, gamma, best):
    """The same shortfall by plain recursion over the tree, one start gain."""
    edge = p_win * (1 + odds) - 1

    def loss(t: int, g: float) -> float:
        if t == rounds:
            return 0.0
        theta = policy(t, g)
        here = gamma**t * stake * edge * (best - theta)
        win, lose = g + odds * stake * theta, g - stake * theta
        return here + p_win * loss(t + 1, win) + (1 - p_win) * loss(t + 1, lose)

    return loss(0, g0)


def test_a_constant_bet_loses_its_expected_value_every_round():
    always = episode_epsilon_mean_judge(_constant(1.0), (-40.0, 40.0), **RULES)
    assert float(always) == pytest.approx(3 * 10 * 0.04, abs=1e-12)
    never = episode_epsilon_mean_judge(_constant(0.0), (-40.0, 40.0), **RULES)
    assert float(never) == 0.0
    half = episode_epsilon_mean_judge(_constant(0.5), (0.0, 0.0), **RULES, gamma=0.9)
    assert float(half) == pytest.approx(0.5 * 0.4 * (1 + 0.9 + 0.81), abs=1e-12)
    # a favourable bet: the best plan bets everything, never betting falls short
    rules = {**RULES, "p_win": 0.6}
    assert float(episode_epsilon_mean_judge(_constant(0.0), (5.0, 5.0), **rules)) == (
        pytest.approx(3 * 10 * 0.2, abs=1e-12)
    )


def test_a_gain_dependent_policy_matches_a_recursion_over_the_tree():
    """Bets that depend on the gain reached (more after losses): tree against recursion."""

    def policy(t: int, g: float) -> float:
        return min(1.0, max(0.0, 0.3 - g / 50 + 0.1 * t))

    def batched(t, gains):
        return (0.3 - gains / 50 + 0.1 * t).clamp(0.0, 1.0)

    for g0 in (-20.0, 0.0, 17.5):
        for gamma, best in ((1.0, (0.0, 1.0)), (0.95, (0.1, 0.9))):
            tree = episode_epsilon_mean_judge(
                batched, (g0, g0), **RULES, gamma=gamma, exposures=best
            )
            by_hand = _by_recursion(policy, g0, *RULES.values(), gamma, best[0])
            assert float(tree) == pytest.approx(by_hand, abs=1e-12)


def test_the_actors_exposure_range():
    low, high = actor_exposures(2.0)
    assert low == pytest.approx((1 - math.tanh(2.0)) / 2) and low + high == pytest.approx(1.0)
    assert actor_exposures(None) == (0.0, 1.0)
    # a policy on the range's lower edge is the best the actors can do: ε 0 against it
    eps = episode_epsilon_mean_judge(_constant(low), (-40.0, 40.0), **RULES, exposures=(low, high))
    assert abs(float(eps)) < 1e-12


def test_learner_exposure_reads_the_actors_as_the_policy_table_does(tmp_path):
    from cptmarl.training.config import load_config
    from cptmarl.training.evaluate import CASINO_GAINS, casino_policy_rows, load_trained
    from cptmarl.training.runner import train

    run = tmp_path / "casino"
    overrides = {"iterations": 1, "updates_per_iteration": 2, "num_envs": 8, "seeds": [0, 1]}
    train(load_config("theory-casino-neutral", overrides={**overrides, "compile": False}), run)
    _, setup, _ = load_trained(run)
    env = setup.envs[0]
    rows = casino_policy_rows(setup.learner, env, [0, 1], setup.agent_names)
    exposure = learner_exposure(setup.learner, 0, env.config.rounds, env.config.gain_scale)
    gains = torch.tensor(CASINO_GAINS, dtype=torch.float64).unsqueeze(0)
    for t in range(env.config.rounds):
        theta = exposure(t, gains)  # [S, G]
        for s in (0, 1):
            table = [r["theta"] for r in rows if r["seed"] == s and r["round"] == t]
            assert theta[s].tolist() == pytest.approx(table, abs=1e-6)


@pytest.mark.slow
def test_learned_epsilon_finds_the_exact_one_in_the_casino(tmp_path):
    """`--method learned` against the exact whole-episode ε of a mean judge, per seed, on a
    briefly trained neutral casino run. The margin was measured on 10 seeds by
    benchmarks/verify_casino.py: the exact ε lay inside the 95% CI on 8, and at most 0.0006
    outside it (the actors' range is a penalty's, not a wall, and an actor may end just beyond
    it); so 1.5x the CI's half-width plus 0.002."""
    from cptmarl.cpt import CPTParams
    from cptmarl.training.config import load_config
    from cptmarl.training.evaluate import load_trained
    from cptmarl.training.runner import train
    from cptmarl.verify.learned import learned_epsilon

    run = tmp_path / "casino"
    overrides = {"iterations": 2, "seeds": [0, 1, 2], "compile": False, "threads": 1}
    train(load_config("theory-casino-neutral", overrides=overrides), run, progress=False)
    config, setup, _ = load_trained(run)
    rules = setup.envs[0].config
    exposure = learner_exposure(setup.learner, 0, rules.rounds, rules.gain_scale)
    kw = {k: getattr(rules, k) for k in ("rounds", "p_win", "odds", "stake")}
    reach = actor_exposures(config.preact_limit)
    exact = episode_epsilon_mean_judge(exposure, rules.start_gain, **kw, exposures=reach)
    learned = learned_epsilon(
        run, config, 0, CPTParams.risk_neutral(), 30, 2, lambda _: None, episodes=20_000
    )
    for e, r in zip(exact.tolist(), learned, strict=True):
        half = (r.ci[1] - r.ci[0]) / 2
        assert abs(r.epsilon - e) <= 1.5 * half + 0.002, (e, r)
