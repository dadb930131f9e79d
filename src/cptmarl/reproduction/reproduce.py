"""`cptmarl reproduce`: rerun the paper's experiments, draw Figures 1-7, judge its findings.

Layout of ``out_dir``::

    cptmarl.lock              while a reproduction writes here: its pid, host and command
    reproduce.json            profile, seeds and accumulated wall time of this reproduction;
                              ``"finished": true`` once the report is written (its last write)
    requests/<preset>.json    the training config asked for each preset (checked on resume)
    runs/<preset>/            one training run per preset (the runner's files)
    runs/<preset>/eval/       evaluate(): summary.json, bids.csv (auction), frames/ (fig7 runs)
    aggregates/<preset>.csv   per-iteration mean and 95% bootstrap band across seeds
    figures/fig1_*.png|pdf .. fig7_*.png|pdf
    findings.json, report.md, report.html

Resumable: a run with ``finished.json`` is kept and skipped; a run that was interrupted is
continued with ``resume=True``; evaluation is skipped where ``eval/summary.json`` exists.
Every file is written atomically, so a kill or a full disk leaves the previous version or
none. Training and evaluation are injectable (``train_fn``, ``evaluate_fn``); by default they
are [`train`][cptmarl.training.runner.train] and [`evaluate`][cptmarl.training.evaluate.evaluate],
imported when first needed. What runs with which config is
[`cptmarl.reproduction.plan`][cptmarl.reproduction.plan], how the runs execute
[`cptmarl.reproduction.scheduling`][cptmarl.reproduction.scheduling].
"""

from __future__ import annotations

import csv
import json
import math
import os
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cptmarl.errors import UserError
from cptmarl.reproduction import stats
from cptmarl.reproduction.jsonfiles import damaged, read_json, write_json
from cptmarl.reproduction.plan import (  # noqa: F401  (re-exported: the public API)
    BUDGET_KEYS,
    MAX_SEEDS,
    PAPER_REPORT,
    _default_make_config,
    budget_shortfall,
    is_theory,
    parse_only,
    presets_for,
    preview_reasons,
    profile_seeds,
    run_kind,
    run_mapping,
    seeds_text,
)
from cptmarl.reproduction.profiles import EXPERIMENTS, PROFILES, RENDERED
from cptmarl.reproduction.scheduling import (  # noqa: F401  (re-exported)
    Progress,
    RunRecord,
    RunTask,
    _accumulate_timing,
    _action,
    _default_evaluate,
    _default_train,
    _run_parallel,
    _run_task,
    _run_with_executor,
    _with_threads,
    available_cores,
    run_work,
    seconds_to_finish,
)
from cptmarl.training.io import atomic_write_text
from cptmarl.training.lock import folder_lock

TrainFn = Callable[..., Any]
EvaluateFn = Callable[..., Any]
#: the scheduler's task record under its earlier name (tests and notebooks use it)
_Task = RunTask
#: the manifest; ``"finished": true`` in it is the reproduction's finished marker
MANIFEST = "reproduce.json"


@dataclass
class Reproduction:
    out_dir: Path
    profile: str
    seeds: int
    figures_selected: list[str]
    runs: dict[str, stats.RunData]
    records: list[RunRecord]
    figures: dict[str, list[Path]] = field(default_factory=dict)
    figure_notes: dict[str, str] = field(default_factory=dict)
    findings: list = field(default_factory=list)
    mappings: dict[str, dict] = field(default_factory=dict)
    wall_s: float = 0.0
    #: seeds of the theory checks (presets ``theory-*``); None: as many as ``seeds``
    theory_seeds: int | None = None
    #: the seeds are first_seed, first_seed + 1, ... (``--first-seed``; fresh seeds for a check)
    first_seed: int = 0
    machine: dict[str, str] = field(default_factory=dict)
    jobs: int = 1
    report_md: Path | None = None
    report_html: Path | None = None
    #: finding id -> why its verdict is a preview (its runs' budget shortfalls); see
    #: [`preview_reasons`][cptmarl.reproduction.plan.preview_reasons]
    previews: dict[str, list[str]] = field(default_factory=dict)

    @property
    def seeds_label(self) -> str:
        """E.g. "5 seeds (10 for our theory checks)"."""
        return seeds_text(self.seeds, self.theory_seeds or self.seeds, self.first_seed)


