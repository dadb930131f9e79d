"""report.md and a self-contained report.html (figures embedded as base64) for a reproduction.

Both are rendered from one list of blocks, so they always say the same thing.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cptmarl.reproduction import findings as fnd
from cptmarl.reproduction import stats
from cptmarl.reproduction.plan import PAPER_REPORT
from cptmarl.reproduction.profiles import EXPERIMENTS, PROFILES
from cptmarl.training import presets as presets_mod
from cptmarl.training.io import atomic_write_text

PAPER = (
    'Lalmohammed, Gupta, Shah, Ramji. "Modeling Human Behavior Without Humans: Prospect '
    'Theoretic Multi-Agent Reinforcement Learning", ICML 2025'
)

Block = tuple  # ("h", level, text[, anchor]) | ("p", text) | ("ul", [items])
#               | ("table", header, rows) | ("img", path, caption) | ("pre", text)
#               | ("summary", [SummaryRow])

#: Verdict -> (mark for Markdown, background colour for HTML). The verdict's word is always in
#: the cell too, so colour is never the only cue (red and green alone fail colour-blind readers).
VERDICT_STYLE: dict[str, tuple[str, str]] = {
    stats.REPRODUCED: ("✅", "#1a9850"),
    stats.NOT_REPRODUCED: ("❌", "#d73027"),
    stats.INCONCLUSIVE: ("⚪", "#f0a202"),
    fnd.NOT_RUN: ("—", "#9e9e9e"),
}
THUMB_SCALE = 0.12  # thumbnails in the summary: this fraction of the figure's PNG size


@dataclass(frozen=True)
class SummaryRow:
    """One finding on the report's first screen."""

    id: str
    claim: str
    verdict: str
    effect: str  # each part's value [95% CI]
    figure: str  # figure id, e.g. "fig2"
    thumb: Path | None  # the figure's PNG, shown small
    #: the verdict comes from runs below the check's declared budget
    preview: bool = False
    #: for a preview: the committed paper profile's verdict at the declared budget
    at_paper_budget: str | None = None


def _ci_width(e) -> str:
    width = e.hi - e.lo
    return f"{width:.3g}" if np.isfinite(width) else "nan"


#: What the report says, instead of ``0 [nan, nan]``, for a coverage comparison the floor rule
#: decided: both arms covered no landmark in any seed, so there is no difference to estimate.
FLOOR_WORDS = "both arms cover no landmark in any seed: nothing to compare (floor rule)"


def _at_floor(r, p) -> bool:
    """Whether part ``p`` of finding ``r`` is a comparison stopped by the floor rule (its
    estimate is 0 without a CI, and the finding's details say why)."""
    e = p.estimate
    return (
        e.value == 0.0
        and not np.isfinite(e.lo)
        and not np.isfinite(e.hi)
        and fnd.FLOOR_NOTE in (r.details or "")
    )


#: What the report says, instead of ``nan [nan, nan]``, for a statistic the runs cannot give
#: (a second-half spread of a run of two iterations): no estimate, so no verdict from it.
NO_ESTIMATE_WORDS = "no estimate: too few iterations or seeds for this statistic"
#: ... and for an estimate without a CI (one seed, or no spread to resample)
NO_CI_WORDS = "[no CI: too few seeds]"


def _value(r, p, width: bool = False) -> str:
    """A part's value and 95% CI (and the CI's width), or the words for a comparison the
    floor rule stopped or a statistic the runs cannot give."""
    if _at_floor(r, p):
        return FLOOR_WORDS
    e = p.estimate
    if not np.isfinite(e.value):
        return NO_ESTIMATE_WORDS
    if not (np.isfinite(e.lo) and np.isfinite(e.hi)):
        return f"{e.value:.3g} {NO_CI_WORDS}"  # as Estimate.fmt writes the value
    text = e.fmt()
    return f"{text}, width {_ci_width(e)}" if width else text


def _effect(r) -> str:
    """Each part's value and 95% CI on one line (the full table adds the CI widths)."""
    if not r.parts:
        return "—"
    if len(r.parts) == 1:
        return _value(r, r.parts[0])
    return "; ".join(f"({p.label}) {_value(r, p)}" for p in r.parts)


