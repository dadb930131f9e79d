"""`cptmarl verify RUN`: each agent's CPT exploitability (ε) with confidence intervals."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cptmarl.commands.arguments import add_ray_backend, directory_path, whole_number


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "verify",
        help="how far each learned agent is from its CPT best response (epsilon, with CIs)",
        description="Writes RUN/verify/ (or --out): epsilon.csv (one row per seed, agent and "
        "method), by_observation.csv, report.md and epsilon.png. Each agent is judged by its "
        "own CPT profile (neutral agents by the mean) unless --as names another.",
    )
    p.add_argument(
        "run_dir",
        type=directory_path,
        metavar="RUN",
        help="a run directory, or a reproduction folder (its runs/*: every run in one table)",
    )
    p.add_argument(
        "--agents",
        type=whole_number,
        nargs="+",
        default=None,
        metavar="I",
        help="agent indices to judge (default: every agent that learns)",
    )
    p.add_argument(
        "--as",
        dest="judge",
        default=None,
        metavar="PROFILE",
        help="judge by this profile instead: a preset (tk92), neutral, a mapping "
        "('{alpha: 0.88, ...}') or a fit's params.json",
    )
    p.add_argument(
        "--method",
        default="auto",
        choices=("auto", "grid", "learned", "exact"),
        help="auto: grid (+ exact where theory knows the answer) for one-shot envs with an "
        "action grid, learned otherwise",
    )
    p.add_argument("--out", type=directory_path, default=None, metavar="DIR")
    p.add_argument(
        "--samples",
        type=whole_number,
        default=2500,
        help="grid: outcomes per observation and action in each sample set (default 2500)",
    )
    p.add_argument("--n-obs", type=whole_number, default=100, help="grid: observations")
    p.add_argument("--n-actions", type=whole_number, default=201, help="grid: actions")
    p.add_argument(
        "--iterations",
        type=whole_number,
        default=None,
        help="learned: training iterations of each best response (default: the run's)",
    )
    p.add_argument(
        "--br-seeds",
        type=whole_number,
        default=2,
        help="learned: fresh best-response seeds per run seed (one warm-started is added)",
    )
    p.add_argument(
        "--threads", type=whole_number, default=None, help="torch CPU threads (default: the run's)"
    )
    add_ray_backend(p, "learned: each agent's best responses a Ray Tune trial")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import os
    import shutil

    from cptmarl.sweeps.ray_backend import executor_for

    # Tune's files beside the output (a path a cluster's nodes share), removed afterwards
    storage = (Path(args.out).parent if args.out else Path(args.run_dir)) / (
        f".verify.ray-{os.getpid()}"
    )
    executor = executor_for(args.backend, args.address, storage)
    try:
        return _verify(args, executor)
    finally:
        shutil.rmtree(storage, ignore_errors=True)


def _verify(args: argparse.Namespace, executor) -> int:
    from cptmarl.verify import verify_reproduction, verify_run

    options = {
        "agents": args.agents,
        "judge": args.judge,
        "method": args.method,
        "samples": args.samples,
        "n_obs": args.n_obs,
        "n_actions": args.n_actions,
        "learned_iterations": args.iterations,
        "learned_seeds": args.br_seeds,
        "threads": args.threads,
        "executor": executor,
    }
    log = lambda msg: print(msg, file=sys.stderr)  # noqa: E731
    if (
        not (Path(args.run_dir) / "config.yaml").is_file()
        and (Path(args.run_dir) / "runs").is_dir()
    ):
        result = verify_reproduction(args.run_dir, out=args.out, log=log, **options)
        print(f"{len(result['rows'])} rows, {len(result['skipped'])} runs not verified")
        print(f"written to {result['out']}")
        return 0
    summary = verify_run(args.run_dir, out=args.out, log=log, **options)
    for r in summary["rows"]:
        print(
            f"seed {r['seed']} {r['agent']} {r['method']:7s} eps {r['epsilon']:.4f} "
            f"[{r['ci_low']:.4f}, {r['ci_high']:.4f}]  eps_ce {r['epsilon_ce']:.4f} "
            f"[{r['ce_ci_low']:.4f}, {r['ce_ci_high']:.4f}]"
        )
    out = Path(args.out) if args.out is not None else Path(args.run_dir) / "verify"
    print(f"written to {out}")
    return 0
