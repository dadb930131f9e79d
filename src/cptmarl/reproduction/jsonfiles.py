"""The small JSON files a reproduction keeps (its manifest, requests and timing records):
written atomically, read back with a one-line error when damaged."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from cptmarl.errors import UserError
from cptmarl.training.io import atomic_write_text


def damaged(path: Path, why: str) -> UserError:
    """The one-line error for a damaged file of a reproduction folder."""
    return UserError(
        f"{path} is damaged ({why}); delete it and run the same command again "
        "(reproduce writes it anew), or use another --out"
    )


def read_json(path: Path) -> dict[str, Any]:
    """One of the JSON objects reproduce writes; a damaged one is a one-line error."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        data, why = None, f"{type(e).__name__}: {e}"
    else:
        why = "not a JSON object"
    if not isinstance(data, dict):
        raise damaged(path, why)
    return data


def write_json(path: Path, obj: Any) -> None:
    """``obj`` as JSON at ``path``, atomically (a crash or a full disk leaves the old file)."""
    text = json.dumps(obj, indent=2, sort_keys=True, default=str)
    atomic_write_text(Path(path), text)
