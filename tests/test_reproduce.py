"""The reproduce pipeline: fake trainer with known properties, resume, --only, real smoke test."""

import csv
import json
import re
import zlib
from pathlib import Path

import numpy as np
import pytest

from cptmarl.cli import main
from cptmarl.envs.lottery import LOTTERY_CASES
from cptmarl.errors import UserError
from cptmarl.reproduction import findings as fnd
from cptmarl.reproduction import reproduce as rp
from cptmarl.reproduction import stats
from cptmarl.reproduction.figures import FIGURE_FILES

T = 40  # iterations the fake writes, whatever the profile asks


def _agent_names(config):
    kw = config.env_kwargs
    if config.env == "tag":
        return [f"predator_{i}" for i in range(kw.get("num_predators", 1))] + [
            f"prey_{i}" for i in range(kw.get("num_prey", 1))
        ]
    if config.env == "spread":
        return [f"agent_{i}" for i in range(kw.get("n_agents", 3))]
    if config.env == "lottery":
        return list(LOTTERY_CASES)
    if config.env == "casino":
        return [f"player_{i}" for i in range(kw.get("n_agents", 1))]
    return [f"bidder_{i}" for i in range(kw.get("n_bidders", 6))]


def _agent_entries(config, n):
    return config.agents if isinstance(config.agents, list | tuple) else [config.agents] * n


def _risks(config, n):
    def risk(a):
        if a in (None, "neutral"):
            return "neutral"
        return "fixed" if isinstance(a, dict) and "policy" in a else "cpt"

    return [risk(a) for a in _agent_entries(config, n)]


def _params(entry, risk):
    """Theory presets give CPT mappings: record them as agents.json does."""
    return dict(entry) if risk == "cpt" and isinstance(entry, dict) else None


def _theory_bids(run_dir, agents, values):
    """A perfect learner: each learning bidder bids the theory curve of its check."""
    from cptmarl.reproduction import theory_checks as tc

    run = stats.load_run(run_dir, name=run_dir.name)
    out = {}
    for a in agents:
        if a["risk"] == "fixed":
            n = len(agents)
            out[a["name"]] = (n - 1) / n * values
        elif run.name.startswith("theory-sym"):
            out[a["name"]] = tc.equilibrium_curve(run, a["name"], values)
        else:
            out[a["name"]] = tc.best_response_curve(run, a["name"], values)
    return out


def _sat(level, tau, noise, rng):
    t = np.arange(T)
    return level * (1 - np.exp(-t / tau)) + rng.normal(0, noise, T)


# per preset: (reward level, tau, noise) — built so that every paper finding holds
SHAPES = {
    "tag-baseline": (10, 4, 0.4),
    "tag-moderate": (10, 4, 3.0),
    "tag-extreme": (5, 14, 0.1),
    "spread-baseline": (20, 12, 0.3),
    "spread-moderate": (20, 3, 0.3),
    "spread-extreme": (8, 12, 0.3),
    "spread-pair-baseline": (10, 4, 0.05),
    "spread-obs-opaque": (10, 4, 0.3),
    "spread-obs-mixed": (10, 4, 0.3),
    "spread-obs-averse": (8, 4, 0.3),
}
# the distance-reward arms of Figures 2-3 (F3-F5) take the same shapes as the indicator ones
SHAPES.update({f"{k}-distance": v for k, v in list(SHAPES.items()) if k.startswith("spread")})
# the distributional arms of F1-F4 (Figure 11) those of the paper's arms
SHAPES.update({p: SHAPES[p.removesuffix("-distributional")] for p in rp.EXPERIMENTS["fig11"][1]})


