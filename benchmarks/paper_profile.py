"""The least time the paper profile's updates can take on this machine: their matmuls alone.

    python benchmarks/paper_profile.py --measured benchmarks/results/paper-profile-run

For every run of ``cptmarl reproduce --profile paper`` (its preset under the paper profile, with
the profile's seeds), one real update is recorded after one iteration of rollouts, and its
GEMMs (forward and backward) are replayed alone on one torch thread
(``benchmarks/gemm_replay.py``). A run's floor is that time x updates per iteration x
iterations: no rollout, no Python, no optimiser, nothing but the matrix products the authors'
budgets ask for. Runs whose updates run the same GEMMs share one replay, and the replays'
timing rounds are taken in turn across the whole measurement: timed one after another,
identical GEMMs came out up to 36% apart on a VM whose speed drifts by the minute. The
profile's floor on the machine's cores is the sum over runs divided by the core count (each
run on one thread, every core busy all the time). ``--measured DIR ...`` adds
the train time each run took in the first of those reproductions that recorded one
(``wall_s`` in ``runs/<preset>/metrics.csv``: rollouts and updates, no start-up or
evaluation), and, where the runs recorded it, their CPU time (``cpu_s``), which on a VM leaves
out what the host took from the guest (steal; ``wall_s`` counts it).

The floor is measured twice: with one core busy (one replay at a time, the rest of the machine
idle) and with every core busy (``--jobs`` processes replaying the same sets in turn at once,
one thread each, as ``cptmarl reproduce --jobs 2`` trains its runs). Where cores share
caches, memory bandwidth or a host, the second is the least time the runs can take when they
are trained side by side.

Writes benchmarks/results/paper_profile.md, and the floors it measured to
benchmarks/results/paper_profile.json. Targets: issue 9, the paper profile in <= 30 minutes on 2
cores; issue 25, the runs' iterations within 1.3x of their floor.

With ``--measured``, a second table splits each run's iterations into what they spend: updates
at the run's early rate (iterations 1-5), the slowdown of the later iterations beyond that rate,
the first iteration beyond a steady one (the compile, mostly) with any later stall of more than
twice the run's median update, and the rollouts (``env_steps_per_s`` in ``metrics.csv``).
Runs trained by ``benchmarks/profile_beside_floors.py`` add two tables from their
``matmul_floor.json``: against the best-of replays just before and after each run, and against
the replays beside every 10th iteration, timed like the iterations (one pass per update, in the
run's process, in the same minute): the latter is the ratio for issue 25.

    python benchmarks/paper_profile.py --floors benchmarks/results/paper_profile.json \
        --measured benchmarks/results/paper-profile-run

takes the floors from that file instead of measuring them: a run's time compares only with
floors measured on the machine that ran it.

    python benchmarks/paper_profile.py --slice 12 --presets tag-baseline spread-moderate

trains only the first ITERATIONS of each named run instead (its profile settings, one thread,
``compile`` as the run resolves it) and compares each iteration after the first two (compile,
buffer filling) with a replay of its floor taken right after it; writes
benchmarks/results/paper_profile_slices.md. A look at where a preset's code stands against
its floor in the same minutes of the host, alone on the machine; not the profile's
measurement.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from gemm_replay import (  # noqa: E402
    alone_and_busy_best_of,
    record_matmuls,
    replay_pass,
)
from harness import cpu_model, write_results  # noqa: E402
from paper_profile_runs import (  # noqa: E402
    TARGET_RATIO,
    TimeSplit,
    beside_floor,
    beside_lines,
    breakdown_lines,
    during_floor,
    during_lines,
    time_split,
)

from cptmarl.reproduction.profiles import EXPERIMENTS  # noqa: E402
from cptmarl.reproduction.reproduce import (  # noqa: E402
    is_theory,
    presets_for,
    profile_seeds,
    run_mapping,
)
from cptmarl.training.config import compiles, load_config  # noqa: E402
from cptmarl.training.runner import Trainer  # noqa: E402

TARGET_MIN = 30.0
# what the tests and other benchmarks read here (the run tables live in paper_profile_runs.py)
__all__ = [
    "TARGET_RATIO",
    "TimeSplit",
    "beside_floor",
    "during_floor",
    "during_lines",
    "record_config_update",
    "seeds_for",
    "time_split",
]


def record_config_update(config) -> tuple[list, float]:
    """(one update's GEMMs, GFLOP per update) of ``config``, from a throwaway copy after one
    iteration of rollouts; eager on one thread, since inductor runs the same GEMMs as external
    kernels a dispatch mode misses. Every random draw of a run comes from its own seeded
    generators, so a live run of the same config in the same process is not touched."""
    copy = dataclasses.replace(config, iterations=1, compile=False, threads=1)
    trainer = Trainer(copy)
    trainer.run_iteration()  # fills the buffer past one batch; Adam's state exists
    batch = trainer.buffer.sample(copy.batch_size, trainer.replay_gens)
    learner = trainer.setup.learner
    calls, _ = record_matmuls(lambda: learner.update(batch))
    return calls, sum(c.flops for c in calls) / 1e9


def record_update(preset: str) -> tuple[list, float, int, int, int]:
    """(one update's GEMMs, GFLOP per update, updates in the run, seeds, iterations) of a run
    of the paper profile."""
    seeds = seeds_for(preset)
    config = load_config(run_mapping(preset, "paper", seeds))
    calls, gflop = record_config_update(config)
    updates = config.iterations * config.updates_per_iteration
    return calls, gflop, updates, seeds, config.iterations


def gemm_signature(calls: list) -> tuple:
    """What a replay of ``calls`` depends on: runs with equal signatures share one floor."""
    return tuple((c.op, c.inputs, tuple(sorted(c.kwargs.items()))) for c in calls)


def update_floors(presets: list[str], repeats: int, jobs: int, rounds: int = 6) -> list[tuple]:
    """Per preset: (matmul seconds per update alone, the same with ``jobs`` cores busy or None,
    GFLOP per update, updates, seeds, iterations).

    One replay per distinct set of GEMMs (presets that run the same GEMMs get the same floor),
    timed by ``alone_and_busy_best_of``: rounds of every set in turn, across the whole
    measurement, so that a host whose speed drifts by the minute moves every floor alike, a
    round alone (one process) and a round busy (``jobs`` processes replaying at once, as
    ``cptmarl reproduce --jobs`` trains its runs) taken in turn.
    """
    recorded = [record_update(p) for p in presets]
    groups: dict[tuple, int] = {}  # signature -> index of its call set
    call_sets, group_of = [], []
    for calls, *_ in recorded:
        group = groups.setdefault(gemm_signature(calls), len(call_sets))
        if group == len(call_sets):
            call_sets.append(calls)
        group_of.append(group)
    alone, busy = alone_and_busy_best_of(call_sets, max(1, repeats // 2), rounds, jobs)
    return [
        (alone[g], busy[g] if busy else None, *sizes)
        for g, (_, *sizes) in zip(group_of, recorded, strict=True)
    ]


def slice_rows(presets: list[str], iterations: int) -> list[str]:
    """Per preset: floor and measured seconds per iteration over a slice of the run.

    After the first two iterations (compile, buffer filling), each iteration is followed by
    one replay of its updates' GEMMs (as many passes as it has updates), so that an iteration
    and its floor are timed in the same minute of the host: the ratio is the median of the
    pairs' ratios."""
    rows = []
    for preset in presets:
        calls, _, _, seeds, _ = record_update(preset)
        floor_pass = replay_pass(calls)
        full = load_config(run_mapping(preset, "paper", seeds_for(preset)))
        per_iteration = full.updates_per_iteration
        # compile as the whole run would (auto counts the run's updates, not the slice's)
        config = dataclasses.replace(full, iterations=iterations, threads=1, compile=compiles(full))
        trainer = Trainer(config)
        walls, floors = [], []
        for it in range(iterations):
            t0 = time.perf_counter()
            trainer.run_iteration()
            walls.append(time.perf_counter() - t0)
            if it >= 2:
                t0 = time.perf_counter()
                for _ in range(per_iteration):
                    floor_pass()
                floors.append(time.perf_counter() - t0)
        steady, floor = statistics.median(walls[2:]), statistics.median(floors)
        ratio = statistics.median(w / f for w, f in zip(walls[2:], floors, strict=True))
        rollout = statistics.median(
            trainer.config.num_envs
            * trainer.config.steps_per_iteration
            * len(config.seeds)
            / r["env_steps_per_s"]
            for r in trainer.rows[2 * len(config.seeds) :: len(config.seeds)]
        )
        rows.append(
            f"| {preset} | {seeds} | {'yes' if config.compile else 'no'} | "
            f"{floor * 1e3:.0f} | {steady * 1e3:.0f} | {rollout * 1e3:.0f} | "
            f"{ratio:.2f}x | {walls[0]:.1f} |"
        )
        print(rows[-1], flush=True)
    return rows


def seeds_for(preset: str) -> list[int]:
    paper_seeds, theory_seeds = profile_seeds("paper")
    return theory_seeds if is_theory(preset) else paper_seeds


def measure_floors(presets: list[str], repeats: int, jobs: int) -> dict[str, dict]:
    """Per preset: its sizes and its floor alone and (``jobs`` > 1) with every core busy."""
    measured = {}
    for preset, row in zip(presets, update_floors(presets, repeats, jobs), strict=True):
        per_update, busy_per_update, gflop, updates, seeds, iterations = row
        measured[preset] = {
            "seeds": seeds,
            "iterations": iterations,
            "updates": updates,
            "gflop_per_update": round(gflop, 4),
            "matmuls_per_update_ms": round(per_update * 1e3, 3),
            "floor_s": round(per_update * updates, 2),
            "busy_floor_s": round(busy_per_update * updates, 2) if jobs > 1 else None,
        }
    return measured


def load_floors(path: Path, presets: list[str]) -> tuple[dict[str, dict], dict]:
    """Floors and their record (machine, jobs, command) from a ``paper_profile.json``."""
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
        floors = record["floors"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        sys.exit(f"--floors {path}: not a paper_profile.json ({exc})")
    missing = [p for p in presets if p not in floors]
    if missing:
        sys.exit(f"--floors {path}: no floor for {', '.join(missing)}; measure them again")
    return floors, record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument(
        "--measured", type=Path, nargs="+", default=[], help="paper reproduction dirs"
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path(__file__).resolve().parent / "results" / "paper_profile.md",
    )
    parser.add_argument(
        "--jobs",
        type=int,
        default=os.cpu_count() or 1,
        help="replays at once for the busy floor (default: the cores; 1: no busy floor)",
    )
    parser.add_argument(
        "--floors",
        type=Path,
        default=None,
        help="take the floors from this paper_profile.json instead of measuring them",
    )
    parser.add_argument("--slice", type=int, default=None, metavar="ITERATIONS")
    parser.add_argument("--presets", nargs="+", default=None, help="with --slice")
    args = parser.parse_args()
    torch.set_num_threads(1)
    cores = os.cpu_count() or 1
    if args.slice is not None and args.slice < 3:
        sys.exit(
            f"--slice must be at least 3 (the first two iterations are not timed), got {args.slice}"
        )
    if args.slice is not None:
        out = args.out.with_name("paper_profile_slices.md")
        lines = [
            "# Paper profile: slices of runs against their floor",
            "",
            f"Command: `python benchmarks/paper_profile.py {' '.join(sys.argv[1:])}`",
            f"Machine: {cpu_model()}, {cores} cores, one torch thread, torch "
            f"{torch.__version__}, Python {platform.python_version()}",
            "",
            f"The first {args.slice} iterations of each run (paper profile settings), after the "
            "first two each followed by one replay of its updates' GEMMs (the update's matmuls "
            "alone, as many passes as the iteration has updates), so that an iteration and its "
            "floor are timed in the same minute of the host; medians over those iterations, "
            "and iteration / floor the median of the pairs' ratios.",
            "",
            "| preset | seeds | compiled | floor per iteration (ms) | iteration (ms) | "
            "rollout (ms) | iteration / floor | first iteration (s) |",
            "|---|---|---|---|---|---|---|---|",
            *slice_rows(args.presets or [], args.slice),
        ]
        write_results(out, lines, echo=False)
        print(f"wrote {out}")
        return

    presets = presets_for(list(EXPERIMENTS))
    if args.floors is not None:
        floors, record = load_floors(args.floors, presets)
        machine = (
            f"{record.get('machine', '?')} (floors from `{args.floors}`, {record.get('date', '?')})"
        )
        jobs = int(record.get("jobs", 1))
        cores = int(record.get("cores", cores))
    else:
        floors = measure_floors(presets, args.repeats, args.jobs)
        machine = cpu_model()
        jobs = args.jobs
        record = {
            "machine": machine,
            "cores": cores,
            "jobs": jobs,
            "torch": torch.__version__,
            "date": time.strftime("%Y-%m-%d", time.gmtime()),
            "command": f"python benchmarks/paper_profile.py {' '.join(sys.argv[1:])}".rstrip(),
            "floors": floors,
        }
        floors_out = args.out.with_suffix(".json")
        tmp = floors_out.with_name(floors_out.name + ".tmp")
        tmp.write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")
        tmp.replace(floors_out)
    busy = jobs > 1 and all(floors[p]["busy_floor_s"] is not None for p in presets)
    rows = []
    floor_total, busy_total = 0.0, 0.0
    measured_total, floor_of_measured, busy_of_measured = 0.0, 0.0, 0.0
    cpu_total, floor_of_cpu = 0.0, 0.0
    for preset in presets:
        f = floors[preset]
        floor, busy_floor = f["floor_s"], f["busy_floor_s"] if busy else None
        floor_total += floor
        busy_total += busy_floor or 0.0
        split = next((t for d in args.measured if (t := time_split(d / "runs" / preset))), None)
        got = None if split is None else split.total_s
        if got is not None:
            measured_total += got
            floor_of_measured += floor
            busy_of_measured += busy_floor or 0.0
        if split is not None and split.cpu_s is not None:
            cpu_total += split.cpu_s
            floor_of_cpu += floor
        cells = [
            preset,
            str(f["seeds"]),
            str(f["iterations"]),
            str(f["updates"]),
            f"{f['gflop_per_update']:.2f}",
            f"{f['matmuls_per_update_ms']:.1f}",
            f"{floor / 60:.2f}",
        ]
        if busy:
            cells.append(f"{busy_floor / 60:.2f}")
        cells.append(f"{got / 60:.2f}" if got is not None else "-")
        cells.append(f"{got / floor:.2f}x" if got is not None else "-")
        if busy:
            cells.append(f"{got / busy_floor:.2f}x" if got is not None else "-")
        rows.append("| " + " | ".join(cells) + " |")
        print(rows[-1], flush=True)

    header = [
        "preset",
        "seeds",
        "iterations",
        "updates",
        "GFLOP per update",
        "matmuls per update (ms)",
        "floor (min)",
    ]
    if busy:
        header.append(f"floor, {jobs} cores busy (min)")
    header += ["measured iterations (min)", "measured / floor"]
    if busy:
        header.append("measured / busy floor")
    wall_floor = floor_total / cores / 60
    lines = [
        "# Paper profile: the matmul floor",
        "",
        f"Command: `python benchmarks/paper_profile.py {' '.join(sys.argv[1:])}`".rstrip(),
        f"Machine: {machine}, {cores} cores, one torch thread per run, "
        f"torch {record.get('torch', torch.__version__)}, Python {platform.python_version()}",
        "",
        "Per run of the paper profile: one update's GEMMs (forward and backward, all agents and "
        "seeds stacked) replayed alone, times the run's updates. Nothing else an update or a "
        "rollout does is counted, so no implementation of these budgets can be faster. "
        "Floor: one replay at a time, the other cores idle (one replay per distinct set of "
        "GEMMs, every set timed in turn, round by round, across the whole measurement)"
        + (
            f"; busy floor: {jobs} processes replaying every set in turn at once, one thread "
            "each, as the reproduction trains its runs (the processes starting at different "
            "sets; a round counts only if every process replayed throughout it), its rounds "
            "taken in turn with the floor's"
            if busy
            else ""
        )
        + ".",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
        *rows,
        "",
        f"- Sum of the runs' floors: {floor_total / 60:.1f} min of one core"
        + (f" ({busy_total / 60:.1f} min with {jobs} cores busy)." if busy else "."),
        f"- On {cores} cores, every core busy throughout: at least **{wall_floor:.1f} min** of "
        f"wall time (target <= {TARGET_MIN:.0f} min: "
        f"{'possible' if wall_floor <= TARGET_MIN else 'not possible at these budgets'}).",
    ]
    if floor_of_measured > 0:
        where = ", ".join(f"`{d}`" for d in args.measured)
        ratio = measured_total / floor_of_measured
        verdict = "met" if ratio <= TARGET_RATIO else "missed"
        lines.append(
            f"- Runs with a measured iteration time in {where}: "
            f"{measured_total / 60:.1f} min against a floor of {floor_of_measured / 60:.1f} min "
            f"({ratio:.2f}x; target <= {TARGET_RATIO}x: {verdict})."
        )
        if busy:
            busy_ratio = measured_total / busy_of_measured
            lines.append(
                f"- The same against the floor with {jobs} cores busy: "
                f"{measured_total / 60:.1f} min against {busy_of_measured / 60:.1f} min "
                f"({busy_ratio:.2f}x; target <= {TARGET_RATIO}x: "
                f"{'met' if busy_ratio <= TARGET_RATIO else 'missed'})."
            )
    if floor_of_cpu > 0:
        cpu_ratio = cpu_total / floor_of_cpu
        lines.append(
            f"- Their CPU time (`cpu_s`: the training process's, without what a VM's host took "
            f"from it; without the compiler's worker processes): {cpu_total / 60:.1f} min "
            f"against a floor of {floor_of_cpu / 60:.1f} min ({cpu_ratio:.2f}x)."
        )
    lines += beside_lines(presets, args.measured)
    lines += during_lines(presets, args.measured)
    lines += breakdown_lines(presets, floors, args.measured)
    write_results(args.out, lines, echo=False)
    print("\n".join(lines[-4:]))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
