"""Compiled updates: when compiling pays, and what the compiled Adam step costs.

    python benchmarks/compile.py                    # both parts, 1 torch thread (~20 min)
    python benchmarks/compile.py --part break-even  # or --part adam

``break-even``, per preset (its own sizes, seeds and batch): the first compiled update (the
compile) and the eager and compiled update times, each in a fresh process, with inductor's
on-disk cache empty ("cold": a new machine, or new shapes) and then filled by the first process
("warm": a later run with the same shapes, as in a reproduction or a sweep). Break-even = (first
compiled update - one eager update) / (eager - compiled): the updates after which a compiled run
has caught up. ``compile: auto`` (cptmarl.training.config.COMPILE_MIN_UPDATES) is set from it.

``adam``: the compiled update's Adam step takes its step-dependent scalars from an opaque op
(``cptmarl::adam_scales``, the library's form) or computes them inline from each 0-d step
tensor, the form it replaced (inductor fused those into every weight loop: two ``pow`` per
vector of weights). Compiled update times only, each form in fresh processes, the forms
interleaved.

Writes benchmarks/results/compile.md (both parts' tables).
"""

from __future__ import annotations

import argparse
import itertools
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
from harness import cpu_model, interleaved_best_of, write_results  # noqa: E402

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
#: the Adam forms' presets: a cpt Spread update, a distributional one and a theory auction's
ADAM_PRESETS = ("spread-moderate", "spread-moderate-distance-distributional", "theory-br-cpt")
ADAM_FORMS = ("inline", "opaque")


def inline_adam_step_(params, grads, exp_avgs, exp_avg_sqs, steps, *, lr, betas, eps):
    """The replaced form: the bias corrections computed from each 0-d step tensor in place."""
    import torch

    beta1, beta2 = betas
    with torch.no_grad():
        for p, g, m, v, step in zip(params, grads, exp_avgs, exp_avg_sqs, steps, strict=True):
            step.add_(1.0)
            m.lerp_(g, 1.0 - beta1)
            v.mul_(beta2).addcmul_(g, g, value=1.0 - beta2)
            step_size = lr / (1.0 - beta1**step)
            denom = v.sqrt() / (1.0 - beta2**step).sqrt() + eps
            p.sub_(step_size * m / denom)


def measure(preset: str, seeds: int, rounds: int, repeats: int, adam: str) -> dict:
    """In this process: the first compiled update, then the update's time per arm (eager and
    compiled with the library's Adam; compiled only with ``adam="inline"``)."""
    import torch

    import cptmarl.agents.maddpg as maddpg
    from cptmarl.training.config import load_config
    from cptmarl.training.runner import Trainer

    if adam == "inline":
        maddpg.adam_step_ = inline_adam_step_
    torch.set_num_threads(1)
    trainers = {}
    for compile in (False, True) if adam == "opaque" else (True,):
        config = load_config(
            preset, {"compile": compile, "seeds": list(range(seeds)), "threads": 1}
        )
        trainer = Trainer(config)
        trainer._rollout(0, 0.1)  # fills the buffer (a whole iteration's rows)
        trainers[compile] = trainer
    cfg = trainers[True].config
    batches = {
        k: list(t.buffer.sample_batches(repeats, cfg.batch_size, t.replay_gens))
        for k, t in trainers.items()
    }
    first = {}
    for compile, trainer in trainers.items():
        t0 = time.perf_counter()
        trainer.setup.learner.update(batches[compile][0])
        first[compile] = time.perf_counter() - t0

    def arm(compile: bool):
        learner, rows = trainers[compile].setup.learner, itertools.cycle(batches[compile])
        return lambda: learner.update(next(rows))

    arms = list(trainers)
    times = interleaved_best_of([arm(c) for c in arms], repeats, rounds, 2)
    best = dict(zip(arms, times, strict=True))
    row = {
        "preset": preset,
        "seeds": seeds,
        "batch": cfg.batch_size,
        "adam": adam,
        "run_updates": cfg.iterations * cfg.updates_per_iteration,
        "first_compiled_s": first[True],
        "compiled_ms": best[True] * 1e3,
    }
    if False in best:
        saved = best[False] - best[True]
        row["eager_ms"] = best[False] * 1e3
        row["break_even"] = (first[True] - best[False]) / saved if saved > 0 else float("inf")
    return row


