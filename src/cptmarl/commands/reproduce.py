"""`cptmarl reproduce`: rerun the paper's experiments, write Figures 1-7 and a claims report."""

from __future__ import annotations

import argparse

from cptmarl.commands.arguments import add_ray_backend, directory_path, whole_number


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "reproduce",
        help="rerun the paper's experiments: figures 1-7 and a report of which findings hold",
        description=(
            "Train every variant of the paper's experiments over seeds (resumably: finished "
            "runs are kept, an interrupted reproduction continues where it stopped), draw "
            "Figures 1-7 (PNG and PDF) and write report.md / report.html with one verdict per "
            "finding (reproduced / not reproduced / inconclusive) and its statistic and CI."
        ),
    )
    parser.add_argument(
        "--profile",
        default="paper",
        choices=("paper", "quick", "tiny"),
        help="paper (default: the authors' budgets, 5 seeds and 10 for the theory checks; "
        "about 110 minutes on 2 cores), quick (<= 3 minutes on 2 cores, 3 seeds), tiny "
        "(seconds; smoke test)",
    )
    parser.add_argument(
        "--seeds",
        type=whole_number,
        default=None,
        help="seeds per variant, theory checks included (default: paper 5 and 10 for the "
        "theory checks, quick 3, tiny 2)",
    )
    parser.add_argument(
        "--first-seed",
        type=whole_number,
        default=0,
        help="the first seed (default 0): --seeds 20 --first-seed 10 trains seeds 10-29, "
        "fresh seeds for a check",
    )
    parser.add_argument(
        "--only",
        default=None,
        help="comma-separated figures, e.g. fig2,fig5 (default: every figure; quick and tiny "
        "leave out fig11, which --only fig11 runs)",
    )
    parser.add_argument("--out", required=True, type=directory_path, help="output directory")
    parser.add_argument(
        "--jobs",
        type=whole_number,
        default=None,
        help="runs trained at once, each in its own process with at most cores/jobs torch "
        "threads (default: the machine's cores); with --backend ray: at most this many trials "
        "at once (default: as many as the CPUs allow)",
    )
    add_ray_backend(parser, "each run a Ray Tune trial (local: --jobs processes)")
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue the reproduction in --out (refused if there is none); the same command "
        "without it continues it too",
    )
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from cptmarl.reproduction.plan import paper_verdicts
    from cptmarl.reproduction.reproduce import (
        PAPER_REPORT,
        available_cores,
        reproduce,
        verdict_counts,
    )
    from cptmarl.sweeps.ray_backend import executor_for

    # with Ray, --jobs caps the trials at once (None: as many as the CPUs allow)
    executor = executor_for(args.backend, args.address, args.out / "ray", args.jobs)
    result = reproduce(
        args.out,
        profile=args.profile,
        seeds=args.seeds,
        only=args.only,
        jobs=args.jobs if args.jobs is not None else available_cores(),
        executor=executor,
        resume=args.resume,
        first_seed=args.first_seed,
    )
    paper = paper_verdicts() if result.previews else {}
    if paper:
        header = "at the paper's budget"
        print(f"{'finding':12s} {'verdict':25s} {header:22s} claim")
    for r in result.findings:
        preview = r.id in result.previews
        verdict = r.verdict + (" (preview)" if preview else "")
        at_paper = f"{paper.get(r.id, '') if preview else '':22s} " if paper else ""
        print(f"{r.id:12s} {verdict:25s} {at_paper}{r.claim}")
    counts = ", ".join(f"{k}: {v}" for k, v in sorted(verdict_counts(result.findings).items()))
    if result.previews:
        print(
            f"{counts}\n{len(result.previews)} of {len(result.findings)} verdicts are previews: "
            "their runs trained below the checks' declared budgets (see the report's Settings "
            f"and budgets).\nThe verdicts at the declared budgets: {PAPER_REPORT} in the "
            "cptmarl repository, the committed paper profile (--profile paper, about 110 min on "
            "2 cores)."
        )
    else:
        print(counts)
    print(f"report: {result.report_md}\n        {result.report_html}")
    return 0