def machine_info() -> dict[str, str]:
    info = {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": str(os.cpu_count()),
        "python": platform.python_version(),
        "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "unset"),
    }
    try:
        import torch

        info["torch"] = torch.__version__
        info["torch_threads"] = str(torch.get_num_threads())
        info["cuda"] = torch.cuda.get_device_name(0) if torch.cuda.is_available() else "none"
    except Exception:  # pragma: no cover - torch is a dependency
        pass
    return info


def write_aggregates(run: stats.RunData, path: Path) -> None:
    """Per-iteration mean and 95% bootstrap band across seeds of every reward/env column."""
    cols = [c for c in run.columns if c.startswith(("reward/", "env/", "return_std/", "cpt/"))]
    header = ["iteration", "n_seeds"]
    data = []
    for c in cols:
        mean, lo, hi = stats.band(run.columns[c])
        header += [f"{c}:mean", f"{c}:lo", f"{c}:hi"]
        data += [mean, lo, hi]
    lines = [",".join(header)]
    for j, it in enumerate(run.iterations):
        vals = [str(int(it)), str(len(run.seeds))]
        vals += ["" if not math.isfinite(float(d[j])) else f"{float(d[j]):.6g}" for d in data]
        lines.append(",".join(vals))
    atomic_write_text(path, "\n".join(lines) + "\n")


