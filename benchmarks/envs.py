"""Throughput of the cptmarl environments; writes benchmarks/results/envs.md.

Run from the repository root:

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/envs.py

Each configuration is stepped with fixed random actions (made once, outside the timed loop)
for at least ``--seconds`` seconds after a warm-up. ``steps/s`` counts batched ``step`` calls,
``env-steps/s`` = steps/s x num_envs and ``agent-steps/s`` = env-steps/s x n_agents (for the
auction: bidder-steps/s).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import torch

torch.set_num_threads(1)

from harness import cpu_model, write_results  # noqa: E402

from cptmarl.envs import make_env  # noqa: E402

ROOT = Path(__file__).resolve().parent
NUM_ENVS = (1, 64, 1024)


def steps_per_second(step, seconds: float) -> float:
    """Call ``step()`` (after 5 warm-up calls) for at least ``seconds``; calls per second."""
    for _ in range(5):
        step()
    n, t0 = 0, time.perf_counter()
    while True:
        for _ in range(10):
            step()
        n += 10
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return n / dt


def bench(env, seconds: float) -> float:
    gen = torch.Generator().manual_seed(0)
    acts = [torch.rand(env.num_envs, d, generator=gen) * 2 - 1 for d in env.action_dims]
    env.reset(seed=0)
    return steps_per_second(lambda: env.step(acts), seconds)


def bench_vmas_builtin(scenario: str, num_envs: int, seconds: float, **kw) -> tuple[int, float]:
    """VMAS's own scenario through ``vmas.make_env`` (reference; no auto-reset)."""
    from vmas import make_env as vmas_make_env

    env = vmas_make_env(scenario, num_envs=num_envs, continuous_actions=True, seed=0, **kw)
    gen = torch.Generator().manual_seed(0)
    acts = [
        torch.rand(num_envs, env.get_agent_action_size(a), generator=gen) * 2 - 1
        for a in env.agents
    ]
    return env.n_agents, steps_per_second(lambda: env.step(acts), seconds)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="timed seconds per config")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "envs.md")
    ap.add_argument("--no-pettingzoo", action="store_true", help="skip the adapter rows")
    args = ap.parse_args()

    load_before = os.getloadavg()
    rows = []
    # tag/spread step with the batched sphere physics by default; "physics: vmas" rows time
    # VMAS's own World.step on the same scenarios (the same numbers, bit for bit)
    configs = [(name, name, n, {}) for name in ("auction", "tag", "spread") for n in NUM_ENVS]
    configs += [
        (f"{name}, physics: vmas", name, n, {"physics": "vmas"})
        for name in ("tag", "spread")
        for n in NUM_ENVS
    ]
    for label, name, n, kw in configs:
        env = make_env(name, n, seed=0, **kw)
        sps = bench(env, args.seconds)
        rows.append((label, n, env.n_agents, sps))
        print(
            f"{label:28s} num_envs={n:5d}  {sps:10.1f} steps/s  {sps * n * env.n_agents:14.0f} "
            "agent-steps/s",
            flush=True,
        )
    for label, scen, kw in [
        (
            "reference: VMAS simple_tag (1 vs 1, 2 obstacles)",
            "simple_tag",
            {"num_adversaries": 1, "num_good_agents": 1},
        ),
        ("reference: VMAS simple_spread", "simple_spread", {}),
    ]:
        agents, sps = bench_vmas_builtin(scen, 64, args.seconds, **kw)
        rows.append((label, 64, agents, sps))
        print(f"{label:28s} num_envs=   64  {sps:10.1f} steps/s", flush=True)
    if not args.no_pettingzoo:
        try:
            from mpe2 import simple_spread_v4

            from cptmarl.envs.pettingzoo_adapter import from_pettingzoo
        except ImportError:
            pass
        else:
            for n in (1, 64):
                env = from_pettingzoo(
                    lambda: simple_spread_v4.parallel_env(continuous_actions=True, max_cycles=100),
                    n,
                    seed=0,
                )
                sps = bench(env, args.seconds)
                rows.append(("pettingzoo adapter: mpe2 spread", n, env.n_agents, sps))
                print(f"adapter mpe2 spread num_envs={n:5d} {sps:10.1f} steps/s", flush=True)

    lines = [
        "# Environment throughput",
        "",
        "Command (from the repository root):",
        "",
        "    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/envs.py"
        + ("" if args.seconds == 2.0 else f" --seconds {args.seconds}"),
        "",
        f"Machine: {cpu_model()}, {os.cpu_count()} logical CPUs, {platform.platform()}; "
        f"Python {platform.python_version()}, torch {torch.__version__}, "
        f"torch threads {torch.get_num_threads()}, OMP_NUM_THREADS="
        f"{os.environ.get('OMP_NUM_THREADS', 'unset')}; device cpu; load average before the "
        f"run {load_before[0]:.2f} (other processes share these cores, so expect noise).",
        f"Date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. "
        f"Each row: >= {args.seconds:g} s of stepping with fixed random actions, after 5 warm-up "
        "steps; default env options (tag/spread: episodes of 100 steps, so auto-resets are "
        "included; the auction resets every step).",
        "",
        "| env | num_envs | agents | steps/s | env-steps/s | agent-steps/s |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    notes = [
        "",
        "tag and spread step with the batched sphere physics (`physics: batched`, the default); "
        "their `physics: vmas` rows step the same scenarios with VMAS's own `World.step`, which "
        "gives the same numbers bit for bit (`tests/test_sphere_physics.py`).",
        "",
        "Reference rows: VMAS's own scenarios through `vmas.make_env` (simple_tag uses 10 physics "
        "sub-steps and walls; ours 1 sub-step like MPE), and the PettingZoo adapter around "
        "mpe2's simple_spread_v4 (copies step sequentially in Python).",
    ]
    for name, n, agents, sps in rows:
        lines.append(
            f"| {name} | {n} | {agents} | {sps:,.0f} | {sps * n:,.0f} | {sps * n * agents:,.0f} |"
        )
    auction_1024 = [r for r in rows if r[0] == "auction" and r[1] == 1024]
    if auction_1024:
        _, n, agents, sps = auction_1024[0]
        ok = sps * n * agents >= 1e6
        lines += [
            "",
            f"Auction at 1024 envs: {sps * n * agents:,.0f} bidder-steps/s "
            f"({'meets' if ok else 'MISSES'} the 1e6 target).",
        ]
    lines += notes
    lines.append("")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_results(args.out, lines, echo=False)
    print(f"wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
