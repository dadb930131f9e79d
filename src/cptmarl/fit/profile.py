"""``params.json``: a fit's CPT parameters, as a file agents load (``{fit: path}`` profiles).

The file is a JSON object::

    {"format": "cptmarl-fit-params", "version": 1,
     "params": {"alpha": ..., "beta": ..., "lam": ..., "gamma": ..., "delta": ...,
                "weighting": "tk", "ref": 0.0},
     "phi": ...,                    # choice data only: the logit's sensitivity
     "kind", "model", "loss", "data", "citation", "fitted", "fixed", "not_identified", "ci95"}

Only ``format``, ``version`` and ``params`` are read back; ``params`` holds the fields of
[`CPTParams`][cptmarl.cpt.CPTParams] (``pwl_gain``/``pwl_loss`` for the pwl weighting).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from cptmarl.cpt import CPTParams
from cptmarl.errors import UserError

FORMAT = "cptmarl-fit-params"
VERSION = 1


def params_record(result: Any) -> dict[str, Any]:
    """The ``params.json`` object of a [`FitResult`][cptmarl.fit.fitting.FitResult]."""
    spec = result.spec
    params = result.params.to_dict()
    if params.get("pwl_gain") is None:
        params.pop("pwl_gain", None)
        params.pop("pwl_loss", None)
    if params.get("weighting") not in ("llo", "prelec2"):  # elevations are 1 there: not stored
        params.pop("elevation_gain", None)
        params.pop("elevation_loss", None)
    record: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "params": params,
    }
    if result.phi is not None:
        record["phi"] = result.phi
    record.update(
        {
            "kind": result.data.kind,
            "model": spec.model,
            "loss": result.loss,
            "data": result.data.source,
            "citation": result.data.citation,
            "fitted": list(result.names),
            "fixed": {k: float(v) for k, v in spec.held().items()},
            "not_identified": dict(result.identifiability.not_identified),
            "ci95": result.ci95,
            "estimates": result.estimates,
            "use": "agents: [{fit: path/to/params.json}, ...] in a training config",
        }
    )
    return record


def load_fit_params(path: str | Path) -> CPTParams:
    """The CPT parameters of a ``params.json`` written by ``cptmarl fit``.

    Raises:
        UserError: one line naming the file: missing, not JSON, not a fit's params file,
            written by a newer cptmarl, or holding parameters CPT rejects.
    """
    record = _read_record(path)
    return _params(record["params"], repr(str(path)), "params")


def load_population(path: str | Path) -> list[tuple[float, CPTParams]]:
    """The types of a mixture's ``params.json`` (``cptmarl fit --mixture C``): ``(share,
    params)`` per type, in the file's order (type 1 first).

    Raises:
        UserError: one line naming the file: what
            [`load_fit_params`][cptmarl.fit.profile.load_fit_params] rejects, no ``types``
            list (not a mixture's fit), or shares that are not probabilities summing to 1.
    """
    name = repr(str(path))
    record = _read_record(path)
    types = record.get("types")
    if not isinstance(types, list) or not types:
        raise UserError(
            f"{name} has no 'types': a population needs the params.json of a mixture "
            "(cptmarl fit --errors per-subject --mixture C)"
        )
    out = []
    for t, entry in enumerate(types, start=1):
        share = entry.get("share") if isinstance(entry, dict) else None
        if not isinstance(share, int | float) or isinstance(share, bool) or not 0 <= share <= 1:
            raise UserError(f"{name}: types[{t}].share must be a number in [0, 1], got {share!r}")
        params = entry.get("params")
        if not isinstance(params, dict):
            raise UserError(f"{name}: types[{t}] has no 'params' mapping; fit again")
        out.append((float(share), _params(params, name, f"types[{t}].params")))
    total = math.fsum(s for s, _ in out)
    if abs(total - 1.0) > 1e-6:
        raise UserError(f"{name}: the types' shares sum to {total:.6g}, not 1")
    return out


def _read_record(path: str | Path) -> dict:
    """The JSON object of a fit's ``params.json``, checked for its format and version."""
    path = Path(path)
    name = repr(str(path))
    if not path.is_file():
        what = "is a folder" if path.is_dir() else "does not exist"
        hint = " (give the params.json inside it)" if path.is_dir() else ""
        raise UserError(f"fit params file {name} {what}{hint}; write one with `cptmarl fit`")
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UserError(f"fit params file {name} is not valid JSON ({first}); fit again") from None
    except OSError as exc:
        raise UserError(f"fit params file {name} cannot be read: {exc.strerror}") from None
    if not isinstance(record, dict) or record.get("format") != FORMAT:
        raise UserError(f"{name} is not a params.json of `cptmarl fit` (no format {FORMAT!r})")
    version = record.get("version")
    if not isinstance(version, int) or version > VERSION:
        raise UserError(
            f"{name} has version {version!r}; this cptmarl reads version {VERSION} (upgrade it)"
        )
    if not isinstance(record.get("params"), dict):
        raise UserError(f"{name} has no 'params' mapping; fit again")
    return record


def _params(params: dict, name: str, where: str) -> CPTParams:
    for key, value in params.items():
        if key in ("weighting", "pwl_gain", "pwl_loss"):
            continue
        if not isinstance(value, int | float) or isinstance(value, bool):
            raise UserError(f"{name}: {where}.{key} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise UserError(f"{name}: {where}.{key} is {value!r}, not a finite number")
    try:
        return CPTParams.from_dict(params)
    except (TypeError, ValueError) as exc:
        raise UserError(f"{name}: {exc}") from None