def run_child(preset: str, seeds: int, cache: str, args, adam: str = "opaque") -> dict:
    env = {**os.environ, "TORCHINDUCTOR_CACHE_DIR": cache, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, __file__, "--child", preset, "--seeds", str(seeds), "--adam", adam]
    cmd += ["--rounds", str(args.rounds), "--repeats", str(args.repeats)]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"{preset} ({adam}, {cache}): {done.stderr.strip()[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def preset_seeds(item: str) -> tuple[str, int]:
    from cptmarl.training.config import load_config

    preset, _, n = item.partition(":")
    return preset, int(n) if n else len(load_config(preset).seeds)


def break_even_part(args) -> list[str]:
    from cptmarl.training.config import COMPILE_MIN_UPDATES

    rows = []
    for item in args.presets:
        preset, seeds = preset_seeds(item)
        with tempfile.TemporaryDirectory(prefix="inductor-") as cache:
            for state in ("cold", "warm"):
                r = run_child(preset, seeds, cache, args)
                r["cache"] = state
                rows.append(r)
                print(json.dumps(r), flush=True)
    lines = [
        "## When compiling pays: the break-even",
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
    return lines


def adam_part(args) -> list[str]:
    best: dict[tuple[str, str], float] = {}
    seeds: dict[str, int] = {}
    for item in args.adam_presets:
        preset, n = preset_seeds(item)
        seeds[preset] = n
        with tempfile.TemporaryDirectory(prefix="inductor-") as cache:
            for _ in range(args.adam_rounds):
                for form in ADAM_FORMS:
                    got = run_child(preset, n, cache, args, adam=form)
                    key = (preset, form)
                    best[key] = min(best.get(key, float("inf")), got["compiled_ms"])
                    print(preset, form, f"{got['compiled_ms']:.2f} ms", flush=True)
    presets = list(seeds)
    return [
        "## Adam's step-dependent scalars in the compiled update",
        "",
        f"Compiled update, best of {args.rounds} rounds of {args.repeats} updates in each of "
        f"{args.adam_rounds} fresh processes per form, the forms interleaved. inline: the bias "
        "corrections computed from the 0-d step tensors inside the fused loops (two `pow` per "
        "vector of weights); opaque: taken from `cptmarl::adam_scales` (the library's form).",
        "",
        "| preset | seeds | inline (ms) | opaque (ms) | opaque / inline |",
        "|---|---|---|---|---|",
        *(
            f"| {p} | {seeds[p]} | {best[(p, 'inline')]:.2f} | {best[(p, 'opaque')]:.2f} "
            f"| {best[(p, 'opaque')] / best[(p, 'inline')]:.3f} |"
            for p in presets
        ),
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=["all", "break-even", "adam"], default="all")
    parser.add_argument("--presets", nargs="*", default=list(PRESETS), help="PRESET[:SEEDS]")
    parser.add_argument("--adam-presets", nargs="*", default=list(ADAM_PRESETS))
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--adam-rounds", type=int, default=2, help="fresh processes per form")
    parser.add_argument("--seeds", type=int, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--adam", choices=ADAM_FORMS, default="opaque", help=argparse.SUPPRESS)
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--out", type=Path, default=HERE / "results" / "compile.md")
    args = parser.parse_args()
    if args.child is not None:
        row = measure(args.child, args.seeds, args.rounds, args.repeats, args.adam)
        print(json.dumps(row))
        return
    lines = [
        "# Compiled updates: the break-even, and Adam's step in the graph",
        "",
        f"Command: `python benchmarks/compile.py {' '.join(sys.argv[1:])}`".rstrip(),
        f"Machine: {cpu_model()}, {os.cpu_count()} cores, 1 torch thread, "
        f"torch {__import__('torch').__version__}, Python {platform.python_version()}",
        "",
    ]
    if args.part in ("all", "break-even"):
        lines += [*break_even_part(args), ""]
    if args.part in ("all", "adam"):
        lines += adam_part(args)
    write_results(args.out, lines, echo=False)
    print(f"written to {args.out}")


if __name__ == "__main__":
    main()