def summary_rows(rep) -> list[SummaryRow]:
    """The first screen: per finding its claim, verdict, effect with CI, and figure."""
    from cptmarl.reproduction.plan import paper_verdicts

    paper = paper_verdicts() if rep.previews else {}
    rows = []
    for r in rep.findings:
        pngs = [p for p in rep.figures.get(r.figure, []) if p.suffix == ".png"]
        thumb = pngs[0] if pngs else None
        preview = r.id in rep.previews
        at_paper = paper.get(r.id, "not in it") if preview else None
        rows.append(
            SummaryRow(r.id, r.claim, r.verdict, _effect(r), r.figure, thumb, preview, at_paper)
        )
    return rows


#: The summary's column beside a preview's verdict.
AT_PAPER_BUDGET = "at the paper's budget"


#: The mark after a verdict whose runs trained below the check's declared budget.
PREVIEW = "preview"


def preview_note(rep) -> tuple[str, str] | None:
    """When some verdicts are previews: a sentence for the report's first line (the summary
    must still fit one screen) and the full note below the summary; None when none is."""
    previews = rep.previews
    if not previews:
        return None
    first = (
        f" **Preview:** {len(previews)} of {len(rep.findings)} verdicts come from runs below "
        f"their checks' declared budgets; the verdicts at those budgets: `{PAPER_REPORT}` (the "
        "committed paper profile)."
    )
    full = (
        f"**Preview:** the verdicts marked *{PREVIEW}* come from runs trained below their "
        f"checks' declared budgets (listed under Settings and budgets). They show the pipeline "
        "at work, not whether the claims hold at those budgets. The verdicts at the declared "
        f"budgets are in the committed paper profile, `{PAPER_REPORT}` in the cptmarl "
        "repository (`cptmarl reproduce --profile paper`, about 110 min on 2 cores)."
    )
    return first, full


def shortfall_lines(rep) -> list[str]:
    """Each run below its declared budget, once: ``"preset: iterations 30 < 100, ..."``."""
    seen: list[str] = []
    for reasons in rep.previews.values():
        seen += [r for r in reasons if r not in seen]
    return seen


def _fmt_s(seconds: float) -> str:
    seconds = float(seconds)
    if seconds < 120:
        return f"{seconds:.1f} s"
    return f"{seconds / 60:.1f} min"


def run_seconds(rep) -> dict[str, float]:
    """Each run's own recorded cost in seconds: training and evaluation as ``reproduce`` timed
    them over all its invocations (``reproduce_timing.json``); for a run whose training was not
    timed there (e.g. copied in from another reproduction), the sum of its iterations'
    ``wall_s`` in ``metrics.csv`` stands for its training."""
    out: dict[str, float] = {}
    for rec in rep.records:
        train = float(rec.train_s)
        run = rep.runs.get(rec.preset)
        if train <= 0 and run is not None and run.has("wall_s"):
            # every seed's row of an iteration carries the same wall_s (seeds train stacked)
            train = float(np.nansum(np.nanmax(run.col("wall_s"), axis=0)))
        out[rec.preset] = train + float(rec.eval_s)
    return out


def cost_lines(rep) -> list[str]:
    """The wall time of the invocations in this folder, and what a fresh run of the profile
    costs: the runs' own recorded times, in all and shared out over ``rep.jobs`` at a time."""
    kept = sum(rec.status == "kept" for rec in rep.records)
    trained = len(rep.records) - kept
    lines = [
        f"Total wall time of the invocations in this folder: {_fmt_s(rep.wall_s)} "
        f"({rep.jobs} run(s) at a time); the last one trained {trained} run(s) and kept {kept} "
        "finished before"
    ]
    seconds = run_seconds(rep)
    total = sum(seconds.values())
    if total > 0:
        jobs = max(1, min(rep.jobs, len(seconds)))
        at_once = (
            f", so about {_fmt_s(total / jobs)} of wall time with {jobs} at a time (an estimate: "
            "their sum shared out evenly)"
            if jobs > 1
            else ""
        )
        lines.append(
            f"A fresh run of this profile: its {len(seconds)} runs' own recorded times "
            f"(training and evaluation) add up to {_fmt_s(total)}{at_once}"
        )
    return lines


