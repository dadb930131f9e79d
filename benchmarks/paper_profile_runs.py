"""What the paper profile's measured runs spent, against their matmul floors (paper_profile.py).

Reads a reproduction's ``runs/<preset>/metrics.csv`` (``wall_s``, ``cpu_s``,
``env_steps_per_s``) and, for runs trained by ``profile_beside_floors.py``, their
``matmul_floor.json``; returns the Markdown lines of the tables ``paper_profile.py --measured``
writes. Reads files only: nothing here times anything.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import statistics
from pathlib import Path

from cptmarl.errors import UserError
from cptmarl.training.config import load_config

TARGET_RATIO = 1.3


@dataclasses.dataclass(frozen=True)
class TimeSplit:
    """What a run's iterations spent, in seconds (they add up to the ``wall_s`` sum)."""

    early_updates_s: float  # every iteration's updates at the median rate of iterations 1-5
    later_s: float  # what the updates of iterations 1.. took beyond that rate (stalls apart)
    stalls_s: float  # iteration 0 beyond a steady one (the compile) + later stalls
    rollouts_s: float
    #: the iterations' summed ``cpu_s`` (CPU time of the run's process, without what a VM's
    #: host took); None where ``metrics.csv`` has no such column (runs before it was added)
    cpu_s: float | None = None

    @property
    def total_s(self) -> float:
        return self.early_updates_s + self.later_s + self.stalls_s + self.rollouts_s


def time_split(run_dir: Path) -> TimeSplit | None:
    """Split ``run_dir``'s iterations (its ``metrics.csv``) into a ``TimeSplit``.

    Per iteration: rollout seconds = seeds x frames / ``env_steps_per_s``, update seconds =
    ``wall_s`` minus that. A stall is iteration 0's update beyond the early rate (the median
    of iterations 1-5), or a later update of more than twice the run's median, beyond that
    median. None without a readable metrics file.
    """
    per_iteration: dict[int, tuple[float, int, float]] = {}
    cpu: dict[int, float] = {}
    seeds: set[str] = set()
    try:
        with open(run_dir / "metrics.csv", newline="", encoding="utf-8") as f:
            for row in csv.DictReader(f):
                seeds.add(row["seed"])
                it = int(row["iteration"])
                per_iteration.setdefault(
                    it, (float(row["wall_s"]), int(row["frames"]), float(row["env_steps_per_s"]))
                )
                if row.get("cpu_s"):
                    cpu.setdefault(it, float(row["cpu_s"]))
    except (OSError, KeyError, ValueError):
        return None
    if not per_iteration:
        return None
    rollouts, updates, frames_before = [], [], 0
    for it in sorted(per_iteration):
        wall, frames, steps_per_s = per_iteration[it]
        rollout = len(seeds) * (frames - frames_before) / steps_per_s if steps_per_s else 0.0
        frames_before = frames
        rollouts.append(rollout)
        updates.append(wall - rollout)
    early = statistics.median(updates[1:6]) if len(updates) > 1 else updates[0]
    median = statistics.median(updates)
    stalls = max(0.0, updates[0] - early) + sum(u - median for u in updates[1:] if u > 2 * median)
    early_total = early * len(updates)
    return TimeSplit(
        early_updates_s=early_total,
        later_s=sum(updates) - stalls - early_total,
        stalls_s=stalls,
        rollouts_s=sum(rollouts),
        cpu_s=sum(cpu.values()) if cpu.keys() == per_iteration.keys() else None,
    )


def beside_floor(run_dir: Path) -> tuple[float, float] | None:
    """The run's floor in seconds, from the matmul seconds per update replayed just before
    and just after it trained (``matmul_floor.json``, written by
    ``benchmarks/profile_beside_floors.py``) times its updates (its ``config.yaml``): (before,
    after). None where either file is missing or cannot be read."""
    try:
        record = json.loads((run_dir / "matmul_floor.json").read_text(encoding="utf-8"))
        times = record["matmuls_per_update_s"]
        before, after = float(times["before"]), float(times["after"])
        config = load_config(run_dir / "config.yaml")
    except (OSError, ValueError, KeyError, TypeError, UserError):
        return None
    if not (before > 0 and after > 0):
        return None
    updates = config.iterations * config.updates_per_iteration
    return before * updates, after * updates


def first_measured(preset: str, measured: list[Path], floor_of):
    """(``time_split``, ``floor_of``) of ``preset``'s run in the first of ``measured`` where both
    can be read; None where none has them."""
    for d in measured:
        run_dir = d / "runs" / preset
        if (split := time_split(run_dir)) and (floor := floor_of(run_dir)):
            return split, floor
    return None


