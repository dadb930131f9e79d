"""One writer per folder: the lock file a `train`, `sweep` or `reproduce` holds while it writes.

The lock is ``<folder>/cptmarl.lock``, a small JSON object naming its holder: ``pid``, ``host``,
``started`` (UTC, ISO 8601), ``command`` and, on Linux, ``pid_start`` (the process's start time
in clock ticks since boot, which tells a live holder from a new process that reuses its pid).

- It is created whole or not at all: written to a temporary file, then hard-linked to its name
  (``link`` fails when the name exists, also on NFS), so two writers never both win.
- A second writer finds it and is refused with one line naming the holder.
- A lock whose holder is dead (its pid is gone on this host, or now belongs to a process
  started later) is stale: it is taken over with a one-line notice. A lock from another host
  cannot be checked from here; the refusal says which file to delete once that process is gone.
- Leaving the block removes the lock (only if it is still ours); a process killed with
  ``kill -9`` leaves it behind, stale, for the next writer to take over.

An ancestor folder's live lock counts too: a ``train --out SWEEP/trials/x`` while that sweep
runs is refused. The trials a sweep or a reproduction runs take no locks of their own: the
folder's lock covers them, and a trial rescheduled after its node died must not wait for a lock
that only a dead process on another host could release.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import shlex
import socket
import sys
import tempfile
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

from cptmarl.errors import UserError
from cptmarl.training.io import write_failed

LOCK_FILE = "cptmarl.lock"


def _notice(text: str) -> None:
    print(f"cptmarl: {text}", file=sys.stderr)


def _process_start(pid: int) -> int | None:
    """Start time of ``pid`` in clock ticks since boot (Linux ``/proc``), None if unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    try:  # the command name (field 2) may hold spaces and parentheses: split after it
        return int(stat[stat.rindex(")") + 2 :].split()[19])
    except (ValueError, IndexError):
        return None


def holder_alive(holder: dict[str, Any]) -> bool | None:
    """Whether the lock's holder still runs: True / False on this host, None on another."""
    if holder.get("host") != socket.gethostname():
        return None
    pid = holder.get("pid")
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        pass
    recorded, now = holder.get("pid_start"), _process_start(pid)
    return recorded is None or now is None or recorded == now


def describe(holder: dict[str, Any]) -> str:
    """E.g. ``pid 4711 on host node1 since 2026-12-21T20:00:00Z (cptmarl sweep s.yaml ...)``."""
    command = str(holder.get("command") or "?")
    command = command if len(command) <= 120 else command[:117] + "..."
    return (
        f"pid {holder.get('pid')} on host {holder.get('host')} since "
        f"{holder.get('started', '?')} ({command})"
    )


def read_lock(path: Path) -> dict[str, Any] | None:
    """The holder recorded in a lock file; None if there is none; ``{}`` if unreadable."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return {}
    return data if isinstance(data, dict) else {}


def _create(path: Path, holder: dict[str, Any]) -> bool:
    """Create ``path`` holding ``holder``, whole, unless it exists (then False)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(holder, f, indent=2)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        try:
            os.link(tmp, path)
        except FileExistsError:
            return False
        return True
    finally:
        Path(tmp).unlink(missing_ok=True)


def _take_over(path: Path, stale: dict[str, Any]) -> bool:
    """Move the stale lock aside; False if another writer changed it meanwhile (it then stays)."""
    aside = path.with_name(f".{path.name}.stale-{uuid.uuid4().hex}")
    try:
        os.rename(path, aside)
    except FileNotFoundError:
        return True  # someone else removed it: try to create ours
    if read_lock(aside) != stale:  # we moved a fresh lock someone else just made: put it back
        with suppress(FileExistsError):
            os.link(aside, path)
        aside.unlink(missing_ok=True)
        return False
    aside.unlink(missing_ok=True)
    return True


def _live_ancestor(folder: Path) -> tuple[Path, dict[str, Any]] | None:
    for parent in folder.resolve().parents:
        holder = read_lock(parent / LOCK_FILE)
        if holder and holder_alive(holder) is not False:
            return parent / LOCK_FILE, holder
    return None


def acquire(
    folder: Path | str, command: str | None = None, notice: Callable[[str], None] = _notice
) -> dict[str, Any]:
    """Take ``folder``'s lock (creating ``folder``); returns the holder record written.

    Raises:
        UserError: one line naming the holder, when a live process (or one on another host)
            holds this folder's lock or an ancestor folder's.
    """
    folder = Path(folder)
    path = folder / LOCK_FILE
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise write_failed(path, exc) from None
    ancestor = _live_ancestor(folder)
    if ancestor is not None:
        raise UserError(
            f"{str(folder)!r} lies inside {str(ancestor[0].parent)!r}, which is in use by "
            f"{describe(ancestor[1])}; wait for it to finish or choose another --out"
        )
    holder = {
        "pid": os.getpid(),
        "pid_start": _process_start(os.getpid()),
        "host": socket.gethostname(),
        "started": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "command": command if command is not None else shlex.join(sys.argv),
        "token": uuid.uuid4().hex,
    }
    for _ in range(5):  # each round either wins, refuses, or lost a race for a stale lock
        try:
            created = _create(path, holder)
        except OSError as exc:  # an unwritable folder, a full disk
            raise write_failed(path, exc) from None
        if created:
            return holder
        current = read_lock(path)
        if current is None:
            continue  # released between our attempt and our look
        alive = holder_alive(current) if current else False
        if alive is True:
            raise UserError(
                f"{str(folder)!r} is in use by {describe(current)}; wait for it to finish or "
                "choose another --out"
            )
        if alive is None:
            raise UserError(
                f"{str(folder)!r} is in use by {describe(current)}, which cannot be checked "
                f"from this host; if that process is gone, delete {str(path)!r} and run again"
            )
        if _take_over(path, current):
            what = describe(current) if current else "an unreadable holder"
            notice(f"taking over the stale lock {str(path)!r} of {what}: that process is gone")
    raise UserError(f"could not take the lock {str(path)!r}: other writers keep changing it")


def release(folder: Path | str, holder: dict[str, Any]) -> None:
    """Remove ``folder``'s lock if it is still ``holder``'s (never someone else's)."""
    path = Path(folder) / LOCK_FILE
    current = read_lock(path)
    if current and current.get("token") == holder.get("token"):
        path.unlink(missing_ok=True)


@contextmanager
def folder_lock(
    folder: Path | str, command: str | None = None, notice: Callable[[str], None] = _notice
) -> Iterator[dict[str, Any]]:
    """Hold ``folder``'s lock for the block (see the module docstring and
    [`acquire`][cptmarl.training.lock.acquire]); ``command`` defaults to this process's
    command line."""
    holder = acquire(folder, command, notice)
    try:
        yield holder
    finally:
        release(folder, holder)
