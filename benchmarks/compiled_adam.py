"""The compiled update's Adam step: step-dependent scalars in an opaque op, or inline.

    python benchmarks/compiled_adam.py          # 3 presets x 2 forms x 2 rounds, ~15 min

Inductor fuses 0-d computations into the loops that consume them, so an Adam step written with
``beta ** step`` on a 0-d step tensor evaluates two ``pow`` per vector of weights.
``cptmarl.agents.functional_adam.adam_step_`` takes them from an opaque op
(``cptmarl::adam_scales``) instead; ``inline`` below is the form it replaced. Per preset (its
paper-profile seeds and sizes, one torch thread, ``compile: true``): compiled updates on the
run's own replay rows after one iteration, best of 3 blocks of 20, each form in a fresh process,
the forms interleaved. Writes benchmarks/results/compiled_adam.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from harness import cpu_model, write_results  # noqa: E402

PRESETS = ("spread-moderate", "spread-moderate-distance-distributional", "theory-br-cpt")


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


def measure(preset: str, form: str) -> dict:
    import torch
    from paper_profile import seeds_for

    import cptmarl.agents.maddpg as maddpg
    from cptmarl.reproduction.reproduce import run_mapping
    from cptmarl.training.config import load_config
    from cptmarl.training.runner import Trainer

    if form == "inline":
        maddpg.adam_step_ = inline_adam_step_
    seeds = seeds_for(preset)
    config = load_config(run_mapping(preset, "paper", seeds))
    config = dataclasses.replace(config, iterations=1, threads=1, compile=True)
    torch.set_num_threads(1)
    trainer = Trainer(config)
    trainer.run_iteration()  # fills the buffer, compiles
    learner = trainer.setup.learner
    batches = list(trainer.buffer.sample_batches(65, config.batch_size, trainer.replay_gens))
    for batch in batches[:5]:
        learner.update(batch)
    blocks = []
    for r in range(3):
        t0 = time.perf_counter()
        for batch in batches[5 + 20 * r : 25 + 20 * r]:
            learner.update(batch)
        blocks.append((time.perf_counter() - t0) / 20)
    return {"preset": preset, "form": form, "seeds": seeds, "update_s": min(blocks)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=list(PRESETS))
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--child", nargs=2, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--out", type=Path, default=HERE / "results" / "compiled_adam.md")
    args = parser.parse_args()
    if args.child:
        print(json.dumps(measure(*args.child)))
        return
    import torch

    best: dict[tuple[str, str], float] = {}
    seeds: dict[str, int] = {}
    for preset in args.presets:
        for _ in range(args.rounds):
            for form in ("inline", "opaque"):
                done = subprocess.run(
                    [sys.executable, __file__, "--child", preset, form],
                    capture_output=True,
                    text=True,
                    env={**os.environ, "OMP_NUM_THREADS": "1"},
                )
                if done.returncode != 0:
                    sys.exit(f"{preset} ({form}) failed: {done.stderr.strip()[-2000:]}")
                got = json.loads(done.stdout.strip().splitlines()[-1])
                key = (preset, form)
                best[key] = min(best.get(key, float("inf")), got["update_s"])
                seeds[preset] = got["seeds"]
                print(preset, form, f"{got['update_s'] * 1e3:.2f} ms", flush=True)
    rows = [
        f"| {p} | {seeds[p]} | {best[(p, 'inline')] * 1e3:.2f} | {best[(p, 'opaque')] * 1e3:.2f} "
        f"| {best[(p, 'opaque')] / best[(p, 'inline')]:.3f} |"
        for p in args.presets
    ]
    lines = [
        "# Compiled updates: Adam's step-dependent scalars",
        "",
        f"Command: `python benchmarks/compiled_adam.py {' '.join(sys.argv[1:])}`".rstrip(),
        f"Machine: {cpu_model()}, 1 torch thread, torch {torch.__version__}, Python "
        f"{platform.python_version()}",
        "",
        "Compiled update (`compile: true`, paper-profile seeds and sizes), best of 3 blocks of 20 "
        f"updates in each of {args.rounds} fresh processes per form, the forms interleaved. "
        "inline: the bias corrections computed from the 0-d step tensors inside the fused "
        "loops (two `pow` per vector of weights); opaque: taken from `cptmarl::adam_scales`.",
        "",
        "| preset | seeds | inline (ms) | opaque (ms) | opaque / inline |",
        "|---|---|---|---|---|",
        *rows,
    ]
    write_results(args.out, lines, echo=False)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
