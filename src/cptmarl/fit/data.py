"""Data to fit CPT to: certainty equivalents and choices, read and checked.

Two kinds of data (see docs/fit.md for the file formats):

``ce``
    Each row is a lottery (outcomes and probabilities) and the certainty equivalent a person
    (or the median person) gave for it, in money units.
``choice``
    Each row is a pair of lotteries A and B and how often B was chosen: a rate in [0, 1] and the
    number of choices behind it (``trials``; 1 when unknown).

Readers: [`tk92_table3`][cptmarl.fit.data.tk92_table3] (built in),
[`read_ce_csv`][cptmarl.fit.data.read_ce_csv],
[`read_choice_csv`][cptmarl.fit.data.read_choice_csv],
[`read_choices13k`][cptmarl.fit.data.read_choices13k] (Peterson et al. 2021), and
[`load_data`][cptmarl.fit.loading.load_data] (in `cptmarl.fit.loading`), which picks one from the
command line's ``--data``/``--kind``/``--format``. Every problem with a file is a one-line
[`UserError`][cptmarl.errors.UserError] naming the file, the line and the value.

Lotteries are stored padded to a common width ``m``: outcomes ``[N, m]`` and probabilities
``[N, m]`` (float64), the padding being copies of the row's first outcome with probability 0
(a zero-probability outcome gets decision weight exactly 0, so the padding changes nothing).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import torch

from cptmarl.errors import UserError
from cptmarl.fit import tk92

F64 = torch.float64
KINDS = ("ce", "choice")
FORMATS = ("csv", "choices13k", "bruhin2010")
#: The built-in data sets, by the name ``--data`` takes.
BUILTIN = ("tk92-table3",)
#: Allowed deviation of a lottery's probabilities from summing to 1 (CSV text is rounded).
PROB_SUM_TOL = 1e-6
#: Choices13k: each subject chose 5 times per problem (``bRate`` is the mean of their rates).
C13K_TRIALS_PER_SUBJECT = 5
C13K_FILES = ("c13k_selections.csv", "c13k_problems.json")

CE_COLUMNS = ("outcomes", "probs", "ce")
CHOICE_COLUMNS = ("a_outcomes", "a_probs", "b_outcomes", "b_probs")
OPTIONAL_COLUMNS = ("problem", "subject")


@dataclass(frozen=True)
class Lotteries:
    """``N`` discrete lotteries, padded to ``m`` outcomes.

    Attributes:
        outcomes: ``[N, m]`` float64, money units.
        probs: ``[N, m]`` float64, each row >= 0 and summing to 1.
    """

    outcomes: torch.Tensor
    probs: torch.Tensor

    def __len__(self) -> int:
        return int(self.outcomes.shape[0])

    def subset(self, index: torch.Tensor) -> Lotteries:
        return Lotteries(self.outcomes[index], self.probs[index])

    @property
    def has_gains(self) -> torch.Tensor:
        """``[N]`` bool: the lottery has an outcome >= 0 with probability > 0 (ref 0)."""
        return ((self.outcomes >= 0) & (self.probs > 0)).any(-1)

    @property
    def has_losses(self) -> torch.Tensor:
        """``[N]`` bool: the lottery has an outcome < 0 with probability > 0 (ref 0)."""
        return ((self.outcomes < 0) & (self.probs > 0)).any(-1)


@dataclass(frozen=True)
class FitData:
    """A data set to fit (one row per observation).

    Attributes:
        kind: ``"ce"`` or ``"choice"``.
        source: where it came from (a path or a built-in name), for reports.
        a: the lotteries (``ce``) or the A options (``choice``).
        b: the B options (``choice``), else None.
        observed: ``[N]`` float64: the certainty equivalents (``ce``, money units) or the rates
            of choosing B (``choice``, in [0, 1]).
        trials: ``[N]`` float64 > 0: the number of choices behind each rate (``choice``; 1 when
            the data does not say); 1 for ``ce``.
        problem: ``[N]`` int64 problem ids (0..P-1): rows of one problem stay on one side of a
            train/test split.
        subject: ``[N]`` int64 subject ids (0..S-1) when the data names subjects, else None;
            the bootstrap then resamples subjects instead of rows.
        inputs: the columns of each row as text, for ``fit.csv`` (name -> ``N`` strings).
        citation: how to cite the data (built-in sets), else None.
    """

    kind: str
    source: str
    a: Lotteries
    b: Lotteries | None
    observed: torch.Tensor
    trials: torch.Tensor
    problem: torch.Tensor
    subject: torch.Tensor | None = None
    inputs: dict[str, list[str]] = field(default_factory=dict)
    citation: str | None = None

    def __len__(self) -> int:
        return int(self.observed.shape[0])

    @property
    def n_problems(self) -> int:
        return int(self.problem.max()) + 1 if len(self) else 0

    def subset(self, index: torch.Tensor) -> FitData:
        """The rows ``index`` (a long tensor), ids not renumbered."""
        idx = index.tolist()
        return FitData(
            kind=self.kind,
            source=self.source,
            a=self.a.subset(index),
            b=self.b.subset(index) if self.b is not None else None,
            observed=self.observed[index],
            trials=self.trials[index],
            problem=self.problem[index],
            subject=self.subject[index] if self.subject is not None else None,
            inputs={k: [v[i] for i in idx] for k, v in self.inputs.items()},
            citation=self.citation,
        )


# ----------------------------------------------------------------------------- lotteries
def _pad(rows: Sequence[tuple[list[float], list[float]]]) -> Lotteries:
    """Outcome and probability lists -> padded ``[N, m]`` tensors (see the module docstring)."""
    width = max((len(x) for x, _ in rows), default=1)
    outcomes = torch.zeros(len(rows), width, dtype=F64)
    probs = torch.zeros(len(rows), width, dtype=F64)
    for i, (x, q) in enumerate(rows):
        outcomes[i, :] = x[0]
        outcomes[i, : len(x)] = torch.tensor(x, dtype=F64)
        probs[i, : len(q)] = torch.tensor(q, dtype=F64)
    return Lotteries(outcomes, probs)


def check_lottery(outcomes: list[float], probs: list[float], where: str) -> list[float]:
    """Check one lottery; returns its probabilities rescaled to sum to exactly 1.

    Raises:
        UserError: naming ``where`` and the problem: no outcomes, lengths that differ, a
            non-finite outcome, a probability that is NaN or negative, or probabilities that do
            not sum to 1 within [`PROB_SUM_TOL`][cptmarl.fit.data.PROB_SUM_TOL].
    """
    if not outcomes:
        raise UserError(f"{where}: a lottery needs at least one outcome")
    if len(outcomes) != len(probs):
        raise UserError(
            f"{where}: {len(outcomes)} outcomes but {len(probs)} probabilities; give one "
            "probability per outcome"
        )
    for x in outcomes:
        if not math.isfinite(x):
            raise UserError(f"{where}: outcome {x!r} is not a finite number")
    for q in probs:
        if not math.isfinite(q) or q < 0:
            raise UserError(f"{where}: probability {q!r} must be a finite number >= 0")
    total = math.fsum(probs)
    if abs(total - 1.0) > PROB_SUM_TOL:
        raise UserError(
            f"{where}: probabilities {probs} sum to {total:.10g}, not 1 (within {PROB_SUM_TOL:g})"
        )
    return [q / total for q in probs]


def _number(text: str, what: str, where: str) -> float:
    """A number as people write it in a CSV cell: ``0.5``, ``3e-4``, ``1/3``, ``-2``."""
    t = text.strip()
    try:
        return float(t)
    except ValueError:
        pass
    try:
        return float(Fraction(t))
    except (ValueError, ZeroDivisionError, OverflowError):
        raise UserError(f"{where}: {what} {text!r} is not a number") from None


def _number_list(text: str, what: str, where: str) -> list[float]:
    """A ``;``-separated list of numbers (``"0;100"``)."""
    parts = [p for p in text.replace(" ", "").split(";") if p != ""]
    if not parts:
        raise UserError(f"{where}: {what} is empty; write numbers separated by ';' (e.g. 0;100)")
    return [_number(p, what, where) for p in parts]


def format_list(values: Sequence[float]) -> str:
    """The ``;``-separated text of a list of numbers (how ``fit.csv`` writes lotteries)."""
    return ";".join(f"{v:.12g}" for v in values)


# ----------------------------------------------------------------------------- files
def _read_table(path: Path, required: Sequence[str], what: str) -> list[dict[str, str]]:
    """The rows of a CSV file with a header; UserError for a missing, unreadable or empty file
    or a missing column."""
    if not path.exists():
        raise UserError(f"{what} {str(path)!r} does not exist")
    if path.is_dir():
        raise UserError(
            f"{what} {str(path)!r} is a folder; give a CSV file (or --format choices13k for "
            "a Choices13k folder)"
        )
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise UserError(
            f"{what} {str(path)!r} is not UTF-8 text (a CSV file is expected)"
        ) from None
    except OSError as exc:
        raise UserError(f"{what} {str(path)!r} cannot be read: {exc.strerror}") from None
    if not text.strip():
        raise UserError(f"{what} {str(path)!r} is empty; it needs a header line and data rows")
    try:
        reader = csv.DictReader(text.splitlines())
        header = [h.strip() for h in (reader.fieldnames or [])]
        rows = [{(k or "").strip(): (v or "") for k, v in r.items()} for r in reader]
    except csv.Error as exc:
        raise UserError(f"{what} {str(path)!r} is not valid CSV: {exc}") from None
    missing = [c for c in required if c not in header]
    if missing:
        raise UserError(
            f"{what} {str(path)!r} has no column {missing[0]!r} (its columns: "
            f"{', '.join(header) or 'none'}; needed: {', '.join(required)}; see docs/fit.md)"
        )
    if not rows:
        raise UserError(f"{what} {str(path)!r} has a header but no data rows")
    return rows


def _where(path: Path, i: int) -> str:
    return f"{path.name} line {i + 2}"  # line 1 is the header


def _ids(labels: Sequence[str]) -> torch.Tensor:
    """Labels -> ids 0..K-1 in order of first appearance."""
    seen: dict[str, int] = {}
    return torch.tensor([seen.setdefault(s, len(seen)) for s in labels], dtype=torch.long)


def _optional_ids(rows: list[dict[str, str]], column: str) -> torch.Tensor | None:
    if column not in rows[0]:
        return None
    return _ids([r[column].strip() for r in rows])


def _inputs(rows: list[dict[str, str]]) -> dict[str, list[str]]:
    columns = list(rows[0])
    return {c: [r.get(c, "") for r in rows] for c in columns if c}


def read_ce_csv(path: str | Path) -> FitData:
    """Certainty equivalents from a CSV file.

    Columns: ``outcomes`` and ``probs`` (``;``-separated lists, e.g. ``0;100`` and ``0.5;0.5``),
    ``ce`` (the certainty equivalent, money units); optional ``problem`` (rows with the same
    label are one problem; default: rows with the same lottery) and ``subject``. Other columns
    are carried into ``fit.csv``.
    """
    path = Path(path)
    rows = _read_table(path, CE_COLUMNS, "CE data")
    lotteries, observed, keys = [], [], []
    for i, r in enumerate(rows):
        where = _where(path, i)
        x = _number_list(r["outcomes"], "outcomes", where)
        q = check_lottery(x, _number_list(r["probs"], "probs", where), where)
        ce = _number(r["ce"], "ce", where)
        if not math.isfinite(ce):
            raise UserError(f"{where}: ce {r['ce']!r} is not a finite number")
        lotteries.append((x, q))
        observed.append(ce)
        keys.append(f"{format_list(x)}|{format_list(q)}")
    problem = _optional_ids(rows, "problem")
    return FitData(
        kind="ce",
        source=str(path),
        a=_pad(lotteries),
        b=None,
        observed=torch.tensor(observed, dtype=F64),
        trials=torch.ones(len(rows), dtype=F64),
        problem=problem if problem is not None else _ids(keys),
        subject=_optional_ids(rows, "subject"),
        inputs=_inputs(rows),
    )


def read_choice_csv(path: str | Path) -> FitData:
    """Choices between two lotteries from a CSV file.

    Columns: ``a_outcomes``, ``a_probs``, ``b_outcomes``, ``b_probs`` (``;``-separated lists),
    and either ``b_rate`` (the rate of choosing B, in [0, 1]; with an optional ``n``, the
    number of choices behind it, default 1) or ``b_count`` and ``n`` (B chosen ``b_count``
    times out of ``n``). Optional ``problem`` and ``subject`` as for
    [`read_ce_csv`][cptmarl.fit.data.read_ce_csv].
    """
    path = Path(path)
    rows = _read_table(path, CHOICE_COLUMNS, "choice data")
    header = set(rows[0])
    if "b_rate" not in header and "b_count" not in header:
        raise UserError(
            f"choice data {str(path)!r} has no column 'b_rate' or 'b_count' (the rate, or the "
            "count with n, of choosing B; see docs/fit.md)"
        )
    if "b_count" in header and "n" not in header:
        raise UserError(f"choice data {str(path)!r} has 'b_count' but no column 'n' (trials)")
    a_rows, b_rows, rates, trials, keys = [], [], [], [], []
    for i, r in enumerate(rows):
        where = _where(path, i)
        xa = _number_list(r["a_outcomes"], "a_outcomes", where)
        qa = check_lottery(xa, _number_list(r["a_probs"], "a_probs", where), where + " (A)")
        xb = _number_list(r["b_outcomes"], "b_outcomes", where)
        qb = check_lottery(xb, _number_list(r["b_probs"], "b_probs", where), where + " (B)")
        n = _number(r["n"], "n", where) if "n" in header and r["n"].strip() else 1.0
        if not math.isfinite(n) or n <= 0:
            raise UserError(f"{where}: n {r.get('n')!r} must be a number > 0 (choices)")
        if "b_count" in header:
            count = _number(r["b_count"], "b_count", where)
            if not math.isfinite(count) or count < 0 or count > n:
                raise UserError(f"{where}: b_count {r['b_count']!r} must lie in [0, n={n:g}]")
            rate = count / n
        else:
            rate = _number(r["b_rate"], "b_rate", where)
            if not math.isfinite(rate) or not 0.0 <= rate <= 1.0:
                raise UserError(f"{where}: b_rate {r['b_rate']!r} must lie in [0, 1]")
        a_rows.append((xa, qa))
        b_rows.append((xb, qb))
        rates.append(rate)
        trials.append(n)
        keys.append("|".join(format_list(v) for v in (xa, qa, xb, qb)))
    problem = _optional_ids(rows, "problem")
    return FitData(
        kind="choice",
        source=str(path),
        a=_pad(a_rows),
        b=_pad(b_rows),
        observed=torch.tensor(rates, dtype=F64),
        trials=torch.tensor(trials, dtype=F64),
        problem=problem if problem is not None else _ids(keys),
        subject=_optional_ids(rows, "subject"),
        inputs=_inputs(rows),
    )


def tk92_table3() -> FitData:
    """Tversky & Kahneman (1992) Table 3 as ``ce`` data (56 rows; see
    ``cptmarl.fit.tk92``).

    Each prospect is its own problem; the ``inputs`` keep the table's columns.
    """
    table = tk92.rows()
    lotteries, keys = [], []
    for r in table:
        p = float(r["p_high"])
        lotteries.append(([float(r["outcome_low"]), float(r["outcome_high"])], [1.0 - p, p]))
        keys.append(f"{r['outcome_low']}|{r['outcome_high']}|{p}")
    inputs = {c: [f"{r[c]:g}" if c != "domain" else str(r[c]) for r in table] for c in table[0]}
    inputs.pop("median_ce")
    return FitData(
        kind="ce",
        source="tk92-table3",
        a=_pad(lotteries),
        b=None,
        observed=torch.tensor([float(r["median_ce"]) for r in table], dtype=F64),
        trials=torch.ones(len(table), dtype=F64),
        problem=_ids(keys),
        inputs=inputs,
        citation=tk92.CITATION,
    )


def read_choices13k(folder: str | Path, *, all_problems: bool = False) -> FitData:
    """Choices13k (Peterson et al. 2021) from a folder with ``c13k_selections.csv`` and
    ``c13k_problems.json``.

    Args:
        folder: the folder (the data is not shipped: fetch it from its source, see docs/fit.md).
        all_problems: keep every row; by default only the 9,831 problems with
            ``Feedback == True`` and ``Amb == False`` (the subset of the published comparisons).

    Returns:
        ``choice`` data: A and B are the exact distributions of ``c13k_problems.json`` (B may
        have up to 9 outcomes), the observed rate is ``bRate`` and ``trials`` is 5 choices per
        subject (``5 * n``); rows of one ``Problem`` share a problem id.
    """
    folder = Path(folder)
    if not folder.is_dir():
        what = "does not exist" if not folder.exists() else "is not a folder"
        raise UserError(
            f"Choices13k folder {str(folder)!r} {what}; it must hold {' and '.join(C13K_FILES)}"
        )
    missing = [f for f in C13K_FILES if not (folder / f).is_file()]
    if missing:
        raise UserError(f"Choices13k folder {str(folder)!r} has no {missing[0]}")
    csv_path, json_path = folder / C13K_FILES[0], folder / C13K_FILES[1]
    needed = ("Problem", "Feedback", "n", "Amb", "bRate")
    rows = _read_table(csv_path, needed, "Choices13k table")
    try:
        dists = json.loads(json_path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UserError(f"{str(json_path)!r} is not valid JSON: {first}") from None
    if not isinstance(dists, dict):
        raise UserError(f"{str(json_path)!r} must map row indices to distributions")

    def flag(text: str, column: str, where: str) -> bool:
        t = text.strip().lower()
        if t not in ("true", "false"):
            raise UserError(f"{where}: {column} {text!r} must be True or False")
        return t == "true"

    a_rows, b_rows, rates, trials, labels, kept, kept_index = [], [], [], [], [], [], []
    for i, r in enumerate(rows):
        where = _where(csv_path, i)
        if not all_problems and (
            not flag(r["Feedback"], "Feedback", where) or flag(r["Amb"], "Amb", where)
        ):
            continue
        entry = dists.get(str(i))
        if not isinstance(entry, dict) or "A" not in entry or "B" not in entry:
            raise UserError(f"{json_path.name}: no distributions A and B for row {i} ({where})")
        pair = []
        for option in ("A", "B"):
            try:
                q = [float(p) for p, _ in entry[option]]
                x = [float(v) for _, v in entry[option]]
            except (TypeError, ValueError):
                raise UserError(
                    f"{json_path.name} row {i} {option}: expected [probability, outcome] pairs"
                ) from None
            pair.append((x, check_lottery(x, q, f"{json_path.name} row {i} {option}")))
        rate = _number(r["bRate"], "bRate", where)
        n = _number(r["n"], "n", where)
        if not math.isfinite(rate) or not 0.0 <= rate <= 1.0:
            raise UserError(f"{where}: bRate {r['bRate']!r} must lie in [0, 1]")
        if not math.isfinite(n) or n <= 0:
            raise UserError(f"{where}: n {r['n']!r} must be a number > 0 (subjects)")
        a_rows.append(pair[0])
        b_rows.append(pair[1])
        rates.append(rate)
        trials.append(C13K_TRIALS_PER_SUBJECT * n)
        labels.append(r["Problem"].strip())
        kept.append(r)
        kept_index.append(i)
    if not kept:
        raise UserError(f"Choices13k table {str(csv_path)!r} has no rows to fit")
    a, b = _pad(a_rows), _pad(b_rows)
    # "row": the CSV row index, which is also the row's key in c13k_problems.json
    inputs = {"row": [str(i) for i in kept_index]}
    inputs.update({c: [r[c] for r in kept] for c in ("Problem", "Feedback", "Amb", "n")})
    inputs["a_outcomes"] = [format_list(x) for x, _ in a_rows]
    inputs["a_probs"] = [format_list(q) for _, q in a_rows]
    inputs["b_outcomes"] = [format_list(x) for x, _ in b_rows]
    inputs["b_probs"] = [format_list(q) for _, q in b_rows]
    return FitData(
        kind="choice",
        source=str(folder),
        a=a,
        b=b,
        observed=torch.tensor(rates, dtype=F64),
        trials=torch.tensor(trials, dtype=F64),
        problem=_ids(labels),
        inputs=inputs,
        citation=(
            "J. C. Peterson, D. D. Bourgin, M. Agrawal, D. Reichman, T. L. Griffiths (2021), "
            "Using large-scale experiments and machine learning to discover theories of human "
            "decision-making, Science 372:1209-1214 (Choices13k)"
        ),
    )


def _read_csv_of_kind(path: Path, kind: str | None) -> FitData:
    if kind == "ce":
        return read_ce_csv(path)
    if kind == "choice":
        return read_choice_csv(path)
    header = _read_table(path, (), "data")[0]
    if "ce" in header:
        return read_ce_csv(path)
    if "b_rate" in header or "b_count" in header:
        return read_choice_csv(path)
    if "bRate" in header and "Problem" in header:
        raise UserError(
            f"{str(path)!r} looks like Choices13k's table: give its folder (with "
            "c13k_problems.json) as --data, with --format choices13k"
        )
    raise UserError(
        f"cannot tell the kind of {str(path)!r}: it has neither a 'ce' column (--kind ce) nor "
        "'b_rate'/'b_count' (--kind choice); see docs/fit.md"
    )


def split_by_problem(
    data: FitData, test_fraction: float, seed: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Train and test row indices, whole problems on each side.

    Args:
        data: the rows.
        test_fraction: share of the problems held out, in [0, 1); 0 gives no test rows.
        seed: the permutation's seed (``torch.Generator``), so a split is reproducible.

    Returns:
        ``(train, test)``: sorted long tensors of row indices. With a fraction > 0 at least
        one problem is held out and at least one is kept.
    """
    if not (isinstance(test_fraction, int | float) and 0.0 <= test_fraction < 1.0):
        raise UserError(f"--test-fraction must lie in [0, 1), got {test_fraction!r}")
    n_problems = data.n_problems
    all_rows = torch.arange(len(data))
    if test_fraction == 0.0:
        return all_rows, all_rows[:0]
    if n_problems < 2:
        raise UserError("a held-out split needs at least 2 problems; use --test-fraction 0")
    n_test = min(max(1, round(test_fraction * n_problems)), n_problems - 1)
    gen = torch.Generator().manual_seed(int(seed))
    held = torch.zeros(n_problems, dtype=torch.bool)
    held[torch.randperm(n_problems, generator=gen)[:n_test]] = True
    is_test = held[data.problem]
    return all_rows[~is_test], all_rows[is_test]