def beside_lines(presets: list[str], measured: list[Path]) -> list[str]:
    """The table of the measured runs against the floors measured beside them, and totals."""
    rows, wall, cpu, least, mean, least_of_cpu, drifts = [], 0.0, 0.0, 0.0, 0.0, 0.0, []
    for preset in presets:
        found = first_measured(preset, measured, beside_floor)
        if found is None:
            continue
        split, (before, after) = found
        low = min(before, after)
        wall, least, mean = wall + split.total_s, least + low, mean + (before + after) / 2
        drifts.append(max(before, after) / low - 1.0)
        if split.cpu_s is not None:
            cpu, least_of_cpu = cpu + split.cpu_s, least_of_cpu + low
        cells = [preset, *(f"{x / 60:.2f}" for x in (before, after, split.total_s))]
        cells.append(f"{split.total_s / low:.2f}x")
        cells.append(f"{split.cpu_s / low:.2f}x" if split.cpu_s is not None else "-")
        rows.append("| " + " | ".join(cells) + " |")
    if not rows:
        return []
    ratio = wall / least
    lines = [
        "",
        "## Against floors measured beside the runs",
        "",
        "Each run's GEMMs replayed in its own process just before and just after it trained, "
        "while the other job trained its own run (`benchmarks/profile_beside_floors.py`): "
        "floors from the same minutes of the host as the run. Minutes of one core; the ratios "
        "against the lesser of the two.",
        "",
        "| preset | floor before (min) | floor after (min) | measured (min) | measured / floor "
        "| CPU time / floor |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
        f"- Against the floors measured beside the runs: {wall / 60:.1f} min against a floor "
        f"of {least / 60:.1f} min ({ratio:.2f}x; target <= {TARGET_RATIO}x: "
        f"{'met' if ratio <= TARGET_RATIO else 'missed'}); against the means of each run's two "
        f"floors ({mean / 60:.1f} min), {wall / mean:.2f}x.",
        f"- A run's two floors differ by {statistics.median(drifts):.0%} in the median run and "
        f"{max(drifts):.0%} at most ({len(drifts)} runs).",
    ]
    if least_of_cpu > 0:
        lines.append(
            f"- Their CPU time (`cpu_s`, without what the host took from the guest): "
            f"{cpu / 60:.1f} min against {least_of_cpu / 60:.1f} min "
            f"({cpu / least_of_cpu:.2f}x)."
        )
    return lines


@dataclasses.dataclass(frozen=True)
class DuringFloor:
    """A run's floor from replays beside its iterations (``matmul_floor.json``'s ``during``)."""

    samples: int
    every: int  # the sampled iterations' spacing
    floor_per_iteration_s: float  # the replays' mean: one iteration's updates as GEMMs only
    iterations: int
    paired_ratio: float  # median over the sampled iterations of wall_s / their replay
    sampled_wall_s: float
    sampled_floor_s: float
    floor_cpu_per_iteration_s: float

    @property
    def floor_s(self) -> float:
        return self.floor_per_iteration_s * self.iterations

    @property
    def floor_cpu_s(self) -> float:
        return self.floor_cpu_per_iteration_s * self.iterations


def during_floor(run_dir: Path) -> DuringFloor | None:
    """The run's ``DuringFloor``; None where ``matmul_floor.json`` has no samples (runs
    measured before they were taken) or a run resumed part-way (its samples cover only part)."""
    try:
        record = json.loads((run_dir / "matmul_floor.json").read_text(encoding="utf-8"))
        during = record["during"]
        samples = [
            (float(x["wall_s"]), float(x["floor_s"]), float(x["floor_cpu_s"]))
            for x in during["samples"]
        ]
        config = load_config(run_dir / "config.yaml")
    except (OSError, ValueError, KeyError, TypeError, UserError):
        return None
    if not samples or during.get("resumed") or any(not (f > 0) for _, f, _ in samples):
        return None
    return DuringFloor(
        samples=len(samples),
        every=int(during["every"]),
        floor_per_iteration_s=statistics.fmean(f for _, f, _ in samples),
        iterations=config.iterations,
        paired_ratio=statistics.median(w / f for w, f, _ in samples),
        sampled_wall_s=sum(w for w, _, _ in samples),
        sampled_floor_s=sum(f for _, f, _ in samples),
        floor_cpu_per_iteration_s=statistics.fmean(c for _, _, c in samples),
    )


