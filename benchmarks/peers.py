"""cptmarl against the TorchRL MADDPG tutorial and BenchMARL: the same work, the same cores.

    python benchmarks/peers.py                              # 3 agents (make bench-peers)
    python benchmarks/peers.py --agents 3 6 12 24 --out benchmarks/results/peers-scaling.md
    python benchmarks/peers.py --agents 3 12 24 --layout default shared_pooled shared_pooled

Runs the team's timing script (``../shared/peers/run.sh``: Simple Spread with N agents and N
landmarks, 10 envs x 100 steps and 100 updates at batch 128 per iteration, every system at each
thread count in ``--threads``, ``--rounds`` interleaved rounds) once per N, and writes its table
with the ratios of each peer's best round to cptmarl's best: over every thread count, and with
every system on one torch thread. ``cptmarl5`` is cptmarl with 5 seeds stacked (its time is for
all 5), compared per seed-iteration with 5 runs of a peer. With several N the file starts with
one row of ratios per N. ``--layout`` sets cptmarl's ``critic_layout`` (one for every N, or one
per N); the peers always run their own MADDPG critics (one per agent, on every agent's
observation and action), so only ``default`` is the same work, and the table names the layout.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import shutil
import subprocess
import sys
from datetime import UTC, datetime
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
from harness import cpu_model, write_results  # noqa: E402

from cptmarl.agents.critic_layout import CRITIC_LAYOUTS  # noqa: E402

PEERS = ("torchrl", "benchmarl")
LAYOUT_CAVEAT = (
    "Where cptmarl's critic_layout is not `default`, the work differs: the peers train one "
    "critic per agent on every agent's observation and action (the paper's MADDPG critic), "
    'cptmarl the layout named (docs/learner.md, "Critic layouts"). `default` is the same work.'
)
ROW = re.compile(r"\| (cptmarl5?|torchrl|benchmarl)_t(\d+)_r\d+ \| [\d.]+ \| [\d.]+ \| ([\d.]+) \|")


def best_totals(table: str, threads: int | None = None) -> dict[str, float]:
    """Each system's least total seconds per iteration over the rounds of a run.sh table
    (rows ``| system_tT_rR | collect | train | total |``), at ``threads`` only if given."""
    best: dict[str, float] = {}
    for line in table.splitlines():
        m = ROW.match(line)
        if m and (threads is None or int(m.group(2)) == threads):
            system, total = m.group(1), float(m.group(3))
            best[system] = min(best.get(system, total), total)
    return best


def ratios(best: dict[str, float]) -> dict[str, float]:
    """``peer`` (per iteration) and ``peer x5`` (5 peer runs against 5 stacked cptmarl seeds)
    ratios of the peers' best times to cptmarl's; a system missing from ``best`` is left out."""
    out = {}
    for peer in PEERS:
        if peer in best and "cptmarl" in best:
            out[peer] = best[peer] / best["cptmarl"]
        if peer in best and "cptmarl5" in best:
            out[f"{peer} x5"] = 5 * best[peer] / best["cptmarl5"]
    return out


def ratio_lines(best: dict[str, float], prefix: str = "") -> list[str]:
    lines = []
    for key, r in ratios(best).items():
        peer, _, x5 = key.partition(" ")
        per = "per seed-iteration (5 stacked seeds)" if x5 else "per iteration"
        lines.append(f"- {prefix}{peer} / cptmarl {per}: **{r:.2f}x**")
    return lines


def table_rows(text: str) -> str:
    """The table of run.sh's output (its progress lines and its own ratios dropped)."""
    return "\n".join(line for line in text.splitlines() if line.startswith("|"))


