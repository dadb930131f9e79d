"""When compiling the update pays: compile time against the time each compiled update saves.

    python benchmarks/compile.py            # the presets below, 1 torch thread (a few minutes)

Per preset (its own sizes, seeds and batch): the first compiled update (the compile) and the
eager and compiled update times (best of interleaved rounds), each in a fresh process, with
inductor's on-disk cache empty ("cold": a new machine, or new shapes) and then filled by the
first process ("warm": a later run with the same shapes, as in a reproduction or a sweep).
Break-even = (first compiled update - one eager update) / (eager - compiled): the updates after
which a compiled run has caught up. Writes benchmarks/results/compile.md; ``compile: auto``
(cptmarl.training.config.COMPILE_MIN_UPDATES) is set from it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from harness import cpu_model, write_results  # noqa: E402

#: the paper profile's kinds of update, as PRESET or PRESET:SEEDS (default: the preset's
#: seeds): Spread and Tag (cpt, maddpg, 5 seeds), the peers' work (Spread, maddpg, 1 seed), the
#: auction's mixture critic, the casino's quantile critic, the lottery's mixture, a theory best
#: response (batch 256)
PRESETS = (
    "spread-moderate",
    "tag-baseline",
    "spread-baseline-distance:1",
    "auction-cpt-distributional",
    "theory-casino-cpt",
    "theory-fourfold",
    "theory-br-cpt",
)


def measure(preset: str, seeds: int, rounds: int, repeats: int) -> dict:
    """In this process: the first compiled update, then eager vs compiled per update."""
    import torch

    from cptmarl.training.config import load_config
    from cptmarl.training.runner import Trainer

    torch.set_num_threads(1)
    trainers = {}
    for compile in (False, True):
        config = load_config(
            preset, {"compile": compile, "seeds": list(range(seeds)), "threads": 1}
        )
        trainer = Trainer(config)
        trainer._rollout(0, 0.1)  # fills the buffer (a whole iteration's rows)
        trainers[compile] = trainer
    cfg = trainers[False].config
    batches = {
        k: list(t.buffer.sample_batches(repeats, cfg.batch_size, t.replay_gens))
        for k, t in trainers.items()
    }
    first = {}
    for compile, trainer in trainers.items():
        t0 = time.perf_counter()
        trainer.setup.learner.update(batches[compile][0])
        first[compile] = time.perf_counter() - t0
    best = {False: float("inf"), True: float("inf")}
    for _ in range(rounds):  # interleaved: the machine's drift hits both alike
        for compile, trainer in trainers.items():
            learner = trainer.setup.learner
            t0 = time.perf_counter()
            for batch in batches[compile]:
                learner.update(batch)
            best[compile] = min(best[compile], (time.perf_counter() - t0) / repeats)
    saved = best[False] - best[True]
    return {
        "preset": preset,
        "seeds": seeds,
        "batch": cfg.batch_size,
        "run_updates": cfg.iterations * cfg.updates_per_iteration,
        "first_compiled_s": first[True],
        "eager_ms": best[False] * 1e3,
        "compiled_ms": best[True] * 1e3,
        "break_even": (first[True] - best[False]) / saved if saved > 0 else float("inf"),
    }


def run_child(preset: str, seeds: int, cache: str, args) -> dict:
    env = {**os.environ, "TORCHINDUCTOR_CACHE_DIR": cache, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, __file__, "--child", preset, "--seeds", str(seeds)]
    cmd += ["--rounds", str(args.rounds), "--repeats", str(args.repeats)]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"{preset} ({cache}): {done.stderr.strip()[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="*", default=list(PRESETS), help="PRESET[:SEEDS]")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--seeds", type=int, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--out", type=Path, default=HERE / "results" / "compile.md")
    args = parser.parse_args()
    if args.child is not None:
        print(json.dumps(measure(args.child, args.seeds, args.rounds, args.repeats)))
        return
    from cptmarl.training.config import COMPILE_MIN_UPDATES, load_config

    rows = []
    for item in args.presets:
        preset, _, n = item.partition(":")
        seeds = int(n) if n else len(load_config(preset).seeds)
        with tempfile.TemporaryDirectory(prefix="inductor-") as cache:
            for state in ("cold", "warm"):
                r = run_child(preset, seeds, cache, args)
                r["cache"] = state
                rows.append(r)
                print(json.dumps(r), flush=True)
    lines = [
        "# Compiled updates: the break-even",
        "",
        f"Command: `python benchmarks/compile.py {' '.join(sys.argv[1:])}`".rstrip(),
        f"Machine: {cpu_model()}, {os.cpu_count()} cores, 1 torch thread, "
        f"torch {__import__('torch').__version__}, Python {platform.python_version()}",
        "",
        "Each row is a fresh process; cold: inductor's on-disk cache empty, warm: filled by the "
        "cold process before it (a later run with the same shapes). Update times are the best "
        f"of {args.rounds} interleaved rounds of {args.repeats} updates on the preset's own "
        "replay rows.",
        "",
        "| preset | seeds | batch | cache | first compiled update (s) | eager update (ms) | "
        "compiled update (ms) | compiled / eager | break-even (updates) | run's updates |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['preset']} | {r['seeds']} | {r['batch']} | {r['cache']} | "
            f"{r['first_compiled_s']:.1f} | {r['eager_ms']:.2f} | {r['compiled_ms']:.2f} | "
            f"{r['compiled_ms'] / r['eager_ms']:.2f} | {r['break_even']:.0f} | "
            f"{r['run_updates']} |"
        )
    cold = [r["break_even"] for r in rows if r["cache"] == "cold"]
    above = sum(b > COMPILE_MIN_UPDATES for b in cold)
    lines += [
        "",
        f"- Largest cold break-even: {max(cold):.0f} updates. `compile: auto` compiles runs of "
        f"at least {COMPILE_MIN_UPDATES} updates: "
        + (
            "above every cold break-even here."
            if not above
            else f"below {above} of the {len(cold)} cold break-evens here."
        ),
    ]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_results(args.out, lines, echo=False)
    print(f"written to {args.out}")


if __name__ == "__main__":
    main()
