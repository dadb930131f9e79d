"""`cptmarl check DIR`: verify a run, sweep or reproduction folder (one line per problem)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "check",
        help="verify a run, sweep or reproduction folder: finished, metrics complete, "
        "checkpoints load",
        description=(
            "Check that every run in DIR (a `train` run, a `sweep` or a `reproduce` folder) "
            "finished, that its metrics.csv has every iteration of every seed and that its "
            "checkpoints load, and that the folder's finished marker (results.csv, "
            "reproduce.json) agrees with its runs. Prints one line per problem and exits 1 if "
            "there is any, 0 if none. Writes nothing."
        ),
    )
    p.add_argument("dir", type=Path, help="the folder to check")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from cptmarl.training.check import check_folder

    report = check_folder(args.dir)
    for line in report.problems:
        print(line)
    runs = f"{report.runs_checked} run{'s' if report.runs_checked != 1 else ''}"
    if report.problems:
        print(f"{report.kind} {args.dir}: {len(report.problems)} problem(s) in {runs} checked")
        return 1
    print(f"{report.kind} {args.dir}: ok ({runs} checked)")
    return 0
