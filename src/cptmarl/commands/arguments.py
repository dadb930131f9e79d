"""Argument types shared by the subcommands (argparse turns their errors into one line)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path


def whole_number(text: str) -> int:
    """An integer written as people write it: ``300``, ``3e2``, ``1_000`` (``1.5`` is refused).

    The range is checked where the value is used, so ``-1e3`` reaches that check and gets its
    message (e.g. "num_envs must be an integer >= 1").
    """
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value) or value != int(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    return int(value)


def directory_path(text: str) -> Path:
    """A directory argument; the empty string is refused (``Path("")`` would be the cwd)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path is not a directory; name one")
    return Path(text)


def add_ray_backend(parser: argparse.ArgumentParser, ray_does: str) -> None:
    """``--backend local|ray`` and ``--address HOST:PORT``; ``ray_does`` says what runs as Ray
    Tune trials (e.g. "each run a Ray Tune trial")."""
    parser.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help=f"local: this machine (default); ray: {ray_does} (needs the extra cptmarl[ray]; "
        "see docs/sweeps.md)",
    )
    parser.add_argument(
        "--address", default=None, help="with --backend ray: join this Ray cluster (HOST:PORT)"
    )
