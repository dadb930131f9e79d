"""A sweep's results, readable without Ray: results.csv, summary.md and heatmaps (PNG + PDF).

``results.csv`` has one row per trial: ``trial``, the swept values (one column per key), then
for each metric ``<metric>:mean``, ``<metric>:lo``, ``<metric>:hi`` (mean over seeds and its 95%
percentile-bootstrap CI, ``cptmarl.training.results.bootstrap``), then ``n_seeds``,
``train_s``, ``status`` (finished / failed / pending) and ``error``.

Figures: for each pair of grid keys with at least two values each and each metric, a heatmap
``figures/heatmap_<metric>__<key1>__<key2>.png|pdf`` (cells averaged over any other swept
keys); with a single grid key, a line ``figures/line_<metric>__<key>.png|pdf`` with CI bars.
"""

from __future__ import annotations

import itertools
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cptmarl.sweeps import metrics as metrics_mod
from cptmarl.sweeps.spec import SweepSpec
from cptmarl.training.io import atomic_savefig, atomic_write_csv, atomic_write_text
from cptmarl.training.results import BOOT_SEED, LEVEL, N_BOOT, Estimate


@dataclass
class TrialResult:
    """One trial's outcome: per metric its estimate over seeds, or why there is none."""

    name: str
    params: dict[str, Any]
    status: str  # "finished", "failed" or "pending"
    estimates: dict[str, Estimate] = field(default_factory=dict)
    n_seeds: int = 0
    train_s: float = float("nan")
    error: str = ""


def value_text(value: Any) -> str:
    """A swept value as a CSV cell / axis label (JSON for lists and mappings)."""
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, str | int):
        return str(value)
    return json.dumps(value, sort_keys=True)


def _num(x: float) -> str:
    return "" if not math.isfinite(x) else f"{x:.6g}"


def write_results_csv(spec: SweepSpec, results: list[TrialResult], path: Path) -> None:
    columns = ["trial", *spec.keys]
    for m in spec.metrics:
        columns += [f"{m}:mean", f"{m}:lo", f"{m}:hi"]
    columns += ["n_seeds", "train_s", "status", "error"]
    rows = []
    for r in results:
        row: dict[str, Any] = {"trial": r.name}
        row.update({k: value_text(r.params[k]) for k in spec.keys})
        for m in spec.metrics:
            est = r.estimates.get(m)
            if est is not None:
                row.update({f"{m}:mean": _num(est.value), f"{m}:lo": _num(est.lo)})
                row[f"{m}:hi"] = _num(est.hi)
        row.update(n_seeds=r.n_seeds, train_s=_num(r.train_s), status=r.status, error=r.error)
        rows.append(row)
    atomic_write_csv(path, columns, rows)


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", text).strip("-")


def _grid_values(spec: SweepSpec, key: str) -> list[Any]:
    """The key's values in the file's order (duplicates dropped)."""
    out: list[Any] = []
    for v in spec.source.get("grid", {}).get(key, []):
        if value_text(v) not in [value_text(o) for o in out]:
            out.append(v)
    return out


def _cells(results, metric, a, b, va, vb) -> tuple[np.ndarray, list[list[Estimate | None]]]:
    """Mean of ``metric`` per (value of a, value of b), over the trials in that cell."""
    means = np.full((len(va), len(vb)), np.nan)
    single: list[list[Estimate | None]] = [[None] * len(vb) for _ in va]
    for i, x in enumerate(va):
        for j, y in enumerate(vb):
            ests = [
                r.estimates[metric]
                for r in results
                if metric in r.estimates
                and value_text(r.params[a]) == value_text(x)
                and value_text(r.params[b]) == value_text(y)
            ]
            vals = [e.value for e in ests if math.isfinite(e.value)]
            if vals:
                means[i, j] = float(np.mean(vals))
            if len(ests) == 1:
                single[i][j] = ests[0]
    return means, single


def _save(fig, out_dir: Path, stem: str) -> list[Path]:
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext in ("png", "pdf"):
        p = out_dir / f"{stem}.{ext}"
        atomic_savefig(fig, p, dpi=150, bbox_inches="tight")
        paths.append(p)
    plt.close(fig)
    return paths


