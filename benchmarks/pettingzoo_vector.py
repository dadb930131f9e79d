"""PettingZoo envs stepped in batches: cptmarl's adapter vs SuperSuit's process vectorisation.

Run from the repository root (SuperSuit is optional; rows for it are skipped if missing):

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/pettingzoo_vector.py

64 copies of mpe2's simple_spread_v4 (continuous actions, 3 agents) are stepped with fixed
random actions for ``--seconds`` after a warm-up; "steps/s" counts batched steps (all 64 copies
advance once). SuperSuit: ``pettingzoo_env_to_vec_env_v1`` (one gymnasium vector env per copy,
agents as its sub-envs) then ``concat_vec_envs_v1(vec, 64, num_cpus)``: ``num_cpus=0`` steps the
copies in this process, ``num_cpus=k`` in k worker processes over shared memory. Results are
appended to benchmarks/results/pettingzoo_vector.md.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch

torch.set_num_threads(1)

from harness import cpu_model, write_results  # noqa: E402

ROOT = Path(__file__).resolve().parent
N_COPIES = 64


def env_fn():
    from mpe2 import simple_spread_v4

    return simple_spread_v4.parallel_env(continuous_actions=True)


def rate(step, seconds: float) -> float:
    for _ in range(3):
        step()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        step()
        n += 1
    return n / (time.perf_counter() - t0)


def adapter_rate(seconds: float) -> float:
    from cptmarl.envs.pettingzoo_adapter import from_pettingzoo

    env = from_pettingzoo(env_fn, N_COPIES, seed=0)
    env.reset(seed=0)
    g = torch.Generator().manual_seed(0)
    actions = [torch.rand(N_COPIES, d, generator=g) * 2 - 1 for d in env.action_dims]
    return rate(lambda: env.step(actions), seconds)


def supersuit_rate(seconds: float, num_cpus: int) -> float:
    import supersuit as ss

    vec = ss.pettingzoo_env_to_vec_env_v1(env_fn())
    env = ss.concat_vec_envs_v1(vec, N_COPIES, num_cpus=num_cpus, base_class="gymnasium")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(0, 1, size=(env.num_envs, *env.action_space.shape)).astype(np.float32)
    try:
        return rate(lambda: env.step(actions), seconds)
    finally:
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "pettingzoo_vector.md")
    args = parser.parse_args()
    load = os.getloadavg()[0]
    rows = [("cptmarl adapter (Python loop, one process)", adapter_rate(args.seconds))]
    try:
        import supersuit

        version = supersuit.__version__ if hasattr(supersuit, "__version__") else "?"
        for cpus in (0, 1, 2):
            label = f"SuperSuit {version} concat_vec_envs_v1, num_cpus={cpus}"
            rows.append((label, supersuit_rate(args.seconds, cpus)))
    except ImportError:
        rows.append(("SuperSuit: not installed", float("nan")))
    lines = [
        "# PettingZoo envs in batches: adapter vs SuperSuit",
        "",
        "Command (from the repository root):",
        "",
        "    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/pettingzoo_vector.py",
        "",
        f"Machine: {cpu_model()}, {os.cpu_count()} logical CPUs; Python "
        f"{platform.python_version()}, torch {torch.__version__}; load average before the run "
        f"{load:.2f} (other processes share these cores). "
        f"Date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.",
        "",
        f"{N_COPIES} copies of mpe2 simple_spread_v4 (continuous actions, 3 agents), fixed random "
        f"actions, >= {args.seconds:g} s per row.",
        "",
        "| stepping | batched steps/s | env-steps/s |",
        "|---|---:|---:|",
    ]
    for label, r in rows:
        lines.append(f"| {label} | {r:,.0f} | {r * N_COPIES:,.0f} |")
    lines += [
        "",
        "SuperSuit is not a dependency of cptmarl (it did not pay here, see docs/envs.md); to "
        "measure it, install it beside cptmarl (`pip install supersuit`) and rerun. With the "
        "learner in the main process and only 2 cores, worker processes have nothing to win; "
        "on many idle cores and an expensive env they would.",
    ]
    write_results(args.out, lines)


if __name__ == "__main__":
    main()
