"""Statistics for the reproduction: multi-seed aggregation, bootstrap CIs, curve statistics.

Everything here is deterministic: every bootstrap draws from ``numpy.random.default_rng(seed)``
with a fixed default seed, so the same runs always give the same report.

Definitions (used by ``cptmarl.reproduction.findings``, fixed before any result was seen):

* **Per-iteration band** — for each iteration, the mean over seeds and a 95% percentile-bootstrap
  CI of that mean (resampling seeds with replacement, ``N_BOOT`` resamples). NaN entries (an
  iteration in which a seed finished no episode) are left out of that iteration.
* **Second half** of a curve of T iterations: iterations ``T//2 .. T-1``.
* **Early window**: the first ``max(1, ceil(T/4))`` iterations; **late window**: the last
  ``max(1, ceil(T/4))``; **final window**: the last ``max(1, ceil(T/10))`` iterations.
* **Settling iteration** of a curve: smooth it with a trailing moving average of width
  ``w = max(1, round(T/10))``; let ``final`` be the mean of the last ``w`` raw values and
  ``band = 0.1 * (max - min)`` of the smoothed curve; the settling iteration is the first ``t``
  from which the smoothed curve stays within ``final ± band`` until the end.
  A curve **converges** if it settles by iteration ``0.8 * (T - 1)``.
* **Bootstrap CI of a statistic** of one group of per-seed values: percentile interval of the
  statistic over resamples of the seeds. **Two groups** (two variants, independent runs):
  each group's seeds are resampled independently.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# Shared with the sweeps; re-exported here (stats.bootstrap, stats.read_metrics, ...).
from cptmarl.training.results import (  # noqa: F401
    BOOT_SEED,
    LEVEL,
    N_BOOT,
    Estimate,
    _finite,
    _percentile_ci,
    bootstrap,
    final_slice,
    read_bids,
    read_metrics,
    read_policy,
)


# --------------------------------------------------------------------------- windows and curves
def early_slice(n: int) -> slice:
    return slice(0, max(1, math.ceil(n / 4)))


def late_slice(n: int) -> slice:
    return slice(n - max(1, math.ceil(n / 4)), n)


def second_half_slice(n: int) -> slice:
    return slice(n // 2, n)


def window_mean(curve: np.ndarray, which: slice) -> float:
    vals = _finite(np.asarray(curve, dtype=float)[which])
    return float(vals.mean()) if vals.size else float("nan")


def second_half_std(curve: np.ndarray) -> float:
    """Across-iteration standard deviation (ddof=0) of the curve's second half."""
    curve = np.asarray(curve, dtype=float)
    vals = _finite(curve[second_half_slice(len(curve))])
    return float(vals.std()) if vals.size else float("nan")


def second_half_var(curve: np.ndarray) -> float:
    s = second_half_std(curve)
    return s * s


def _fill_nan(curve: np.ndarray) -> np.ndarray:
    """Carry the last finite value forward (leading NaNs take the first finite value)."""
    curve = np.asarray(curve, dtype=float).copy()
    good = np.isfinite(curve)
    if not good.any():
        return np.zeros_like(curve)
    idx = np.where(good, np.arange(len(curve)), 0)
    np.maximum.accumulate(idx, out=idx)
    out = curve[idx]
    first = int(np.argmax(good))
    out[:first] = curve[first]
    return out


def moving_average(curve: np.ndarray, width: int) -> np.ndarray:
    """Trailing moving average; the first ``width-1`` points average what is there."""
    curve = np.asarray(curve, dtype=float)
    c = np.cumsum(np.insert(curve, 0, 0.0))
    n = np.arange(1, len(curve) + 1)
    lo = np.maximum(0, n - width)
    return (c[n] - c[lo]) / (n - lo)


def settling_iteration(curve: np.ndarray) -> int:
    """First iteration from which the smoothed curve stays within ±10% of its range of the end."""
    curve = _fill_nan(curve)
    n = len(curve)
    if n == 0:
        return 0
    w = max(1, round(n / 10))
    smooth = moving_average(curve, w)
    final = float(curve[-w:].mean())
    band = 0.1 * float(smooth.max() - smooth.min())
    outside = np.abs(smooth - final) > band + 1e-12
    if not outside.any():
        return 0
    return int(np.nonzero(outside)[0][-1] + 1)


