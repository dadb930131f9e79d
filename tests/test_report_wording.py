"""What the report says in words: the floor rule's finding instead of ``0 [nan, nan]``, and the
cost of a fresh run of the profile beside the wall time of the invocations in its folder."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from cptmarl.reproduction import findings as fnd
from cptmarl.reproduction import report, stats
from cptmarl.reproduction import reproduce as rp
from cptmarl.reproduction.stats import Estimate

ROOT = Path(__file__).resolve().parents[1]


def _run(name: str, walls: list[float], seeds: int = 2) -> stats.RunData:
    """A run whose metrics hold only each iteration's wall_s (the same for every seed)."""
    wall = np.tile(np.asarray(walls, dtype=float), (seeds, 1))
    return stats.RunData(name, list(range(seeds)), np.arange(len(walls)), {"wall_s": wall}, [])


def _floor_result() -> fnd.FindingResult:
    """F4-indicator as the findings give it when no seed of either arm covers a landmark."""
    at_floor = Estimate(0.0, float("nan"), float("nan"), (5, 5))
    part = fnd.Part("final coverage", "difference", "< 0", at_floor, stats.INCONCLUSIVE)
    details = f"baseline per-seed mean 0 (n=5); extreme per-seed mean 0 (n=5); {fnd.FLOOR_NOTE}"
    return fnd.FindingResult("F4-indicator", "claim", "fig2", stats.INCONCLUSIVE, [part], details)


def _rep(tmp_path, records, runs, jobs=2, wall_s=600.0, findings=()) -> rp.Reproduction:
    return rp.Reproduction(
        out_dir=tmp_path,
        profile="paper",
        seeds=5,
        figures_selected=[],
        runs=runs,
        records=records,
        findings=list(findings),
        mappings={r.preset: rp.run_mapping(r.preset, "paper", 5) for r in records},
        wall_s=wall_s,
        jobs=jobs,
    )


def test_the_floor_rule_is_said_in_words_not_as_nan(tmp_path):
    result = _floor_result()
    rows = report.summary_rows(_rep(tmp_path, [], {}, findings=[result]))
    assert rows[0].effect == report.FLOOR_WORDS
    md = report.render_markdown(
        report.build_blocks(_rep(tmp_path, [], {}, findings=[result])), tmp_path
    )
    assert "[nan" not in md and "width nan" not in md
    assert md.count(report.FLOOR_WORDS) == 2  # the summary and the findings table
    # an estimate that merely lacks a CI (no data) is not the floor rule's
    other = fnd.FindingResult("F1", "claim", "fig1", stats.INCONCLUSIVE, result.parts, "")
    effect = report.summary_rows(_rep(tmp_path, [], {}, findings=[other]))[0].effect
    assert effect == f"0 {report.NO_CI_WORDS}"


def test_a_statistic_the_runs_cannot_give_is_said_in_words_not_as_nan(tmp_path):
    """A tiny run's second-half spread (one iteration) has no value: words, not ``nan``."""
    none = Estimate(float("nan"), float("nan"), float("nan"), (2, 2))
    part = fnd.Part("variance", "ratio", "> 1", none, stats.INCONCLUSIVE)
    result = fnd.FindingResult("F1", "claim", "fig1", stats.INCONCLUSIVE, [part], "")
    rep = _rep(tmp_path, [], {}, findings=[result])
    assert report.summary_rows(rep)[0].effect == report.NO_ESTIMATE_WORDS
    md = report.render_markdown(report.build_blocks(rep), tmp_path)
    assert "nan [" not in md and "[nan" not in md and "width nan" not in md


def test_a_fresh_profile_costs_the_runs_own_times(tmp_path):
    records = [
        # trained by the last invocation: timed by reproduce
        rp.RunRecord("tag-baseline", tmp_path / "a", "trained", train_s=300.0, eval_s=6.0),
        # kept from an earlier invocation, its timing record kept too
        rp.RunRecord("tag-moderate", tmp_path / "b", "kept", train_s=240.0, eval_s=0.0),
        # copied in without a timing record: its iterations' wall_s stand for its training
        rp.RunRecord("tag-extreme", tmp_path / "c", "kept", train_s=0.0, eval_s=6.0),
    ]
    runs = {"tag-extreme": _run("tag-extreme", [100.0, 200.0, 300.0])}
    rep = _rep(tmp_path, records, runs, jobs=2, wall_s=360.0)
    assert report.run_seconds(rep) == {
        "tag-baseline": 306.0,
        "tag-moderate": 240.0,
        "tag-extreme": 606.0,
    }
    wall, fresh = report.cost_lines(rep)
    assert "Total wall time of the invocations in this folder: 6.0 min" in wall
    assert "trained 1 run(s) and kept 2" in wall
    # 1152 s in all, over 2 runs at a time
    assert "add up to 19.2 min" in fresh and "about 9.6 min of wall time with 2 at a time" in fresh