def during_lines(presets: list[str], measured: list[Path]) -> list[str]:
    """The table of the measured runs against the floors replayed beside their iterations."""
    rows, spacings = [], set()
    wall = cpu = floor = floor_cpu = sampled_wall = sampled_floor = 0.0
    for preset in presets:
        found = first_measured(preset, measured, during_floor)
        if found is None:
            continue
        split, during = found
        spacings.add(during.every)
        wall, floor = wall + split.total_s, floor + during.floor_s
        sampled_wall += during.sampled_wall_s
        sampled_floor += during.sampled_floor_s
        if split.cpu_s is not None:
            cpu += split.cpu_s
            floor_cpu += during.floor_cpu_s
        rows.append(
            f"| {preset} | {during.samples} | {during.paired_ratio:.2f}x | "
            f"{during.floor_s / 60:.2f} | {split.total_s / 60:.2f} | "
            f"{split.total_s / during.floor_s:.2f}x |"
        )
    if not rows:
        return []
    ratio = wall / floor
    lines = [
        "",
        "## Against floors replayed beside the iterations",
        "",
        f"In each run's process, after one iteration in every "
        f"{'/'.join(map(str, sorted(spacings)))} (past the first two and any actor warm-up), "
        "that iteration's updates replayed as GEMMs only, so that an iteration and "
        "its floor are timed in the same minute of the host (`benchmarks/profile_beside_floors.py"
        "`). A run's floor: the replays' mean times its iterations (a warm-up's critic-only "
        "updates counted as whole ones). Its measured time is every iteration's, the first "
        "(compile) and the rollouts included. Minutes of one core.",
        "",
        "| preset | sampled iterations | sampled: iteration / its floor (median) "
        "| floor (min) | measured (min) | measured / floor |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
        f"- Against the floors replayed beside the iterations: {wall / 60:.1f} min against a "
        f"floor of {floor / 60:.1f} min ({ratio:.2f}x; target <= {TARGET_RATIO}x: "
        f"{'met' if ratio <= TARGET_RATIO else 'missed'}).",
        f"- The sampled iterations alone (no compile): {sampled_wall / 60:.1f} min against "
        f"their replays' {sampled_floor / 60:.1f} min ({sampled_wall / sampled_floor:.2f}x).",
    ]
    if floor_cpu > 0:
        lines.append(
            f"- CPU time (`cpu_s`, and the replays' own): {cpu / 60:.1f} min against "
            f"{floor_cpu / 60:.1f} min ({cpu / floor_cpu:.2f}x)."
        )
    return lines


def breakdown_lines(presets: list[str], floors: dict[str, dict], measured: list[Path]) -> list[str]:
    """The table of where each measured run's time goes, and its totals."""
    rows, totals = [], [0.0] * 6
    for preset in presets:
        split = next((t for d in measured if (t := time_split(d / "runs" / preset))), None)
        if split is None:
            continue
        floor = floors[preset]["floor_s"]
        parts = (
            floor,
            split.early_updates_s,
            split.later_s,
            split.stalls_s,
            split.rollouts_s,
            split.total_s,
        )
        totals = [t + x for t, x in zip(totals, parts, strict=True)]
        cells = [preset, *(f"{x / 60:.2f}" for x in parts), f"{split.total_s / floor:.2f}x"]
        rows.append("| " + " | ".join(cells) + " |")
    if not rows:
        return []
    floor, early, later, stalls, rollouts, total = totals
    cells = ["**all**", *(f"**{x / 60:.1f}**" for x in totals), f"**{total / floor:.2f}x**"]
    rows.append("| " + " | ".join(cells) + " |")
    beyond = total - floor
    share = {
        "updates at their early rate, beyond the floor": early - floor,
        "later iterations' slowdown": later,
        "first iterations (compiles) and stalls": stalls,
        "rollouts": rollouts,
    }
    return [
        "",
        "## Where the measured time goes",
        "",
        "Each run's iterations split by `time_split` (this script): updates at the rate of "
        "iterations 1-5, what later updates took beyond it, iteration 0 beyond a steady one "
        "(its compile) plus any later update of more than twice the run's median, and the "
        "rollouts. All in minutes of one core.",
        "",
        "| preset | floor | updates at their early rate | later slowdown | first iteration "
        "and stalls | rollouts | measured | measured / floor |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        f"- Beyond the floor: {beyond / 60:.1f} min, "
        + "; ".join(f"{name} {x / 60:.1f} min ({x / beyond:.0%})" for name, x in share.items())
        + ".",
    ]
