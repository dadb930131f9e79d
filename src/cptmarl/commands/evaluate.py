"""`cptmarl evaluate RUN_DIR`: noise-free episodes with a trained run's policy."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from cptmarl.commands.arguments import whole_number


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "evaluate",
        help="play noise-free episodes with a trained policy",
        description="Writes RUN_DIR/eval/summary.json and, for the auction, the learned bid "
        "function of every agent (RUN_DIR/eval/bids.csv).",
    )
    p.add_argument("run_dir", type=Path)
    p.add_argument("--episodes", type=whole_number, default=10, help="episodes per seed")
    p.add_argument(
        "--render",
        type=Path,
        default=None,
        metavar="DIR",
        help="write the final frame of one episode per seed as PNG (tag, spread)",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from cptmarl.training.evaluate import evaluate

    summary = evaluate(args.run_dir, episodes=args.episodes, render_dir=args.render)
    print(json.dumps(summary["seeds"], indent=2))
    print(f"written to {args.run_dir / 'eval'}")
    return 0
