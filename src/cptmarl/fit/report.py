"""The text outputs of a fit: ``report.md``, ``fit.csv`` rows, ``metrics.json`` and the lines the
CLI prints. Pure functions of a [`FitResult`][cptmarl.fit.fitting.FitResult] (no files here)."""

from __future__ import annotations

import math
from typing import Any

from cptmarl.fit.data import format_list
from cptmarl.fit.models import MEANINGS
from cptmarl.fit.tk92 import PUBLISHED


def _fmt(x: float | None, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}g}"


def parameter_rows(result) -> list[dict[str, Any]]:
    """One row per parameter: name, estimate, CI, SE, status (fitted / fixed / held), meaning."""
    ident = result.identifiability
    held = result.spec.held()
    rows = []
    names = list(result.spec.scalar_names) + list(result.spec.knot_names())
    for name in names:
        if name in result.names:
            status = "fitted"
            if name in ident.at_bound:
                status += f", at its {ident.at_bound[name]}"
        elif name in ident.not_identified:
            status = "not identified: held at TK92's median"
        elif name in held:
            status = "fixed"
        elif result.spec.model == "eu" and name == "beta":
            status = "tied to alpha"
        else:
            status = "fixed"
        rows.append(
            {
                "name": name,
                "estimate": result.estimates.get(name),
                "ci95": result.ci95.get(name),
                "se": ident.standard_errors.get(name),
                "status": status,
                "meaning": MEANINGS.get(name, "pwl weighting at this probability"),
            }
        )
    return rows


def summary_lines(result) -> list[str]:
    """What ``cptmarl fit`` prints: the parameters, the errors, what the data cannot identify."""
    m = result.metrics
    lines = [
        f"{result.spec.describe()} fitted to {result.data.source}: {m['n_train']} train rows"
        + (f", {m['n_test']} held out" if m["n_test"] else "")
        + f" ({m['wall_s']:.2f} s)"
    ]
    for row in parameter_rows(result):
        ci = row["ci95"]
        ci_text = f"  95% CI [{_fmt(ci[0])}, {_fmt(ci[1])}]" if ci else ""
        lines.append(f"  {row['name']:<9} {_fmt(row['estimate']):>9}{ci_text}  {row['status']}")
    if result.phi is not None and "phi" not in result.spec.scalar_names:
        lines.append(f"  phi       {_fmt(result.phi)}")
    err = f"  train MSE {_fmt(m['train_mse'])}"
    if "train_rmse" in m:
        err += f" (RMSE {_fmt(m['train_rmse'])})"
    if m["test_mse"] is not None:
        err += f", test MSE {_fmt(m['test_mse'])}"
    lines.append(err)
    for name, why in result.identifiability.not_identified.items():
        lines.append(f"  not identified: {name}: {why}")
    for a, b, r in result.identifiability.tradeoffs:
        lines.append(f"  trade-off: {a} and {b} (correlation {r:+.2f})")
    return lines


def metrics_record(result) -> dict[str, Any]:
    """``metrics.json``: ``train_mse``, ``test_mse``, ``n_train``, ``n_test``, ``wall_s`` first,
    then the rest of [`FitResult.metrics`][cptmarl.fit.FitResult.metrics]."""
    m = dict(result.metrics)
    first = {k: m.pop(k) for k in ("train_mse", "test_mse", "n_train", "n_test", "wall_s")}
    return {**first, **m, "data": result.data.source}


def fit_rows(result) -> tuple[list[str], list[dict[str, Any]]]:
    """``fit.csv``: the row's inputs, ``split`` (train/test), ``observed``, ``predicted``."""
    data = result.data
    inputs = dict(data.inputs)
    if not inputs:  # data built in Python without its text: write the lotteries
        inputs = {"outcomes": [format_list(r) for r in data.a.outcomes.tolist()]}
    columns = [*inputs, "split", "observed", "predicted"]
    split = ["train"] * len(data)
    for i in result.test_index.tolist():
        split[i] = "test"
    rows = []
    for i in range(len(data)):
        row = {c: inputs[c][i] for c in inputs}
        row.update(
            split=split[i],
            observed=f"{float(data.observed[i]):.10g}",
            predicted=f"{float(result.predicted[i]):.10g}",
        )
        rows.append(row)
    return columns, rows