def test_verdicts_below_the_declared_budget_are_previews():
    # the quick profile trains below every preset's own budget and the paper profile's seeds
    quick = rp.budget_shortfall("theory-br-cpt", rp.run_mapping("theory-br-cpt", "quick", 3))
    assert quick == ["iterations 20 < 100", "updates_per_iteration 25 < 100", "seeds 3 < 10"]
    assert rp.budget_shortfall("theory-br-cpt", rp.run_mapping("theory-br-cpt", "paper", 10)) == []
    # the paper profile's budget on fewer seeds is below it too
    assert rp.budget_shortfall("tag-baseline", rp.run_mapping("tag-baseline", "paper", 3)) == [
        "seeds 3 < 5"
    ]
    t1 = fnd.FindingResult("T1", "claim", "fig5", stats.REPRODUCED)
    mappings = {p: rp.run_mapping(p, "paper", 5) for p in ("auction-cpt", "auction-neutral")}
    assert rp.preview_reasons([t1], mappings) == {}
    mappings["auction-neutral"] = rp.run_mapping("auction-neutral", "quick", 3)
    (reasons,) = rp.preview_reasons([t1], mappings).values()
    assert reasons[0].startswith("auction-neutral: iterations 20 < 200")


def test_previews_are_labelled_in_the_report_and_the_terminal(tmp_path, monkeypatch, capsys):
    from cptmarl.cli import main

    t1 = fnd.FindingResult("T1", "claim", "fig5", stats.REPRODUCED)
    f7 = fnd.FindingResult("F7", "claim", "fig5", stats.NOT_REPRODUCED)
    rep = _rep(tmp_path, [], {}, findings=[t1, f7])
    rep.previews = {"T1": ["auction-neutral: iterations 30 < 200"]}
    md = report.render_markdown(report.build_blocks(rep), tmp_path)
    first_screen = md.split("## Findings")[0]
    assert "**Preview:** 1 of 2 verdicts" in first_screen
    assert rp.PAPER_REPORT in first_screen
    assert "| T1 | claim | ✅ **reproduced** (preview) | reproduced |" in first_screen
    assert "| F7 | claim | ❌ **not reproduced** |  |" in first_screen
    assert "- auction-neutral: iterations 30 < 200" in md
    htm = report.render_html(report.build_blocks(rep))
    assert "reproduced <small>(preview)</small></td>" in htm

    monkeypatch.setattr(rp, "reproduce", lambda *a, **k: rep)
    assert main(["reproduce", "--profile", "quick", "--out", str(tmp_path / "q")]) == 0
    out = capsys.readouterr().out
    # beside a preview, the committed paper profile's verdict (T1 held there)
    assert re.search(r"^finding +verdict +at the paper.s budget +claim$", out, re.M)
    assert re.search(r"^T1 +reproduced \(preview\) +reproduced +claim$", out, re.M)
    assert re.search(r"^F7 +not reproduced +claim$", out, re.M)
    assert "1 of 2 verdicts are previews" in out and rp.PAPER_REPORT in out


def test_paper_verdicts_copy_the_committed_profile():
    """The verdicts a preview is shown beside are the committed paper profile's, finding by
    finding (the package ships a copy: rerunning the profile means updating both)."""
    import json

    from cptmarl.reproduction.plan import paper_verdicts

    committed = json.loads((ROOT / "docs" / "reproduction" / "findings.json").read_text())
    assert paper_verdicts() == {f["id"]: f["verdict"] for f in committed}


def test_a_preview_verdict_stands_beside_the_paper_profiles(tmp_path):
    """A quick run's preview verdicts come with the verdict the committed paper profile reached
    at the declared budget, in the summary of report.md and report.html."""
    from cptmarl.reproduction.plan import paper_verdicts

    result = _floor_result()
    rep = _rep(tmp_path, [], {}, findings=[result])
    rep.previews = {result.id: ["2 of 40 iterations"]}
    [row] = report.summary_rows(rep)
    assert row.preview and row.at_paper_budget == paper_verdicts()[result.id]
    blocks = report.build_blocks(rep)
    md = report.render_markdown(blocks, tmp_path)
    assert f"| {report.AT_PAPER_BUDGET} |" in md
    line = next(x for x in md.splitlines() if x.startswith(f"| {result.id} |"))
    assert f"| {row.at_paper_budget} |" in line
    assert f"<th>{report.AT_PAPER_BUDGET}</th>" in report.render_html(blocks)
    # without previews the column is not there
    rep.previews = {}
    assert report.AT_PAPER_BUDGET not in report.render_markdown(report.build_blocks(rep), tmp_path)
