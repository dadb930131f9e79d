"""Scaling: replay memory and sampling, critic layouts, many bidders, many seeds.

    OMP_NUM_THREADS=1 python benchmarks/scaling.py          # every part (~15 min), scaling.md
    OMP_NUM_THREADS=1 python benchmarks/scaling.py layouts --agents 12 24   # one part, printed

Parts (each a section of benchmarks/results/scaling.md; one part alone prints its section and
writes a file only with ``--out``):

- ``memory``: the peak resident set of ``cptmarl train`` at 24 agents, 5 seeds and
  ``buffer_size: 1e6`` (the replay grows with the rows stored; it used to allocate them all).
- ``replay``: an iteration's replay sampling (100 batches of 128 rows per seed, 5 seeds) at 3
  and 24 agents, as the runner gathers them.
- ``bidders``: the auction with N bidders (half TK92, half neutral), distributional, 5 seeds;
  cost per agent-update = an update's seconds / (N x seeds).
- ``seeds``: the ``theory-br-cpt`` preset with that many seeds stacked in one process; cost per
  seed-update.
- ``best-response``: ``cptmarl.theory.best_response`` of a TK92 bidder against N - 1
  Bayes-Nash bidders.
- ``layouts``: one Spread update at N agents per critic layout, and where its time goes (torch's
  profiler, self CPU time by operator).
- ``floors``: an update's FLOPs at N agents (torch's FLOP counter), the least time 100 of them
  take at the cores' float32 GEMM roof, and what 8x BenchMARL per seed-iteration asks, from
  the peers call's ``results/peers-scaling.md`` (run that first; ``--floor-threads``, default 2,
  as its best setting).

Training parts are timed from their metrics rows (``wall_s`` and ``updates_per_s`` of the
iterations after the first, which holds the first update's one-off costs). Eager updates,
one torch thread.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from harness import best_of, calls_for, cpu_model, write_results  # noqa: E402

from cptmarl.agents.replay import ReplayBuffer  # noqa: E402
from cptmarl.training.config import load_config  # noqa: E402
from cptmarl.training.presets import preset_config  # noqa: E402
from cptmarl.training.runner import Trainer  # noqa: E402

TK92 = {"alpha": 0.88, "beta": 0.88, "lam": 2.25, "gamma": 0.61, "delta": 0.69}


def timed_iterations(config, iterations: int) -> tuple[float, float]:
    """Median ``(update seconds, iteration seconds)`` per iteration over the iterations after
    the first."""
    trainer = Trainer(config)  # replay_storage memory: no run directory needed
    updates, walls = [], []
    for it in range(iterations):
        row = trainer.run_iteration()[0]
        if it == 0 or not row["updates_per_s"]:  # the first update's costs; a short buffer
            continue
        updates.append(config.updates_per_iteration / row["updates_per_s"])
        walls.append(row["wall_s"])
    return statistics.median(updates), statistics.median(walls)


def memory(args) -> list[str]:
    cmd = [
        *(sys.executable, "-m", "cptmarl.cli", "train", "--env", "spread", "--variant", "maddpg"),
        *("--seeds", *map(str, range(5)), "--iterations", str(args.memory_iterations)),
        *("--threads", "1", "--num-envs", "10", "--batch-size", "128", "--updates", "1"),
        *("--set", "env_kwargs.reward=distance", "--set", "env_kwargs.n_agents=24"),
        *("--set", "steps_per_iteration=100", "--set", "buffer_size=1e6"),
        *("--set", "checkpoint_every=1000", "--no-compile", "--quiet"),
    ]
    with tempfile.TemporaryDirectory(prefix="scaling-memory-") as tmp:
        t0 = time.perf_counter()
        proc = subprocess.Popen([*cmd, "--out", tmp], env={**os.environ, "OMP_NUM_THREADS": "1"})
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        sys.exit(f"memory: cptmarl train failed ({status})")
    peak_gb = usage.ru_maxrss * 1024 / 1e9  # ru_maxrss is in kB on Linux
    rows = args.memory_iterations * 10 * 100
    shown = shlex.join(["cptmarl", *cmd[3:], "--out", "DIR"])
    return [
        "## Replay memory: 24 agents, 5 seeds, `buffer_size: 1e6`",
        "",
        f"```\nOMP_NUM_THREADS=1 {shown}\n```",
        "",
        "| what | figure |",
        "| --- | --- |",
        f"| peak resident set of the run's process (`ru_maxrss`) | **{peak_gb:.2f} GB** "
        "(target: within 6 GB) |",
        f"| rows stored per seed at the end | {rows:,} of the 10⁶ allowed |",
        f"| wall time | {wall:.0f} s ({args.memory_iterations} iterations, one update each) |",
        "",
        "The peak does not depend on how many updates an iteration runs (each update allocates "
        "and frees the same tensors), so one update per iteration keeps this to minutes; its "
        "wall time is not a training speed. The peak includes the last checkpoint, which copies "
        "the filled rows once more. Allocating all 10⁶ rows up front, with `obs` and `next_obs` "
        "both stored, would need 5 × 10⁶ × 19,498 B = 97.5 GB.",
    ]


def filled_replay(S: int, N: int, D: int, A: int, rows: int, E: int = 10, steps: int = 100):
    """A replay of ``rows`` rows per seed, filled as the runner fills it: ``E`` copies,
    episodes of ``steps`` steps, each episode's last step a cut."""
    buf = ReplayBuffer(S, rows, N, D, A)
    g = torch.Generator().manual_seed(0)
    obs = torch.rand(S, E, N, D, generator=g)
    ids = torch.arange(E).expand(S, E).clone()
    for t in range(rows // E):
        nxt = torch.rand(S, E, N, D, generator=g)
        last = (t + 1) % steps == 0
        end = torch.full((S, E), last)
        buf.add(obs, torch.rand(S, E, N, A), torch.rand(S, E, N), nxt, end, end, ids, last=last)
        if last:
            buf.finish_episodes(end, ids, torch.rand(S, E, N))
            ids = ids + E
            obs = torch.rand(S, E, N, D, generator=g)
        else:
            obs = nxt
    return buf


def replay(args) -> list[str]:
    S, updates, batch = 5, 100, 128
    lines = [
        "## Replay sampling",
        "",
        f"An iteration's sampling ({updates} batches of {batch} rows per seed, {S} seeds, "
        "gathered as the runner gathers them, each batch's `next_obs` touched) from "
        f"{args.replay_rows:,} rows stored per seed (Spread with N agents and N landmarks: "
        "observations of 4N + 2 floats); best of 5 rounds of 2.",
        "",
        "| agents | ms per iteration's sampling | observation bytes per row |",
        "| --- | --- | --- |",
    ]
    for N in args.replay_agents:
        D = 4 + 2 * N + 2 * (N - 1)  # own velocity and position, landmarks, the others
        buf = filled_replay(S, N, D, 5, args.replay_rows)
        gens = [torch.Generator().manual_seed(s) for s in range(S)]

        def iteration(buf=buf, gens=gens):
            for b in buf.sample_batches(updates, batch, gens):
                b.next_obs.sum()  # touch the batch as an update would

        ms = 1e3 * best_of(iteration, repeats=2, rounds=5)
        lines.append(f"| {N} | {ms:.1f} | {N * D * 4:,} |")
        print(lines[-1], flush=True)
    return lines


def bidders(args) -> list[str]:
    lines = [
        "## Many bidders",
        "",
        "Distributional variant, mixture critics of 8 atoms on the bidder's own value and bid "
        "(as `auction-cpt-distributional`), half the bidders TK92 and half neutral, 5 seeds, "
        f"batch 256, 10 envs × 30 steps and {args.updates} updates per iteration, "
        f"{args.iterations} iterations (the first not timed). An agent-update is one critic "
        "step, one actor step and a Polyak step of one bidder of one seed.",
        "",
        "| bidders | seeds | s per update | s per iteration | ms per agent-update |",
        "| --- | --- | --- | --- | --- |",
    ]
    for n in args.bidders:
        config = load_config(
            dict(
                env="auction",
                env_kwargs={"n_bidders": n, "v_max": 100, "mode": "competitive"},
                variant="distributional",
                distribution="mixture",
                n_atoms=8,
                agents=[{**TK92, "weighting": "tk"}] * (n // 2) + ["neutral"] * (n - n // 2),
                iterations=args.iterations,
                num_envs=10,
                steps_per_iteration=30,
                updates_per_iteration=args.updates,
                batch_size=256,
                buffer_size=10_000,
                seeds=list(range(5)),
                compile=False,
                threads=1,
            )
        )
        update_s, wall_s = timed_iterations(config, args.iterations)
        per_agent = 1e3 * update_s / args.updates / (n * 5)
        lines.append(
            f"| {n} | 5 | {update_s / args.updates:.3f} | {wall_s:.2f} | {per_agent:.3f} |"
        )
        print(lines[-1], flush=True)
    return lines


def seeds(args) -> list[str]:
    lines = [
        "## Many seeds of `theory-br-cpt`",
        "",
        "The preset (one TK92 learner against one Bayes–Nash bidder, mixture critic, 256-256) "
        f"with its seeds replaced by 0..S-1 in one process, {args.updates} updates per "
        f"iteration, {args.iterations} iterations (the first not timed).",
        "",
        "| seeds | s per update | s per iteration | ms per seed-update |",
        "| --- | --- | --- | --- |",
    ]
    base = load_config(preset_config("theory-br-cpt"))
    for n in args.seeds:
        config = dataclasses.replace(
            base,
            seeds=tuple(range(n)),
            iterations=args.iterations,
            updates_per_iteration=args.updates,
            compile=False,
            threads=1,
        )
        update_s, wall_s = timed_iterations(config, args.iterations)
        per_seed = 1e3 * update_s / args.updates / n
        lines.append(f"| {n} | {update_s / args.updates:.3f} | {wall_s:.2f} | {per_seed:.2f} |")
        print(lines[-1], flush=True)
    return lines


def best_response(args) -> list[str]:
    from cptmarl.cpt import CPTParams
    from cptmarl.theory.auction import best_response as br

    params = CPTParams(**TK92)
    values = torch.linspace(0, 100, 101, dtype=torch.float64)
    lines = [
        "## The best response against many Bayes–Nash bidders",
        "",
        "`cptmarl.theory.best_response` of a TK92 bidder against N − 1 Bayes–Nash bidders, "
        "v_max 100, 101 values.",
        "",
        "| bidders | s | bid at v = 50, 80, 100 | Bayes–Nash bid there |",
        "| --- | --- | --- | --- |",
    ]
    for n in args.br_bidders:
        t0 = time.perf_counter()
        out = br(values, params, n_opponents=n - 1)
        s = time.perf_counter() - t0
        bids = ", ".join(f"{float(out.bid[i]):.2f}" for i in (50, 80, 100))
        bne = ", ".join(f"{(n - 1) / n * v:.2f}" for v in (50, 80, 100))
        lines.append(f"| {n} | {s:.2f} | {bids} | {bne} |")
        print(lines[-1], flush=True)
    return lines


#: operator groups of the layouts' profile: aten names summed into each column
PROFILE_GROUPS = {
    "matmuls (bmm, baddbmm, mm, addmm)": ("aten::bmm", "aten::baddbmm", "aten::mm", "aten::addmm"),
    "cat": ("aten::cat",),
    "Adam (fused)": ("aten::_fused_adam_",),
    "index_select": ("aten::index_select",),
}


def spread_trainer(n_agents: int, layout: str) -> Trainer:
    """A one-seed Spread trainer (distance reward, ``maddpg``, batch 128, hidden 128-128, eager)
    after one iteration, which filled its buffer and ran the first update."""
    config = load_config(
        dict(
            env="spread",
            env_kwargs={"n_agents": n_agents, "reward": "distance"},
            variant="maddpg",
            iterations=1,
            num_envs=10,
            steps_per_iteration=100,
            updates_per_iteration=1,
            batch_size=128,
            buffer_size=10_000,
            hidden=[128, 128],
            critic_layout=layout,
            compile=False,
            seeds=[0],
        )
    )
    trainer = Trainer(config)
    trainer.run_iteration()
    return trainer


def layouts(args) -> list[str]:
    from torch.profiler import ProfilerActivity, profile

    from cptmarl.agents.critic_layout import CRITIC_LAYOUTS

    times = [
        "## Critic layouts at many agents: where an update's time goes",
        "",
        "Spread (distance reward) with N agents and N landmarks, `maddpg`, batch 128, one seed: "
        f"{args.layout_updates} updates timed after an iteration that filled the buffer, then "
        f"{args.layout_updates} more under torch's profiler (self CPU time by operator).",
        "",
        "| agents | critic_layout | critic weights per seed | ms per update (1 seed) |",
        "| --- | --- | --- | --- |",
    ]
    heads = list(PROFILE_GROUPS)
    shares = [
        "",
        f"| agents | critic_layout | {' | '.join(heads)} | total self CPU |",
        "| --- | --- |" + " --- |" * (len(heads) + 1),
    ]
    for n in args.agents:
        for layout in CRITIC_LAYOUTS:
            trainer = spread_trainer(n, layout)
            learner = trainer.setup.learner
            batches = list(
                trainer.buffer.sample_batches(args.layout_updates, 128, trainer.replay_gens)
            )
            t0 = time.perf_counter()
            for b in batches:
                learner.update(b)
            ms = 1e3 * (time.perf_counter() - t0) / len(batches)
            weights = sum(p.numel() for p in learner.critic.parameters())
            times.append(f"| {n} | {layout} | {weights:,} | {ms:.1f} |")
            print(times[-1], flush=True)
            with profile(activities=[ProfilerActivity.CPU]) as prof:
                for b in batches:
                    learner.update(b)
            self_us = {e.key: e.self_cpu_time_total for e in prof.key_averages()}
            total = sum(self_us.values())
            cells = [
                f"{100 * sum(self_us.get(k, 0.0) for k in keys) / total:.1f}%"
                for keys in PROFILE_GROUPS.values()
            ]
            shares.append(f"| {n} | {layout} | {' | '.join(cells)} | {total / 1e6:.2f} s |")
    return times + shares


#: the layouts a user of that many agents would pick (benchmarks/results/peers-scaling.md):
#: the paper's critic at 3, the cheapest layout from 6 on
FLOOR_LAYOUTS = {3: "default", 6: "shared_pooled", 12: "shared_pooled", 24: "shared_pooled"}
#: GEMMs ``[m, k] @ [k, n]`` whose best rate is taken as the cores' roof: the Spread updates'
#: own shapes (rows x 128 hidden units, agents x batch 128 rows) and a large square one
ROOF_SHAPES = ((128, 128, 128), (768, 128, 128), (1536, 128, 128), (3072, 128, 128), (2048,) * 3)


def update_flops(n_agents: int, layout: str) -> float:
    """Floating-point operations of one eager Spread update of one seed (batch 128, hidden
    128-128, ``maddpg``), counted by ``torch.utils.flop_counter`` (matmuls: 2 per
    multiply-add)."""
    from torch.utils.flop_counter import FlopCounterMode

    trainer = spread_trainer(n_agents, layout)
    batch = next(iter(trainer.buffer.sample_batches(1, 128, trainer.replay_gens)))
    with FlopCounterMode(display=False) as counter:
        trainer.setup.learner.update(batch)
    return float(counter.get_total_flops())


def gemm_roof(threads: int) -> tuple[float, tuple[int, int, int]]:
    """The best rate (FLOP/s) of float32 GEMMs at ``threads`` torch threads over
    ``ROOF_SHAPES``, and its shape: best of 5 rounds of about 0.2 s each."""
    torch.set_num_threads(threads)
    best = (0.0, ROOF_SHAPES[0])
    for m, k, n in ROOF_SHAPES:
        a, b = torch.randn(m, k), torch.randn(k, n)
        calls = calls_for(lambda a=a, b=b: a @ b, 0.2)
        seconds = best_of(lambda a=a, b=b: a @ b, calls, rounds=5)
        best = max(best, (2.0 * m * k * n / seconds, (m, k, n)))
    torch.set_num_threads(1)
    return best


def floors(args) -> list[str]:
    """The peers call's ratios per N, then per N the FLOPs of an update, the least time 100 of
    them can take at the GEMM roof, and what 8x BenchMARL per seed-iteration asks of them."""
    from peers import PEERS, best_totals, ratios  # a sibling script (this folder is on sys.path)

    roof, shape = gemm_roof(args.floor_threads)
    sections = {}
    if args.peers.is_file():
        for part in args.peers.read_text().split("\n## ")[1:]:
            head = part.splitlines()[0]  # "N agents, cptmarl with `critic_layout: L`"
            sections[int(head.split()[0])] = (head.split("`critic_layout: ")[1].rstrip("`"), part)
    lines = [
        "## Against the peers at every N, and what 8x BenchMARL per seed-iteration asks",
        "",
        f"Command: `python benchmarks/scaling.py floors --out benchmarks/results/scaling.md`, "
        f"after the one peers call of [{args.peers.name}]({args.peers.name}) (its command, "
        "machine and rounds are there). Seconds per iteration, each system's best round; cptmarl "
        "with the critic layout named (a user's pick at that N: the paper's critic at 3, the "
        "cheapest from 6 on; the peers always train one critic per agent on every agent's "
        "observation and action, so only `default` is the same work).",
        "",
        "| agents | critic_layout | cptmarl | cptmarl, 5 stacked seeds | TorchRL tutorial "
        "| BenchMARL | per iteration (TorchRL / BenchMARL) | per seed-iteration |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for n, (layout, table) in sections.items():
        best = best_totals(table)
        r = ratios(best)
        cells = [f"{best[k]:.3f}" if k in best else "–" for k in ("cptmarl", "cptmarl5", *PEERS)]
        pair = [
            " / ".join(f"{r[p + x]:.2f}x" if p + x in r else "–" for p in PEERS)
            for x in ("", " x5")
        ]
        lines.append(f"| {n} | `{layout}` | " + " | ".join(cells + pair) + " |")
    lines += [
        "",
        f"What the 8x asks, at {args.floor_threads} torch threads (that call's best setting): "
        f"the cores' float32 GEMM roof is {roof / 1e9:.0f} GFLOP/s (the best of "
        f"{len(ROOF_SHAPES)} shapes, here {'x'.join(map(str, shape))}). An update's FLOPs are "
        "counted by `torch.utils.flop_counter` on one eager update of one seed (Spread, batch "
        "128, hidden 128-128): they are the work, whichever way it is scheduled. The floor is "
        '100 such updates at the roof, per seed; "needs" is BenchMARL\'s best second per '
        "iteration over 8, less cptmarl's own collection per seed; the last column is the "
        "roof's share the whole update would have to run at to meet it (above 100%: no float32 "
        "implementation of that work on these cores can).",
        "",
        "| agents | critic_layout | MFLOP per seed-update | floor: s per seed-iteration "
        "| cptmarl now (5 stacked, per seed) | 8x BenchMARL needs | roof share needed |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for n in args.floor_agents:
        layout = sections[n][0] if n in sections else FLOOR_LAYOUTS.get(n, "shared_pooled")
        flops = update_flops(n, layout)
        floor = 100 * flops / roof
        cells = ["–", "–", "–"]
        if n in sections:
            table = sections[n][1]
            best = best_totals(table)
            collect = min(
                float(line.split("|")[2]) for line in table.splitlines() if "| cptmarl5_" in line
            )
            if "cptmarl5" in best and "benchmarl" in best:
                needs = best["benchmarl"] / 8 - collect / 5
                share = f"{100 * floor / needs:.0f}%" if needs > 0 else "over 100%"
                cells = [f"{best['cptmarl5'] / 5:.3f}", f"{needs:.3f}", share]
        lines.append(
            f"| {n} | `{layout}` | {flops / 1e6:.0f} | {floor:.3f} | " + " | ".join(cells) + " |"
        )
        print(lines[-1], flush=True)
    return lines


PARTS = {
    "memory": memory,
    "replay": replay,
    "bidders": bidders,
    "seeds": seeds,
    "best-response": best_response,
    "layouts": layouts,
    "floors": floors,
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("part", nargs="?", choices=["all", *PARTS], default="all")
    ap.add_argument("--bidders", type=int, nargs="+", default=[64])
    ap.add_argument("--br-bidders", type=int, nargs="+", default=[2, 64])
    ap.add_argument("--seeds", type=int, nargs="+", default=[5, 64])
    ap.add_argument("--agents", type=int, nargs="+", default=[12, 24], help="layouts' agents")
    ap.add_argument("--replay-agents", type=int, nargs="+", default=[3, 24])
    ap.add_argument("--iterations", type=int, default=3)
    ap.add_argument("--updates", type=int, default=10)
    ap.add_argument("--layout-updates", type=int, default=5)
    ap.add_argument("--memory-iterations", type=int, default=20)
    ap.add_argument("--replay-rows", type=int, default=20_000)
    ap.add_argument("--floor-agents", type=int, nargs="+", default=[3, 6, 12, 24])
    ap.add_argument("--floor-threads", type=int, default=2, help="floors: torch threads")
    ap.add_argument("--peers", type=Path, default=HERE / "results" / "peers-scaling.md")
    ap.add_argument(
        "--out",
        type=Path,
        default=None,
        help="default: results/scaling.md (all); with one part, its section of --out is "
        "replaced (or added) and the others kept",
    )
    args = ap.parse_args()
    torch.set_num_threads(1)
    parts = list(PARTS) if args.part == "all" else [args.part]
    lines = [
        "# Scaling: replay memory and sampling, critic layouts, many bidders, many seeds",
        "",
        "Command: `"
        + " ".join(
            ["OMP_NUM_THREADS=1 python benchmarks/scaling.py", *map(shlex.quote, sys.argv[1:])]
        )
        + "`",
        f"Machine: {cpu_model()}, {os.cpu_count()} cores, one torch thread, torch "
        f"{torch.__version__}, Python {platform.python_version()}; eager updates.",
    ]
    for part in parts:
        lines += ["", *PARTS[part](args)]
    out = args.out or (HERE / "results" / "scaling.md" if args.part == "all" else None)
    if out is None:
        print("\n".join(lines))
        return
    if args.part != "all" and out.is_file():  # one part: its section replaced, the rest kept
        lines = replace_section(out.read_text().splitlines(), lines[lines.index("") + 1 :])
    write_results(out, lines, echo=False)
    print(f"written to {out}")


def replace_section(old: list[str], section: list[str]) -> list[str]:
    """``old`` (a results file's lines) with the ``## `` section titled as ``section``'s first
    line replaced by ``section``, or ``section`` appended where there is none."""
    starts = [i for i, line in enumerate(old) if line.startswith("## ")]
    for i in starts:
        if old[i] == section[0]:
            end = next((j for j in starts if j > i), len(old))
            tail = old[end:]
            return [*old[:i], *section, *([""] if tail else []), *tail]
    return [*old, "", *section]


if __name__ == "__main__":
    main()