def reproduce(
    out_dir: Path | str,
    profile: str = "paper",
    seeds: int | None = None,
    only: str | Sequence[str] | None = None,
    train_fn: TrainFn | None = None,
    evaluate_fn: EvaluateFn | None = None,
    make_config: Callable[[dict[str, Any]], Any] | None = None,
    log: Callable[[str], None] = print,
    jobs: int = 1,
    executor: Callable[[dict], dict] | None = None,
    resume: bool = False,
    command: str | None = None,
    first_seed: int = 0,
) -> Reproduction:
    """Run (or continue) a reproduction into ``out_dir``; see the module docstring.

    ``jobs`` runs are trained at once (``cptmarl reproduce`` defaults to
    [`available_cores`][cptmarl.reproduction.scheduling.available_cores]); with more than one
    each runs in its own process (spawned; ``train_fn``, ``evaluate_fn`` and ``make_config``
    must then be picklable). ``executor`` runs them elsewhere instead, e.g. as Ray Tune trials
    (``cptmarl reproduce --backend ray``). An earlier reproduction in ``out_dir`` is always
    continued; ``resume=True`` (``--resume``) insists that there is one. While it runs,
    ``out_dir`` holds a lock naming this process and ``command``: a second reproduction aimed
    at it is refused (see [`folder_lock`][cptmarl.training.lock.folder_lock]).
    """
    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise UserError(f"--out {str(out_dir)!r} is a file, not a directory")
    if profile not in PROFILES:
        raise UserError(f"unknown profile {profile!r}; choose from {', '.join(PROFILES)}")
    n_seeds, n_theory = profile_seeds(profile, seeds)
    if not 1 <= n_seeds <= MAX_SEEDS:
        raise UserError(f"--seeds must be between 1 and {MAX_SEEDS}, got {n_seeds}")
    if jobs < 1:
        raise UserError(f"--jobs must be at least 1, got {jobs}")
    if first_seed < 0:
        raise UserError(f"--first-seed must be 0 or more, got {first_seed}")
    if resume and not (out_dir / MANIFEST).is_file():
        raise UserError(
            f"--resume: {str(out_dir)!r} holds no reproduction to continue (no {MANIFEST})"
        )
    figs = parse_only(only, profile)
    fns = (
        train_fn or _default_train,
        evaluate_fn or _default_evaluate,
        make_config or _default_make_config,
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    with folder_lock(out_dir, command):
        manifest = _start_manifest(out_dir, profile, n_seeds, n_theory, first_seed)
        tasks = _tasks(
            out_dir, profile, figs, n_seeds, n_theory, jobs, executor is not None, first_seed
        )
        try:
            records = _train_all(out_dir, tasks, fns, jobs, executor, log)
        finally:
            manifest["wall_s"] += time.perf_counter() - t_start
            write_json(out_dir / MANIFEST, manifest)
            t_start = time.perf_counter()
        result = _judge(out_dir, profile, figs, n_seeds, n_theory, tasks, records, jobs)
        result.first_seed = first_seed
        from cptmarl.reproduction.seed_tails import write_seed_tails

        write_seed_tails(
            result.runs, out_dir, f"Every seed of the theory checks: {result.seeds_label}"
        )
        from cptmarl.reproduction import report

        manifest["wall_s"] += time.perf_counter() - t_start
        result.wall_s = manifest["wall_s"]
        result.report_md, result.report_html = report.write_report(result)
        # the finished marker, written last: a folder whose reproduce.json says finished has
        # its whole report (`cptmarl check` relies on it)
        write_json(out_dir / MANIFEST, {**manifest, "finished": True, "figures": figs})
    log(f"report: {result.report_md}")
    return result


def _start_manifest(
    out_dir: Path, profile: str, n_seeds: int, n_theory: int, first_seed: int = 0
) -> dict:
    """Check an earlier reproduction's settings against these; write the unfinished manifest."""
    manifest_path = out_dir / MANIFEST
    manifest = {
        "profile": profile,
        "seeds": n_seeds,
        "theory_seeds": n_theory,
        "wall_s": 0.0,
        "finished": False,
    }
    if first_seed:
        manifest["first_seed"] = first_seed
    if manifest_path.exists():
        old = read_json(manifest_path)
        try:
            old_seeds = int(old.get("seeds", -1))
            old_theory = int(old.get("theory_seeds", old_seeds))
            old_wall = float(old.get("wall_s", 0.0))
            old_first = int(old.get("first_seed", 0))
        except (TypeError, ValueError):
            raise damaged(manifest_path, "seeds or wall_s not a number") from None
        same = (old_seeds, old_theory, old_first) == (n_seeds, n_theory, first_seed)
        if old.get("profile") != profile or not same:
            raise UserError(
                f"{out_dir} holds a reproduction with profile {old.get('profile')!r} and "
                f"{seeds_text(old_seeds, old_theory, old_first)}; continue it with the same "
                "settings or use another --out"
            )
        manifest["wall_s"] = old_wall
    write_json(manifest_path, manifest)
    return manifest


def _tasks(
    out_dir: Path,
    profile: str,
    figs: list[str],
    n_seeds: int,
    n_theory: int,
    jobs: int,
    on_executor: bool,
    first_seed: int = 0,
) -> list[RunTask]:
    """One task per preset the figures need, its request checked against an earlier one."""
    episodes = int(PROFILES[profile]["eval_episodes"])
    tasks = []
    for preset in presets_for(figs):
        n = n_theory if is_theory(preset) else n_seeds
        mapping = run_mapping(preset, profile, n, first_seed)
        request = out_dir / "requests" / f"{preset}.json"
        if request.exists() and read_json(request) != json.loads(json.dumps(mapping)):
            raise UserError(
                f"{out_dir / 'runs' / preset} was started with other settings (see {request}), "
                f"e.g. by an earlier version of cptmarl; use another --out, or delete {out_dir} "
                "to start over"
            )
        run_dir = out_dir / "runs" / preset
        finished = (run_dir / "finished.json").exists()
        resume = not finished and run_dir.is_dir() and any(run_dir.iterdir())
        render = run_dir / "eval" / "frames" if preset in RENDERED else None
        tasks.append(RunTask(preset, run_dir, mapping, finished, resume, episodes, render))
    # the cores shared out among the runs trained at once (a Ray trial asks for one CPU)
    at_once = min(jobs, max(1, sum(not t.finished for t in tasks)))
    for t in tasks:
        t.max_threads = 1 if on_executor else max(1, available_cores() // at_once)
    return tasks


def _train_all(
    out_dir: Path, tasks: list[RunTask], fns, jobs: int, executor, log
) -> list[RunRecord]:
    """Train, resume or keep every task's run: in this process (``jobs`` 1), in a pool of
    ``jobs`` processes, or through ``executor``. Each run's request is recorded first."""
    if executor is None and jobs <= 1:
        records = []
        progress = Progress(tasks, 1, log)
        for i, t in enumerate(tasks, 1):
            log(f"[{i}/{len(tasks)}] {_action(t)} {t.preset}")
            if not t.finished:
                write_json(out_dir / "requests" / f"{t.preset}.json", t.mapping)
            records.append(_run_task(t, *fns))
            progress.finished(t, records[-1])
        return records
    for i, t in enumerate(tasks, 1):
        log(f"[{i}/{len(tasks)}] queue: {_action(t)} {t.preset}")
        if not t.finished:
            write_json(out_dir / "requests" / f"{t.preset}.json", t.mapping)
    if executor is not None:
        return _run_with_executor(tasks, fns, executor, log)
    return _run_parallel(tasks, fns, jobs, log)


def _judge(
    out_dir: Path,
    profile: str,
    figs: list[str],
    n_seeds: int,
    n_theory: int,
    tasks: list[RunTask],
    records: list[RunRecord],
    jobs: int,
) -> Reproduction:
    """Aggregates, figures and findings from the finished runs (the report comes after)."""
    from cptmarl.reproduction import figures, findings

    runs = {t.preset: _load_finished(t.run_dir, t.preset) for t in tasks}
    for p, run in runs.items():
        write_aggregates(run, out_dir / "aggregates" / f"{p}.csv")
    mappings = {t.preset: t.mapping for t in tasks}
    result = Reproduction(
        out_dir=out_dir,
        profile=profile,
        seeds=n_seeds,
        theory_seeds=n_theory,
        figures_selected=figs,
        runs=runs,
        records=records,
        mappings=mappings,
        machine=machine_info(),
        jobs=jobs,
    )
    for f in figs:
        paths, note = figures.make_figure(f, runs, out_dir / "figures")
        result.figures[f] = paths
        if note:
            result.figure_notes[f] = note
    selected = [fd for fd in findings.FINDINGS if fd.figure in figs]
    result.findings = findings.evaluate_all(runs, selected)
    result.previews = preview_reasons(result.findings, mappings)
    write_json(out_dir / "findings.json", [r.to_dict() for r in result.findings])
    return result


def _load_finished(run_dir: Path, preset: str) -> stats.RunData:
    """A finished run's files for the report; a damaged one is a one-line error."""
    try:
        return stats.load_run(run_dir, name=preset)
    except (OSError, ValueError, KeyError, IndexError, csv.Error) as e:  # JSONDecodeError too
        raise UserError(
            f"{run_dir} cannot be read for the report ({type(e).__name__}: {e}); delete that "
            "folder and run the same command again to train it anew"
        ) from None


def verdict_counts(results) -> dict[str, int]:
    counts: dict[str, int] = {}
    for r in results:
        counts[r.verdict] = counts.get(r.verdict, 0) + 1
    return counts


__all__ = [
    "EXPERIMENTS",
    "PROFILES",
    "Reproduction",
    "parse_only",
    "reproduce",
    "run_mapping",
    "verdict_counts",
]
