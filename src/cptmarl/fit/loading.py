"""``--data``, ``--kind`` and ``--format`` to a data set: the one place that knows every reader.

Apart from [`cptmarl.fit.data`][cptmarl.fit.data] so that the readers of other formats (the
Bruhin et al. reader builds on ``data``'s helpers) sit below it, with no circle.
"""

from __future__ import annotations

from pathlib import Path

from cptmarl.errors import UserError
from cptmarl.fit.bruhin import read_bruhin2010
from cptmarl.fit.data import (
    BUILTIN,
    C13K_FILES,
    FORMATS,
    KINDS,
    FitData,
    _read_csv_of_kind,
    read_choices13k,
    tk92_table3,
)


def load_data(
    data: str | Path, kind: str | None = None, fmt: str | None = None, *, all_problems=False
) -> FitData:
    """The data set ``--data`` names, of ``--kind`` (inferred when None) in ``--format``.

    Args:
        data: a built-in name (``tk92-table3``), a CSV file, or a Choices13k folder.
        kind: ``"ce"`` or ``"choice"``; None infers it from the data (the built-in table and
            Choices13k; a CSV by its columns: ``ce`` or ``b_rate``/``b_count``).
        fmt: ``"csv"``, ``"choices13k"`` or ``"bruhin2010"`` (a file of Bruhin et al. 2010,
            or a folder of them: [`read_bruhin2010`][cptmarl.fit.bruhin.read_bruhin2010]);
            None: ``choices13k`` for a folder holding its two files, ``csv`` otherwise.
        all_problems: Choices13k only: keep every row (see
            [`read_choices13k`][cptmarl.fit.data.read_choices13k]).

    Raises:
        UserError: an unknown kind or format, a kind the data is not, or any problem the
            readers find.
    """
    if kind is not None and kind not in KINDS:
        raise UserError(f"unknown kind {kind!r}; choose one of {', '.join(KINDS)}")
    if fmt is not None and fmt not in FORMATS:
        raise UserError(f"unknown format {fmt!r}; choose one of {', '.join(FORMATS)}")
    text = str(data)
    if text in BUILTIN:
        if fmt == "choices13k":
            raise UserError(f"{text} is a built-in CE table, not a Choices13k folder")
        found = tk92_table3()
    else:
        path = Path(text)
        if fmt is None:
            has_c13k = path.is_dir() and all((path / f).is_file() for f in C13K_FILES)
            fmt = "choices13k" if has_c13k else "csv"
        if fmt == "choices13k":
            found = read_choices13k(path, all_problems=all_problems)
        elif fmt == "bruhin2010":
            found = read_bruhin2010(path)
        else:
            if not path.exists() and not path.suffix:
                raise UserError(
                    f"--data {text!r}: no such file, and not a built-in data set "
                    f"({', '.join(BUILTIN)})"
                )
            found = _read_csv_of_kind(path, kind)
    if kind is not None and found.kind != kind:
        raise UserError(
            f"--kind {kind} does not fit {found.source!r}, which holds {found.kind} data "
            f"(drop --kind, or use --kind {found.kind})"
        )
    return found
