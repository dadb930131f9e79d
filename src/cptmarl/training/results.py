"""Reading a finished run's results and summarising per-seed values with a bootstrap CI.

Shared by the reproduction (``cptmarl.reproduction.stats`` re-exports these) and the sweeps
(``cptmarl.sweeps``), so that both read ``metrics.csv`` and the ``eval/`` files and compute
CIs in one way. Every bootstrap draws from ``numpy.random.default_rng(seed)`` with a fixed default
seed, so the same runs always give the same numbers.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

N_BOOT = 2000
LEVEL = 0.95
BOOT_SEED = 12345


def final_slice(n: int) -> slice:
    """The last tenth of ``n`` iterations (at least one): ``n - max(1, ceil(n/10)) .. n-1``."""
    return slice(n - max(1, math.ceil(n / 10)), n)


def _finite(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return x[np.isfinite(x)]


@dataclass(frozen=True)
class Estimate:
    """A statistic's value on the data and its bootstrap CI."""

    value: float
    lo: float
    hi: float
    n: tuple[int, ...] = ()

    def fmt(self, digits: int = 3) -> str:
        def f(x: float) -> str:
            return "nan" if not math.isfinite(x) else f"{x:.{digits}g}"

        return f"{f(self.value)} [{f(self.lo)}, {f(self.hi)}]"

    def to_dict(self) -> dict:
        return {"value": self.value, "ci_lo": self.lo, "ci_hi": self.hi, "n": list(self.n)}


def _percentile_ci(boots: np.ndarray, level: float) -> tuple[float, float]:
    boots = boots[np.isfinite(boots)]
    if boots.size == 0:
        return float("nan"), float("nan")
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(boots, [a, 1.0 - a])
    return float(lo), float(hi)


def bootstrap(
    values: Sequence[float],
    stat: Callable[[np.ndarray], float] = np.mean,
    n_boot: int = N_BOOT,
    level: float = LEVEL,
    seed: int = BOOT_SEED,
) -> Estimate:
    """Percentile bootstrap CI of ``stat`` over one group of per-seed values (NaNs dropped)."""
    x = _finite(np.asarray(values, dtype=float))
    if x.size == 0:
        return Estimate(float("nan"), float("nan"), float("nan"), (0,))
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, x.size, size=(n_boot, x.size))
    boots = np.array([stat(x[row]) for row in idx], dtype=float)
    lo, hi = _percentile_ci(boots, level)
    return Estimate(float(stat(x)), lo, hi, (int(x.size),))


def _to_float(text: str) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return float("nan")


def read_metrics(path: Path) -> tuple[list[int], np.ndarray, dict[str, np.ndarray]]:
    """Read a runner ``metrics.csv`` into ``(seeds, iterations, {column: [seeds, T]})``."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise ValueError(f"{path} has no rows")
    seeds = sorted({int(float(r["seed"])) for r in rows})
    iters = sorted({int(float(r["iteration"])) for r in rows})
    si = {s: i for i, s in enumerate(seeds)}
    ti = {t: i for i, t in enumerate(iters)}
    names = [c for c in rows[0] if c not in ("iteration", "seed")]
    cols = {c: np.full((len(seeds), len(iters)), np.nan) for c in names}
    for r in rows:
        i, j = si[int(float(r["seed"]))], ti[int(float(r["iteration"]))]
        for c in names:
            cols[c][i, j] = _to_float(r.get(c, ""))
    return seeds, np.asarray(iters), cols


def read_bids(path: Path) -> dict[str, np.ndarray]:
    """Read ``eval/bids.csv`` (seed,agent,value,bid): ``{agent: [seeds, grid], "value": grid}``."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    seeds = sorted({int(float(r["seed"])) for r in rows})
    values = sorted({float(r["value"]) for r in rows})
    agents = sorted({r["agent"] for r in rows})
    si = {s: i for i, s in enumerate(seeds)}
    vi = {v: i for i, v in enumerate(values)}
    out: dict[str, np.ndarray] = {a: np.full((len(seeds), len(values)), np.nan) for a in agents}
    for r in rows:
        out[r["agent"]][si[int(float(r["seed"]))], vi[float(r["value"])]] = float(r["bid"])
    out["value"] = np.asarray(values)
    return out


def read_policy(path: Path) -> dict[str, np.ndarray]:
    """Read ``eval/policy.csv`` (casino: seed,agent,round,gain,theta): ``{agent: theta [seeds,
    rounds, gains], "gain": gains}`` (seeds, rounds and gains sorted)."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    seeds = sorted({int(r["seed"]) for r in rows})
    rounds = sorted({int(r["round"]) for r in rows})
    gains = sorted({float(r["gain"]) for r in rows})
    si, ti, gi = ({x: i for i, x in enumerate(v)} for v in (seeds, rounds, gains))
    out: dict[str, np.ndarray] = {}
    for r in rows:
        theta = out.setdefault(r["agent"], np.full((len(seeds), len(rounds), len(gains)), np.nan))
        theta[si[int(r["seed"])], ti[int(r["round"])], gi[float(r["gain"])]] = float(r["theta"])
    out["gain"] = np.asarray(gains)
    return out
