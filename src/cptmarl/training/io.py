"""Atomic file writes: a reader (or a crash) never sees a half-written file."""

from __future__ import annotations

import csv
import errno
import io
import json
import os
import re
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, BinaryIO

from cptmarl.errors import UserError


class WriteFailed(UserError):
    """A file could not be written (full disk, unwritable folder, ...): one line naming it."""


def write_failed(path: Path, exc: OSError) -> WriteFailed:
    """The one-line error for a failed write of ``path`` (nothing half-written is left)."""
    why = exc.strerror or str(exc) or type(exc).__name__
    code = errno.errorcode.get(exc.errno, "") if exc.errno else ""
    return WriteFailed(
        f"cannot write {str(path)!r}: {why}{f' ({code})' if code else ''}; nothing half-written "
        "was left there: free space (or make the folder writable) and run the same command "
        "with --resume"
    )


def _atomic_write(path: Path, write: Callable[[BinaryIO], None]) -> None:
    """Write ``path`` through a temporary file in its folder, fsync'd, then renamed over it:
    readers see the old file or the new one, never part of one. Any OSError (ENOSPC, EACCES,
    EROFS, ...) becomes a one-line [`WriteFailed`][cptmarl.training.io.WriteFailed] naming
    ``path``, with the temporary file removed."""
    path = Path(path)
    tmp: str | None = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        raise write_failed(path, exc) from None
    except BaseException:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: Path, data: bytes) -> None:
    _atomic_write(path, lambda f: f.write(data))


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def atomic_write_csv(path: Path, columns: Sequence[str], rows: Sequence[dict[str, Any]]) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), extrasaction="ignore", restval="")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(path, buf.getvalue())


