"""`cptmarl sweep`: the sweep file, metrics, results, and the tiny sweep on local Ray (2 CPUs)."""

from __future__ import annotations

import csv
import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from cptmarl.cli import main
from cptmarl.errors import UserError
from cptmarl.sweeps import metrics as sweep_metrics
from cptmarl.sweeps.report import TrialResult, figures, write_results_csv
from cptmarl.sweeps.spec import load_sweep, parse_sweep
from cptmarl.training.results import Estimate, bootstrap, final_slice

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "examples" / "sweeps" / "tiny.yaml"
BUDGET = {
    "iterations": 2,
    "num_envs": 2,
    "steps_per_iteration": 1,
    "updates_per_iteration": 0,
    "batch_size": 2,
    "buffer_size": 8,
    "hidden": [8],
}


def _spec(grid, metrics=("reward/mean",), base=None, **extra):
    base = base if base is not None else {"base": "auction-cpt", **BUDGET}
    return parse_sweep({"base": base, "grid": grid, "metrics": list(metrics), **extra})


# --------------------------------------------------------------------------- the file
def test_grid_is_the_product_with_per_agent_parameters():
    spec = _spec({"agents[0:3].lam": [1.0, 2.0], "agents[1].gamma": [0.5, 0.7, 0.9]})
    assert len(spec.trials) == 6
    assert spec.keys == ["agents[0:3].lam", "agents[1].gamma"]
    t = next(t for t in spec.trials if t.params == {"agents[0:3].lam": 2.0, "agents[1].gamma": 0.7})
    agents = t.mapping["agents"]
    assert [a["lam"] for a in agents[:3]] == [2.0, 2.0, 2.0]
    assert [a["gamma"] for a in agents[:3]] == [0.61, 0.7, 0.61]
    assert agents[3:] == ["neutral"] * 3
    assert len({t.name for t in spec.trials}) == 6
    assert t.mapping["iterations"] == 2


def test_single_profile_and_preset_name_expand_to_one_mapping_per_agent():
    from cptmarl.cpt import CPTParams

    base = {"env": "auction", "env_kwargs": {"n_bidders": 4}, "agents": "tk92", **BUDGET}
    spec = _spec({"agents[2].lam": [3.0]}, base=base)
    agents = spec.trials[0].mapping["agents"]
    assert len(agents) == 4
    tk = CPTParams.tk92()
    for i, a in enumerate(agents):
        if i == 2:
            assert a["lam"] == 3.0 and a["alpha"] == tk.alpha and a["gamma"] == tk.gamma
        else:
            assert a == "tk92"


def test_random_draws_are_reproducible_and_in_range():
    def draw(seed):
        rand = {
            "trials": 5,
            "seed": seed,
            "params": {"nu": {"uniform": [0.5, 2.0]}, "lr_actor": {"loguniform": [1.0e-5, 1.0e-3]}},
        }
        return _spec({"tau": [0.01, 0.02]}, random=rand)

    a, b, c = draw(0), draw(0), draw(1)
    assert len(a.trials) == 10
    assert [t.params for t in a.trials] == [t.params for t in b.trials]
    assert [t.params for t in a.trials] != [t.params for t in c.trials]
    assert all(0.5 <= t.params["nu"] <= 2.0 for t in a.trials)
    assert all(1.0e-5 <= t.params["lr_actor"] <= 1.0e-3 for t in a.trials)


@pytest.mark.parametrize(
    ("grid", "extra", "needle"),
    [
        ({"learning_rate": [1.0]}, {}, "'learning_rate'"),
        ({}, {}, "grid is empty"),
        ({"nu": []}, {}, "'nu' has an empty list"),
        ({"nu": 0.5}, {}, "'nu': give a list"),
        ({"agents[9].lam": [1.0]}, {}, "selects no agent"),
        ({"agents[4].lam": [1.0]}, {}, "agents[4] is risk-neutral"),
        ({"nu[0]": [1.0]}, {}, "only agents[...] takes an index"),
        ({"nu": [1.0]}, {"metric": ["x"]}, "unknown sweep file key(s) ['metric']"),
    ],
)
def test_bad_sweep_file_is_one_line_naming_the_key(grid, extra, needle):
    with pytest.raises(UserError) as exc:
        _spec(grid, **extra)
    assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_load_sweep_reads_the_example_files():
    spec = load_sweep(TINY)
    assert spec.name == "tiny" and len(spec.trials) >= 4
    assert spec.metrics == ["reward/mean", "bid_shading/cpt"]
    big = load_sweep(ROOT / "examples" / "sweeps" / "auction-lambda-gamma.yaml", seeds=[7])
    assert big.trials[0].mapping["seeds"] == [7]
    assert {k for k in big.keys} == {"agents[0:3].lam", "agents[0:3].gamma"}


@pytest.mark.parametrize(
    ("metric", "needle"),
    [
        ("reward/meen", "unknown metric 'reward/meen'"),
        ("bid_shading/bidder_9", "no such bidder group"),
    ],
)
def test_unknown_metric_is_caught_before_any_training(tmp_path, metric, needle):
    from cptmarl.sweeps.run import validate_trials

    spec = _spec({"nu": [0.5, 1.0]}, metrics=["reward/mean", metric])
    with pytest.raises(UserError) as exc:
        validate_trials(spec, tmp_path, log=lambda s: None)
    assert needle in str(exc.value) and "\n" not in str(exc.value)
    assert not (tmp_path / "trials").exists()