def converges(curve: np.ndarray) -> bool:
    n = len(curve)
    return settling_iteration(curve) <= 0.8 * (n - 1)


# --------------------------------------------------------------------------- bootstrap
def bootstrap_two(
    a: Sequence[float],
    b: Sequence[float],
    stat: Callable[[np.ndarray, np.ndarray], float],
    n_boot: int = N_BOOT,
    level: float = LEVEL,
    seed: int = BOOT_SEED,
) -> Estimate:
    """Percentile bootstrap CI of ``stat(a, b)``, resampling the two groups independently."""
    xa = _finite(np.asarray(a, dtype=float))
    xb = _finite(np.asarray(b, dtype=float))
    if xa.size == 0 or xb.size == 0:
        return Estimate(float("nan"), float("nan"), float("nan"), (int(xa.size), int(xb.size)))
    rng = np.random.default_rng(seed)
    ia = rng.integers(0, xa.size, size=(n_boot, xa.size))
    ib = rng.integers(0, xb.size, size=(n_boot, xb.size))
    with np.errstate(divide="ignore", invalid="ignore"):
        boots = np.array([stat(xa[r], xb[s]) for r, s in zip(ia, ib, strict=True)], dtype=float)
        value = float(stat(xa, xb))
    lo, hi = _percentile_ci(boots, level)
    return Estimate(value, lo, hi, (int(xa.size), int(xb.size)))


def diff_of_means(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.mean(a) - np.mean(b))


def ratio_of_means(a: np.ndarray, b: np.ndarray) -> float:
    mb = float(np.mean(b))
    if mb == 0.0:
        return float("inf") if float(np.mean(a)) > 0 else float("nan")
    return float(np.mean(a) / mb)