def atomic_savefig(fig: Any, path: Path, **savefig_kwargs: Any) -> None:
    """A matplotlib figure saved atomically, in the format of ``path``'s suffix (png, pdf)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format=Path(path).suffix.lstrip("."), **savefig_kwargs)
    atomic_write_bytes(path, buffer.getvalue())


def atomic_torch_save(path: Path, obj: Any) -> None:
    import torch

    def write(f: BinaryIO) -> None:
        try:
            torch.save(obj, f)
        except RuntimeError as exc:
            # torch's zip writer reports a failed f.write (e.g. ENOSPC) as a RuntimeError
            cause = exc.__cause__ or exc.__context__
            if isinstance(cause, OSError):
                raise cause from None
            raise

    _atomic_write(path, write)


# ----------------------------------------------------------------------------- checkpoints
#: Every checkpoint cptmarl writes is a dict with these three keys besides its contents.
CHECKPOINT_FORMAT = "cptmarl-checkpoint"
#: 2: loads with ``weights_only=True``; replay buffer holds only its filled rows. 1 (no
#: ``format`` key): written before 0.2, same contents; still read.
CHECKPOINT_VERSION = 2
CHECKPOINT_KINDS = ("trainer", "policy")


def save_checkpoint(path: Path, kind: str, state: dict[str, Any]) -> None:
    """Write ``state`` (tensors, dicts, lists, tuples, str/int/float/bool/None only) atomically
    as a checkpoint of ``kind`` ("trainer": everything to resume; "policy": actors only)."""
    if kind not in CHECKPOINT_KINDS:
        raise ValueError(f"unknown checkpoint kind {kind!r}")
    header = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "kind": kind}
    atomic_torch_save(path, {**header, **state})


def latest_policy(run_dir: Path) -> Path:
    """The newest ``checkpoints/policy_iter_*.pt`` of a run directory (UserError if none)."""
    policies = sorted((Path(run_dir) / "checkpoints").glob("policy_iter_*.pt"))
    if not policies:
        raise UserError(f"{str(run_dir)!r} has no checkpoints/policy_iter_*.pt; train it first")
    return policies[-1]


def _first_line(exc: BaseException) -> str:
    for line in str(exc).splitlines():
        if line.strip():
            return line.strip()[:200]
    return type(exc).__name__


def load_checkpoint(path: str | Path, device: Any = "cpu") -> dict[str, Any]:
    """Load a cptmarl checkpoint safely; any problem is a one-line ``UserError`` naming the file.

    Args:
        path: a checkpoint file (``checkpoints/last.pt``, ``checkpoints/policy_iter_XXXXX.pt``)
            or a run directory, which means its latest policy checkpoint.
        device: where tensors are loaded (``map_location``), e.g. ``"cpu"`` or ``"cuda"``.

    Returns:
        The checkpoint dict, always with ``kind`` ("trainer" or "policy"), ``version``, ``config``
        (the run's config as a plain dict) and ``iteration``. A policy checkpoint holds ``actor``
        (the state dict of the stacked actors, seeds x agents) and, from version 2 on,
        ``agent_names``, ``seeds``, ``obs_dims`` and ``action_dims``; a trainer checkpoint holds
        ``learner``, ``buffer``, generator states and the metrics rows.

    Only tensors and plain data are unpickled (``torch.load(weights_only=True)``), so a file from
    someone else cannot run code. A missing, truncated, tampered or foreign file, or one written
    by a newer cptmarl, raises ``UserError``.
    """
    import pickle

    import torch

    path = Path(path)
    if path.is_dir():
        path = latest_policy(path)
    name = repr(str(path))
    if not path.is_file():
        raise UserError(f"checkpoint {name} does not exist")
    redo = "train the run again (into a new --out) or restore the file from a copy"
    try:
        state = torch.load(path, map_location=device, weights_only=True)
    except pickle.UnpicklingError as exc:
        found = re.search(r"GLOBAL ([\w.]+)", str(exc))
        if found is None:  # not a zip file: torch tried its legacy format
            raise UserError(
                f"checkpoint {name} cannot be read (not a checkpoint, or damaged); {redo}"
            ) from None
        raise UserError(
            f"checkpoint {name} was refused: it refers to {found.group(1)}, but cptmarl "
            f"checkpoints hold only tensors and plain data (tampered, or not from cptmarl); {redo}"
        ) from None
    except Exception as exc:  # torch raises RuntimeError, EOFError, zip errors, OSError, ...
        # torch's legacy loader fails on text with bare KeyErrors ('174812789'): a file that
        # does not start like a zip archive (as every torch.save does) is no checkpoint at all
        try:
            with open(path, "rb") as f:
                zip_like = f.read(2) == b"PK"
        except OSError:  # unreadable: torch's own message says why
            zip_like = True
        why = f"truncated or damaged: {_first_line(exc)}" if zip_like else "not a checkpoint"
        raise UserError(f"checkpoint {name} cannot be read ({why}); {redo}") from None
    if not isinstance(state, dict):
        raise UserError(f"checkpoint {name} is not a cptmarl checkpoint (a {type(state).__name__})")
    if "format" not in state:  # version 1: infer the kind from the contents
        kind = "trainer" if "learner" in state else "policy" if "actor" in state else None
        state = {"format": CHECKPOINT_FORMAT, "version": 1, "kind": kind, **state}
    version = state.get("version")
    if state.get("format") != CHECKPOINT_FORMAT or not isinstance(version, int):
        raise UserError(
            f"checkpoint {name} is not a cptmarl checkpoint (format {state['format']!r})"
        )
    if version > CHECKPOINT_VERSION:
        raise UserError(
            f"checkpoint {name} has format version {version}, newer than this cptmarl reads "
            f"({CHECKPOINT_VERSION}); upgrade cptmarl"
        )
    required = {
        "trainer": ("config", "iteration", "learner", "buffer"),
        "policy": ("config", "iteration", "actor"),
    }
    kind = state.get("kind")
    if kind not in required:
        raise UserError(f"checkpoint {name} is not a cptmarl checkpoint (kind {kind!r})")
    missing = [k for k in required[kind] if k not in state]
    if missing or not isinstance(state["config"], dict):
        raise UserError(
            f"checkpoint {name} is incomplete (no {', '.join(missing) or 'config'}); {redo}"
        )
    return state
