"""Rollout speed of the trainer: all seeds' env copies batched in one VMAS world stepped by the
batched sphere physics, against one env object per seed stepped by VMAS's own World.step (the
layout and physics of the issue's measurement); writes benchmarks/results/rollout.md.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/rollout.py

The work of one iteration of the peers' benchmark: 10 copies x 100 steps of Simple Spread
(3 agents) per seed, with the actors acting and the replay buffer filling. Frames/s counts
env-steps of all seeds. Targets: with 5 seeds >= 3x the per-seed objects on VMAS's step; with 1
seed no slower. Both arms share the rest of the rollout (actors, replay, the Spread observations),
so the speed-up credits only the layout and the physics.
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from harness import cpu_model, write_results  # noqa: E402

from cptmarl.training.config import load_config  # noqa: E402
from cptmarl.training.runner import Trainer  # noqa: E402
from cptmarl.training.seed_envs import SeedEnvs  # noqa: E402

E, STEPS = 10, 100


def rollout_frames_per_s(n_seeds: int, batch_seeds: bool, physics: str, rounds: int) -> float:
    config = load_config(
        {
            "env": "spread",
            "variant": "maddpg",
            "agents": "neutral",
            "num_envs": E,
            "steps_per_iteration": STEPS,
            "seeds": list(range(n_seeds)),
            "threads": 1,
        }
    )
    trainer = Trainer(config)
    env_seeds = list(config.seeds)  # which seeds does not matter for timing
    env_kwargs = {**config.env_kwargs, "physics": physics}
    envs = SeedEnvs("spread", E, "cpu", env_seeds, env_kwargs, batch_seeds)
    trainer.setup = dataclasses.replace(trainer.setup, seed_envs=envs, envs=envs.envs)
    trainer._rollout(0, 0.1)  # warm-up
    best = float("inf")
    for it in range(1, rounds + 1):
        t0 = time.perf_counter()
        trainer._rollout(it, 0.1)
        best = min(best, time.perf_counter() - t0)
    return n_seeds * E * STEPS / best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5, help="timed rollouts per setting (best)")
    ap.add_argument(
        "--out", type=Path, default=Path(__file__).resolve().parent / "results" / "rollout.md"
    )
    args = ap.parse_args()
    torch.set_num_threads(1)
    lines = [
        "# Rollout benchmark",
        "",
        "Command: `OMP_NUM_THREADS=1 python benchmarks/rollout.py`",
        f"Machine: {cpu_model()}, 1 torch thread, torch {torch.__version__}, "
        f"Python {platform.python_version()}",
        "",
        f"One trainer rollout: {E} Simple Spread copies x {STEPS} steps per seed, actors "
        "acting, replay filling; best of "
        f"{args.rounds}. Frames/s counts env-steps of all seeds.",
        "",
        "| seeds | one env per seed, VMAS step (frames/s) | seed blocks, VMAS step (frames/s) "
        "| seed blocks, batched physics (frames/s) | speed-up | target |",
        "|---|---|---|---|---|---|",
    ]
    for n_seeds in (1, 5):
        looped = rollout_frames_per_s(n_seeds, False, "vmas", args.rounds)
        blocks = rollout_frames_per_s(n_seeds, True, "vmas", args.rounds)
        batched = rollout_frames_per_s(n_seeds, True, "batched", args.rounds)
        target = ">= 3x" if n_seeds > 1 else ">= 1x (no slower)"
        need = 3.0 if n_seeds > 1 else 1.0
        verdict = "met" if batched / looped >= need else "missed"
        lines.append(
            f"| {n_seeds} | {looped:.0f} | {blocks:.0f} | {batched:.0f} | "
            f"{batched / looped:.2f}x | {target}: {verdict} |"
        )
        print(lines[-1], flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_results(args.out, lines, echo=False)
    print(f"written to {args.out}")


if __name__ == "__main__":
    main()
