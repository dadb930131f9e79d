"""Every seed, not the mean: the per-seed distribution of each theory check's statistic.

The theory findings judge a CI over seeds; a user who trains one seed gets one draw. This table
says what that draw can be: for each check, the statistic's min, median, 90th percentile and
max over the seeds, against the check's own per-seed tolerance, and the seeds outside it.
Written by every reproduction that trains theory presets (``seed_tails.md``, ``.json``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cptmarl.reproduction import theory_checks as tc
from cptmarl.reproduction.jsonfiles import write_json
from cptmarl.reproduction.stats import RunData
from cptmarl.training.io import atomic_write_text


@dataclass(frozen=True)
class SeedStatistic:
    """One per-seed statistic of a theory check and its tolerance: a seed is inside when the
    statistic is below ``bound`` (``below``) or above it."""

    check: str
    preset: str
    label: str
    per_seed: Callable[[RunData], np.ndarray]
    bound: float
    below: bool = True
    #: shown in percent of v_max (the auction distances)
    percent: bool = False

    def inside(self, values: np.ndarray) -> np.ndarray:
        return values < self.bound if self.below else values > self.bound


STATISTICS = (
    SeedStatistic(
        "T1′",
        "theory-sym-neutral",
        "mean |bid − v/2|, % of v_max",
        tc.t1_per_seed,
        tc.NEUTRAL_TOLERANCE,
        percent=True,
    ),
    SeedStatistic(
        "T1′",
        "theory-br-neutral",
        "mean |bid − v/2|, % of v_max",
        tc.t1_per_seed,
        tc.NEUTRAL_TOLERANCE,
        percent=True,
    ),
    SeedStatistic(
        "T2",
        "theory-br-cpt",
        "mean |bid − BR|, % of v_max",
        lambda run: tc.t2_per_seed(run)[0],
        tc.BR_TOLERANCE,
        percent=True,
    ),
    SeedStatistic(
        "T2",
        "theory-br6-cpt",
        "mean |bid − BR|, % of v_max",
        lambda run: tc.t2_per_seed(run)[0],
        tc.BR_TOLERANCE,
        percent=True,
    ),
    SeedStatistic(
        "T3",
        "theory-sym-cpt",
        "worse bidder's mean |bid − b(v)|, % of v_max",
        tc.t3_per_seed,
        tc.EQUILIBRIUM_TOLERANCE,
        percent=True,
    ),
    SeedStatistic(
        "T4",
        "theory-fourfold",
        "smallest case margin toward CPT",
        tc.t4_per_seed,
        0.0,
        below=False,
    ),
    SeedStatistic(
        "T5",
        "theory-br-cpt-ref10",
        "mean (bid − v/2)",
        lambda run: tc.t5_per_seed(run)[0],
        0.0,
        below=False,
    ),
    SeedStatistic(
        "T5",
        "theory-br-cpt-ref10",
        "mean |bid − BR|, % of v_max",
        lambda run: tc.t5_per_seed(run)[1],
        tc.REF_TOLERANCE,
        percent=True,
    ),
    SeedStatistic(
        "T6",
        "theory-casino-cpt",
        "mean |θ − θ*|",
        tc.t6_per_seed,
        tc.CASINO_TOLERANCE,
    ),
    SeedStatistic(
        "T6",
        "theory-casino-neutral",
        "mean θ",
        tc.t6_per_seed,
        tc.CASINO_NEUTRAL_EXPOSURE,
    ),
)


def seed_tails(runs: dict[str, RunData]) -> list[dict]:
    """One row per statistic whose run is in ``runs``: the quantiles over seeds, the tolerance,
    the worst seed and the seeds outside (the statistic in the units it is shown in)."""
    rows = []
    for stat in STATISTICS:
        run = runs.get(stat.preset)
        if run is None:
            continue
        try:
            values = np.asarray(stat.per_seed(run), dtype=float)
        except KeyError:  # a run without the evaluation this check reads
            continue
        scale = 100.0 if stat.percent else 1.0
        shown = values * scale
        inside = stat.inside(values)
        worst = int(np.nanargmax(shown) if stat.below else np.nanargmin(shown))
        rows.append(
            {
                "check": stat.check,
                "preset": stat.preset,
                "statistic": stat.label,
                "tolerance": ("< " if stat.below else "> ") + f"{stat.bound * scale:g}",
                "seeds": len(values),
                "min": float(np.nanmin(shown)),
                "median": float(np.nanmedian(shown)),
                "p90": float(np.nanquantile(shown, 0.9 if stat.below else 0.1)),
                "max": float(np.nanmax(shown)),
                "worst_seed": run.seeds[worst],
                "outside": [s for s, ok in zip(run.seeds, inside, strict=True) if not ok],
                "per_seed": dict(zip(map(str, run.seeds), shown.round(4).tolist(), strict=True)),
            }
        )
    return rows


def render_markdown(rows: list[dict], title: str) -> str:
    lines = [
        f"# {title}",
        "",
        "Each theory check's per-seed statistic over the seeds of this reproduction: a seed is "
        "inside when it meets the tolerance by itself (the findings judge a CI over seeds "
        "instead). `p90` is the 90th percentile toward failing (the 10th for a statistic that "
        "must stay above its bound).",
        "",
        "| check | preset | statistic | tolerance | seeds | min | median | p90 | max | "
        "worst seed | outside |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        outside = ", ".join(map(str, r["outside"])) or "none"
        statistic = r["statistic"].replace("|", "\\|")  # a table cell
        lines.append(
            f"| {r['check']} | `{r['preset']}` | {statistic} | {r['tolerance']} | "
            f"{r['seeds']} | {r['min']:.3g} | {r['median']:.3g} | {r['p90']:.3g} | "
            f"{r['max']:.3g} | {r['worst_seed']} | {outside} |"
        )
    return "\n".join(lines) + "\n"


def write_seed_tails(runs: dict[str, RunData], out_dir: Path, title: str) -> list[dict]:
    """Write ``seed_tails.json`` and ``seed_tails.md`` into ``out_dir`` (nothing when no theory
    run is there); returns the rows."""
    rows = seed_tails(runs)
    if rows:
        write_json(Path(out_dir) / "seed_tails.json", rows)
        atomic_write_text(Path(out_dir) / "seed_tails.md", render_markdown(rows, title))
    return rows


def main(argv: list[str] | None = None) -> int:
    """``python -m cptmarl.reproduction.seed_tails RUN_DIR ... --out DIR [--title TEXT]``: the
    table for runs trained outside a reproduction (each folder named after its preset, with its
    ``eval/``, as ``cptmarl evaluate`` writes it)."""
    import argparse

    from cptmarl.reproduction.stats import load_run

    parser = argparse.ArgumentParser(prog="python -m cptmarl.reproduction.seed_tails")
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--title", default="Every seed of the theory checks")
    args = parser.parse_args(argv)
    runs = {Path(r).name: load_run(Path(r), Path(r).name) for r in args.runs}
    Path(args.out).mkdir(parents=True, exist_ok=True)
    rows = write_seed_tails(runs, args.out, args.title)
    print(render_markdown(rows, args.title) if rows else "no theory check's run among these")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