def test_bid_shading_needs_the_auction(tmp_path):
    from cptmarl.sweeps.run import validate_trials

    base = {"env": "spread", **BUDGET, "env_kwargs": {"max_steps": 2}}
    spec = _spec({"nu": [0.5]}, metrics=["bid_shading"], base=base)
    with pytest.raises(UserError, match="needs the auction env"):
        validate_trials(spec, tmp_path, log=lambda s: None)


# --------------------------------------------------------------------------- metrics
def _csv_rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _fake_run(run_dir: Path, reward: np.ndarray, slope: dict[str, float]) -> None:
    """A run directory with metrics.csv (reward/mean[seed, iteration]) and eval/bids.csv."""
    run_dir.mkdir(parents=True)
    rows = ["iteration,seed,reward/mean,wall_s"]
    for s in range(reward.shape[0]):
        rows += [f"{t},{s},{reward[s, t]},0.5" for t in range(reward.shape[1])]
    (run_dir / "metrics.csv").write_text("\n".join(rows) + "\n")
    agents = [{"name": n, "risk": "cpt" if n.startswith("c") else "neutral"} for n in slope]
    (run_dir / "agents.json").write_text(json.dumps(agents))
    (run_dir / "eval").mkdir()
    lines = ["seed,agent,value,bid"]
    for s in range(reward.shape[0]):
        for n, k in slope.items():
            lines += [f"{s},{n},{v},{k * (1 + s) * v}" for v in range(0, 101)]
    (run_dir / "eval" / "bids.csv").write_text("\n".join(lines) + "\n")


def test_metrics_read_the_last_tenth_and_the_bid_slope(tmp_path):
    rng = np.random.default_rng(0)
    reward = rng.normal(size=(3, 20))
    _fake_run(tmp_path / "r", reward, {"c0": 0.5, "c1": 0.7, "n0": 0.9})
    got = sweep_metrics.per_seed("reward/mean", tmp_path / "r")
    np.testing.assert_allclose(got, reward[:, final_slice(20)].mean(axis=1))
    assert final_slice(20) == slice(18, 20)
    # bid = k (1 + seed) v  ->  sum bid / sum v = k (1 + seed)
    np.testing.assert_allclose(
        sweep_metrics.per_seed("bid_shading/cpt", tmp_path / "r"), [0.6, 1.2, 1.8]
    )
    np.testing.assert_allclose(
        sweep_metrics.per_seed("bid_shading/n0", tmp_path / "r"), [0.9, 1.8, 2.7]
    )
    np.testing.assert_allclose(
        sweep_metrics.per_seed("bid_shading", tmp_path / "r"), np.array([0.7, 1.4, 2.1])
    )
    assert sweep_metrics.train_seconds(tmp_path / "r") == pytest.approx(10.0)


def test_results_csv_and_heatmaps(tmp_path):
    spec = _spec({"nu": [0.5, 1.0], "tau": [0.01, 0.02, 0.03]}, metrics=["reward/mean"])
    results = []
    for k, t in enumerate(spec.trials):
        est = bootstrap([k, k + 1.0, k + 2.0])
        results.append(TrialResult(t.name, t.params, "finished", {"reward/mean": est}, 3))
    results[-1] = TrialResult(spec.trials[-1].name, spec.trials[-1].params, "failed", error="E: x")
    write_results_csv(spec, results, tmp_path / "results.csv")
    rows = _csv_rows(tmp_path / "results.csv")
    assert list(rows[0])[:5] == ["trial", "nu", "tau", "reward/mean:mean", "reward/mean:lo"]
    assert float(rows[2]["reward/mean:mean"]) == pytest.approx(3.0)
    assert float(rows[2]["reward/mean:lo"]) <= 3.0 <= float(rows[2]["reward/mean:hi"])
    assert rows[-1]["status"] == "failed" and rows[-1]["error"] == "E: x"
    assert rows[-1]["reward/mean:mean"] == ""
    paths = figures(spec, results, tmp_path / "figures")
    assert sorted(p.suffix for p in paths) == [".pdf", ".png"]
    assert all(p.stat().st_size > 1000 for p in paths)


def test_bootstrap_is_shared_with_the_reproduction():
    from cptmarl.reproduction import stats

    assert stats.bootstrap is bootstrap and stats.Estimate is Estimate