def build_blocks(rep) -> list[Block]:
    """The report's content; ``rep`` is a ``cptmarl.reproduction.reproduce.Reproduction``."""

    b: list[Block] = []
    b.append(("h", 1, "cptmarl reproduction report"))
    note = preview_note(rep)
    short = (
        " — far below the paper's budget: these verdicts describe short runs"
        if rep.profile != "paper" and note is None
        else ""
    )
    theory = rep.theory_seeds or rep.seeds
    first_seed = getattr(rep, "first_seed", 0)
    first = note[0] if note is not None else ""
    b.append(("p", f"Paper: {PAPER}. Profile: **{rep.profile}**, {rep.seeds_label}{short}.{first}"))
    b.append(("summary", summary_rows(rep)))
    counts: dict[str, int] = {}
    for r in rep.findings:
        counts[r.verdict] = counts.get(r.verdict, 0) + 1
    summary = ", ".join(f"{v}: {n}" for v, n in sorted(counts.items())) or "no findings evaluated"
    b.append(
        (
            "ul",
            [
                f"Generated: {_dt.datetime.now(_dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}",
                f"Profile: **{rep.profile}** — {PROFILES[rep.profile]['description']}",
                f"Seeds per variant: {rep.seeds} (seeds {first_seed}..{first_seed + rep.seeds - 1})"
                + (
                    f"; theory checks (T-findings): {theory} "
                    f"(seeds {first_seed}..{first_seed + theory - 1})"
                    if theory != rep.seeds
                    else ""
                ),
                f"Figures: {', '.join(rep.figures_selected)}",
                *cost_lines(rep),
                "Machine: " + "; ".join(f"{k} {v}" for k, v in rep.machine.items()),
                f"Verdicts: {summary}",
            ],
        )
    )
    if note is not None:
        b.append(("p", note[1]))
    elif rep.profile != "paper":
        b.append(
            (
                "p",
                f"**Caution:** the `{rep.profile}` profile trains far below the paper's budget; "
                "its verdicts describe these short runs, not the paper's claims at full budget. "
                "Run `cptmarl reproduce --profile paper` for that.",
            )
        )

    # ---- findings table
    b.append(("h", 2, "Findings"))
    b.append(
        (
            "p",
            "Each statistic and decision rule below was fixed in code "
            "(`cptmarl.reproduction.findings`) before any result was seen. CIs are 95% "
            "percentile bootstrap intervals over seeds.",
        )
    )
    rows = []
    for r in rep.findings:
        if r.verdict == fnd.NOT_RUN:
            rows.append([r.id, r.claim, "—", "—", "—", f"not run (missing {', '.join(r.missing)})"])
            continue
        stat = "<br>".join(f"({p.label}) {p.statistic}" for p in r.parts)
        meas = "<br>".join(f"({p.label}) {_value(r, p, width=True)}" for p in r.parts)
        rule = "<br>".join(f"({p.label}) {p.rule}: {p.verdict}" for p in r.parts)
        label = f"**{r.verdict}**" + (f" ({PREVIEW})" if r.id in rep.previews else "")
        rows.append([r.id, r.claim, stat, meas, rule, label])
    b.append(
        (
            "table",
            [
                "id",
                "claim",
                "statistic",
                "value [95% CI], CI width",
                "rule: part verdict",
                "verdict",
            ],
            rows,
        )
    )
    if any(r.id.startswith("T") and r.id != "T1" for r in rep.findings):
        b.append(
            (
                "p",
                "T1′–T5 are our theory checks of the `distributional` variant, not the paper's "
                "findings: learned bids and choices against curves computed exactly by "
                "`cptmarl.theory` and `cptmarl.envs.lottery`. T5 says which specification the "
                "paper's overbidding claim (F7) needs: with reference point 0 a CPT bidder's best "
                "response lies *below* Bayes–Nash (T2), and only a reference point above 0 "
                "(losing is then a loss) puts it above. Every seed's statistic, against the "
                "check's per-seed tolerance: `seed_tails.md`.",
            )
        )
    details = [f"{r.id}: {r.details}" for r in rep.findings if r.details]
    if details:
        b.append(("h", 3, "Per-seed numbers behind each finding"))
        b.append(("ul", details))

    # ---- figures
    b.append(("h", 2, "Figures"))
    from cptmarl.reproduction.figures import FIGURE_FILES

    for f in rep.figures_selected:
        title = EXPERIMENTS[f][0]
        b.append(("h", 3, f"{f}: {title}", f))
        pngs = [p for p in rep.figures.get(f, []) if p.suffix == ".png"]
        for p in pngs:
            b.append(("img", p, f"{FIGURE_FILES[f]} — runs: {', '.join(EXPERIMENTS[f][1])}"))
        if f in rep.figure_notes:
            b.append(("p", f"Note: {rep.figure_notes[f]}"))

    # ---- settings
    b.append(("h", 2, "Settings and budgets"))
    srows = []
    for rec in rep.records:
        m = rep.mappings.get(rec.preset, {})
        frames = m.get("iterations", 0) * m.get("num_envs", 0) * m.get("steps_per_iteration", 0)
        prov = presets_mod.provenance(rec.preset)
        srows.append(
            [
                rec.preset,
                f"{m.get('env')} {m.get('env_kwargs', {})}",
                m.get("variant", "maddpg"),
                "<br>".join(presets_mod.agents_summary(m.get("agents", "neutral"))),
                f"{m.get('iterations')} it x {m.get('num_envs')} envs x "
                f"{m.get('steps_per_iteration')} "
                f"steps ({frames} frames/seed); {m.get('updates_per_iteration')} upd x batch "
                f"{m.get('batch_size')}",
                f"{rec.status}; train {_fmt_s(rec.train_s)}, eval {_fmt_s(rec.eval_s)}",
                f"CPT params: {prov.get('cpt_params', '?')}",
            ]
        )
    b.append(
        ("table", ["preset", "env", "variant", "agents", "budget", "run", "provenance"], srows)
    )
    shortfalls = shortfall_lines(rep)
    if shortfalls:
        b.append(
            (
                "p",
                "Runs below their declared budget (the preset's values and the paper profile's "
                "seeds); the verdicts that use them are previews:",
            )
        )
        b.append(("ul", shortfalls))
    b.append(
        (
            "p",
            "Every other setting is the preset's (see `cptmarl presets NAME`). Table 1 values "
            "come from the paper's Table 1 as reproduced in the authors' public repository "
            "README; choices of ours (agent counts of the two-agent rows, iterations within the "
            "paper's 100-200 range, which agents carry CPT) are marked in each preset's "
            "`paper_ref.provenance`.",
        )
    )

    # ---- diagnostics: how strongly CPT acted on the actor updates
    drows = []
    for name, run in rep.runs.items():
        for agent in run.agent_names:
            col = f"scale/{agent}"
            risk = next((a.get("risk") for a in run.agents if a["name"] == agent), "?")
            if risk != "cpt" or not run.has(col):
                continue
            sc = run.col(col)
            sc = sc[np.isfinite(sc)]
            phi = run.col(f"phi/{agent}") if run.has(f"phi/{agent}") else np.array([np.nan])
            phi = phi[np.isfinite(phi)]
            if sc.size == 0:
                continue
            drows.append(
                [
                    name,
                    agent,
                    f"{sc.mean():.4g}",
                    f"{sc.min():.4g} .. {sc.max():.4g}",
                    f"{phi.mean():.4g}" if phi.size else "—",
                ]
            )
    if drows:
        b.append(("h", 2, "Diagnostics: CPT actor scaling"))
        b.append(
            (
                "p",
                "exp(nu*Phi) multiplies each CPT agent's actor loss (paper Eq. 8-9). Adam is "
                "nearly invariant to a constant loss scale, so values near a constant mean the "
                "scaling changed little; this table lets the reader judge how much CPT acted.",
            )
        )
        b.append(
            (
                "table",
                ["run", "agent", "mean exp(nu*Phi)", "range", "mean Phi"],
                drows,
            )
        )

    # ---- statistics
    b.append(("h", 2, "Statistics and decision rules"))
    b.append(("pre", (stats.__doc__ or "").strip()))
    b.append(("pre", (fnd.__doc__ or "").strip()))
    b.append(
        (
            "ul",
            [
                f"Coverage equivalence / non-inferiority margin m = {fnd.COVERAGE_MARGIN:g} x "
                "number of landmarks.",
                f"Dynamic-variance factor: {fnd.DYNAMIC_VARIANCE_FACTOR:g}.",
                f"'Near the maximum': modal bid >= {fnd.MODAL_BID_FRACTION:g} x v_max "
                f"({fnd.BID_BINS} bins).",
                f"Bayes-Nash tolerance: {fnd.BNE_TOLERANCE:g} x v_max.",
                f"Bootstrap: {stats.N_BOOT} resamples, seed {stats.BOOT_SEED}, level "
                f"{stats.LEVEL:g}.",
                "With few seeds (e.g. 3 or 5) the bootstrap CI is narrow-biased; "
                "inconclusive verdicts are expected at small budgets.",
            ],
        )
    )
    return b


