"""``verify/report.md`` and ``verify/epsilon.png``: the ε table and its curves, for people;
``read_epsilon``: the table back, for scripts."""

from __future__ import annotations

import contextlib
import csv
from collections import defaultdict
from pathlib import Path
from typing import Any

from cptmarl.training.io import atomic_write_text

_METHOD_NOTES = {
    "grid": "grid best response on common random numbers, picked on one sample set and "
    "scored on an independent one; CI from per-observation bootstrap variances (normal)",
    "exact": "exact best response from cptmarl.theory (float64), on the same observations",
    "learned": "a best response trained against the frozen other agents (distributional "
    "variant); a lower bound on ε, CI by a bootstrap over held-out episodes",
}


def read_epsilon(run_dir: Path, method: str | None = None) -> dict[str, list[dict[str, Any]]]:
    """``run_dir/verify/epsilon.csv`` as ``{agent: [row per seed]}`` (only ``method``'s rows
    if given), numbers as floats and ``seed`` as int; ``{}`` when the run has not been verified.
    """
    path = Path(run_dir) / "verify" / "epsilon.csv"
    if not path.is_file():
        return {}
    out: dict[str, list[dict[str, Any]]] = defaultdict(list)
    with path.open(newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            if method is not None and row["method"] != method:
                continue
            record: dict[str, Any] = dict(row)
            for key, value in row.items():
                with contextlib.suppress(TypeError, ValueError):  # text columns stay text
                    record[key] = float(value)
            record["seed"] = int(record["seed"])
            out[row["agent"]].append(record)
    return dict(out)


def _fmt(x: Any, digits: int = 3) -> str:
    return f"{float(x):.{digits}f}"


def write_report(
    path: Path, summary: dict[str, Any], rows: list[dict[str, Any]], config: Any, figure: str | None
) -> None:
    """A Markdown page: one table row per (seed, agent, method), then the worst seed of each."""
    lines = [
        f"# cptmarl verify: {summary['run']}",
        "",
        f"Env `{config.env}`, variant `{config.variant}`, policy of iteration "
        f"{summary['policy_iteration']} (from its {summary.get('policy_source', 'checkpoint')}), "
        f"seeds {', '.join(str(s) for s in config.seeds)}. "
        f"Judge: {summary['judge']}. ε is the judge's value of its best response minus that of "
        "the policy (utility units); ε_CE is the same in certainty equivalents (money units).",
        "",
        "| seed | agent | method | objective | CPT(policy) | CPT(best) | ε [95% CI] | "
        "ε_CE [95% CI] | in-sample ε | samples | s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['seed']} | {r['agent']} | {r['method']} | {r['objective']} | "
            f"{_fmt(r['cpt_policy'])} | {_fmt(r['cpt_best'])} | {_fmt(r['epsilon'])} "
            f"[{_fmt(r['ci_low'])}, {_fmt(r['ci_high'])}] | {_fmt(r['epsilon_ce'])} "
            f"[{_fmt(r['ce_ci_low'])}, {_fmt(r['ce_ci_high'])}] | "
            f"{_fmt(r['epsilon_in_sample'])} | {r['n_samples']} | {_fmt(r['wall_s'], 1)} |"
        )
    lines += ["", "## Worst seed", "", "| agent | method | worst seed | ε_CE | mean ε_CE |"]
    lines.append("|---|---|---|---|---|")
    groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        groups[(r["agent"], r["method"])].append(r)
    for (agent, method), rs in groups.items():
        worst = max(rs, key=lambda r: float(r["epsilon_ce"]))
        mean = sum(float(r["epsilon_ce"]) for r in rs) / len(rs)
        lines.append(
            f"| {agent} | {method} | {worst['seed']} | {_fmt(worst['epsilon_ce'])} | {_fmt(mean)} |"
        )
    lines += ["", "## Methods", ""]
    for method in dict.fromkeys(r["method"] for r in rows):
        lines.append(f"- `{method}`: {_METHOD_NOTES[method]}.")
    if figure:
        lines += ["", f"![ε by observation]({figure})"]
    atomic_write_text(path, "\n".join(lines) + "\n")


def write_figure(
    path: Path, rows: list[dict[str, Any]], by_obs: list[dict[str, Any]]
) -> str | None:
    """ε_CE by observation (top) and the policy's against the best action (bottom), one column
    per judged agent; returns the file name, or None when there is no per-observation curve."""
    curves: dict[str, dict[tuple[str, int], list[dict[str, Any]]]] = defaultdict(
        lambda: defaultdict(list)
    )
    for r in by_obs:
        curves[r["agent"]][(r["method"], r["seed"])].append(r)
    if not curves or all(len(pts) < 2 for c in curves.values() for pts in c.values()):
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    agents = list(curves)
    fig, axes = plt.subplots(2, len(agents), figsize=(5 * len(agents), 6.5), squeeze=False)
    styles = {"grid": "-", "exact": "--"}
    for col, agent in enumerate(agents):
        top, bottom = axes[0][col], axes[1][col]
        for (method, seed), pts in curves[agent].items():
            xs = [p["obs"] for p in pts]
            ls = styles.get(method, ":")
            top.plot(xs, [p["epsilon_ce"] for p in pts], ls, lw=1, label=f"{method} s{seed}")
            if method != "exact":
                bottom.plot(xs, [p["policy_action"] for p in pts], "-", lw=1, color="0.4")
            else:
                bottom.plot(xs, [p["best_action"] for p in pts], "--", lw=1.2, color="C3")
        top.set_title(f"{agent}: ε_CE by {pts[0]['obs_label']}")
        top.set_ylabel("ε (certainty equivalent)")
        top.axhline(0.0, color="0.7", lw=0.8)
        bottom.set_xlabel(pts[0]["obs_label"])
        bottom.set_ylabel(f"{pts[0]['action_label']}: policy (grey), exact best (red)")
        if len(curves[agent]) <= 12:
            top.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path).name


def write_reproduction_report(
    path: Path, folder: Path, rows: list[dict[str, Any]], skipped: list[tuple[str, str]]
) -> None:
    """The ε table of a whole reproduction: per run, agent and method, the seeds' mean and worst
    ε_CE and the worst seed's CI; then the runs that could not be verified, and why."""
    lines = [
        f"# ε of every run: {folder}",
        "",
        "How far each learned agent is from its CPT best response, judged by its own profile "
        "(neutral agents by the mean): ε_CE in certainty-equivalent (money) units, from "
        "`cptmarl verify` (docs/verify.md). Each run's own table, with every seed, is in "
        "`runs/<run>/report.md`; all rows in `epsilon.csv`.",
        "",
        "| run | agent | method | seeds | mean ε_CE | worst seed | its ε_CE [95% CI] |",
        "|---|---|---|---:|---:|---:|---|",
    ]
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        groups[(r["run"], r["agent"], r["method"])].append(r)
    for (run, agent, method), rs in groups.items():
        worst = max(rs, key=lambda r: float(r["epsilon_ce"]))
        mean = sum(float(r["epsilon_ce"]) for r in rs) / len(rs)
        ci = (
            f"[{_fmt(worst['ce_ci_low'])}, {_fmt(worst['ce_ci_high'])}]"
            if method != "exact"
            else "(exact)"
        )
        lines.append(
            f"| {run} | {agent} | {method} | {len(rs)} | {_fmt(mean)} | {worst['seed']} | "
            f"{_fmt(worst['epsilon_ce'])} {ci} |"
        )
    if skipped:
        lines += ["", "## Not verified", ""]
        lines += [f"- `{run}`: {why}" for run, why in skipped]
    atomic_write_text(path, "\n".join(lines) + "\n")