# --------------------------------------------------------------------------- the CLI
def test_without_ray_the_command_names_the_extra(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now raises ImportError
    code = main(["sweep", str(TINY), "--out", str(tmp_path / "s")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.startswith("cptmarl: error:") and "cptmarl[ray]" in err and "\n" not in err
    assert not (tmp_path / "s").exists()


def test_unreachable_address_is_one_line(tmp_path, capsys):
    pytest.importorskip("ray")
    code = main(["sweep", str(TINY), "--out", str(tmp_path / "s"), "--address", "127.0.0.1:9"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "127.0.0.1:9" in err and "\n" not in err


# --------------------------------------------------------------------------- on Ray
def flaky_train(config, run_dir, resume=False):
    """Trial 'lam=1,gamma=1' always fails; 'lam=2.25,gamma=0.61' dies once mid-run."""
    from cptmarl.training import runner

    run_dir = Path(run_dir)
    if run_dir.name == "lam=1,gamma=1":
        raise UserError("boom: this trial always fails")
    marker = run_dir.parent.parent / f"died-{run_dir.name}"
    if run_dir.name == "lam=2.25,gamma=0.61" and not marker.exists():
        marker.write_text("")
        original = runner.Trainer.run_iteration

        def die_at_2(self):
            if self.iteration == 2:  # after the iteration-2 checkpoint (checkpoint_every 1)
                os._exit(1)  # the worker process dies, as if killed
            return original(self)

        runner.Trainer.run_iteration = die_at_2
    return runner.train(config, run_dir, resume=resume, progress=False)


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    from ray import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers need flaky_train
    os.environ.setdefault("TUNE_DISABLE_AUTO_CALLBACK_LOGGERS", "1")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    yield ray
    ray.shutdown()


def _timing_free(path: Path) -> list[dict]:
    rows = _csv_rows(path)
    for r in rows:
        for k in ("wall_s", "cpu_s", "env_steps_per_s", "updates_per_s"):
            r.pop(k, None)
    return rows


def test_tiny_sweep_on_ray_retries_resumes_and_reports(local_ray, tmp_path):
    from cptmarl.sweeps.run import run_sweep
    from cptmarl.training.config import load_config
    from cptmarl.training.runner import train

    spec = load_sweep(TINY)
    out = tmp_path / "sweep"
    first = run_sweep(spec, out, retries=1, train_fn=flaky_train, log=lambda s: None)
    status = {r.name: r for r in first.results}
    assert len(status) == 4
    assert status["lam=1,gamma=1"].status == "failed"
    assert "boom: this trial always fails" in status["lam=1,gamma=1"].error
    assert sum(r.status == "finished" for r in first.results) == 3
    assert (out / "died-lam=2.25,gamma=0.61").exists()  # that worker really died once

    # The retried trial resumed from its checkpoint and matches an uninterrupted run.
    revived = next(t for t in spec.trials if t.name == "lam=2.25,gamma=0.61")
    ref = train(load_config(revived.mapping), tmp_path / "ref", progress=False)
    got = _timing_free(out / "trials" / revived.name / "metrics.csv")
    assert got == _timing_free(ref / "metrics.csv") and len(got) == 3 * 2

    # results.csv agrees with the run directories.
    rows = {r["trial"]: r for r in _csv_rows(out / "results.csv")}
    assert rows["lam=1,gamma=1"]["status"] == "failed"
    values = sweep_metrics.per_seed("reward/mean", out / "trials" / revived.name)
    assert float(rows[revived.name]["reward/mean:mean"]) == pytest.approx(values.mean(), 1e-5)
    assert len(list((out / "figures").glob("heatmap_*.png"))) == 2
    assert "Failed trials" in (out / "summary.md").read_text()

    # Second call: only the failed trial runs; finished ones are not touched.
    before = (out / "trials" / revived.name / "metrics.csv").stat().st_mtime_ns
    second = run_sweep(spec, out, log=lambda s: None)
    assert second.launched == ["lam=1,gamma=1"]
    assert all(r.status == "finished" for r in second.results)
    assert (out / "trials" / revived.name / "metrics.csv").stat().st_mtime_ns == before
    third = run_sweep(spec, out, log=lambda s: None)
    assert third.launched == []
    assert not any(Path(ROOT).glob("ray_results*"))


def test_reproduce_backend_ray_tiny(local_ray, tmp_path):
    import functools

    from cptmarl.reproduction.reproduce import reproduce
    from cptmarl.sweeps.ray_backend import run_calls

    executor = functools.partial(run_calls, storage=tmp_path / "ray", log=lambda s: None)
    result = reproduce(tmp_path / "r", profile="tiny", only="fig5", executor=executor, log=str)
    fig5 = ("auction-cpt", "auction-neutral", "auction-cpt-distributional")
    assert {r.preset for r in result.records} == set(fig5)
    assert all(r.status == "trained" for r in result.records)
    for preset in fig5:
        assert (tmp_path / "r" / "runs" / preset / "finished.json").exists()
        assert (tmp_path / "r" / "runs" / preset / "eval" / "bids.csv").exists()
    again = reproduce(tmp_path / "r", profile="tiny", only="fig5", executor=executor, log=str)
    assert all(r.status == "kept" for r in again.records)


def test_agent_keys_follow_a_swept_agent_count():
    base = {"env": "auction", "agents": "tk92", **BUDGET}
    spec = _spec({"env_kwargs.n_bidders": [2, 4], "agents[0].lam": [3.0]}, base=base)
    assert [len(t.mapping["agents"]) for t in spec.trials] == [2, 4]
    assert all(t.mapping["agents"][0]["lam"] == 3.0 for t in spec.trials)