def heatmap(results, metric: str, a: str, b: str, va, vb, out_dir: Path, others: bool):
    """One heatmap of ``metric`` over keys ``a`` (rows) x ``b`` (columns); returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    means, single = _cells(results, metric, a, b, va, vb)
    fig, ax = plt.subplots(figsize=(1.2 * len(vb) + 2.5, 0.8 * len(va) + 1.8))
    finite = means[np.isfinite(means)]
    im = ax.imshow(
        np.ma.masked_invalid(means),
        cmap="viridis",
        aspect="auto",
        vmin=float(finite.min()) if finite.size else None,
        vmax=float(finite.max()) if finite.size else None,
    )
    mid = float(finite.mean()) if finite.size else 0.0
    for i in range(len(va)):
        for j in range(len(vb)):
            est = single[i][j]
            if not math.isfinite(means[i, j]):
                text = "n/a"
            elif est is not None and math.isfinite(est.lo):
                text = f"{est.value:.3g}\n[{est.lo:.3g}, {est.hi:.3g}]"
            else:
                text = f"{means[i, j]:.3g}"
            color = "black" if means[i, j] > mid else "white"
            ax.text(j, i, text, ha="center", va="center", fontsize=7, color=color)
    ax.set_xticks(range(len(vb)), [value_text(v) for v in vb], fontsize=8)
    ax.set_yticks(range(len(va)), [value_text(v) for v in va], fontsize=8)
    ax.set_xlabel(b)
    ax.set_ylabel(a)
    note = " (mean over the other swept keys)" if others else ""
    ax.set_title(f"{metric}{note}", fontsize=10)
    fig.colorbar(im, ax=ax, label=metric)
    return _save(fig, out_dir, f"heatmap_{_slug(metric)}__{_slug(a)}__{_slug(b)}")


def line(results, metric: str, a: str, va, out_dir: Path) -> list[Path]:
    """``metric`` (mean and 95% CI over seeds) against the values of the one grid key ``a``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    xs, ys, lo, hi = [], [], [], []
    for i, x in enumerate(va):
        ests = [
            r.estimates[metric]
            for r in results
            if metric in r.estimates and value_text(r.params[a]) == value_text(x)
        ]
        if len(ests) == 1 and math.isfinite(ests[0].value):
            xs.append(i)
            ys.append(ests[0].value)
            lo.append(ests[0].value - ests[0].lo if math.isfinite(ests[0].lo) else 0.0)
            hi.append(ests[0].hi - ests[0].value if math.isfinite(ests[0].hi) else 0.0)
    ax.errorbar(xs, ys, yerr=[lo, hi], marker="o", color="#1f77b4", capsize=3, lw=1.5)
    ax.set_xticks(range(len(va)), [value_text(v) for v in va], fontsize=8)
    ax.set_xlabel(a)
    ax.set_ylabel(metric)
    ax.set_title(f"{metric} (mean, 95% CI over seeds)", fontsize=10)
    ax.grid(alpha=0.3)
    return _save(fig, out_dir, f"line_{_slug(metric)}__{_slug(a)}")


def figures(spec: SweepSpec, results: list[TrialResult], out_dir: Path) -> list[Path]:
    """Heatmaps (every pair of grid keys with >= 2 values) or lines (a single such key)."""
    varied = [k for k in spec.grid_keys if len(_grid_values(spec, k)) >= 2]
    paths: list[Path] = []
    for m in spec.metrics:
        if len(varied) == 1:
            paths += line(results, m, varied[0], _grid_values(spec, varied[0]), out_dir)
        for a, b in itertools.combinations(varied, 2):
            others = len(spec.keys) > 2
            va, vb = _grid_values(spec, a), _grid_values(spec, b)
            paths += heatmap(results, m, a, b, va, vb, out_dir, others)
    return paths


def _metrics_meaning(spec) -> str:
    """What the sweep's kinds of metric mean, for the summary's metrics line."""
    parts = ["a metrics.csv column is averaged over the last tenth of the iterations"]
    if any(m.startswith(metrics_mod.BID_SHADING) for m in spec.metrics):
        parts.append(
            "`bid_shading` is sum bid(v) / sum v over v = 0..v_max of the noise-free bid function"
        )
    if any(m in metrics_mod.POLICY_METRICS for m in spec.metrics):
        parts.append(
            "`exposure_after_losses` / `_gains` is the noise-free casino policy's mean exposure "
            "over the states with gain so far below / above 0 (eval/policy.csv)"
        )
    return "; ".join(parts)


def write_summary(
    spec: SweepSpec,
    results: list[TrialResult],
    path: Path,
    figure_paths: list[Path],
    command: str = "",
    wall_s: float | None = None,
) -> None:
    """``summary.md``: what was swept, one table row per trial, failures and figures."""
    finished = sum(r.status == "finished" for r in results)
    failed = [r for r in results if r.status == "failed"]
    lines = [f"# Sweep `{spec.name}`", ""]
    if spec.source.get("description"):
        lines += [str(spec.source["description"]).strip(), ""]
    base = spec.source.get("base")
    lines += [
        f"- base: `{json.dumps(base) if not isinstance(base, str) else base}`",
        f"- swept: {', '.join(f'`{k}`' for k in spec.keys)}",
        f"- trials: {len(results)} ({finished} finished, {len(failed)} failed, "
        f"{len(results) - finished - len(failed)} pending)",
        f"- seeds per trial: {results[0].n_seeds if results else 0} (stacked in one process)",
        f"- metrics: {', '.join(f'`{m}`' for m in spec.metrics)} — {_metrics_meaning(spec)}",
        f"- CI: 95% percentile bootstrap over seeds ({N_BOOT} resamples, seed {BOOT_SEED}, "
        f"level {LEVEL:g})",
    ]
    if command:
        lines.append(f"- command: `{command}`")
    if wall_s is not None:
        lines.append(f"- wall time of this call: {wall_s:.0f} s")
    lines += ["", "| trial | " + " | ".join(spec.keys) + " | " + " | ".join(spec.metrics) + " |"]
    lines.append("|" + "---|" * (1 + len(spec.keys) + len(spec.metrics)))
    for r in results:
        cells = [r.name] + [value_text(r.params[k]) for k in spec.keys]
        for m in spec.metrics:
            est = r.estimates.get(m)
            cells.append(est.fmt() if est is not None else r.status)
        lines.append("| " + " | ".join(cells) + " |")
    if failed:
        lines += ["", "## Failed trials", ""]
        lines += [f"- `{r.name}`: {r.error}" for r in failed]
    if figure_paths:
        lines += ["", "## Figures", ""]
        for p in figure_paths:
            if p.suffix == ".png":
                lines.append(f"![{p.stem}]({p.relative_to(path.parent).as_posix()})")
    atomic_write_text(path, "\n".join(lines) + "\n")
