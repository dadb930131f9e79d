"""Scaling figures for benchmarks/results/scaling.md: many bidders, many seeds, big critics.

Each part is a short run timed from its metrics rows (``wall_s`` and ``updates_per_s`` of the
iterations after the first, which holds the first update's one-off costs)::

    OMP_NUM_THREADS=1 python benchmarks/scaling.py bidders --bidders 64 256
    OMP_NUM_THREADS=1 python benchmarks/scaling.py seeds --seeds 64
    OMP_NUM_THREADS=1 python benchmarks/scaling.py best-response --bidders 64
    OMP_NUM_THREADS=1 python benchmarks/scaling.py layouts --agents 12 24

``bidders``: the auction with N bidders (half TK92, half neutral), distributional, 5 seeds;
cost per agent-update = an update's seconds / (N x seeds). ``seeds``: the ``theory-br-cpt``
preset with that many seeds stacked in one process; cost per seed-update. ``best-response``:
``cptmarl.theory.best_response`` of a TK92 bidder against N - 1 Bayes-Nash bidders.
``layouts``: one Spread update at N agents per critic layout, and where its time goes
(torch's profiler, the top operators by self CPU time).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

import torch

from cptmarl.training.config import load_config
from cptmarl.training.presets import preset_config
from cptmarl.training.runner import Trainer


def timed_iterations(config, iterations: int) -> tuple[float, float, float]:
    """Median ``(update seconds, iteration seconds, rollout seconds)`` per iteration over the
    iterations after the first."""
    trainer = Trainer(config)  # replay_storage memory: no run directory needed
    updates, walls, rollouts = [], [], []
    for it in range(iterations):
        row = trainer.run_iteration()[0]
        if it == 0 or not row["updates_per_s"]:  # the first update's costs; a short buffer
            continue
        update_s = config.updates_per_iteration / row["updates_per_s"]
        updates.append(update_s)
        walls.append(row["wall_s"])
        rollouts.append(row["wall_s"] - update_s)
    return statistics.median(updates), statistics.median(walls), statistics.median(rollouts)


def bidders(args) -> None:
    print("| bidders | seeds | s per update | s per iteration | ms per agent-update |")
    print("| --- | --- | --- | --- | --- |")
    for n in args.bidders:
        tk92 = {"alpha": 0.88, "beta": 0.88, "lam": 2.25, "gamma": 0.61, "delta": 0.69}
        config = load_config(
            dict(
                env="auction",
                env_kwargs={"n_bidders": n, "v_max": 100, "mode": "competitive"},
                variant="distributional",
                distribution="mixture",
                n_atoms=8,
                agents=[{**tk92, "weighting": "tk"}] * (n // 2) + ["neutral"] * (n - n // 2),
                iterations=args.iterations,
                num_envs=10,
                steps_per_iteration=30,
                updates_per_iteration=args.updates,
                batch_size=256,
                buffer_size=10_000,
                seeds=list(range(5)),
                compile=args.compile,
                threads=1,
            )
        )
        update_s, wall_s, _ = timed_iterations(config, args.iterations)
        per_agent = 1e3 * update_s / args.updates / (n * 5)
        print(
            f"| {n} | 5 | {update_s / args.updates:.3f} | {wall_s:.2f} | {per_agent:.3f} |",
            flush=True,
        )


def seeds(args) -> None:
    print("| preset | seeds | s per update | s per iteration | ms per seed-update |")
    print("| --- | --- | --- | --- | --- |")
    base = load_config(preset_config("theory-br-cpt"))
    for n in args.seeds:
        config = dataclasses.replace(
            base,
            seeds=tuple(range(n)),
            iterations=args.iterations,
            updates_per_iteration=args.updates,
            compile=args.compile,
            threads=1,
        )
        update_s, wall_s, _ = timed_iterations(config, args.iterations)
        per_seed = 1e3 * update_s / args.updates / n
        print(
            f"| theory-br-cpt | {n} | {update_s / args.updates:.3f} | {wall_s:.2f} | "
            f"{per_seed:.2f} |",
            flush=True,
        )


def best_response(args) -> None:
    from cptmarl.cpt import CPTParams
    from cptmarl.theory.auction import best_response as br

    params = CPTParams(alpha=0.88, beta=0.88, lam=2.25, gamma=0.61, delta=0.69)
    values = torch.linspace(0, 100, 101, dtype=torch.float64)
    print("| bidders | values | s | bid at v = 50, 80, 100 | Bayes-Nash bid there |")
    print("| --- | --- | --- | --- | --- |")
    for n in args.bidders:
        t0 = time.perf_counter()
        out = br(values, params, n_opponents=n - 1)
        s = time.perf_counter() - t0
        bids = [float(out.bid[i]) for i in (50, 80, 100)]
        bne = [(n - 1) / n * v for v in (50, 80, 100)]
        print(
            f"| {n} | {len(values)} | {s:.2f} | {', '.join(f'{b:.2f}' for b in bids)} | "
            f"{', '.join(f'{b:.2f}' for b in bne)} |",
            flush=True,
        )


def layouts(args) -> None:
    from torch.profiler import ProfilerActivity, profile

    from cptmarl.agents.critic_layout import CRITIC_LAYOUTS

    print("| agents | critic_layout | critic weights per seed | ms per update (1 seed) |")
    print("| --- | --- | --- | --- |")
    profiles = []
    for n in args.agents:
        for layout in CRITIC_LAYOUTS:
            config = load_config(
                dict(
                    env="spread",
                    env_kwargs={"n_agents": n, "reward": "distance"},
                    variant="maddpg",
                    iterations=1,
                    num_envs=10,
                    steps_per_iteration=100,
                    updates_per_iteration=1,
                    batch_size=128,
                    buffer_size=10_000,
                    critic_layout=layout,
                    compile=False,
                    seeds=[0],
                )
            )
            trainer = Trainer(config)
            trainer.run_iteration()  # fills the buffer, runs the first updates
            learner = trainer.setup.learner
            batches = list(trainer.buffer.sample_batches(args.updates, 128, trainer.replay_gens))
            t0 = time.perf_counter()
            for b in batches:
                learner.update(b)
            ms = 1e3 * (time.perf_counter() - t0) / len(batches)
            weights = sum(p.numel() for p in learner.critic.parameters())
            print(f"| {n} | {layout} | {weights:,} | {ms:.1f} |", flush=True)
            if layout in ("default", "shared_pooled"):
                with profile(activities=[ProfilerActivity.CPU]) as prof:
                    for b in batches[:5]:
                        learner.update(b)
                table = prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=8)
                profiles.append((n, layout, table))
    for n, layout, table in profiles:
        print(f"\n{n} agents, critic_layout {layout}, 5 updates:\n{table}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("part", choices=["bidders", "seeds", "best-response", "layouts"])
    ap.add_argument("--bidders", type=int, nargs="+", default=[64, 256])
    ap.add_argument("--seeds", type=int, nargs="+", default=[64])
    ap.add_argument("--agents", type=int, nargs="+", default=[12, 24])
    ap.add_argument("--iterations", type=int, default=3)
    ap.add_argument("--updates", type=int, default=10)
    ap.add_argument("--compile", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(1)
    {"bidders": bidders, "seeds": seeds, "best-response": best_response, "layouts": layouts}[
        args.part
    ](args)


if __name__ == "__main__":
    main()