def run_peers(args, n_agents: int, layout: str) -> str:
    """run.sh's table for ``n_agents``, cptmarl with ``critic_layout: layout``."""
    folder = Path(
        os.environ.get("PEERS_DIR") or Path(os.environ.get("TMPDIR", "/tmp")) / "cptmarl-peers"
    )
    shutil.rmtree(folder / "runs", ignore_errors=True)  # run.sh summarises every run it finds
    extra = (["--compile"] if args.compile else []) + ["--set", f"critic_layout={layout}"]
    env = {
        **os.environ,
        "THREADS": " ".join(map(str, args.threads)),
        "N_AGENTS": str(n_agents),
        "CPT_PY": str(ROOT / "benchmarks" / "cptmarl_for_peers.sh"),
        "CPT_REAL_PY": sys.executable,
        "CPTMARL_PEERS_ARGS": " ".join(extra),
    }
    if args.buffer is not None:
        env["BUFFER"] = str(args.buffer)
    cmd = ["bash", str(args.script), str(args.iters), str(args.rounds)]
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"{args.script} (N_AGENTS={n_agents}) failed: {done.stderr.strip()[-2000:]}")
    table = table_rows(done.stdout)
    if not best_totals(table).get("cptmarl"):
        sys.exit(f"{args.script} (N_AGENTS={n_agents}) gave no cptmarl rows:\n{table}")
    return table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--script", type=Path, default=ROOT.parent / "shared" / "peers" / "run.sh")
    ap.add_argument("--agents", type=int, nargs="+", default=[3])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--iters", type=int, default=15)
    ap.add_argument("--rounds", type=int, default=4, help="interleaved rounds of every system")
    ap.add_argument("--buffer", type=int, default=None, help="cptmarl's replay capacity")
    ap.add_argument("--compile", action=argparse.BooleanOptionalAction, default=True)
    ap.add_argument(
        "--layout",
        nargs="+",
        default=["default"],
        choices=CRITIC_LAYOUTS,
        help="cptmarl's critic_layout: one for every N, or one per --agents entry",
    )
    ap.add_argument(
        "--out", type=Path, default=None, help="default: results/peers[-eager|-scaling].md"
    )
    ap.add_argument("--from-table", type=Path, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.from_table is None and not args.script.is_file():
        sys.exit(f"no peers script at {args.script} (--script PATH)")
    if len(args.layout) not in (1, len(args.agents)):
        sys.exit(f"--layout: {len(args.layout)} names for {len(args.agents)} agent counts")
    names = args.layout if len(args.layout) > 1 else args.layout * len(args.agents)
    layouts = dict(zip(args.agents, names, strict=True))
    name = "peers-scaling" if args.agents != [3] else "peers" if args.compile else "peers-eager"
    out = args.out or HERE / "results" / f"{name}.md"
    tables = {}
    for n in args.agents:
        tables[n] = (
            table_rows(args.from_table.read_text())
            if args.from_table
            else run_peers(args, n, layouts[n])
        )
        print(f"{n} agents:\n{tables[n]}", flush=True)
    how = "with --compile" if args.compile else "with eager updates"
    lines = [
        "# cptmarl vs peers",
        "",
        "Command: `" + shlex.join(["python", "benchmarks/peers.py", *sys.argv[1:]]) + "`",
        f"Machine: {cpu_model()}, {os.cpu_count()} cores, {datetime.now(UTC):%Y-%m-%d}; "
        f"`{args.script.name} {args.iters} {args.rounds}` with THREADS="
        f'"{" ".join(map(str, args.threads))}", cptmarl {how}',
        "",
        "Seconds per iteration (median of iterations 3 onwards of each round); each ratio is a "
        "peer's best round over cptmarl's best.",
    ]
    if set(layouts.values()) != {"default"}:
        lines += ["", LAYOUT_CAVEAT]
    if len(tables) > 1:
        lines += [
            "",
            "| agents | cptmarl critic_layout | cptmarl s/iter | torchrl | benchmarl "
            "| per iteration (torchrl / benchmarl) "
            "| per seed-iteration, 5 stacked (torchrl / benchmarl) |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for n, table in tables.items():
            best, r = best_totals(table), ratios(best_totals(table))

            def pair(suffix: str, r=r) -> str:
                return " / ".join(
                    f"{r[p + suffix]:.2f}x" if p + suffix in r else "–" for p in PEERS
                )

            lines.append(
                f"| {n} | `{layouts[n]}` | {best['cptmarl']:.3f} "
                f"| {best.get('torchrl', float('nan')):.3f} "
                f"| {best.get('benchmarl', float('nan')):.3f} | {pair('')} | {pair(' x5')} |"
            )
    for n, table in tables.items():
        lines += ["", f"## {n} agents, cptmarl with `critic_layout: {layouts[n]}`", "", table, ""]
        lines += ratio_lines(best_totals(table))
        if 1 in args.threads and len(args.threads) > 1:
            lines += ratio_lines(best_totals(table, threads=1), prefix="one thread: ")
    write_results(out, lines, echo=False)
    print(f"written to {out}")


if __name__ == "__main__":
    main()
