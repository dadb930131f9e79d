"""The outputs of per-subject fits and of mixtures: ``subjects.csv``, ``types.csv``, the
``types`` of ``params.json``, ``report.md`` sections, the lines the CLI prints and the figure of
each type's weighting functions. Pure functions (no files here)."""

from __future__ import annotations

import io
import math
from typing import Any

import torch

from cptmarl.cpt import weight_gain, weight_loss
from cptmarl.fit.likelihood import DOMAINS


def _g(x: float) -> str:
    return "" if x is None or not math.isfinite(x) else f"{x:.6g}"


def params_dict(params) -> dict[str, Any]:
    """A type's [`CPTParams`][cptmarl.cpt.CPTParams] as ``params.json`` stores them."""
    out = params.to_dict()
    if out.get("pwl_gain") is None:
        out.pop("pwl_gain", None)
        out.pop("pwl_loss", None)
    if out.get("weighting") not in ("llo", "prelec2"):
        out.pop("elevation_gain", None)
        out.pop("elevation_loss", None)
    return out


# ----------------------------------------------------------------------------- subjects
def subjects_rows(fits) -> tuple[list[str], list[dict[str, str]]]:
    """``subjects.csv``: subject, rows, each parameter with its 95% interval, the sigmas, the
    log-likelihood, ``identified`` (yes/no) and the flags that say why not."""
    columns = ["subject", "rows"]
    for n in fits.names:
        columns += [n, f"{n}_lo", f"{n}_hi"]
    columns += [f"sigma_{d}" for d in DOMAINS] + ["log_likelihood", "identified", "flags"]
    rows = []
    for i, label in enumerate(fits.labels):
        row = {"subject": label, "rows": str(int(fits.rows[i]))}
        for j, n in enumerate(fits.names):
            row[n] = _g(float(fits.estimates[i, j]))
            row[f"{n}_lo"] = _g(float(fits.ci95[i, j, 0]))
            row[f"{n}_hi"] = _g(float(fits.ci95[i, j, 1]))
        for d, name in enumerate(DOMAINS):
            row[f"sigma_{name}"] = _g(float(fits.sigma[i, d]))
        row["log_likelihood"] = _g(float(fits.log_likelihood[i]))
        row["identified"] = "no" if fits.flags[i] else "yes"
        row["flags"] = "; ".join(fits.flags[i])
        rows.append(row)
    return columns, rows


def subjects_summary(fits) -> list[str]:
    """Median and quartiles of each parameter over the identified subjects."""
    keep = torch.tensor(fits.identified)
    m = fits.metrics
    lines = [
        f"per-subject fits: {m['n_subjects']} subjects, {m['n_identified']} identified, "
        f"{m['n_subjects'] - m['n_identified']} flagged ({m['wall_s']:.1f} s)"
    ]
    if bool(keep.any()):
        est = fits.estimates[keep]
        q = torch.quantile(est, torch.tensor([0.25, 0.5, 0.75], dtype=est.dtype), dim=0)
        for j, n in enumerate(fits.names):
            lines.append(
                f"  {n:<15} median {q[1, j]:.3f}  (quartiles {q[0, j]:.3f}, {q[2, j]:.3f})"
            )
    return lines


def subjects_markdown(fits) -> str:
    lines = ["", "## Per-subject fits", ""]
    lines += [f"    {x}" for x in subjects_summary(fits)]
    lines += [
        "",
        "Intervals: Wald (estimate +- 1.96 se from each subject's information). A subject is "
        "flagged (`identified = no` in `subjects.csv`, with the reasons) when a domain has no "
        "rows, its information matrix is singular or ill-conditioned, a parameter ends at a "
        "bound, or an interval is wider than the parameter's range.",
        "",
    ]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- mixtures
def types_rows(mix) -> tuple[list[str], list[dict[str, str]]]:
    """``types.csv``: each subject's posterior type probabilities, its most likely type and
    its sigmas."""
    c = len(mix.types)
    columns = ["subject", *[f"p_type{t + 1}" for t in range(c)], "type"]
    columns += [f"sigma_{d}" for d in DOMAINS]
    rows = []
    for i, label in enumerate(mix.labels):
        post = mix.posterior[i]
        row = {"subject": label, "type": str(int(post.argmax()) + 1)}
        row.update({f"p_type{t + 1}": f"{float(post[t]):.6g}" for t in range(c)})
        row.update({f"sigma_{d}": _g(float(mix.sigma[i, j])) for j, d in enumerate(DOMAINS)})
        rows.append(row)
    return columns, rows