def band(matrix: np.ndarray, n_boot: int = N_BOOT, level: float = LEVEL, seed: int = BOOT_SEED):
    """Per-iteration mean over seeds and bootstrap CI: ``matrix`` is ``[seeds, iterations]``.

    Returns ``(mean, lo, hi)``, each ``[iterations]``. With one seed the band collapses to the mean.
    """
    m = np.atleast_2d(np.asarray(matrix, dtype=float))
    s, t = m.shape
    with np.errstate(invalid="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            mean = np.nanmean(m, axis=0)
            if s <= 1:
                return mean, mean.copy(), mean.copy()
            rng = np.random.default_rng(seed)
            idx = rng.integers(0, s, size=(n_boot, s))
            boots = np.nanmean(m[idx], axis=1)  # [n_boot, t]
            a = (1.0 - level) / 2.0
            lo = np.nanquantile(boots, a, axis=0)
            hi = np.nanquantile(boots, 1.0 - a, axis=0)
    return mean, lo, hi


# --------------------------------------------------------------------------- verdicts
REPRODUCED = "reproduced"
NOT_REPRODUCED = "not reproduced"
INCONCLUSIVE = "inconclusive"


def _bad(est: Estimate) -> bool:
    return not (math.isfinite(est.lo) and math.isfinite(est.hi))


def greater_than(est: Estimate, threshold: float) -> str:
    """Claim "stat > c": CI above -> reproduced; CI at or below -> not; else inconclusive."""
    if _bad(est):
        return INCONCLUSIVE
    if est.lo > threshold:
        return REPRODUCED
    if est.hi <= threshold:
        return NOT_REPRODUCED
    return INCONCLUSIVE


def less_than(est: Estimate, threshold: float) -> str:
    """Claim "stat < c": CI below -> reproduced; CI at or above -> not; else inconclusive."""
    if _bad(est):
        return INCONCLUSIVE
    if est.hi < threshold:
        return REPRODUCED
    if est.lo >= threshold:
        return NOT_REPRODUCED
    return INCONCLUSIVE


def within(est: Estimate, margin: float) -> str:
    """Equivalence "|stat| < margin": CI inside (-m, m) -> reproduced; wholly outside -> not."""
    if _bad(est):
        return INCONCLUSIVE
    if -margin < est.lo and est.hi < margin:
        return REPRODUCED
    if est.hi <= -margin or est.lo >= margin:
        return NOT_REPRODUCED
    return INCONCLUSIVE


def not_below(est: Estimate, margin: float) -> str:
    """Non-inferiority "statistic > -margin": CI above → reproduced; CI at or below → not."""
    return greater_than(est, -margin)


def combine(verdicts: Sequence[str]) -> str:
    """All parts reproduced → reproduced; any part not reproduced → not; else inconclusive."""
    if verdicts and all(v == REPRODUCED for v in verdicts):
        return REPRODUCED
    if any(v == NOT_REPRODUCED for v in verdicts):
        return NOT_REPRODUCED
    return INCONCLUSIVE


# --------------------------------------------------------------------------- run data
@dataclass
class RunData:
    """One finished run's metrics, read from its directory: ``columns[name]`` is ``[seeds, T]``."""

    name: str
    seeds: list[int]
    iterations: np.ndarray
    columns: dict[str, np.ndarray]
    agents: list[dict]
    bids: dict[str, np.ndarray] | None = None  # agent -> [seeds, grid]; "value" -> grid
    frames: dict[int, Path] = field(default_factory=dict)
    summary: dict | None = None
    config: dict = field(default_factory=dict)
    #: lottery runs: seed -> case -> (learned exposure, CPT optimum, EV optimum)
    lottery: dict[int, dict[str, tuple[float, float, float]]] | None = None
    #: casino runs: agent -> theta ``[seeds, rounds, gains]``; "gain" -> the gain grid
    policy: dict[str, np.ndarray] | None = None

    @property
    def agent_names(self) -> list[str]:
        return [a["name"] for a in self.agents]

    def col(self, name: str) -> np.ndarray:
        if name not in self.columns:
            raise KeyError(f"run {self.name!r} has no metric {name!r}")
        return self.columns[name]

    def has(self, name: str) -> bool:
        return name in self.columns

    def agents_where(self, pred: Callable[[dict], bool]) -> list[str]:
        return [a["name"] for a in self.agents if pred(a)]

    def group_reward(self, agents: Sequence[str]) -> np.ndarray:
        """Mean over the given agents of ``reward/<agent>``: ``[seeds, T]``."""
        if not agents:
            raise KeyError(f"run {self.name!r}: empty agent group")
        stack = np.stack([self.col(f"reward/{a}") for a in agents])
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.nanmean(stack, axis=0)


def read_lottery(path: Path) -> dict[int, dict[str, tuple[float, float, float]]]:
    """Read ``eval/lottery.csv``: seed -> case -> (exposure, cpt_optimal, ev_optimal)."""
    out: dict[int, dict[str, tuple[float, float, float]]] = {}
    with open(path, newline="", encoding="utf-8") as fh:
        for r in csv.DictReader(fh):
            out.setdefault(int(r["seed"]), {})[r["agent"]] = (
                float(r["exposure"]),
                float(r["cpt_optimal"]),
                float(r["ev_optimal"]),
            )
    return out


def load_run(run_dir: Path, name: str | None = None) -> RunData:
    """Load a finished run directory (metrics.csv, agents.json, eval/ outputs when present)."""
    run_dir = Path(run_dir)
    seeds, iters, cols = read_metrics(run_dir / "metrics.csv")
    agents = json.loads((run_dir / "agents.json").read_text(encoding="utf-8"))
    bids = None
    if (run_dir / "eval" / "bids.csv").exists():
        bids = read_bids(run_dir / "eval" / "bids.csv")
    summary = None
    if (run_dir / "eval" / "summary.json").exists():
        summary = json.loads((run_dir / "eval" / "summary.json").read_text(encoding="utf-8"))
    config: dict = {}
    if (run_dir / "config.yaml").exists():
        from cptmarl.training import yamlio

        config = yamlio.load_path(run_dir / "config.yaml") or {}
    lottery = None
    if (run_dir / "eval" / "lottery.csv").exists():
        lottery = read_lottery(run_dir / "eval" / "lottery.csv")
    policy = None
    if (run_dir / "eval" / "policy.csv").exists():
        policy = read_policy(run_dir / "eval" / "policy.csv")
    frames = {}
    render = run_dir / "eval" / "frames"
    for s in seeds:
        p = render / f"final_seed{s}.png"
        if p.exists():
            frames[s] = p
    return RunData(
        name=name or run_dir.name,
        seeds=seeds,
        iterations=iters,
        columns=cols,
        agents=agents,
        bids=bids,
        frames=frames,
        summary=summary,
        config=config,
        lottery=lottery,
        policy=policy,
    )
