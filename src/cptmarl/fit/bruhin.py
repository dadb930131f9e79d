"""Bruhin, Fehr-Duda & Epper (2010): the authors' CSV files of certainty equivalents.

``--format bruhin2010`` reads one of the files (``ch03_data.csv``: Zurich 2003,
``ch06_data.csv``: Zurich 2006, ``cn05_data.csv``: Beijing 2005) or a folder holding them, which
pools those present. Columns: ``id`` (subject, unique within a file), ``lottery``, ``z1``,
``z2`` (outcomes), ``p1`` (probability of ``z1``), ``ce``, ``female``, ``semester``,
``highincome``. A subject's label is the file's stem and the id (``ch03:17``), so the ids of
the pooled files stay distinct; a problem is the file and the lottery.

The authors allow the data's use for replication only: cptmarl does not ship the files; users
get them from the paper's supplement.
"""

from __future__ import annotations

from pathlib import Path

import torch

from cptmarl.errors import UserError
from cptmarl.fit.data import F64, FitData, _ids, _number, _pad, _read_table, _where, check_lottery

#: The authors' files, in the order a folder pools them, and their experiments.
FILES = {
    "ch03_data.csv": "Zurich 2003",
    "ch06_data.csv": "Zurich 2006",
    "cn05_data.csv": "Beijing 2005",
}
COLUMNS = ("id", "lottery", "z1", "z2", "p1", "ce")
CITATION = (
    "A. Bruhin, H. Fehr-Duda and T. Epper (2010), Risk and rationality: uncovering "
    "heterogeneity in probability distortion, Econometrica 78(4):1375-1412 (the authors' "
    "online supplement; use restricted to replication)"
)


def bruhin_files(path: str | Path) -> list[Path]:
    """The files ``--data`` names: the file itself, or those of [`FILES`][cptmarl.fit.bruhin.FILES]
    in a folder."""
    path = Path(path)
    if path.is_dir():
        found = [path / name for name in FILES if (path / name).is_file()]
        if not found:
            raise UserError(
                f"--data {str(path)!r}: the folder holds none of {', '.join(FILES)} "
                "(Bruhin et al.'s files, from the paper's supplement)"
            )
        return found
    if not path.is_file():
        raise UserError(f"--data {str(path)!r}: no such file or folder")
    return [path]


def read_bruhin2010(path: str | Path) -> FitData:
    """The CEs of one of the authors' files, or of all of them in a folder (pooled).

    Raises:
        UserError: a missing file or column, a value that is not a number, a probability
            outside [0, 1] (one line naming the file and line).
    """
    files = bruhin_files(path)
    lotteries, observed, subjects, problems = [], [], [], []
    inputs: dict[str, list[str]] = {
        k: []
        for k in (
            "experiment",
            "subject",
            "lottery",
            "z1",
            "z2",
            "p1",
            "ce",
            "female",
            "semester",
            "highincome",
            "source_line",
        )
    }
    for file in files:
        rows = _read_table(file, COLUMNS, "Bruhin et al. (2010) data")
        stem = file.stem.removesuffix("_data")
        for i, r in enumerate(rows):
            where = _where(file, i)
            z1, z2 = _number(r["z1"], "z1", where), _number(r["z2"], "z2", where)
            p1 = _number(r["p1"], "p1", where)
            if not 0.0 <= p1 <= 1.0:
                raise UserError(f"{where}: p1 {r['p1']!r} is not a probability in [0, 1]")
            probs = check_lottery([z1, z2], [p1, 1.0 - p1], where)
            lotteries.append(([z1, z2], probs))
            observed.append(_number(r["ce"], "ce", where))
            label = f"{stem}:{r['id'].strip()}"
            subjects.append(label)
            problems.append(f"{stem}:{r['lottery'].strip()}")
            inputs["experiment"].append(FILES.get(file.name, stem))
            inputs["subject"].append(label)
            for key in ("lottery", "z1", "z2", "p1", "ce", "female", "semester", "highincome"):
                inputs[key].append(r.get(key, "").strip())
            inputs["source_line"].append(where)
    if not observed:
        raise UserError(f"--data {str(path)!r}: no rows")
    source = str(path)
    return FitData(
        kind="ce",
        source=source,
        a=_pad(lotteries),
        b=None,
        observed=torch.tensor(observed, dtype=F64),
        trials=torch.ones(len(observed), dtype=F64),
        problem=_ids(problems),
        subject=_ids(subjects),
        inputs=inputs,
        citation=CITATION,
    )