def types_record(mix) -> list[dict[str, Any]]:
    """The ``types`` list of ``params.json``: ``{share, params}`` (and intervals)."""
    out = []
    for t, params in enumerate(mix.params):
        entry: dict[str, Any] = {"share": float(mix.shares[t]), "params": params_dict(params)}
        if mix.ci95:
            entry["ci95"] = {k: v[t] for k, v in mix.ci95.items()}
        out.append(entry)
    return out


def mixture_record(mix) -> dict[str, Any]:
    """``mixture.json``: criteria, restarts, shares and type parameters."""
    return {
        "types": len(mix.types),
        "log_likelihood": mix.log_likelihood,
        "bic": mix.bic,
        "icl": mix.icl,
        "nec": mix.nec,
        "entropy": mix.entropy,
        "log_likelihood_one_type": mix.single.metrics["log_likelihood"],
        "bic_one_type": mix.single.metrics["bic"],
        "restarts": mix.restarts,
        "restarts_at_best": mix.restarts_at_best,
        "restart_log_likelihoods": mix.restart_log_likelihoods,
        "shares": mix.shares.tolist(),
        "type_params": mix.types,
        "fitted": mix.names,
        "ci95": mix.ci95,
        **mix.metrics,
        "data": mix.data.source,
    }


def mixture_lines(mix) -> list[str]:
    """What the CLI prints for a mixture."""
    c = len(mix.types)
    m = mix.metrics
    lines = [
        f"{c}-type mixture on {m['n_ces']} CEs of {m['n_subjects']} subjects: "
        f"log-likelihood {mix.log_likelihood:.2f}, BIC {mix.bic:.1f}, ICL {mix.icl:.1f}, "
        f"NEC {_g(mix.nec) or 'n/a'} ({m['wall_s']:.1f} s, {m['em_iterations']} EM iterations)",
        f"  restarts: {mix.restarts_at_best} of {mix.restarts} reached the best log-likelihood",
    ]
    header = "  " + " " * 15 + "".join(f"{'type ' + str(t + 1):>20}" for t in range(c))
    lines.append(header)

    def cell(value: float, ci) -> str:
        text = f"{value:.3f}"
        if ci is not None:
            text += f" [{ci[0]:.2f},{ci[1]:.2f}]"
        return f"{text:>20}"

    share_ci = mix.ci95.get("share")
    lines.append(
        "  share          "
        + "".join(cell(float(mix.shares[t]), share_ci[t] if share_ci else None) for t in range(c))
    )
    for name in mix.names:
        ci = mix.ci95.get(name)
        lines.append(
            f"  {name:<15}"
            + "".join(cell(mix.types[t][name], ci[t] if ci else None) for t in range(c))
        )
    return lines


def mixture_markdown(mix) -> str:
    lines = [f"# CPT mixture: {mix.data.source}", ""]
    lines += [f"    {x}" for x in mixture_lines(mix)]
    lines += [
        "",
        f"One type: log-likelihood {mix.single.metrics['log_likelihood']:.2f}, BIC "
        f"{mix.single.metrics['bic']:.1f}. Restart log-likelihoods: "
        + ", ".join(f"{v:.2f}" for v in sorted(mix.restart_log_likelihoods, reverse=True))
        + ".",
        "",
        "Model (Bruhin, Fehr-Duda & Epper 2010): each subject is one of the types, with "
        "probability its share; every CE is normal around the type's CE with sd sigma_{i,d} * "
        "(z_max - z_min), the sigmas per subject and domain shared across types. EM from "
        "random partitions of the subjects; intervals (when a bootstrap ran) are percentiles "
        "over resamples of subjects, each refitted by EM from the optimum. `types.csv` holds "
        "each subject's posterior type probabilities.",
        "",
    ]
    return "\n".join(lines)


def types_figure(mix) -> bytes:
    """Each type's ``w+(p)`` and ``w-(p)`` (two panels), labelled with its share."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    p = torch.linspace(0.0, 1.0, 401, dtype=torch.float64)
    fig = Figure(figsize=(9.5, 4.3))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    for ax, side, fn in (
        (axes[0], "gains: w+(p)", weight_gain),
        (axes[1], "losses: w-(p)", weight_loss),
    ):
        ax.plot([0, 1], [0, 1], color="0.6", lw=0.8, ls="--")
        for t, params in enumerate(mix.params):
            ax.plot(
                p, fn(p, params), lw=2, label=f"type {t + 1} ({100 * float(mix.shares[t]):.0f}%)"
            )
        ax.set_title(side)
        ax.set_xlabel("p")
        ax.set_aspect("equal")
        ax.legend(loc="upper left", fontsize=8)
    axes[0].set_ylabel("w(p)")
    fig.suptitle(f"{len(mix.params)}-type mixture: {mix.data.source}", fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()
