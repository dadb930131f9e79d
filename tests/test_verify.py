"""cptmarl verify: grid, exact and learned ε, against numbers computed independently."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from cptmarl.cpt import CPTParams
from cptmarl.envs import make_env
from cptmarl.envs.auction import bid_to_action
from cptmarl.errors import UserError
from cptmarl.verify import exact_auction_epsilon, grid_epsilon, read_epsilon
from cptmarl.verify.run import EPSILON_COLUMNS, parse_judge, verify_run

TK92 = CPTParams.tk92()


def _bne_joint(n_bidders: int, v_max: float = 100.0):
    slope = (n_bidders - 1) / n_bidders

    def joint(obs):
        return torch.stack([bid_to_action(slope * v_max * o, v_max) for o in obs]).unsqueeze(0)

    return joint


@pytest.mark.parametrize(
    ("n_bidders", "params", "expected"),
    [(2, TK92, 2.37), (2, TK92.replace(ref=10.0), 3.08), (6, TK92, 0.36)],
)
def test_exact_loss_of_bne_bid_for_tk92_bidder(n_bidders, params, expected):
    # DESIGN.md §6: a TK92 bidder playing Bayes-Nash against Bayes-Nash rivals loses 2.37 CE
    # units ex ante (N=2), 3.08 with reference point 10, 0.36 with N=6 (computed by hand).
    env = make_env("auction", 1, n_bidders=n_bidders)
    grid = env.verify_grid(0, n_obs=200)
    slope = (n_bidders - 1) / n_bidders
    r = exact_auction_epsilon(grid, slope * grid.obs_values, params, n_bidders - 1, slope, 100.0)
    assert round(r.epsilon_ce, 2) == expected
    # the neutral judge: Bayes-Nash is its exact best response
    neutral = CPTParams.risk_neutral()
    r0 = exact_auction_epsilon(grid, slope * grid.obs_values, neutral, n_bidders - 1, slope, 100.0)
    assert abs(r0.epsilon) < 1e-9


def _grid_case(n_bidders, params, n_obs=25, samples=800, n_actions=101):
    env = make_env("auction", n_obs * samples, n_bidders=n_bidders)
    grid = env.verify_grid(0, n_obs=n_obs, n_actions=n_actions)
    [r] = grid_epsilon(env, grid, _bne_joint(n_bidders), 0, [params], samples, (1, 2))
    return grid, r


def test_grid_neutral_bidder_at_bayes_nash_is_not_exploitable():
    # bnelearn's calibration: Bayes-Nash bidders have utility loss ~0 (mean below 0.02 of a
    # U[0, 1] value scale); here v_max = 100, and the estimate's CI must hold 0 or lie near it.
    _, r = _grid_case(2, CPTParams.risk_neutral())
    assert abs(r.epsilon) < 0.5
    assert r.ci[0] < 0.05 and r.ci[1] > -0.5
    assert r.epsilon_in_sample >= r.epsilon  # the winner's curse inflates the in-sample figure


def test_grid_agrees_with_exact_for_tk92_judge_of_bne_bid():
    grid, r = _grid_case(2, TK92)
    exact = exact_auction_epsilon(grid, 0.5 * grid.obs_values, TK92, 1, 0.5, 100.0)
    lo, hi = r.ci_ce
    # the grid (step 1 in the bid) can only miss the exact optimum by a little from below
    assert lo - 0.1 <= exact.epsilon_ce <= hi + 0.02, (r.ci_ce, exact.epsilon_ce)
    assert 2.0 < r.epsilon_ce < 2.7
    # the best grid bid jumps to the sure win (50, the rival's top bid) at high values
    assert float(r.best_action[-1]) == pytest.approx(50.0, abs=1.0)


def test_grid_common_random_numbers_are_reproducible():
    _, a = _grid_case(2, TK92, n_obs=5, samples=300)
    _, b = _grid_case(2, TK92, n_obs=5, samples=300)
    assert a.epsilon == b.epsilon and a.ci == b.ci


def test_parse_judge():
    assert parse_judge(None) is None
    label, p = parse_judge("tk92")
    assert label == "tk92" and p.gamma == pytest.approx(0.61)
    _, p = parse_judge("{alpha: 0.5, beta: 0.5, lam: 1.5, gamma: 0.7, delta: 0.7, ref: -1e1}")
    assert p.alpha == 0.5 and p.ref == -10.0
    _, p = parse_judge("neutral")
    assert p.weighting == "identity"
    with pytest.raises(UserError, match="unknown risk profile"):
        parse_judge("tk93")
    with pytest.raises(UserError, match="gamma"):
        parse_judge("{alpha: 0.5, beta: 0.5, lam: 1.5, gamma: 0.1, delta: 0.7}")
    with pytest.raises(UserError, match="not a profile"):
        parse_judge("{alpha: [")


@pytest.fixture(scope="module")
def tiny_auction_run(tmp_path_factory) -> Path:
    """A TK92 bidder against a Bayes-Nash bidder, 2 iterations, 2 seeds (untrained: its ε is
    large, which the exact method knows)."""
    from cptmarl.training.config import load_config
    from cptmarl.training.runner import train

    out = tmp_path_factory.mktemp("verify") / "br"
    config = load_config(
        "theory-br-cpt",
        overrides={
            "iterations": 2,
            "updates_per_iteration": 5,
            "num_envs": 16,
            "compile": False,
            "seeds": [0, 1],
            "hidden": [32, 32],
            "threads": 1,
        },
    )
    train(config, out, progress=False)
    return out


def test_verify_run_writes_epsilon_table(tiny_auction_run):
    out = tiny_auction_run / "verify"
    summary = verify_run(tiny_auction_run, threads=1, samples=200, n_obs=20, n_actions=51)
    rows = list(csv.DictReader((out / "epsilon.csv").open()))
    assert list(rows[0]) == list(EPSILON_COLUMNS)
    assert {(r["seed"], r["method"]) for r in rows} == {
        ("0", "grid"),
        ("0", "exact"),
        ("1", "grid"),
        ("1", "exact"),
    }
    assert summary["agents"] == ["bidder_0"]  # the bne rival follows a rule: not judged
    for seed in ("0", "1"):
        grid = next(r for r in rows if r["seed"] == seed and r["method"] == "grid")
        exact = next(r for r in rows if r["seed"] == seed and r["method"] == "exact")
        assert float(grid["ci_low"]) <= float(grid["epsilon"]) <= float(grid["ci_high"])
        assert float(exact["epsilon"]) >= 0.0
        # an untrained bidder is far from its best response, and both methods see it
        assert float(exact["epsilon_ce"]) > 1.0
        assert float(grid["epsilon_ce"]) == pytest.approx(float(exact["epsilon_ce"]), rel=0.25)
    # read back for scripts: per agent, one row per seed, numbers as numbers
    table = read_epsilon(tiny_auction_run, method="exact")
    assert list(table) == ["bidder_0"] and [r["seed"] for r in table["bidder_0"]] == [0, 1]
    wanted = [float(r["epsilon_ce"]) for r in rows if r["method"] == "exact"]
    assert [r["epsilon_ce"] for r in table["bidder_0"]] == wanted
    assert table["bidder_0"][0]["method"] == "exact" and read_epsilon(out) == {}
    assert (out / "report.md").read_text().startswith("# cptmarl verify")
    assert (out / "epsilon.png").stat().st_size > 1000
    assert (out / "by_observation.csv").is_file()
    # the run folder itself is untouched but for verify/
    assert not list(tiny_auction_run.glob(".verify*"))
    # a verify killed mid-run left its staging folder: the next one removes it
    dead = tiny_auction_run / ".verify.tmp-999999999"
    (dead / "runs").mkdir(parents=True)
    verify_run(tiny_auction_run, threads=1, method="exact", n_obs=5)
    assert not dead.exists() and (out / "epsilon.csv").is_file()


def test_verify_bad_input(tiny_auction_run, tmp_path):
    with pytest.raises(UserError, match="out of range; this run's agents are 0..1"):
        verify_run(tiny_auction_run, threads=1, agents=[2], samples=20, n_obs=2)
    with pytest.raises(UserError, match="not a run directory"):
        verify_run(tmp_path)
    unfinished = tmp_path / "unfinished"
    (unfinished / "checkpoints").mkdir(parents=True)
    (unfinished / "config.yaml").write_text((tiny_auction_run / "config.yaml").read_text())
    with pytest.raises(UserError, match="is not finished"):
        verify_run(unfinished)
    (unfinished / "checkpoints").rmdir()
    with pytest.raises(UserError, match="keeps no checkpoints"):
        verify_run(unfinished)
    with pytest.raises(UserError, match="--method exact: no closed form"):
        verify_run(
            tiny_auction_run, threads=1, agents=[1], judge="tk92", method="exact", samples=20
        )
    with pytest.raises(UserError, match=r"--samples must be an integer in \[10, 1000000\]"):
        verify_run(tiny_auction_run, threads=1, samples=3)


def test_grid_refused_for_sequential_env():
    from cptmarl.verify.run import _choose_methods

    env = make_env("casino", 1)
    with pytest.raises(UserError, match="is not one-shot"):
        _choose_methods("grid", env, exact_ok=False)
    assert _choose_methods("auto", env, exact_ok=False) == ["learned"]


def test_verify_judges_fixed_rival_as_tk92(tiny_auction_run, tmp_path):
    # --as: the Bayes-Nash rival judged by TK92 (it faces the untrained bidder, so only the
    # grid knows its best response)
    summary = verify_run(
        tiny_auction_run,
        agents=[1],
        judge="tk92",
        samples=200,
        n_obs=10,
        n_actions=51,
        out=tmp_path / "v",
    )
    assert {r["method"] for r in summary["rows"]} == {"grid"}
    assert all(r["judge"] == "tk92" and r["objective"] == "cpt" for r in summary["rows"])


def test_learned_best_response_pipeline(tiny_auction_run, tmp_path):
    """The learned method end to end on the tiny run: it trains the best responses against the
    frozen rival and scores them on held-out episodes. Its ε is a lower bound: at most the exact
    ε (plus the CI's noise)."""
    summary = verify_run(
        tiny_auction_run,
        method="learned",
        learned_iterations=2,
        learned_seeds=1,
        out=tmp_path / "v",
    )
    exact = verify_run(tiny_auction_run, threads=1, method="exact", out=tmp_path / "e")
    for r, e in zip(summary["rows"], exact["rows"], strict=True):
        assert r["method"] == "learned" and r["n_samples"] == 1000
        assert r["ci_low"] <= r["epsilon"] <= r["ci_high"]
        assert r["ci_low"] <= e["epsilon"] + 0.5


def test_learned_best_responses_on_ray_match_the_local_ones(tiny_auction_run, tmp_path):
    """``--backend ray``: each agent's best responses as a Ray Tune trial give the same ε as
    training them here (same seeds, same threads), and Tune's files do not stay in the run."""
    pytest.importorskip("ray")
    os.environ.setdefault("TUNE_DISABLE_AUTO_CALLBACK_LOGGERS", "1")
    from cptmarl.sweeps.ray_backend import executor_for

    options = dict(method="learned", learned_iterations=1, learned_seeds=1, threads=1)
    here = verify_run(tiny_auction_run, out=tmp_path / "here", **options)
    executor = executor_for("ray", None, tmp_path / "tune")
    on_ray = verify_run(tiny_auction_run, out=tmp_path / "ray", executor=executor, **options)
    for a, b in zip(here["rows"], on_ray["rows"], strict=True):
        assert (a["seed"], a["agent"], a["epsilon"]) == (b["seed"], b["agent"], b["epsilon"])
    assert not list(tiny_auction_run.glob(".verify*"))
    with pytest.raises(UserError, match="--address needs --backend ray"):
        executor_for("local", "10.0.0.1:6379", tmp_path / "tune")


def test_cli_verify_one_line_errors(tiny_auction_run, capsys):
    from cptmarl.cli import main

    bad = subprocess.run(
        [sys.executable, "-m", "cptmarl.cli", "verify", str(tiny_auction_run), "--agents", "7"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2
    assert bad.stderr.strip().count("\n") == 0 and "--agents 7 is out of range" in bad.stderr
    run = str(tiny_auction_run)
    assert main(["verify", run, "--as", "{alpha: -1, beta: 1, lam: 1, gamma: 1, delta: 1}"]) == 2
    err = capsys.readouterr().err
    assert "alpha" in err and err.count("\n") == 1
    assert main(["verify", run, "--samples", "1e0"]) == 2
    assert "--samples must be an integer in [10, 1000000]" in capsys.readouterr().err
    assert main(["verify", run, "--threads", "0"]) == 2
    assert "--threads must be an integer in [1, 256]" in capsys.readouterr().err


def test_learned_best_responses_face_the_run_and_warm_start_from_it(tiny_auction_run):
    """The best-response run: agent 0 learns with the judge's profile, the warm-started seed of
    each run seed starts from that seed's actor (same bids), the fresh ones do not."""
    from cptmarl.training.evaluate import load_trained
    from cptmarl.training.io import latest_policy, load_checkpoint
    from cptmarl.training.trainer import Trainer
    from cptmarl.verify.learned import _warm_start, best_response_config

    config, setup, _ = load_trained(tiny_auction_run)
    br_config, faces = best_response_config(tiny_auction_run, config, 0, TK92, 1, fresh=2)
    assert faces == [0, 0, 0, 1, 1, 1] and br_config.variant == "distributional"
    assert br_config.agents[1] == {"policy": "bne"}
    trainer = Trainer(br_config)
    run_policy = load_checkpoint(latest_policy(tiny_auction_run), "cpu")
    _warm_start(trainer.setup.learner, run_policy, 0, [2, 5], faces, [0, 1])
    obs = torch.linspace(0, 1, 11).view(1, 1, 11, 1)
    with torch.no_grad():
        br = trainer.setup.learner.act(obs.expand(6, 2, 11, 1), 0.0)[:, 0, :, 0]
        run = setup.learner.act(obs.expand(2, 2, 11, 1), 0.0)[:, 0, :, 0]
    torch.testing.assert_close(br[2], run[0])
    torch.testing.assert_close(br[5], run[1])
    assert not torch.allclose(br[0], run[0])


def test_committed_run_without_checkpoints_is_verified_from_its_bids(tiny_auction_run, tmp_path):
    """A committed reproduction keeps config, agents.json and eval/ but no checkpoints: verify
    reads the policy from eval/bids.csv, and gets the checkpoint's exact ε up to the linear
    interpolation between integer values; a whole folder of such runs gives one table."""
    import shutil

    from cptmarl.training.evaluate import evaluate
    from cptmarl.verify import verify_reproduction

    evaluate(tiny_auction_run, episodes=2)
    kept = tmp_path / "repro" / "runs" / "br"
    kept.mkdir(parents=True)
    for name in ("config.yaml", "agents.json", "metrics.csv"):
        shutil.copy(tiny_auction_run / name, kept / name)
    shutil.copytree(tiny_auction_run / "eval", kept / "eval")
    from_ckpt = verify_run(tiny_auction_run, threads=1, method="exact", out=tmp_path / "a")
    from_table = verify_run(kept, threads=1, method="exact", out=tmp_path / "b")
    assert from_table["policy_source"].startswith("eval/bids.csv")
    for a, b in zip(from_ckpt["rows"], from_table["rows"], strict=True):
        assert b["epsilon_ce"] == pytest.approx(a["epsilon_ce"], abs=0.05)
    with pytest.raises(UserError, match="keeps no checkpoints"):
        verify_run(kept, threads=1, method="learned")
    result = verify_reproduction(tmp_path / "repro", threads=1, method="exact", out=tmp_path / "r")
    assert {r["run"] for r in result["rows"]} == {"br"} and not result["skipped"]
    text = (tmp_path / "r" / "report.md").read_text()
    assert "| br | bidder_0 | exact | 2 |" in text
    assert (tmp_path / "r" / "runs" / "br" / "epsilon.csv").is_file()
    with pytest.raises(UserError, match="not a reproduction folder"):
        verify_reproduction(tmp_path / "a")


# ----------------------------------------------------------------------------- the casino
CASINO_RULES = {"rounds": 2, "p_win": 0.48, "odds": 1.0, "stake": 10.0}
CASINO_GAINS = torch.arange(-40.0, 41.0, 5.0, dtype=torch.float64)


def test_casino_deviation_gain_of_a_neutral_agent_is_a_rounds_expected_loss():
    from cptmarl.verify import exact_casino_epsilon

    neutral = CPTParams.risk_neutral()
    always = torch.ones(2, len(CASINO_GAINS))
    e = exact_casino_epsilon(always, CASINO_GAINS, neutral, **CASINO_RULES)
    # at every state, not betting this round saves 10 * (0.52 - 0.48) in expectation
    assert torch.allclose(e.by_obs_epsilon, torch.full((2 * 17,), 0.4, dtype=torch.float64))
    assert (e.best_action == 0).all()
    never = exact_casino_epsilon(0 * always, CASINO_GAINS, neutral, **CASINO_RULES)
    assert never.epsilon == 0.0 and never.epsilon_ce == 0.0


def test_the_sophisticated_policy_has_no_deviation_gain_and_never_betting_has_one():
    from cptmarl.theory.casino import casino_sophisticated_policy
    from cptmarl.verify import exact_casino_epsilon

    tk92 = CPTParams(alpha=0.88, beta=0.88, lam=2.25, gamma=0.61, delta=0.69)
    star = casino_sophisticated_policy(tk92, CASINO_GAINS.tolist(), **CASINO_RULES).theta
    e = exact_casino_epsilon(star, CASINO_GAINS, tk92, **CASINO_RULES)
    # 0 up to the later selves' interpolation between the table's gains (steps of 5)
    assert e.by_obs_epsilon.max() < 2e-3 and e.epsilon < 2e-4
    # a TK92 self in losses gains by betting (break-even effect); never betting is exploitable
    never = exact_casino_epsilon(0 * star, CASINO_GAINS, tk92, **CASINO_RULES)
    assert never.epsilon > 100 * e.epsilon
    losses = never.by_obs_epsilon.view(2, -1)[1, CASINO_GAINS < 0]
    assert (losses > 0).all()


def test_verify_casino_run_by_exact_from_checkpoint_and_from_its_table(tmp_path):
    import shutil

    from cptmarl.training.config import load_config
    from cptmarl.training.evaluate import evaluate
    from cptmarl.training.runner import train

    run = tmp_path / "casino"
    overrides = {"iterations": 2, "updates_per_iteration": 3, "num_envs": 8, "seeds": [0, 1]}
    config = load_config("theory-casino-cpt", overrides={**overrides, "compile": False})
    train(config, run, progress=False)
    evaluate(run, episodes=1)
    summary = verify_run(run, method="exact", threads=1)
    eps = [r["epsilon"] for r in summary["rows"]]
    assert [r["method"] for r in summary["rows"]] == ["exact", "exact"] and min(eps) > 0
    kept = tmp_path / "kept"  # a committed run: no checkpoints, its eval/policy.csv
    shutil.copytree(run, kept, ignore=shutil.ignore_patterns("checkpoints", "verify"))
    again = verify_run(kept, threads=1)  # auto: exact only (learned needs the actors)
    assert [r["epsilon"] for r in again["rows"]] == pytest.approx(eps, abs=1e-5)
    with pytest.raises(UserError, match="learned method needs the actors"):
        verify_run(kept, method="learned")


@pytest.mark.parametrize(
    "judge",
    [
        TK92,
        CPTParams(0.95, 1.13, 2.25, 0.43, 0.45, weighting="llo", elevation_gain=1.07),
        CPTParams(0.9, 0.9, 2.0, 0.7, 0.8, weighting="prelec2", elevation_loss=0.8),
        CPTParams.risk_neutral(),
    ],
)
def test_learned_best_responses_train_with_the_judges_own_profile(judge):
    """The best responder's config entry gives back the judge, elevations included (a fitted
    population's llo types are judged by their own weighting)."""
    from cptmarl.training.agent_profiles import parse_agent
    from cptmarl.verify.learned import _profile_entry

    risk = parse_agent(_profile_entry(judge), "agents[0]")
    if judge.weighting == "identity":
        assert risk.params is None  # judged by the mean
    else:
        assert risk.params == judge
