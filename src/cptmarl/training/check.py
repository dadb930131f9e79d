"""`cptmarl check DIR`: verify a run, sweep or reproduction folder before its results are used.

A folder is recognised by its marker files: ``sweep.json`` (a sweep, its runs under
``trials/<name>/``), ``reproduce.json`` (a reproduction, its runs under ``runs/<preset>/``) or
``config.yaml`` / ``metrics.csv`` (one training run). For every run it checks that

- it finished (``finished.json``, readable, for the config's iterations and seeds);
- its ``metrics.csv`` is complete: one row per iteration and seed, every one of the config's
  iterations for every seed, each value a number;
- its checkpoints load: ``checkpoints/last.pt`` (the training state, at the last iteration,
  for this config) and the newest ``checkpoints/policy_iter_*.pt``;
- its evaluation, where one is needed, is there and readable (``eval/summary.json``);

and for a sweep or a reproduction, that its finished marker agrees with its runs (the sweep's
``results.csv`` row per trial; ``reproduce.json``'s ``"finished"`` with findings and report).
Each problem is one line ``PATH: what is wrong``; nothing is written.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cptmarl.errors import UserError
from cptmarl.training.lock import LOCK_FILE, describe, holder_alive, read_lock

FINISHED = "finished.json"


@dataclass
class CheckReport:
    """What [`check_folder`][cptmarl.training.check.check_folder] found."""

    folder: Path
    kind: str  # "run", "sweep" or "reproduction"
    runs_checked: int = 0
    problems: list[str] = field(default_factory=list)


def _read_object(path: Path) -> tuple[Any, str | None]:
    """(parsed JSON, None) or (None, why it cannot be read)."""
    try:
        return json.loads(path.read_text(encoding="utf-8")), None
    except FileNotFoundError:
        return None, "missing"
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        return None, f"unreadable ({type(exc).__name__}: {str(exc)[:120]})"


def _check_metrics(path: Path, iterations: int, seeds: list[int]) -> list[str]:
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            header = reader.fieldnames or []
            rows = list(reader)
    except FileNotFoundError:
        return [f"{path}: missing"]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        return [f"{path}: unreadable ({type(exc).__name__}: {str(exc)[:120]})"]
    if "iteration" not in header or "seed" not in header:
        return [f"{path}: no iteration/seed columns (header {header[:4]})"]
    problems: list[str] = []
    seen: dict[int, list[int]] = {}
    for line, row in enumerate(rows, start=2):
        bad = [k for k, v in row.items() if k is None or v is None]
        if bad:
            problems.append(f"{path}: line {line} has not the header's {len(header)} columns")
            continue
        try:
            it, seed = int(row["iteration"]), int(row["seed"])
        except ValueError:
            problems.append(f"{path}: line {line}: iteration/seed not whole numbers")
            continue
        seen.setdefault(seed, []).append(it)
        for key, value in row.items():
            if value == "":
                continue  # a metric not defined at that iteration (e.g. before any update)
            try:
                number = float(value)
            except ValueError:
                problems.append(f"{path}: line {line}: {key} = {value!r} is not a number")
                break
            if key == "reward/mean" and not math.isfinite(number):
                problems.append(f"{path}: line {line}: reward/mean is {value}")
                break
    if sorted(seen) != sorted(seeds):
        problems.append(f"{path}: seeds {sorted(seen)} in the rows, the config has {seeds}")
    for seed, its in sorted(seen.items()):
        if len(its) != len(set(its)):
            problems.append(f"{path}: seed {seed} has repeated iterations")
        elif len(its) != iterations or max(its) - min(its) + 1 != iterations:
            problems.append(
                f"{path}: seed {seed} has {len(set(its))} of {iterations} iterations "
                f"({min(its)}..{max(its)})"
            )
    return problems


def _check_checkpoints(run_dir: Path, config: dict[str, Any], iterations: int) -> list[str]:
    from cptmarl.training.io import latest_policy, load_checkpoint

    problems = []
    last = run_dir / "checkpoints" / "last.pt"
    try:
        state = load_checkpoint(last)
    except UserError as exc:  # its message names the file
        problems.append(str(exc))
    else:
        if state["kind"] != "trainer" or state["iteration"] != iterations:
            problems.append(
                f"{last}: a {state['kind']} checkpoint at iteration {state['iteration']}, "
                f"expected the training state at iteration {iterations}"
            )
        elif state["config"] != config:
            problems.append(f"{last}: written with another config than {run_dir / 'config.yaml'}")
    try:
        policy = latest_policy(run_dir)
        state = load_checkpoint(policy)
    except UserError as exc:
        problems.append(str(exc))
    else:
        if state["kind"] != "policy" or state["iteration"] != iterations:
            problems.append(
                f"{policy}: the newest policy is at iteration {state['iteration']}, the run "
                f"finished at {iterations}"
            )
    return problems


def check_run(run_dir: Path | str, needs_eval: bool = False) -> list[str]:
    """The problems of one training run directory (see the module docstring); [] if none.

    Args:
        run_dir: the run's folder (``cptmarl train --out``).
        needs_eval: whether its evaluation (``eval/summary.json``) must be there too.
    """
    from cptmarl.training.config import load_config

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        return [f"{run_dir}: missing (never started)"]
    try:
        config = load_config(run_dir / "config.yaml")
    except (UserError, OSError) as exc:
        return [f"{run_dir / 'config.yaml'}: cannot be read ({str(exc)[:160]})"]
    done, why = _read_object(run_dir / FINISHED)
    if why == "missing":
        return [f"{run_dir}: not finished (no {FINISHED}); continue it with --resume"]
    if not isinstance(done, dict):
        return [f"{run_dir / FINISHED}: {why or 'not a JSON object'}"]
    problems = []
    if done.get("iterations") != config.iterations:
        problems.append(
            f"{run_dir / FINISHED}: {done.get('iterations')} iterations, the config asks "
            f"for {config.iterations}"
        )
    if done.get("seeds") != list(config.seeds):
        problems.append(f"{run_dir / FINISHED}: seeds {done.get('seeds')} != {config.seeds}")
    problems += _check_metrics(run_dir / "metrics.csv", config.iterations, list(config.seeds))
    problems += _check_checkpoints(run_dir, config.to_dict(), config.iterations)
    summary = run_dir / "eval" / "summary.json"
    if needs_eval or summary.exists():
        data, why = _read_object(summary)
        if not isinstance(data, dict):
            problems.append(f"{summary}: {why or 'not a JSON object'} (evaluate the run again)")
    return problems


def _check_lock(folder: Path) -> list[str]:
    holder = read_lock(folder / LOCK_FILE)
    if holder and holder_alive(holder) is not False:
        return [f"{folder}: in use by {describe(holder)}; its results are not final yet"]
    return []


def _runs(folder: Path, names: Iterable[str], needs_eval: bool) -> tuple[int, list[str]]:
    count, problems = 0, []
    for name in names:
        count += 1
        problems += check_run(folder / name, needs_eval)
    return count, problems


def _check_sweep(folder: Path, report: CheckReport) -> None:
    sweep, why = _read_object(folder / "sweep.json")
    trials = sweep.get("trials") if isinstance(sweep, dict) else None
    if not isinstance(trials, list) or not all(isinstance(t, dict) for t in trials):
        report.problems.append(f"{folder / 'sweep.json'}: {why or 'no list of trials'}")
        return
    names = [str(t.get("name")) for t in trials]
    needs_eval = bool(sweep.get("needs_evaluation", False))
    report.runs_checked, problems = _runs(folder / "trials", names, needs_eval)
    report.problems += problems
    results = folder / "results.csv"
    try:
        with open(results, newline="", encoding="utf-8") as f:
            rows = {r.get("trial"): r for r in csv.DictReader(f)}
    except FileNotFoundError:
        report.problems.append(f"{results}: missing (run the sweep again to write it)")
        return
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        report.problems.append(f"{results}: unreadable ({type(exc).__name__})")
        return
    for name in names:
        finished = (folder / "trials" / name / FINISHED).exists()
        status = (rows.get(name) or {}).get("status")
        if status is None:
            report.problems.append(f"{results}: no row for trial {name!r}")
        elif (status == "finished") != finished:
            run = "finished" if finished else "not finished"
            report.problems.append(
                f"{results}: trial {name!r} is {status} there but its run is {run} (run the "
                "sweep again to rewrite the table)"
            )


def _check_reproduction(folder: Path, report: CheckReport) -> None:
    manifest, why = _read_object(folder / "reproduce.json")
    if not isinstance(manifest, dict):
        report.problems.append(f"{folder / 'reproduce.json'}: {why or 'not a JSON object'}")
        return
    presets = sorted(p.stem for p in (folder / "requests").glob("*.json"))
    report.runs_checked, problems = _runs(folder / "runs", presets, needs_eval=True)
    report.problems += problems
    if not manifest.get("finished"):
        report.problems.append(
            f"{folder / 'reproduce.json'}: the reproduction has not finished (no report yet); "
            "run the same command with --resume"
        )
        return
    findings, why = _read_object(folder / "findings.json")
    if not isinstance(findings, list):
        report.problems.append(f"{folder / 'findings.json'}: {why or 'not a list of findings'}")
    for name in ("report.md", "report.html"):
        if not (folder / name).is_file():
            report.problems.append(f"{folder / name}: missing")


def check_folder(folder: Path | str) -> CheckReport:
    """Check a run, sweep or reproduction folder; one line per problem in ``problems``.

    Raises:
        UserError: ``folder`` is none of the three (one line naming it).
    """
    folder = Path(folder)
    if (folder / "sweep.json").exists():
        report = CheckReport(folder, "sweep")
        _check_sweep(folder, report)
    elif (folder / "reproduce.json").exists():
        report = CheckReport(folder, "reproduction")
        _check_reproduction(folder, report)
    elif (folder / "config.yaml").exists() or (folder / "metrics.csv").exists():
        report = CheckReport(folder, "run", runs_checked=1)
        report.problems += check_run(folder)
    else:
        raise UserError(
            f"{str(folder)!r} is not a run, sweep or reproduction folder (no config.yaml, "
            "sweep.json or reproduce.json)"
        )
    report.problems = _check_lock(folder) + report.problems
    return report
