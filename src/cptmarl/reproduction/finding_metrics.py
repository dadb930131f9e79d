"""The statistics of the paper's findings, computed from the runs' metrics and bid functions.

Each ``compute_*`` takes the runs by preset name and returns ``(estimates, details)``: one
bootstrap [`Estimate`][cptmarl.reproduction.stats.Estimate] per part of the finding (in the
order of its definition in [`cptmarl.reproduction.findings`][]) and a line of per-seed numbers
for the report. A metric a run lacks raises ``KeyError`` (the finding is then "not run").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from cptmarl.reproduction import stats
from cptmarl.reproduction.stats import Estimate, RunData

#: Equivalence / non-inferiority margin for coverage, as a fraction of the number of landmarks.
COVERAGE_MARGIN = 0.10
#: Finding 6: the dynamic variants' reward variance must exceed this multiple of the baseline's.
DYNAMIC_VARIANCE_FACTOR = 1.5
#: Finding 7: "near the maximum" means the modal bid is at least this fraction of v_max.
MODAL_BID_FRACTION = 0.8
#: Number of equal-width histogram bins over [0, v_max] for the modal bid.
BID_BINS = 20
#: Theory check: mean |learned bid - Bayes-Nash bid| must stay below this fraction of v_max.
BNE_TOLERANCE = 0.10


def predators(run: RunData) -> list[str]:
    """Predator agents of a Simple Tag run (names starting 'predator' or 'adversary')."""
    names = [a for a in run.agent_names if a.startswith(("predator", "adversary"))]
    return names or run.agent_names[:1]


def prey(run: RunData) -> list[str]:
    pred = set(predators(run))
    return [a for a in run.agent_names if a not in pred]


def cpt_agents(run: RunData) -> list[str]:
    return run.agents_where(lambda a: a.get("risk") == "cpt")


def neutral_agents(run: RunData) -> list[str]:
    return run.agents_where(lambda a: a.get("risk") != "cpt")


def predator_reward(run: RunData) -> np.ndarray:
    return run.group_reward(predators(run))


def coverage(run: RunData) -> np.ndarray:
    return run.col("env/covered_landmarks@end")


def n_landmarks(run: RunData) -> int:
    kwargs = run.config.get("env_kwargs") or {}
    return int(kwargs.get("n_landmarks", 3))


def per_seed(matrix: np.ndarray, fn: Callable[[np.ndarray], float]) -> np.ndarray:
    return np.array([fn(row) for row in np.atleast_2d(matrix)], dtype=float)


def early(row: np.ndarray) -> float:
    return stats.window_mean(row, stats.early_slice(len(row)))


def late(row: np.ndarray) -> float:
    return stats.window_mean(row, stats.late_slice(len(row)))


def final(row: np.ndarray) -> float:
    return stats.window_mean(row, stats.final_slice(len(row)))


def second_half_mean(row: np.ndarray) -> float:
    return stats.window_mean(row, stats.second_half_slice(len(row)))


def _ratio(a, b) -> Estimate:
    return stats.bootstrap_two(a, b, stats.ratio_of_means)


def _diff(a, b) -> Estimate:
    return stats.bootstrap_two(a, b, stats.diff_of_means)


def greater_than_rule(c: float) -> Callable[[Estimate], str]:
    return lambda e: stats.greater_than(e, c)


def less_than_rule(c: float) -> Callable[[Estimate], str]:
    return lambda e: stats.less_than(e, c)


def _coverage_diff(a: np.ndarray, b: np.ndarray) -> Estimate:
    """Difference of mean final coverage (a - b); no CI (so: inconclusive) at the floor."""
    if _at_floor(a) and _at_floor(b):
        return Estimate(0.0, float("nan"), float("nan"), (int(a.size), int(b.size)))
    return _diff(a, b)


def _at_floor(values: np.ndarray) -> bool:
    v = values[np.isfinite(values)]
    return v.size > 0 and bool(np.all(v == 0.0))


FLOOR_NOTE = "final coverage is 0 in every seed of both arms: floor rule, inconclusive"


def _floor_note(a: np.ndarray, b: np.ndarray) -> str:
    return f"; {FLOOR_NOTE}" if _at_floor(a) and _at_floor(b) else ""


def _fmt_means(label: str, values: np.ndarray) -> str:
    v = values[np.isfinite(values)]
    return f"{label} per-seed mean {np.mean(v):.4g} (n={v.size})" if v.size else f"{label}: no data"


def compute_f1(runs, suffix: str = ""):
    base, mod = runs["tag-baseline" + suffix], runs["tag-moderate" + suffix]
    sb = per_seed(predator_reward(base), stats.second_half_std)
    sm = per_seed(predator_reward(mod), stats.second_half_std)
    details = f"{_fmt_means('baseline std', sb)}; {_fmt_means('moderate std', sm)}"
    return [_ratio(sm, sb)], details


def compute_f2(runs, suffix: str = ""):
    base, ext = runs["tag-baseline" + suffix], runs["tag-extreme" + suffix]
    rb, re_ = predator_reward(base), predator_reward(ext)
    mb, me = per_seed(rb, second_half_mean), per_seed(re_, second_half_mean)
    sb, se = per_seed(rb, stats.second_half_std), per_seed(re_, stats.second_half_std)
    cb = per_seed(rb, stats.settling_iteration)
    ce = per_seed(re_, stats.settling_iteration)
    details = (
        f"{_fmt_means('baseline mean', mb)}; {_fmt_means('extreme mean', me)}; "
        f"settling iterations baseline {cb.tolist()}, extreme {ce.tolist()}"
    )
    return [_diff(me, mb), _ratio(se, sb), _diff(ce, cb)], details


#: Spread's two settings: the distance reward (the authors' code; F3-F5) and the paper's
#: indicator reward (F3-indicator .. F5-indicator). Preset names carry the setting's suffix.
DISTANCE, INDICATOR = "-distance", ""
#: Suffix of our distributional-variant arms of F1-F4 (F1-dist .. F4-dist, Figure 11).
DISTRIBUTIONAL = "-distributional"


def compute_f3(runs, suffix: str = DISTANCE):
    base, mod = runs["spread-baseline" + suffix], runs["spread-moderate" + suffix]
    eb = per_seed(base.col("reward/mean"), early)
    em = per_seed(mod.col("reward/mean"), early)
    fb, fm = per_seed(coverage(base), final), per_seed(coverage(mod), final)
    details = (
        f"{_fmt_means('baseline early reward', eb)}; {_fmt_means('moderate early reward', em)}; "
        f"{_fmt_means('baseline final coverage', fb)}; {_fmt_means('moderate final coverage', fm)}"
        f"{_floor_note(fm, fb)}"
    )
    return [_diff(em, eb), _coverage_diff(fm, fb)], details


def compute_f4(runs, suffix: str = DISTANCE):
    base, ext = runs["spread-baseline" + suffix], runs["spread-extreme" + suffix]
    fb, fe = per_seed(coverage(base), final), per_seed(coverage(ext), final)
    details = f"{_fmt_means('baseline', fb)}; {_fmt_means('extreme', fe)}{_floor_note(fe, fb)}"
    return [_coverage_diff(fe, fb)], details


def compute_f5(runs, suffix: str = DISTANCE):
    opaque, mixed = runs["spread-obs-opaque" + suffix], runs["spread-obs-mixed" + suffix]
    fo, fm = per_seed(coverage(opaque), final), per_seed(coverage(mixed), final)
    details = f"{_fmt_means('opaque', fo)}; {_fmt_means('transparent', fm)}{_floor_note(fm, fo)}"
    averse = "spread-obs-averse" + suffix
    if averse in runs:
        fa = per_seed(coverage(runs[averse]), final)
        details += f"; {_fmt_means('risk-averse pair (transparent)', fa)}"
    return [_coverage_diff(fm, fo)], details


def compute_f6(variant: str):
    def compute(runs):
        base, dyn = runs["spread-pair-baseline"], runs[variant]
        vb = per_seed(base.col("reward/mean"), stats.second_half_var)
        vd = per_seed(dyn.col("reward/mean"), stats.second_half_var)
        conv = per_seed(dyn.col("reward/mean"), lambda r: float(stats.converges(r)))
        conv_b = per_seed(base.col("reward/mean"), lambda r: float(stats.converges(r)))
        details = (
            f"{_fmt_means('baseline variance', vb)}; {_fmt_means(variant + ' variance', vd)}; "
            f"converged seeds: {variant} {int(conv.sum())}/{conv.size}, "
            f"baseline {int(conv_b.sum())}/{conv_b.size}"
        )
        return [_ratio(vd, vb), stats.bootstrap(conv)], details

    return compute


def _bid_groups(run: RunData):
    if run.bids is None:
        raise KeyError(f"run {run.name!r} has no eval/bids.csv")
    return run.bids


def mean_bid(bids: dict[str, np.ndarray], agents: Sequence[str]) -> np.ndarray:
    """Mean over agents of the bid functions: ``[seeds, grid]``."""
    return np.mean(np.stack([bids[a] for a in agents]), axis=0)


def _v_max(run: RunData, bids) -> float:
    kwargs = run.config.get("env_kwargs") or {}
    return float(kwargs.get("v_max", float(np.max(bids["value"]))))


def modal_bid_fraction(bids_row: np.ndarray, v_max: float, bins: int = BID_BINS) -> float:
    """Centre of the fullest of ``bins`` equal bins over [0, v_max], as a fraction of v_max."""
    counts, edges = np.histogram(np.clip(bids_row, 0.0, v_max), bins=bins, range=(0.0, v_max))
    k = int(np.argmax(counts))  # ties: the lowest bin (conservative for "near the maximum")
    return float((edges[k] + edges[k + 1]) / 2.0 / v_max)


def compute_f7(runs, preset: str = "auction-cpt"):
    run = runs[preset]
    bids = _bid_groups(run)
    cpt, neu = cpt_agents(run), neutral_agents(run)
    bc, bn = mean_bid(bids, cpt), mean_bid(bids, neu)
    shift = np.nanmean(bc - bn, axis=1)  # per seed
    vmax = _v_max(run, bids)
    pooled = np.concatenate([bids[a] for a in cpt], axis=1)  # [seeds, agents*grid]
    modal = per_seed(pooled, lambda r: modal_bid_fraction(r, vmax))
    details = (
        f"CPT bidders {cpt}, neutral bidders {neu}; per-seed mean shift "
        f"{np.round(shift, 3).tolist()}; "
        f"per-seed modal CPT bid / v_max {np.round(modal, 3).tolist()}"
    )
    return [stats.bootstrap(shift), stats.bootstrap(modal)], details


def compute_f8(runs, preset: str = "auction-cpt"):
    run = runs[preset]
    rc = run.group_reward(cpt_agents(run))
    rn = run.group_reward(neutral_agents(run))
    gap = rc - rn
    e_gap, l_gap = per_seed(gap, early), per_seed(gap, late)
    l_cpt = per_seed(rc, late)
    details = (
        f"per-seed early gap {np.round(e_gap, 3).tolist()}; late CPT reward "
        f"{np.round(l_cpt, 3).tolist()}; late gap {np.round(l_gap, 3).tolist()}"
    )
    return [stats.bootstrap(e_gap), stats.bootstrap(l_cpt), stats.bootstrap(l_gap)], details


def bne_bid(values: np.ndarray, n_bidders: int) -> np.ndarray:
    """Risk-neutral Bayes-Nash bid of a first-price auction with values ~ U(0, v_max)."""
    return (n_bidders - 1) * np.asarray(values, dtype=float) / n_bidders


def compute_theory(runs):
    run = runs["auction-neutral"]
    bids = _bid_groups(run)
    neu = neutral_agents(run)
    n = len(run.agent_names)
    values = bids["value"]
    vmax = _v_max(run, bids)
    learned = mean_bid(bids, neu)  # [seeds, grid]
    mad = np.nanmean(np.abs(learned - bne_bid(values, n)[None, :]), axis=1) / vmax
    denom = float(np.sum(values * values)) or 1.0
    slopes = learned @ values / denom
    details = (
        f"N={n}, Bayes-Nash slope (N-1)/N={(n - 1) / n:.3f}; per-seed least-squares slope "
        f"of learned bids {np.round(slopes, 3).tolist()}; per-seed MAD/v_max "
        f"{np.round(mad, 3).tolist()}"
    )
    return [stats.bootstrap(mad)], details
