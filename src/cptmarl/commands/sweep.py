"""`cptmarl sweep`: a grid / random sweep over config keys, each trial a Ray Tune trial."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from cptmarl.commands.arguments import directory_path, whole_number


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sweep",
        help="sweep config keys (e.g. CPT parameters) over a grid, trials run on Ray",
        description=(
            "Run every trial of a sweep file (a base config, a grid and/or random draws over "
            "config keys such as agents[0].lam, and the metrics to report) as a Ray Tune "
            "trial: on a local Ray instance by default, on a cluster with --address. Writes "
            "DIR/trials/<trial>/ (run directories), DIR/results.csv, DIR/summary.md and "
            "heatmaps under DIR/figures/. Calling it again with the same --out runs nothing "
            "that finished and resumes the rest. Needs the extra: pip install 'cptmarl[ray]'."
        ),
    )
    p.add_argument("file", type=Path, help="sweep file (YAML; see docs/sweeps.md)")
    p.add_argument("--out", required=True, type=directory_path, help="sweep directory")
    p.add_argument(
        "--address",
        default=None,
        help="join this Ray cluster (HOST:PORT from `ray start --head`); default: local Ray",
    )
    p.add_argument(
        "--max-concurrent",
        type=whole_number,
        default=None,
        help="at most K trials at once (default: CPUs)",
    )
    p.add_argument(
        "--num-cpus",
        type=whole_number,
        default=None,
        help="CPUs of the local Ray (default: all cores)",
    )
    p.add_argument(
        "--seeds", type=whole_number, nargs="+", default=None, help="seeds of every trial (stacked)"
    )
    p.add_argument(
        "--retries",
        type=whole_number,
        default=None,
        help="reruns of a failing trial before it is reported (default: the file's, else 1)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the sweep in --out (refused if there is none); running the same command "
        "again without it continues it too",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from cptmarl.sweeps.ray_backend import import_ray
    from cptmarl.sweeps.run import run_sweep
    from cptmarl.sweeps.spec import load_sweep

    import_ray()
    spec = load_sweep(args.file, seeds=args.seeds)
    command = "cptmarl " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    result = run_sweep(
        spec,
        args.out,
        address=args.address,
        max_concurrent=args.max_concurrent,
        retries=args.retries,
        num_cpus=args.num_cpus,
        command=command,
        resume=args.resume,
    )
    failed = [r for r in result.results if r.status != "finished"]
    print(
        f"{len(result.results) - len(failed)} of {len(result.results)} trials finished "
        f"in {result.wall_s:.0f} s; results: {result.out_dir / 'results.csv'}"
    )
    return 1 if failed else 0
