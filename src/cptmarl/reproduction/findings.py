"""The paper's findings as pre-registered statistics with decision rules.

Each ``Finding`` names the runs (presets) it needs, what it measures and how the verdict
follows from a 95% bootstrap CI over seeds (see ``cptmarl.reproduction.stats`` for the windows,
the settling iteration and the bootstrap). These definitions were written before any result was
looked at; they are not to be tuned to make a finding pass. The report prints the same text.

Metrics used (columns of the runner's ``metrics.csv``):

* Tag: the **predators' reward** — mean over predator agents of ``reward/<agent>``.
* Spread: ``reward/mean`` and **coverage** ``env/covered_landmarks@end`` (landmarks covered at
  the episodes' last step).
* Auction: group rewards — mean of ``reward/<agent>`` over the CPT bidders and over the
  risk-neutral bidders (``agents.json`` says which is which); learned bid functions from
  ``eval/bids.csv`` (bid on the value grid 0, 1, ..., v_max).

Verdict rules, all on the statistic's 95% CI [lo, hi]:

* claim "> c": reproduced if lo > c, not reproduced if hi <= c, else inconclusive;
* claim "< c": reproduced if hi < c, not reproduced if lo >= c, else inconclusive;
* equivalence "|d| < m": reproduced if -m < lo and hi < m, not reproduced if the CI lies wholly
  outside (-m, m), else inconclusive;
* a finding with several parts is reproduced if every part is, not reproduced if any part is not,
  inconclusive otherwise;
* floor rule (added after the first ``paper`` reproduction, where no Spread run ever covered a
  landmark): a coverage comparison in which both arms have zero final coverage in every seed is
  inconclusive — two runs stuck at the floor are evidence neither of a difference nor of
  equality. It can only turn a verdict into "inconclusive", never into "reproduced".
* Spread's two settings (added before any distance-reward run was looked at): F3-F5 are decided
  on arms trained on the distance reward, as the authors' public code trained Spread (presets
  ``spread-*-distance``); coverage is measured at episode end as before. The same statistics
  and rules on the paper-text indicator-reward arms are reported as F3-indicator to
  F5-indicator, floor rule included.
* The distributional variant's arms (ours; declared in the commit that added their presets,
  before any of them was run): F1-dist to F4-dist apply F1-F4's statistics and rules, floor
  rule included, to the presets of F1-F4 with the suffix ``-distributional`` (Figure 11).
"""

from __future__ import annotations

from collections.abc import Sequence

from cptmarl.reproduction import stats, theory_checks
from cptmarl.reproduction.finding_metrics import (
    BID_BINS,
    BNE_TOLERANCE,
    COVERAGE_MARGIN,
    DISTANCE,
    DISTRIBUTIONAL,
    DYNAMIC_VARIANCE_FACTOR,
    FLOOR_NOTE,
    INDICATOR,
    MODAL_BID_FRACTION,
    bne_bid,
    compute_f1,
    compute_f2,
    compute_f3,
    compute_f4,
    compute_f5,
    compute_f6,
    compute_f7,
    compute_f8,
    compute_theory,
    coverage,
    cpt_agents,
    greater_than_rule,
    less_than_rule,
    mean_bid,
    modal_bid_fraction,
    n_landmarks,
    neutral_agents,
    predator_reward,
    predators,
    prey,
)
from cptmarl.reproduction.finding_rules import NOT_RUN, Finding, FindingResult, Part
from cptmarl.reproduction.stats import RunData

__all__ = [
    "BID_BINS",
    "BNE_TOLERANCE",
    "COVERAGE_MARGIN",
    "DISTANCE",
    "DISTRIBUTIONAL",
    "DYNAMIC_VARIANCE_FACTOR",
    "FINDINGS",
    "FLOOR_NOTE",
    "INDICATOR",
    "MODAL_BID_FRACTION",
    "NOT_RUN",
    "Finding",
    "FindingResult",
    "Part",
    "bne_bid",
    "coverage",
    "cpt_agents",
    "evaluate_all",
    "finding_ids",
    "mean_bid",
    "modal_bid_fraction",
    "neutral_agents",
    "predator_reward",
    "predators",
    "prey",
]


def _cov_margin_text() -> str:
    return f"m = {COVERAGE_MARGIN:g} x number of landmarks"


