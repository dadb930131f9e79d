"""Checkpoint size and time at default settings; writes benchmarks/results/checkpoints.md.

Run from the repository root:

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/checkpoints.py

For each setting (the default config = Spread, and the ``auction-cpt`` preset; 1 and 5 seeds)
it times a few real training iterations, then replays the run's checkpoint schedule (every
``checkpoint_every`` iterations and at the end) on a buffer filled to the level it has at that
point, writing each checkpoint (training state + policy) as a real run does. "before" is the
0.1 layout (``torch.save`` of buffer slices, which serialises the whole ring's storage, and the
whole episode table); "after" is the current ``ReplayBuffer.state_dict`` (filled rows only).
Reported: the final checkpoint's size and write time, and all checkpoints of a run as a share
of its wall time (training time estimated as iterations x measured seconds per iteration).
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

torch.set_num_threads(1)

from harness import cpu_model, write_results  # noqa: E402

from cptmarl.training.config import load_config  # noqa: E402
from cptmarl.training.io import atomic_torch_save, save_checkpoint  # noqa: E402
from cptmarl.training.runner import Trainer, save_policy  # noqa: E402

ROOT = Path(__file__).resolve().parent


def old_buffer_state(buf) -> dict:
    """The 0.1 layout: slices of the full ring (torch.save writes their whole storage), ``obs``
    and ``next_obs`` of every row, and the whole episode table: a ring allocated at capacity."""
    full = {
        name: torch.zeros(
            buf.S, buf.capacity, *getattr(buf, name).shape[2:], dtype=getattr(buf, name).dtype
        )
        for name in (*buf._FIELDS, "episode_table")
    }
    state = {name: t[:, : buf.size] for name, t in full.items() if name != "episode_table"}
    state.update(
        next_obs=full["obs"][:, : buf.size],
        episode_table=full["episode_table"],
        pos=buf.pos,
        size=buf.size,
    )
    return state


def fill(trainer: Trainer, iterations_done: int) -> None:
    """Put the buffer in the state it has after ``iterations_done`` iterations (random rows)."""
    c, buf = trainer.config, trainer.buffer
    rows = iterations_done * c.num_envs * c.steps_per_iteration
    n = min(rows, buf.capacity)
    max_steps = trainer.setup.envs[0].max_steps
    row = torch.arange(rows - n, rows)  # global row numbers; E copies write E rows per step
    ids = row // (c.num_envs * max_steps) * c.num_envs + row % c.num_envs
    buf._reserve(n, int(ids.max()) + 1 if n else 0)  # as the rows' adds would have grown it
    buf.size, buf.pos = n, rows % buf.capacity
    g = torch.Generator().manual_seed(0)
    for name in ("obs", "actions", "rewards"):
        t = getattr(buf, name)
        t[:, :n] = torch.rand(t[:, :n].shape, generator=g)
    buf.episode_id[:, :n] = ids
    buf.episode_end[:, :n] = True
    buf.has_final[:, :n] = buf.store_next_obs


def measure(name: str, source: str, seeds: list[int], iters_timed: int) -> dict:
    config = load_config(source, {"seeds": seeds})
    trainer = Trainer(config)
    trainer.run_iteration()  # warm-up
    t0 = time.perf_counter()
    for _ in range(iters_timed):
        trainer.run_iteration()
    per_iter = (time.perf_counter() - t0) / iters_timed
    schedule = [
        i
        for i in range(1, config.iterations + 1)
        if i % config.checkpoint_every == 0 or i == config.iterations
    ]
    out: dict = {"name": name, "seeds": len(seeds), "iterations": config.iterations}
    out["per_iter_s"] = per_iter
    with tempfile.TemporaryDirectory(dir=ROOT) as tmp:
        for layout in ("before", "after"):
            total_s, last_bytes, last_s = 0.0, 0, 0.0
            for i in schedule:
                fill(trainer, i)
                trainer.iteration = i
                path = Path(tmp) / f"last_{layout}.pt"
                t = time.perf_counter()
                if layout == "before":
                    state = trainer.state_dict()
                    state["buffer"] = old_buffer_state(trainer.buffer)
                    atomic_torch_save(path, state)
                else:
                    save_checkpoint(path, "trainer", trainer.state_dict())
                save_policy(trainer, Path(tmp) / f"policy_{layout}_{i:05d}.pt")
                dt = time.perf_counter() - t
                total_s += dt
                last_bytes, last_s = path.stat().st_size, dt
            run_s = per_iter * config.iterations
            out[layout] = {
                "final_mb": last_bytes / 1e6,
                "final_s": last_s,
                "total_s": total_s,
                "share": total_s / (run_s + total_s),
                "n": len(schedule),
            }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iters-timed", type=int, default=3)
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "checkpoints.md")
    args = parser.parse_args()
    load = os.getloadavg()[0]
    results = []
    for name, source in (("spread (defaults)", None), ("auction-cpt preset", "auction-cpt")):
        for seeds in ([0], [0, 1, 2, 3, 4]):
            r = measure(name, source, seeds, args.iters_timed)
            results.append(r)
            print(r, flush=True)
    lines = [
        "# Checkpoint size and time",
        "",
        "Command (from the repository root):",
        "",
        "    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/checkpoints.py",
        "",
        f"Machine: {cpu_model()}, {os.cpu_count()} logical CPUs; Python "
        f"{platform.python_version()}, torch {torch.__version__}, 1 thread; load average "
        f"before the run {load:.2f} (other processes share these cores).",
        f"Date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.",
        "",
        "Each run checkpoints every `checkpoint_every` (10) iterations and at the end: the "
        "training state (`checkpoints/last.pt`) and a policy file. Training time = iterations x "
        f"seconds per iteration measured over {args.iters_timed} real iterations; the buffer is "
        "filled to the level the run has at each checkpoint. *before*: 0.1 layout (buffer "
        "slices saved with their whole ring storage, whole episode table); *after*: filled rows "
        "only.",
        "",
        "| setting | seeds | s/iter | final ckpt before | final ckpt after | all ckpts before "
        "| all ckpts after | share of run before | share of run after |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in results:
        b, a = r["before"], r["after"]
        lines.append(
            f"| {r['name']} | {r['seeds']} | {r['per_iter_s']:.2f} | "
            f"{b['final_mb']:.0f} MB, {b['final_s']:.2f} s | "
            f"{a['final_mb']:.0f} MB, {a['final_s']:.2f} s | {b['total_s']:.1f} s | "
            f"{a['total_s']:.1f} s | {100 * b['share']:.1f}% | {100 * a['share']:.1f}% |"
        )
    worst = max(r["after"]["share"] for r in results)
    lines += [
        "",
        f"Target (issue 10): checkpointing <= 5% of a run's wall time. After: at most "
        f"{100 * worst:.1f}% ({'met' if worst <= 0.05 else 'NOT met'}).",
        "",
    ]
    write_results(args.out, lines)


if __name__ == "__main__":
    sys.exit(main())