# --------------------------------------------------------------------------- renderers
def _md_cell(text: Any) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def render_markdown(blocks: list[Block], base: Path) -> str:
    out: list[str] = []
    for blk in blocks:
        kind = blk[0]
        if kind == "h":
            out.append("#" * blk[1] + " " + blk[2])
        elif kind == "summary":
            paper = any(r.at_paper_budget is not None for r in blk[1])
            extra = f" {AT_PAPER_BUDGET} |" if paper else ""
            out.append(f"| id | claim | verdict |{extra} effect [95% CI] | figure |")
            out.append("|---|---|---|---|---|" + ("---|" if paper else ""))
            for r in blk[1]:
                mark = VERDICT_STYLE.get(r.verdict, ("", ""))[0]
                verdict = f"{mark} **{r.verdict}**" + (f" ({PREVIEW})" if r.preview else "")
                fig = r.figure
                if r.thumb is not None:
                    rel = Path(r.thumb).resolve().relative_to(base.resolve()).as_posix()
                    fig = f'<a href="{rel}"><img src="{rel}" width="120" alt="{r.figure}"></a>'
                cells = [r.id, r.claim, verdict]
                if paper:
                    cells.append(r.at_paper_budget or "")
                cells += [r.effect, fig]
                out.append("| " + " | ".join(_md_cell(c) for c in cells) + " |")
        elif kind == "p":
            out.append(blk[1])
        elif kind == "ul":
            out.extend(f"- {item}" for item in blk[1])
        elif kind == "table":
            header, rows = blk[1], blk[2]
            out.append("| " + " | ".join(_md_cell(h) for h in header) + " |")
            out.append("|" + "---|" * len(header))
            out.extend("| " + " | ".join(_md_cell(c) for c in row) + " |" for row in rows)
        elif kind == "img":
            rel = Path(blk[1]).resolve().relative_to(base.resolve())
            out.append(f"![{blk[2]}]({rel.as_posix()})")
            out.append(f"*{blk[2]}*")
        elif kind == "pre":
            out.append("```\n" + blk[1] + "\n```")
        out.append("")
    return "\n".join(out)


