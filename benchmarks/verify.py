"""`cptmarl verify` cost and precision; writes benchmarks/results/verify.md.

Run from the repository root:

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/verify.py

It trains a short `theory-br-cpt` run (a TK92 bidder against a Bayes-Nash bidder, 5 seeds,
TRAIN_ITERATIONS iterations: the preset's 10 critic-only ones, then actor steps, so that the
policy is near its best response as a trained run's is; the CIs' width depends on it) and times
`verify_run` with the grid's defaults (100 values x 201 bids x 2500 samples per set) and with
the exact method, on 1 and 2 threads. Reported per setting: wall and CPU seconds, the largest
half-width of the seeds' ε_CE CIs, and how far grid and exact lie apart against the grid's CI.
The targets (issue 40): grid on a 2-bidder auction run of 5 seeds within 60 s on 2 cores at a CI
half-width <= 0.05 certainty-equivalent units (v_max 100).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import torch
from harness import cpu_model, write_results

from cptmarl.training.config import load_config
from cptmarl.training.runner import train
from cptmarl.verify import verify_run

ROOT = Path(__file__).resolve().parent


TRAIN_ITERATIONS = 25


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "verify.md")
    ap.add_argument("--seeds", type=int, default=5)
    args = ap.parse_args()
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "br"
        config = load_config(
            "theory-br-cpt",
            overrides={
                "iterations": TRAIN_ITERATIONS,
                "seeds": list(range(args.seeds)),
                "compile": False,
                "threads": 1,
            },
        )
        train(config, run, progress=False)
        rows = []
        for threads in (1, 2):
            for method in ("grid", "exact"):
                t0, c0 = time.perf_counter(), time.process_time()
                summary = verify_run(run, method=method, threads=threads, out=Path(tmp) / method)
                wall, cpu = time.perf_counter() - t0, time.process_time() - c0
                half = max((r["ce_ci_high"] - r["ce_ci_low"]) / 2 for r in summary["rows"])
                rows.append((threads, method, wall, cpu, half, summary["rows"]))
                print(f"{method} threads={threads}: {wall:.1f} s wall, {cpu:.1f} s CPU", flush=True)
    lines = [
        "# `cptmarl verify`: cost and precision",
        "",
        "Command (from the repository root):",
        "",
        "    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/verify.py",
        "",
        f"Machine: {cpu_model()}, {os.cpu_count()} logical CPUs; Python "
        f"{platform.python_version()}, torch {torch.__version__}; load average before the "
        f"run {load:.2f}.",
        f"Date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.",
        "",
        f"Run: `theory-br-cpt` (a TK92 bidder against a Bayes-Nash bidder), {args.seeds} seeds, "
        f"{TRAIN_ITERATIONS} iterations. Grid: 100 values x 201 bids, 2500 samples per value and "
        "bid in each of the two sample sets. Whole `verify_run` calls (loading the run, writing "
        "verify/ and its figure included). Target: grid <= 60 s on 2 cores, CI half-width <= "
        "0.05 CE units.",
        "",
        "| threads | method | wall s | CPU s | largest ε_CE CI half-width |",
        "|---:|---|---:|---:|---:|",
    ]
    for threads, method, wall, cpu, half, _ in rows:
        lines.append(f"| {threads} | {method} | {wall:.1f} | {cpu:.1f} | {half:.3f} |")
    grid = next(r for r in rows if r[0] == 1 and r[1] == "grid")[5]
    exact = next(r for r in rows if r[0] == 1 and r[1] == "exact")[5]
    lines += [
        "",
        "Grid against exact, per seed (ε_CE; the grid's 95% CI):",
        "",
        "| seed | grid ε_CE [CI] | exact ε_CE | exact inside the CI |",
        "|---:|---|---:|---|",
    ]
    for g, e in zip(grid, exact, strict=True):
        inside = g["ce_ci_low"] <= e["epsilon_ce"] <= g["ce_ci_high"]
        lines.append(
            f"| {g['seed']} | {g['epsilon_ce']:.3f} [{g['ce_ci_low']:.3f}, "
            f"{g['ce_ci_high']:.3f}] | {e['epsilon_ce']:.3f} | {'yes' if inside else 'no'} |"
        )
    lines += [
        "",
        "Learned best responses: `benchmarks/verify_learned.py` "
        "([verify-learned.md](verify-learned.md)); the casino against its exact answer: "
        "`benchmarks/verify_casino.py` ([verify-casino.md](verify-casino.md)).",
    ]
    write_results(args.out, lines)


if __name__ == "__main__":
    sys.exit(main())