def report_markdown(result, params_path: str = "params.json") -> str:
    """``report.md``: parameters with CIs (and TK92's values for Table 3), errors,
    identifiability (what cannot be identified and why, trade-offs, correlations)."""
    m = result.metrics
    ident = result.identifiability
    data = result.data
    out = [f"# CPT fit: {data.source}", ""]
    out.append(
        f"{result.spec.describe()} fitted to {len(data)} {data.kind} rows "
        f"({m['n_train']} train, {m['n_test']} held out by problem"
        + (f", test fraction {m['test_fraction']:g}, seed {m['seed']}" if m["n_test"] else "")
        + f"); loss {result.loss}; {m['starts']} starts, {m['starts_at_best']} of them at the "
        f"best loss; fit {m['wall_s']:.2f} s."
    )
    if data.citation:
        out += ["", f"Data: {data.citation}."]
    tk = data.source == "tk92-table3"
    out += ["", "## Parameters", ""]
    header = "| parameter | estimate | 95% bootstrap CI | asymptotic SE | status |"
    rule = "|---|---|---|---|---|"
    if tk:
        header += " TK92 |"
        rule += "---|"
    out += [header, rule]
    for row in parameter_rows(result):
        ci = row["ci95"]
        line = (
            f"| {row['name']} ({row['meaning']}) | {_fmt(row['estimate'])} | "
            f"{'[' + _fmt(ci[0]) + ', ' + _fmt(ci[1]) + ']' if ci else '-'} | "
            f"{_fmt(row['se']) if row['se'] is not None else '-'} | {row['status']} |"
        )
        if tk:
            line += f" {PUBLISHED.get(row['name'], '-')} |"
        out.append(line)
    if "bootstrap" in m:
        out += [
            "",
            f"CIs: percentiles of {m['bootstrap']} bootstrap refits (resampling "
            f"{m['bootstrap_unit']}s, {m['bootstrap_wall_s']:.1f} s).",
        ]
    out += ["", "## Errors", ""]
    unit = " (money units squared)" if data.kind == "ce" else " (on the rate of choosing B)"
    out.append(f"- train MSE {_fmt(m['train_mse'])}{unit}")
    if "train_rmse" in m:
        out.append(f"- train RMSE {_fmt(m['train_rmse'])}")
    if m["test_mse"] is not None:
        out.append(f"- test MSE {_fmt(m['test_mse'])} ({m['n_test']} rows)")
    out += ["", "## Identifiability", ""]
    if ident.not_identified:
        for name, why in ident.not_identified.items():
            out.append(
                f"- **{name} is not identified by these data**: {why}. It is held at "
                f"TK92's median {PUBLISHED.get(name, 1.0)} in `{params_path}`; set it with "
                f"`--fix {name}=VALUE`."
            )
    else:
        out.append("- every fitted parameter changes the predictions independently.")
    for name, where in ident.at_bound.items():
        out.append(f"- {name} ended at its {where}: the data push it past the fit's range.")
    for a, b, r in ident.tradeoffs:
        out.append(f"- {a} and {b} trade off (correlation {r:+.2f}).")
    out.append(f"- condition number of the scaled Jacobian: {_fmt(ident.condition_number, 3)}.")
    if ident.names:
        for key in ("bootstrap", "asymptotic"):
            if key not in ident.correlations:
                continue
            matrix = ident.correlations[key]
            out += ["", f"Correlations of the estimates ({key}):", ""]
            out.append("| | " + " | ".join(ident.names) + " |")
            out.append("|---" * (len(ident.names) + 1) + "|")
            for name, row in zip(ident.names, matrix, strict=True):
                out.append(f"| {name} | " + " | ".join(f"{v:+.2f}" for v in row) + " |")
    out += [
        "",
        "## Use",
        "",
        "A training config takes the fitted parameters as an agent profile:",
        "",
        "```yaml",
        f"agents: [{{fit: {params_path}}}, {{policy: bne}}]",
        "```",
        "",
    ]
    return "\n".join(out)


def recovery_markdown(recovery) -> str:
    """``recovery.md``: the per-parameter recovery errors."""
    ref = recovery.reference
    out = [
        f"# Parameter recovery: {ref.spec.describe()} on the design of {ref.data.source}",
        "",
        f"{recovery.metrics['draws']} data sets simulated from drawn parameters on the same "
        f"{len(ref.data)} rows ({recovery.noise}), each refitted from "
        f"{recovery.metrics['starts']} starts that do not know the truth; "
        f"{recovery.metrics['wall_s']:.1f} s in all.",
        "",
        "| parameter | true range | bias | MAE | RMSE | corr(true, fitted) |",
        "|---|---|---|---|---|---|",
    ]
    for name in recovery.names:
        e = recovery.errors[name]
        lo, hi = e["range"]
        out.append(
            f"| {name} | [{_fmt(lo, 3)}, {_fmt(hi, 3)}] | {_fmt(e['bias'], 3)} | "
            f"{_fmt(e['mae'], 3)} | {_fmt(e['rmse'], 3)} | {_fmt(e['corr'], 3)} |"
        )
    held = ref.identifiability.not_identified
    if held:
        out += ["", "Not recovered (the design cannot identify them): " + ", ".join(held) + "."]
    out.append("")
    return "\n".join(out)