def _inline_html(text: str) -> str:
    """Escape, then allow the few inline marks the blocks use: **bold**, `code`, <br>."""
    s = html.escape(str(text), quote=False).replace("&lt;br&gt;", "<br>")
    parts = s.split("**")
    s = "".join(f"<b>{p}</b>" if i % 2 else p for i, p in enumerate(parts))
    parts = s.split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))


def render_html(blocks: list[Block]) -> str:
    out = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>cptmarl reproduction "
        "report</title>",
        "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.4}"
        "table{border-collapse:collapse;font-size:0.85em}td,th{border:1px solid #bbb;padding:4px;"
        "vertical-align:top}pre{background:#f4f4f4;padding:8px;white-space:pre-wrap}"
        "img{max-width:100%}"
        "h1{margin:0.2em 0;font-size:1.6em}"
        "#summary table{font-size:11px;line-height:1.15;width:100%}"
        "#summary td,#summary th{padding:1px 4px;vertical-align:middle}"
        "#summary td.effect{font-size:10px}"
        ".verdict{color:#fff;font-weight:bold;white-space:nowrap;text-align:center}"
        "img.thumb{height:26px;max-width:none;display:block}</style></head><body>",
    ]
    for blk in blocks:
        kind = blk[0]
        if kind == "h":
            anchor = f" id='{html.escape(blk[3])}'" if len(blk) > 3 else ""
            out.append(f"<h{blk[1]}{anchor}>{_inline_html(blk[2])}</h{blk[1]}>")
        elif kind == "summary":
            out.append(_summary_html(blk[1]))
        elif kind == "p":
            out.append(f"<p>{_inline_html(blk[1])}</p>")
        elif kind == "ul":
            out.append("<ul>" + "".join(f"<li>{_inline_html(i)}</li>" for i in blk[1]) + "</ul>")
        elif kind == "table":
            head = "".join(f"<th>{_inline_html(h)}</th>" for h in blk[1])
            body = "".join(
                "<tr>" + "".join(f"<td>{_inline_html(c)}</td>" for c in row) + "</tr>"
                for row in blk[2]
            )
            out.append(f"<table><tr>{head}</tr>{body}</table>")
        elif kind == "img":
            data = base64.b64encode(Path(blk[1]).read_bytes()).decode("ascii")
            out.append(
                f"<figure><img alt='{html.escape(blk[2])}' src='data:image/png;base64,{data}'>"
                f"<figcaption>{_inline_html(blk[2])}</figcaption></figure>"
            )
        elif kind == "pre":
            out.append(f"<pre>{html.escape(blk[1])}</pre>")
    out.append("</body></html>")
    return "\n".join(out)