def _build() -> list[Finding]:
    f = []
    f.append(
        Finding(
            "F1",
            "Simple Tag: moderate CPT (risk-seeking) gives reward spikes (higher variance) than "
            "the baseline",
            "fig1",
            ("tag-baseline", "tag-moderate"),
            (
                (
                    "variance",
                    "ratio (moderate / baseline) of the mean over seeds of the predators' "
                    "across-iteration reward std in the second half of training",
                    "> 1",
                ),
            ),
            compute_f1,
            (greater_than_rule(1.0),),
        )
    )
    f.append(
        Finding(
            "F2",
            "Simple Tag: extreme CPT (risk-averse) lowers mean reward and variance and delays "
            "convergence",
            "fig1",
            ("tag-baseline", "tag-extreme"),
            (
                (
                    "mean",
                    "difference (extreme - baseline) of the predators' second-half mean reward",
                    "< 0",
                ),
                (
                    "variance",
                    "ratio (extreme / baseline) of the predators' second-half across-iteration "
                    "reward std",
                    "< 1",
                ),
                (
                    "convergence",
                    "difference (extreme - baseline) of the settling iteration of the predators' "
                    "reward",
                    "> 0",
                ),
            ),
            compute_f2,
            (less_than_rule(0.0), less_than_rule(1.0), greater_than_rule(0.0)),
        )
    )
    f.append(
        Finding(
            "F3",
            "Simple Spread: moderate CPT learns faster early, with similar final coverage",
            "fig2",
            ("spread-baseline-distance", "spread-moderate-distance"),
            (
                (
                    "early",
                    "difference (moderate - baseline) of mean reward/mean over the first quarter "
                    "of iterations",
                    "> 0",
                ),
                (
                    "final coverage",
                    "difference (moderate - baseline) of final coverage (last tenth of iterations)",
                    f"|d| < m, {_cov_margin_text()}",
                ),
            ),
            compute_f3,
            (greater_than_rule(0.0), None),  # type: ignore[arg-type]  # margin bound in evaluate_all
        )
    )
    f.append(
        Finding(
            "F4",
            "Simple Spread: extreme CPT lowers final coverage",
            "fig2",
            ("spread-baseline-distance", "spread-extreme-distance"),
            (
                (
                    "final coverage",
                    "difference (extreme - baseline) of final coverage (last tenth of iterations)",
                    "< 0",
                ),
            ),
            compute_f4,
            (less_than_rule(0.0),),
        )
    )
    f.append(
        Finding(
            "F5",
            "Observability: a risk-seeking + risk-averse pair that sees each other's utilities "
            "keeps "
            "coverage at the opaque level",
            "fig3",
            ("spread-obs-opaque-distance", "spread-obs-mixed-distance"),
            (
                (
                    "final coverage",
                    "difference (transparent - opaque) of final coverage (last tenth of "
                    "iterations)",
                    f"> -m (non-inferiority), {_cov_margin_text()}",
                ),
            ),
            compute_f5,
            (None,),  # type: ignore[arg-type]
        )
    )
    # F3-F5 again in the paper's indicator-reward setting (same statistics, rules, floor rule)
    for paper in [x for x in f if x.id in ("F3", "F4", "F5")]:
        compute = {"F3": compute_f3, "F4": compute_f4, "F5": compute_f5}[paper.id]
        f.append(
            Finding(
                f"{paper.id}-indicator",
                f"(indicator reward, the paper's text) {paper.claim}",
                paper.figure,
                tuple(p.removesuffix(DISTANCE) for p in paper.presets),
                paper.definition,
                lambda runs, c=compute: c(runs, INDICATOR),
                paper.decide,
            )
        )
    for variant, fid in (
        ("spread-dynamic", "F6"),
        ("spread-dynamic-moderate", "F6-moderate"),
        ("spread-dynamic-extreme", "F6-extreme"),
    ):
        f.append(
            Finding(
                fid,
                f"Dynamic CPT parameters ({variant}): reward variance > "
                f"{DYNAMIC_VARIANCE_FACTOR:g}x baseline and no convergence",
                "fig4",
                ("spread-pair-baseline", variant),
                (
                    (
                        "variance",
                        "ratio (dynamic / baseline) of the mean over seeds of the second-half "
                        "across-iteration variance of reward/mean",
                        f"> {DYNAMIC_VARIANCE_FACTOR:g}",
                    ),
                    (
                        "no convergence",
                        "fraction of the dynamic run's seeds whose reward/mean converges "
                        "(settles by 80% of training)",
                        "< 0.5",
                    ),
                ),
                compute_f6(variant),
                (greater_than_rule(DYNAMIC_VARIANCE_FACTOR), less_than_rule(0.5)),
            )
        )
    f.append(
        Finding(
            "F7",
            "Auction: CPT bids are shifted right of neutral bids, with modal CPT bids near the "
            "maximum",
            "fig5",
            ("auction-cpt",),
            (
                (
                    "shift",
                    "per seed, mean over the value grid of (mean CPT bid - mean neutral bid)",
                    "> 0",
                ),
                (
                    "modal bid",
                    f"per seed, centre of the fullest of {BID_BINS} equal bins of the CPT bidders' "
                    "bids over the value grid, as a fraction of v_max",
                    f"> {MODAL_BID_FRACTION:g}",
                ),
            ),
            compute_f7,
            (greater_than_rule(0.0), greater_than_rule(MODAL_BID_FRACTION)),
        )
    )
    f.append(
        Finding(
            "F8",
            "Auction: CPT bidders earn more than neutral bidders early, and less (below zero) "
            "later",
            "fig6",
            ("auction-cpt",),
            (
                (
                    "early gap",
                    "per seed, mean over the first quarter of iterations of (CPT - neutral) group "
                    "reward",
                    "> 0",
                ),
                (
                    "late CPT reward",
                    "per seed, mean CPT group reward over the last quarter of iterations",
                    "< 0",
                ),
                (
                    "late gap",
                    "per seed, mean over the last quarter of iterations of (CPT - neutral) group "
                    "reward",
                    "< 0",
                ),
            ),
            compute_f8,
            (greater_than_rule(0.0), less_than_rule(0.0), less_than_rule(0.0)),
        )
    )
    f.append(
        Finding(
            "T1",
            "Theory check: risk-neutral bidders learn the Bayes-Nash bid (N-1)v/N",
            "fig5",
            ("auction-neutral",),
            (
                (
                    "distance to BNE",
                    "per seed, mean over the value grid of |mean learned bid - (N-1)v/N| / v_max",
                    f"< {BNE_TOLERANCE:g}",
                ),
            ),
            compute_theory,
            (less_than_rule(BNE_TOLERANCE),),
        )
    )
    # F7 and F8 again on the distributional variant's auction (ours; same statistics and rules)
    for paper in [x for x in f if x.id in ("F7", "F8")]:
        compute = compute_f7 if paper.id == "F7" else compute_f8
        f.append(
            Finding(
                f"{paper.id}-dist",
                f"(ours: the distributional variant as an extra arm) {paper.claim}",
                paper.figure,
                ("auction-cpt-distributional",),
                paper.definition,
                lambda runs, c=compute: c(runs, "auction-cpt-distributional"),
                paper.decide,
            )
        )
    # F1-F4 again on the distributional variant's arms (ours; same statistics and rules),
    # declared before the first run of their presets
    for paper in [x for x in f if x.id in ("F1", "F2", "F3", "F4")]:
        compute = {"F1": compute_f1, "F2": compute_f2, "F3": compute_f3, "F4": compute_f4}[paper.id]
        suffix = DISTRIBUTIONAL if paper.id in ("F1", "F2") else DISTANCE + DISTRIBUTIONAL
        f.append(
            Finding(
                f"{paper.id}-dist",
                f"(ours: the distributional variant's arms) {paper.claim}",
                "fig11",
                tuple(p + DISTRIBUTIONAL for p in paper.presets),
                paper.definition,
                lambda runs, c=compute, s=suffix: c(runs, s),
                paper.decide,
            )
        )
    f.extend(theory_checks.build(Finding, greater_than_rule, less_than_rule))
    return f


FINDINGS = _build()


def _bind_margins(finding: Finding, runs: dict[str, RunData]) -> Finding:
    """Fill in the coverage margin (depends on the run's number of landmarks)."""
    base_id = finding.id.removesuffix("-indicator").removesuffix("-dist")
    if base_id not in ("F3", "F5"):
        return finding
    key = finding.presets[0]
    m = COVERAGE_MARGIN * (n_landmarks(runs[key]) if key in runs else 3)
    if base_id == "F3":
        decide = (finding.decide[0], lambda e: stats.within(e, m))
    else:
        decide = (lambda e: stats.not_below(e, m),)
    return Finding(
        finding.id,
        finding.claim,
        finding.figure,
        finding.presets,
        finding.definition,
        finding.compute,
        decide,
    )


def evaluate_all(
    runs: dict[str, RunData], findings: Sequence[Finding] | None = None
) -> list[FindingResult]:
    """Evaluate every finding whose runs are present; the others come back as ``not run``."""
    out = []
    for finding in findings if findings is not None else FINDINGS:
        out.append(_bind_margins(finding, runs).evaluate(runs))
    return out


def finding_ids() -> list[str]:
    return [f.id for f in FINDINGS]
