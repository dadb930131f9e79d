"""``--where COLUMN==VALUE``: keep the rows whose column has a value (e.g. ``female==0``)."""

from __future__ import annotations

import torch

from cptmarl.errors import UserError
from cptmarl.fit.data import FitData


def _same(cell: str, value: str) -> bool:
    """Equal as numbers when both are numbers (``0`` and ``0.0``), else as trimmed text."""
    a, b = cell.strip(), value.strip()
    try:
        return float(a) == float(b)
    except ValueError:
        return a == b


def select_where(data: FitData, condition: str) -> FitData:
    """The rows of ``data`` that meet ``condition`` (``COLUMN==VALUE``), ids kept.

    Raises:
        UserError: a condition not of that form, a column the data does not have, or no row
            that meets it.
    """
    column, sep, value = condition.partition("==")
    column, value = column.strip(), value.strip()
    if not sep or not column or not value or "==" in value:
        raise UserError(f"--where {condition!r}: write COLUMN==VALUE, e.g. --where female==0")
    if column not in data.inputs:
        known = ", ".join(c for c in data.inputs if c != "source_line") or "none"
        raise UserError(f"--where {condition!r}: the data has no column {column!r} ({known})")
    keep = [i for i, cell in enumerate(data.inputs[column]) if _same(cell, value)]
    if not keep:
        raise UserError(f"--where {condition!r}: no row has {column} == {value}")
    picked = data.subset(torch.tensor(keep, dtype=torch.long))
    return FitData(**{**picked.__dict__, "source": f"{data.source} where {column}=={value}"})
