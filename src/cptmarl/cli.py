"""The `cptmarl` command: a thin argparse layer over the library.

Each subcommand lives in its own module under ``cptmarl.commands`` and exposes
``register(subparsers)``; that module's handler imports the heavy parts lazily so that
``cptmarl --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys

from cptmarl import __version__
from cptmarl.errors import TrainingError, UserError

# Subcommand modules, in the order `--help` lists them.
COMMAND_MODULES = (
    "cpt",
    "train",
    "evaluate",
    "verify",
    "presets",
    "reproduce",
    "sweep",
    "fit",
    "check",
)


#: A command-line word that is a negative number in any notation people write: ``-3``, ``-.5``,
#: ``-1e3``, ``-2.5E+3``, ``-1/3``, ``-inf``. argparse's own pattern knows only ``-3`` and
#: ``-0.5``, so ``--outcomes 100 -1e3`` used to read ``-1e3`` as an unknown flag.
NEGATIVE_NUMBER = re.compile(
    r"^-(?:(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][-+]?[0-9]+)?(?:/[0-9]+)?|inf|infinity|nan)$",
    re.IGNORECASE,
)


class OneLineErrorParser(argparse.ArgumentParser):
    """argparse, but a usage mistake is one line (``cptmarl train: error: ...``), exit 2, and a
    negative number in any notation is a value, never a flag (for every subcommand: subparsers
    are built with this class)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineErrorParser(
        prog="cptmarl",
        description="Multi-agent RL with Cumulative Prospect Theory risk attitudes (CPT-MADDPG).",
    )
    parser.add_argument("--version", action="version", version=f"cptmarl {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"cptmarl.commands.{name}")
        except ModuleNotFoundError as exc:  # a command not built yet
            if exc.name != f"cptmarl.commands.{name}":
                raise
            continue
        module.register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "handler", None):
        parser.print_help()
        return 0
    try:
        return int(args.handler(args) or 0)
    except UserError as exc:
        print(f"cptmarl: error: {exc}", file=sys.stderr)
        return 2
    except TrainingError as exc:
        print(f"cptmarl: training stopped: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("cptmarl: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
