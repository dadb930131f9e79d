"""Training iterations with glibc's allocator defaults and with freed memory kept in the process.

    python benchmarks/allocator.py [--presets theory-br-cpt spread-baseline ...]

``cptmarl.training.allocator.keep_freed_memory`` (called when a run is built) stops glibc from
giving freed heap memory back to the kernel, so an update's few-megabyte activations do not
fault their pages in again every step. Here each named run of the paper profile (its profile
settings and seeds, one torch thread, ``compile`` as the run resolves it) trains twice at the
same time, one process per core as ``cptmarl reproduce --jobs 2`` trains: once with
``CPTMARL_KEEP_FREED_MEMORY=0`` (glibc's defaults) and once without (the default). Each process
trains ``--warmup`` iterations (compile, buffer filling), then times ``--iterations`` more and
counts its minor page faults. Both arms see the same machine at the same moment, so a slower
host slows both. Repeated ``--repeats`` times; the table shows the median per iteration.
Writes benchmarks/results/allocator.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from harness import cpu_model, write_results  # noqa: E402

from cptmarl.training.allocator import OPT_OUT  # noqa: E402

PRESETS = (
    "theory-br-cpt",
    "auction-cpt",
    "theory-fourfold",
    "spread-baseline",
    "tag-baseline-distributional",
)


def worker(preset: str, warmup: int, iterations: int) -> dict:
    """Train ``preset`` in this process; seconds and minor page faults per timed iteration."""
    from paper_profile import seeds_for

    from cptmarl.reproduction.reproduce import run_mapping
    from cptmarl.training.config import compiles, load_config
    from cptmarl.training.runner import Trainer

    full = load_config(run_mapping(preset, "paper", seeds_for(preset)))
    config = dataclasses.replace(
        full, iterations=warmup + iterations, threads=1, compile=compiles(full)
    )
    trainer = Trainer(config)
    for _ in range(warmup):
        trainer.run_iteration()
    seconds, faults = [], []
    for _ in range(iterations):
        f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        t0 = time.perf_counter()
        trainer.run_iteration()
        seconds.append(time.perf_counter() - t0)
        faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)
    return {"seconds": seconds, "faults": faults}


def side_by_side(preset: str, warmup: int, iterations: int) -> dict[str, dict]:
    """Both arms at once, one process each; their results by arm."""
    cmd = [sys.executable, __file__, "--worker", preset, "--warmup", str(warmup)]
    cmd += ["--iterations", str(iterations)]
    arms = {"glibc defaults": {**os.environ, OPT_OUT: "0"}, "kept": dict(os.environ)}
    arms["kept"].pop(OPT_OUT, None)
    procs = {
        arm: subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, text=True)
        for arm, env in arms.items()
    }
    out = {}
    for arm, proc in procs.items():
        stdout, _ = proc.communicate()
        if proc.returncode:
            raise SystemExit(f"{preset} ({arm}) failed with exit status {proc.returncode}")
        out[arm] = json.loads(stdout.strip().splitlines()[-1])
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=list(PRESETS))
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(worker(args.worker, args.warmup, args.iterations)), flush=True)
        return
    rows = []
    for preset in args.presets:
        runs = [side_by_side(preset, args.warmup, args.iterations) for _ in range(args.repeats)]
        per = {
            arm: (
                statistics.median(s for r in runs for s in r[arm]["seconds"]),
                statistics.median(f for r in runs for f in r[arm]["faults"]),
            )
            for arm in ("glibc defaults", "kept")
        }
        (d_s, d_f), (k_s, k_f) = per["glibc defaults"], per["kept"]
        cells = (preset, f"{d_s:.2f}", f"{k_s:.2f}", f"{d_s / k_s:.2f}x")
        cells += (f"{d_f:.0f}", f"{k_f:.0f}")
        rows.append("| " + " | ".join(cells) + " |")
        print(rows[-1], flush=True)
    lines = [
        "# Freed memory kept in the process: training iterations",
        "",
        "Command: `python benchmarks/allocator.py`",
        f"Machine: {cpu_model()}, {os.cpu_count()} cores, 1 torch thread per process, "
        f"torch {torch.__version__}, Python {platform.python_version()}",
        "",
        f"Each run of the paper profile trained by two processes at once, one per core: glibc's "
        f"defaults (`{OPT_OUT}=0`) and the default (`keep_freed_memory`). After {args.warmup} "
        f"iterations, {args.iterations} timed; {args.repeats} repeats; medians per iteration "
        "(rollout and updates).",
        "",
        "| run | glibc defaults (s) | kept (s) | speed-up | minor page faults, defaults | "
        "minor page faults, kept |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
    ]
    out = HERE / "results" / "allocator.md"
    write_results(out, lines, echo=False)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
