"""Argument types shared by the subcommands (argparse turns their errors into one line)."""

from __future__ import annotations

import argparse
from pathlib import Path


def directory_path(text: str) -> Path:
    """A directory argument; the empty string is refused (``Path("")`` would be the cwd)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path is not a directory; name one")
    return Path(text)
