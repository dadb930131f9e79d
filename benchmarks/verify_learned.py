"""What `cptmarl verify --method learned` costs against the training of the run it judges.

It trains ``--preset`` (default: a Spread arm of Figure 11) on 2 seeds at ``--iterations``, as
the preset is otherwise set (compiled where the preset compiles), one torch thread; then it
verifies the run by learned best responses at the run's own budget, once for one agent and once
for every agent, each a whole `verify_run` call (loading, training the best responses, the
held-out episodes, writing verify/).

The floor: per run seed the run trains one network pair per agent (N), and the best responses
of one judged agent are 3 (2 fresh + 1 warm-started; the fewest the method allows) each of one
pair, so one judged agent costs about the run's update work and every agent about 3x it.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/verify_learned.py

writes benchmarks/results/verify-learned.md.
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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="spread-baseline-distance-distributional")
    ap.add_argument("--iterations", type=int, default=30)
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "verify-learned.md")
    args = ap.parse_args()
    load = os.getloadavg()[0]
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        overrides = {"iterations": args.iterations, "seeds": [0, 1], "threads": 1}
        config = load_config(args.preset, overrides=overrides)
        t0 = time.perf_counter()
        train(config, run, progress=False)
        train_s = time.perf_counter() - t0
        print(f"train {train_s:.1f} s", flush=True)
        timed = []
        for agents in ([0], None):
            t0 = time.perf_counter()
            summary = verify_run(run, agents=agents, method="learned", threads=1, out=run / "v")
            wall = time.perf_counter() - t0
            timed.append((summary["agents"], wall, summary["rows"]))
            print(f"verify {summary['agents']}: {wall:.1f} s", flush=True)
    lines = [
        "# `cptmarl verify --method learned`: cost against the run's training",
        "",
        "Command (from the repository root):",
        "",
        "    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/verify_learned.py",
        "",
        f"Machine: {cpu_model()}, {os.cpu_count()} logical CPUs; Python "
        f"{platform.python_version()}, torch {torch.__version__}; load average before the "
        f"run {load:.2f}. Date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.",
        "",
        f"Run: `{args.preset}`, 2 seeds, {args.iterations} iterations, compile "
        f"{'on' if config.compile else 'off'} (as the preset), one thread: trained in "
        f"{train_s:.1f} s. Best responses at the run's budget, 2 fresh + 1 warm-started per run "
        "seed (the defaults). Target (issue 40): <= 1.5x the run's training.",
        "",
        "| agents judged | wall s | x the run's training | floor (update work) |",
        "|---|---:|---:|---:|",
    ]
    for names, wall, _ in timed:
        lines.append(
            f"| {', '.join(names)} | {wall:.1f} | {wall / train_s:.2f}x | "
            f"{3 * len(names) / len(timed[-1][0]):.1f}x |"
        )
    lines += ["", "ε per seed and agent (every agent's call):", ""]
    lines += ["| seed | agent | ε [95% CI] |", "|---:|---|---|"]
    for r in timed[-1][2]:
        lines.append(
            f"| {r['seed']} | {r['agent']} | {r['epsilon']:.3f} "
            f"[{r['ci_low']:.3f}, {r['ci_high']:.3f}] |"
        )
    write_results(args.out, lines)
    return 0


if __name__ == "__main__":
    sys.exit(main())