class FakeTrainer:
    def __init__(self, fail_on=None, shapes=None):
        self.calls = []
        self.fail_on = fail_on
        self.shapes = shapes or SHAPES

    def __call__(self, config, run_dir, resume=False):
        run_dir = Path(run_dir)
        name = run_dir.name
        self.calls.append((name, resume))
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "checkpoints").mkdir(exist_ok=True)
        (run_dir / "checkpoints" / "policy_iter_00000.pt").write_text("x")
        if name == self.fail_on:
            raise KeyboardInterrupt
        names = _agent_names(config)
        risks = _risks(config, len(names))
        entries = _agent_entries(config, len(names))
        (run_dir / "agents.json").write_text(
            json.dumps(
                [
                    {"name": n, "risk": r, "params": _params(e, r)}
                    for n, r, e in zip(names, risks, entries, strict=True)
                ]
            )
        )
        (run_dir / "config.yaml").write_text(
            f"env: {config.env}\nenv_kwargs: {json.dumps(dict(config.env_kwargs))}\n"
        )
        rows = []
        for s in config.seeds:
            rng = np.random.default_rng(zlib.crc32(f"{name}/{s}".encode()))
            if name.startswith("spread-dynamic"):
                rew = np.linspace(0, 10, T) + rng.normal(0, 0.5, T)
            elif name.startswith(("auction", "theory")):
                rew = None
            else:
                rew = _sat(*self.shapes[name], rng)
            for t in range(T):
                row = {"iteration": t, "seed": s, "frames": (t + 1) * 100}
                if name.startswith("theory"):
                    for n in names:
                        row[f"reward/{n}"] = rng.normal(1.0, 0.1)
                elif name.startswith("auction"):
                    for n, r in zip(names, risks, strict=True):
                        cpt = (2 - 4 * t / (T - 1)) if r == "cpt" else 0.5
                        row[f"reward/{n}"] = cpt + rng.normal(0, 0.1)
                elif name.startswith("tag"):
                    row["reward/predator_0"] = rew[t]
                    row["reward/prey_0"] = -rew[t]
                else:
                    for n in names:
                        row[f"reward/{n}"] = rew[t]
                    n_l = config.env_kwargs.get("n_landmarks", 3)
                    row["env/covered_landmarks@end"] = rew[t] / 20 * n_l * 0.8
                    if name.startswith("spread-dynamic"):
                        row["cpt/agent_0/alpha"] = 0.7 + 0.01 * t
                row["reward/mean"] = float(np.mean([row[f"reward/{n}"] for n in names]))
                rows.append(row)
        with open(run_dir / "metrics.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        (run_dir / "finished.json").write_text("{}")
        return run_dir


class FakeEvaluate:
    def __init__(self):
        self.calls = []

    def __call__(self, run_dir, episodes=10, render_dir=None):
        import matplotlib.pyplot as plt

        run_dir = Path(run_dir)
        self.calls.append(run_dir.name)
        (run_dir / "eval").mkdir(exist_ok=True)
        seeds, _, _ = stats.read_metrics(run_dir / "metrics.csv")
        agents = json.loads((run_dir / "agents.json").read_text())
        if run_dir.name == "theory-fourfold":
            from cptmarl.cpt import CPTParams
            from cptmarl.envs.lottery import cpt_optimal_exposure, ev_optimal_exposure

            with open(run_dir / "eval" / "lottery.csv", "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(["seed", "agent", "exposure", "cpt_optimal", "ev_optimal"])
                for a in agents:
                    cpt = cpt_optimal_exposure(a["name"], CPTParams(**a["params"]))
                    ev = ev_optimal_exposure(a["name"])
                    for s in seeds:
                        w.writerow([s, a["name"], 0.9 * cpt + 0.1 * ev, cpt, ev])
        elif run_dir.name.startswith("theory-casino"):
            # a near-perfect learner: theta* of its own parameters, off by 0.03
            from cptmarl.reproduction import theory_checks as tc
            from cptmarl.training.evaluate import CASINO_GAINS

            run = stats.load_run(run_dir, name=run_dir.name)
            gains = np.array(CASINO_GAINS, dtype=float)
            with open(run_dir / "eval" / "policy.csv", "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(["seed", "agent", "round", "gain", "theta"])
                for a in agents:
                    exact = tc.casino_policy_curve(run, a["name"], gains)
                    for s in seeds:
                        for t, row in enumerate(exact):
                            for g, th in zip(gains, row, strict=True):
                                w.writerow([s, a["name"], t, g, abs(th - 0.03)])
        elif run_dir.name.startswith("theory"):
            values = np.arange(101.0)
            bids = _theory_bids(run_dir, agents, values)
            with open(run_dir / "eval" / "bids.csv", "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(["seed", "agent", "value", "bid"])
                for s in seeds:
                    for a in agents:
                        for v, b in zip(values, bids[a["name"]], strict=True):
                            w.writerow([s, a["name"], v, b + 0.1 * (s % 2)])
        elif run_dir.name.startswith("auction"):
            with open(run_dir / "eval" / "bids.csv", "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(["seed", "agent", "value", "bid"])
                for s in seeds:
                    for a in agents:
                        for v in range(101):
                            b = min(v + 30, 100) if a["risk"] == "cpt" else 5 * v / 6
                            w.writerow([s, a["name"], v, b])
        if render_dir is not None:
            Path(render_dir).mkdir(parents=True, exist_ok=True)
            for s in seeds:
                plt.imsave(Path(render_dir) / f"final_seed{s}.png", np.full((8, 8, 3), 0.5))
        (run_dir / "eval" / "summary.json").write_text(json.dumps({"episodes_per_seed": episodes}))
        return {}


def _run(out, **kw):
    train, ev = kw.pop("train", None) or FakeTrainer(), kw.pop("ev", None) or FakeEvaluate()
    result = rp.reproduce(out, train_fn=train, evaluate_fn=ev, log=lambda m: None, **kw)
    return result, train, ev


def test_fake_pipeline_writes_every_figure_and_row_from_the_runs(tmp_path):
    result, train, ev = _run(tmp_path, profile="quick", seeds=4)
    assert len(train.calls) == 32 and all(not r for _, r in train.calls)
    assert "fig11" not in result.figures_selected  # quick leaves it out (its skip_figures)
    figs = tmp_path / "figures"
    for stem in (FIGURE_FILES[f] for f in result.figures_selected):
        assert (figs / f"{stem}.png").stat().st_size > 1000
        assert (figs / f"{stem}.pdf").stat().st_size > 1000
    md = (tmp_path / "report.md").read_text()
    htm = (tmp_path / "report.html").read_text()
    ids = [f.id for f in fnd.FINDINGS if f.figure in result.figures_selected]
    for fid in ids:
        assert re.search(rf"^\| {re.escape(fid)} \|", md, re.M), fid
    n_figs = len(result.figures_selected)
    assert htm.count("<figure><img") == n_figs
    # the first screen: one summary line per finding, each with its figure's thumbnail
    summary = htm.split("<section id='summary'>")[1].split("</section>")[0]
    assert summary.count("<tr class='finding'") == len(ids)
    assert summary.count("class='thumb'") == len(ids)
    assert htm.count("data:image/png;base64,") == n_figs + len(ids)
    assert "<img" in htm and "src='figures" not in htm
    # the synthetic runs were built so that the paper's findings hold
    verdicts = {r.id: r.verdict for r in result.findings}
    assert verdicts == {fid: "reproduced" for fid in ids}, {
        r.id: r.details for r in result.findings if r.verdict != "reproduced"
    }
    # every reported number comes from the runs' own metrics: recompute from disk
    runs = {p: stats.load_run(tmp_path / "runs" / p, name=p) for p in result.runs}
    again = {r.id: r for r in fnd.evaluate_all(runs)}
    saved = json.loads((tmp_path / "findings.json").read_text())
    for row in saved:
        for part, ref in zip(row["parts"], again[row["id"]].parts, strict=True):
            assert part["value"] == pytest.approx(ref.estimate.value, nan_ok=True)
            assert f"{ref.estimate.fmt()}" in md
    # aggregates: mean/band per iteration across seeds
    agg = (tmp_path / "aggregates" / "spread-baseline.csv").read_text().splitlines()
    assert agg[0].startswith("iteration,n_seeds,") and len(agg) == T + 1
    mean = runs["spread-baseline"].col("reward/mean").mean(axis=0)
    header = agg[0].split(",")
    k = header.index("reward/mean:mean")
    assert float(agg[1].split(",")[k]) == pytest.approx(mean[0], rel=1e-5)
    assert "Total wall time" in md and "cpu_count" in md


def test_failing_findings_are_reported_as_not_reproduced(tmp_path):
    # swap the roles: the "moderate" Tag run is the calm one -> F1 must not reproduce
    shapes = dict(SHAPES)
    shapes["tag-moderate"], shapes["tag-baseline"] = SHAPES["tag-baseline"], SHAPES["tag-moderate"]
    train = FakeTrainer(shapes=shapes)
    result, _, _ = _run(tmp_path, profile="quick", seeds=4, only="fig1", train=train)
    verdicts = {r.id: r.verdict for r in result.findings}
    assert verdicts["F1"] == "not reproduced"
    md = (tmp_path / "report.md").read_text()
    assert "**not reproduced**" in md


def test_resume_keeps_finished_runs_and_continues_interrupted(tmp_path):
    train = FakeTrainer(fail_on="spread-baseline")
    with pytest.raises(KeyboardInterrupt):
        _run(tmp_path, profile="quick", seeds=2, train=train)
    done_before = [n for n, _ in train.calls]
    assert done_before[-1] == "spread-baseline" and len(done_before) == 7
    train2, ev2 = FakeTrainer(), FakeEvaluate()
    _run(tmp_path, profile="quick", seeds=2, train=train2, ev=ev2)
    names = [n for n, _ in train2.calls]
    assert names[0] == "spread-baseline" and train2.calls[0][1] is True  # resumed
    assert not set(names) & set(done_before[:-1])  # finished runs were kept
    assert len(names) == 26  # 32 runs, 6 finished before the interrupt
    train3, ev3 = FakeTrainer(), FakeEvaluate()
    _run(tmp_path, profile="quick", seeds=2, train=train3, ev=ev3)
    assert train3.calls == [] and ev3.calls == []
    assert json.loads((tmp_path / "reproduce.json").read_text())["wall_s"] > 0


def test_other_settings_in_same_out_dir_are_refused(tmp_path):
    _run(tmp_path, profile="quick", seeds=2, only="fig5")
    with pytest.raises(UserError, match="profile"):
        _run(tmp_path, profile="quick", seeds=3, only="fig5")
    with pytest.raises(UserError, match="profile"):
        _run(tmp_path, profile="paper", seeds=2, only="fig5")


def test_paper_profile_gives_the_theory_checks_ten_seeds(tmp_path):
    def seeds_of(out, preset):
        return json.loads((out / "requests" / f"{preset}.json").read_text())["seeds"]

    result, _, _ = _run(tmp_path / "a", profile="paper", only="fig5,fig9")
    assert seeds_of(tmp_path / "a", "auction-cpt") == list(range(5))
    assert seeds_of(tmp_path / "a", "theory-fourfold") == list(range(10))
    assert (result.seeds, result.theory_seeds) == (5, 10)
    assert "5 seeds (10 for our theory checks)" in result.report_md.read_text()
    # --seeds sets both
    _run(tmp_path / "b", profile="paper", seeds=3, only="fig9")
    assert seeds_of(tmp_path / "b", "theory-fourfold") == [0, 1, 2]
    # a reproduction started before theory_seeds existed had as many as its other runs
    old = tmp_path / "c"
    old.mkdir()
    (old / "reproduce.json").write_text(json.dumps({"profile": "paper", "seeds": 5}))
    with pytest.raises(UserError, match=r"5 seeds; continue it"):
        _run(old, profile="paper", only="fig9")


def test_first_seed_trains_fresh_seeds_and_every_seed_is_tabulated(tmp_path):
    result, _, _ = _run(tmp_path, profile="paper", seeds=4, first_seed=10, only="fig8,fig9")
    request = json.loads((tmp_path / "requests" / "theory-br-cpt.json").read_text())
    assert request["seeds"] == [10, 11, 12, 13]
    assert "4 seeds from seed 10" in result.report_md.read_text()
    tails = {(r["check"], r["preset"], r["statistic"]): r for r in read_json_rows(tmp_path)}
    t2 = tails["T2", "theory-br-cpt", "mean |bid − BR|, % of v_max"]
    # the fake learner bids BR (+0.1 on odd seeds, ~0.1% of v_max): inside, seed 11 the worst
    assert t2["seeds"] == 4 and t2["outside"] == [] and t2["worst_seed"] in (11, 13)
    assert set(t2["per_seed"]) == {"10", "11", "12", "13"}
    assert "| T4 | `theory-fourfold` |" in (tmp_path / "seed_tails.md").read_text()
    with pytest.raises(UserError, match="from seed 10; continue it"):
        _run(tmp_path, profile="paper", seeds=4, only="fig8,fig9")


def read_json_rows(out: Path) -> list[dict]:
    return json.loads((out / "seed_tails.json").read_text())


@pytest.mark.parametrize("text", ["{garbage", "[1, 2]", '{"profile": "quick", "seeds": "x"}'])
def test_a_damaged_manifest_or_request_is_a_one_line_error(tmp_path, text):
    (tmp_path / "reproduce.json").write_text(text)
    with pytest.raises(UserError, match=r"reproduce\.json is damaged .*delete it"):
        _run(tmp_path, profile="quick", seeds=2, only="fig9")
    (tmp_path / "reproduce.json").unlink()
    _run(tmp_path, profile="quick", seeds=2, only="fig9")
    request = tmp_path / "requests" / "theory-fourfold.json"
    request.write_text(text)
    # a JSON object that is not this run's request is one asked with other settings
    with pytest.raises(UserError, match=r"theory-fourfold(\.json is damaged| was started with)"):
        _run(tmp_path, profile="quick", seeds=2, only="fig9")
    # a damaged timing record only restarts the count
    timing = tmp_path / "runs" / "theory-fourfold" / "reproduce_timing.json"
    timing.write_text(text)
    rec = rp.RunRecord("theory-fourfold", timing.parent, "trained", train_s=2.0, eval_s=1.0)
    rp._accumulate_timing(timing.parent, rec)
    assert json.loads(timing.read_text()) == {"train_s": 2.0, "eval_s": 1.0}


def test_a_damaged_finished_run_is_a_one_line_error(tmp_path):
    _run(tmp_path, profile="quick", seeds=2, only="fig9")
    (tmp_path / "runs" / "theory-fourfold" / "metrics.csv").write_text("junk,junk\n")
    with pytest.raises(UserError, match=r"theory-fourfold cannot be read .*delete that folder"):
        _run(tmp_path, profile="quick", seeds=2, only="fig9")


def test_only_selects_figures_and_their_runs(tmp_path):
    result, train, _ = _run(tmp_path, profile="quick", seeds=2, only="fig5,6")
    assert sorted(n for n, _ in train.calls) == [
        "auction-cpt",
        "auction-cpt-distributional",
        "auction-neutral",
    ]
    assert sorted(p.name for p in (tmp_path / "figures").glob("*.png")) == [
        "fig5_auction_bids.png",
        "fig6_auction_rewards.png",
    ]
    assert {r.id for r in result.findings} == {"F7", "F8", "T1", "F7-dist", "F8-dist"}


def test_fig11_runs_when_named_and_decides_the_distributional_findings(tmp_path):
    """quick and tiny leave Figure 11 out unless --only names it; it decides F1-dist..F4-dist
    from its own six runs."""
    for profile in ("quick", "tiny"):
        assert "fig11" not in rp.parse_only(None, profile)
        assert rp.parse_only("fig11", profile) == ["fig11"]
    assert rp.parse_only(None, "paper") == list(rp.EXPERIMENTS)
    result, train, _ = _run(tmp_path, profile="quick", seeds=4, only="fig11")
    assert sorted(n for n, _ in train.calls) == sorted(rp.EXPERIMENTS["fig11"][1])
    png = tmp_path / "figures" / f"{FIGURE_FILES['fig11']}.png"
    assert png.stat().st_size > 1000
    verdicts = {r.id: r.verdict for r in result.findings}
    assert verdicts == {f"F{k}-dist": "reproduced" for k in range(1, 5)}, {
        r.id: r.details for r in result.findings
    }


def test_parse_only_and_profiles():
    assert rp.parse_only(None) == list(rp.EXPERIMENTS)
    assert rp.parse_only("fig5, fig2") == ["fig2", "fig5"]
    with pytest.raises(UserError):
        rp.parse_only("fig12")
    with pytest.raises(UserError):
        rp.run_mapping("tag-baseline", "fast", 2)
    m = rp.run_mapping("spread-dynamic", "quick", 3)
    assert m["seeds"] == [0, 1, 2] and m["iterations"] == 30
    assert m["adaptive"]["freeze_iterations"] == 10 and m["env_kwargs"]["max_steps"] == 25
    assert m["env_kwargs"]["n_agents"] == 2  # preset values survive the merge
    paper = rp.run_mapping("auction-cpt", "paper", 5)
    assert paper["iterations"] == 200 and paper["batch_size"] == 256


def test_cli_reproduce_errors_in_one_line(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--only", "fig12"]) == 2
    assert "unknown figure" in capsys.readouterr().err


def test_smoke_real_pipeline_tiny_budget(tmp_path):
    """The whole reproduction with the real runner and evaluator at a tiny budget (seconds)."""
    result = rp.reproduce(tmp_path, profile="tiny", log=lambda m: None)
    for stem in (FIGURE_FILES[f] for f in result.figures_selected):
        assert (tmp_path / "figures" / f"{stem}.png").exists()
        assert (tmp_path / "figures" / f"{stem}.pdf").exists()
    md = (tmp_path / "report.md").read_text()
    for fid in (f.id for f in fnd.FINDINGS if f.figure in result.figures_selected):
        assert re.search(rf"^\| {re.escape(fid)} \|", md, re.M), fid
    runs = {p: stats.load_run(tmp_path / "runs" / p, name=p) for p in result.runs}
    for name, run in runs.items():
        assert (tmp_path / "runs" / name / "finished.json").exists()
        assert run.seeds == [0, 1]
    assert runs["auction-cpt"].bids is not None
    assert set(runs["spread-baseline"].frames) == {0, 1}
    assert "Diagnostics: CPT actor scaling" in md
    again = {r.id: r for r in fnd.evaluate_all(runs)}
    for r in result.findings:
        assert r.verdict == again[r.id].verdict
        for a, b in zip(r.parts, again[r.id].parts, strict=True):
            assert a.estimate.value == pytest.approx(b.estimate.value, nan_ok=True)


def test_parallel_jobs_real_pipeline_tiny(tmp_path):
    """Two runs at once in spawned processes give the same files as one at a time."""
    result = rp.reproduce(tmp_path, profile="tiny", only="fig5,fig6", jobs=2, log=lambda m: None)
    assert sorted(result.runs) == ["auction-cpt", "auction-cpt-distributional", "auction-neutral"]
    assert {r.status for r in result.records} == {"trained"}
    for r in result.records:
        timing = json.loads((r.run_dir / "reproduce_timing.json").read_text())
        assert timing["train_s"] > 0
    assert (tmp_path / "figures" / "fig5_auction_bids.png").exists()
    assert "2 run(s) at a time" in (tmp_path / "report.md").read_text()
    with pytest.raises(UserError, match="jobs"):
        rp.reproduce(tmp_path, profile="tiny", jobs=0)


def test_theory_presets_keep_their_budgets_under_a_profile():
    m = rp.run_mapping("theory-br-cpt", "quick", 2)
    # "all" of quick (8 envs) does not apply: the preset's own 256 stay
    assert m["iterations"] == 20 and m["num_envs"] == 256
    assert m["hidden"] == [128, 128]
    # an override for one preset by its name, applied after its kind's
    assert rp.run_mapping("theory-fourfold", "quick", 2)["hidden"] == [64, 64]
    assert rp.run_mapping("theory-br-cpt", "paper", 5)["iterations"] == 100
    assert rp.run_mapping("theory-fourfold", "tiny", 2)["n_quantiles"] == 8


def test_progress_lines_say_each_runs_time_and_an_eta(tmp_path):
    lines = []
    rp.reproduce(tmp_path, profile="tiny", only="fig5", jobs=1, log=lines.append)
    done = [m for m in lines if " done " in m]
    assert len(done) == len(rp.EXPERIMENTS["fig5"][1])
    assert done[0].startswith("[1/") and "to go" in done[0]
    assert "to go" not in done[-1]  # nothing left
    lines.clear()
    rp.reproduce(tmp_path, profile="tiny", only="fig5", jobs=1, log=lines.append)
    assert all("(kept)" in m for m in lines if " done " in m)


def test_jobs_default_to_the_cores(monkeypatch):
    monkeypatch.setattr(rp.os, "sched_getaffinity", lambda pid: {0, 1, 2}, raising=False)
    assert rp.available_cores() == 3


def test_eta_prices_the_work_left_not_the_number_of_runs():
    """A short run finishing first must not make a long one look short."""

    def task(name, iterations):
        mapping = {"env": "auction", "iterations": iterations, "seeds": [0]}
        return rp._Task(name, Path(name), mapping, False, False, 1, None)

    short, long = task("short", 10), task("long", 90)
    assert rp.run_work(long.mapping) == pytest.approx(9 * rp.run_work(short.mapping))
    lines = []
    progress = rp.Progress([short, long], 1, lines.append)
    progress.finished(short, rp.RunRecord("short", Path("short"), "trained", train_s=60.0))
    assert lines[-1] == "[1/2] done short (60 s); about 9.0 min to go"  # 9 x the work, 1 job


def test_eta_of_a_started_run_is_its_own_pace(tmp_path):
    """A run already under way is priced at its own seconds per iteration, not at the others'
    (the distributional auction arm costs 3x a cpt one of the same run_work)."""

    def task(name, iterations):
        mapping = {"env": "auction", "iterations": iterations, "seeds": [0, 1]}
        return rp._Task(name, tmp_path / name, mapping, False, False, 1, None)

    short, slow, queued = task("short", 10), task("slow", 90), task("queued", 10)
    (tmp_path / "slow").mkdir()
    walls = enumerate((9, 11))  # two iterations done, two seeds each
    rows = ["iteration,seed,wall_s"] + [f"{i},{s},{w}" for i, w in walls for s in (0, 1)]
    (tmp_path / "slow/metrics.csv").write_text("\n".join(rows) + "\n")
    assert rp.seconds_to_finish(slow) == pytest.approx(88 * 10.0)
    assert rp.seconds_to_finish(queued) is None
    lines = []
    progress = rp.Progress([short, slow, queued], 2, lines.append)
    progress.finished(short, rp.RunRecord("short", tmp_path / "short", "trained", train_s=60.0))
    # slow: 880 s at its own pace; queued: the work of short, 60 s; two at a time
    assert lines[-1] == "[1/3] done short (60 s); about 7.8 min to go"


def test_runs_side_by_side_share_the_cores_and_a_resumed_run_keeps_its_threads(
    tmp_path, monkeypatch
):
    """theory-sym-cpt asks for 2 threads: alone on 2 cores it gets them, beside another run
    one; a run resumed under other --jobs keeps the count its config.yaml says it began with."""
    threads = {}

    class RecordingTrainer(FakeTrainer):
        def __call__(self, config, run_dir, resume=False):
            threads[Path(run_dir).name] = config.threads
            return super().__call__(config, run_dir, resume)

    monkeypatch.setattr(rp, "available_cores", lambda: 2)
    # the jobs in this process, so that the trainer records them (the real pool spawns)
    monkeypatch.setattr(
        rp, "_run_parallel", lambda tasks, fns, jobs, log: [rp._run_task(t, *fns) for t in tasks]
    )
    _run(
        tmp_path / "alone", profile="paper", seeds=2, only="fig8", jobs=1, train=RecordingTrainer()
    )
    assert threads["theory-sym-cpt"] == 2
    _run(tmp_path / "pair", profile="paper", seeds=2, only="fig8", jobs=2, train=RecordingTrainer())
    assert threads["theory-sym-cpt"] == 1

    mapping = rp.run_mapping("theory-sym-cpt", "paper", 2)
    config = rp._default_make_config(mapping)
    run_dir = tmp_path / "started"
    run_dir.mkdir()
    (run_dir / "config.yaml").write_text("threads: 2\n")
    resumed = rp._Task("theory-sym-cpt", run_dir, mapping, False, True, 1, None, max_threads=1)
    assert rp._with_threads(config, resumed).threads == 2
    fresh = rp._Task("theory-sym-cpt", run_dir, mapping, False, False, 1, None, max_threads=1)
    assert rp._with_threads(config, fresh).threads == 1


def test_parallel_runs_start_longest_first(tmp_path, monkeypatch):
    """With 2 jobs the longest runs go first, so that none starts last and runs alone."""
    import concurrent.futures as cf

    submitted = []

    class InlinePool:
        def __init__(self, **kw):
            pass

        def submit(self, fn, task, *args):
            submitted.append(task.preset)
            fut = cf.Future()
            fut.set_result(rp.RunRecord(task.preset, task.run_dir, "trained"))
            return fut

        def shutdown(self, **kw):
            pass

    def task(name, iterations, finished=False):
        mapping = {"env": "auction", "iterations": iterations, "seeds": [0]}
        return rp._Task(name, tmp_path / name, mapping, finished, False, 1, None)

    monkeypatch.setattr(cf, "ProcessPoolExecutor", InlinePool)
    tasks = [task("kept", 500, True), task("short", 10), task("long", 90), task("mid", 40)]
    rp._run_parallel(tasks, (None, None, None), 2, lambda m: None)
    assert submitted == ["long", "mid", "short", "kept"]  # kept runs cost nothing: last


def test_a_full_disk_at_the_report_stops_in_one_line_and_resume_finishes(tmp_path, monkeypatch):
    """ENOSPC while report.md is written: one line naming it, no half-written report, the
    manifest still unfinished; --resume after space is freed trains nothing and finishes."""
    import errno
    import os

    from cptmarl.training import io as io_mod

    real_fsync = os.fsync

    def full(fd):
        if Path(os.readlink(f"/proc/self/fd/{fd}")).name.startswith(".report.md."):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_fsync(fd)

    if not Path("/proc/self/fd").is_dir():
        pytest.skip("needs /proc/self/fd to see which file is written")
    monkeypatch.setattr(io_mod.os, "fsync", full)
    with pytest.raises(UserError) as exc:
        _run(tmp_path, profile="quick", seeds=2, only="fig5")
    text = str(exc.value)
    assert f"cannot write {str(tmp_path / 'report.md')!r}: No space left on device" in text
    assert "\n" not in text and "--resume" in text
    assert not (tmp_path / "report.md").exists() and not list(tmp_path.rglob("*.tmp"))
    assert json.loads((tmp_path / "reproduce.json").read_text())["finished"] is False
    assert not (tmp_path / "cptmarl.lock").exists()
    monkeypatch.undo()
    result, train, ev = _run(tmp_path, profile="quick", seeds=2, only="fig5", resume=True)
    assert train.calls == [] and ev.calls == []  # every run was kept
    assert json.loads((tmp_path / "reproduce.json").read_text())["finished"] is True
    assert result.report_md.is_file()


def test_resume_needs_an_earlier_reproduction(tmp_path):
    with pytest.raises(UserError, match="holds no reproduction to continue"):
        rp.reproduce(tmp_path / "new", profile="tiny", resume=True, log=lambda m: None)
    assert not (tmp_path / "new").exists()


def test_agent_params_keep_a_two_parameter_weightings_elevations():
    """A fitted population's types use llo weighting; the theory checks must judge them with
    their elevations, not the default 1 (agents.json records both)."""
    import types

    from cptmarl.agents.risk import AgentRisk
    from cptmarl.cpt import CPTParams
    from cptmarl.reproduction import theory_checks as tc
    from cptmarl.training.agent_profiles import describe

    p = CPTParams(0.95, 1.13, 2.25, 0.43, 0.45, weighting="llo", elevation_gain=1.07)
    p = p.replace(elevation_loss=0.86)
    [record] = describe([AgentRisk(p)], ["player_0"], [2], [1])
    run = types.SimpleNamespace(agents=[json.loads(json.dumps(record))])
    assert tc.agent_params(run, "player_0") == p