def _thumbnail(png: Path) -> bytes:
    """A small PNG of ``png`` (``THUMB_SCALE`` of its size), for the summary."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import image

    buf = io.BytesIO()
    image.thumbnail(str(png), buf, scale=THUMB_SCALE)
    return buf.getvalue()


def _summary_html(rows: list[SummaryRow]) -> str:
    """The first screen: a table with a line per finding, verdicts colour-coded."""
    paper = any(r.at_paper_budget is not None for r in rows)
    names = ("id", "claim", "verdict") + ((AT_PAPER_BUDGET,) if paper else ())
    head = "".join(f"<th>{h}</th>" for h in (*names, "effect [95% CI]", "figure"))
    body = []
    for r in rows:
        colour = VERDICT_STYLE.get(r.verdict, ("", "#9e9e9e"))[1]
        fig = html.escape(r.figure)
        if r.thumb is not None:
            data = base64.b64encode(_thumbnail(Path(r.thumb))).decode("ascii")
            fig = (
                f"<a href='#{fig}'><img class='thumb' alt='{fig}' "
                f"src='data:image/png;base64,{data}'></a>"
            )
        slug = r.verdict.replace(" ", "-")
        preview = f" <small>({PREVIEW})</small>" if r.preview else ""
        body.append(
            f"<tr class='finding' data-verdict='{slug}' data-preview='{str(r.preview).lower()}'>"
            f"<td><b>{html.escape(r.id)}</b></td>"
            f"<td>{_inline_html(r.claim)}</td>"
            f"<td class='verdict' style='background:{colour}'>{html.escape(r.verdict)}"
            f"{preview}</td>"
            + (f"<td class='paper'>{html.escape(r.at_paper_budget or '')}</td>" if paper else "")
            + f"<td class='effect'>{_inline_html(r.effect)}</td><td>{fig}</td></tr>"
        )
    return (
        "<section id='summary'><table><tr>" + head + "</tr>" + "".join(body) + "</table></section>"
    )


def write_report(rep) -> tuple[Path, Path]:
    """Write ``report.md`` and ``report.html`` into ``rep.out_dir``; returns both paths."""
    blocks = build_blocks(rep)
    md = rep.out_dir / "report.md"
    htm = rep.out_dir / "report.html"
    # atomically: a kill or a full disk leaves the previous report or none, never half of one
    atomic_write_text(md, render_markdown(blocks, rep.out_dir))
    atomic_write_text(htm, render_html(blocks))
    return md, htm
