"""How a reproduction's runs execute: one after another, in a process pool, or through an
executor such as Ray Tune; each run trained (or resumed) and evaluated unless already done,
with a progress line and an ETA per finished run.
"""

from __future__ import annotations

import csv
import functools
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, is_dataclass, replace
from pathlib import Path

from cptmarl.errors import TrainingError, UserError
from cptmarl.reproduction.jsonfiles import read_json, write_json
from cptmarl.reproduction.plan import _default_make_config
from cptmarl.training import yamlio


def _default_train(config, out_dir: Path, resume: bool = False, progress: bool = True):
    from cptmarl.training.runner import train

    return train(config, out_dir, resume=resume, progress=progress)


def _default_evaluate(run_dir: Path, episodes: int = 10, render_dir: Path | None = None):
    from cptmarl.training.evaluate import evaluate

    return evaluate(run_dir, episodes=episodes, render_dir=render_dir)


@dataclass
class RunRecord:
    preset: str
    run_dir: Path
    status: str  # "trained", "resumed", "kept"
    train_s: float = 0.0
    eval_s: float = 0.0


@dataclass
class RunTask:
    """One preset's run as the scheduler sees it: where, with what config, what is left."""

    preset: str
    run_dir: Path
    mapping: dict
    finished: bool
    resume: bool
    episodes: int
    render: Path | None
    #: most torch threads this run may use: the cores shared out among the runs trained at once
    max_threads: int = 1


def available_cores() -> int:
    """CPU cores this process may run on (its affinity where the OS reports one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # macOS, Windows
        return max(1, os.cpu_count() or 1)


def _action(task: RunTask) -> str:
    return "keep (finished)" if task.finished else ("resume" if task.resume else "train")


def _run_task(task: RunTask, train_fn, evaluate_fn, make_config) -> RunRecord:
    """Train (unless finished) and evaluate (unless evaluated) one run."""
    rec = RunRecord(task.preset, task.run_dir, "kept")
    if not task.finished:
        config = _with_threads(make_config(task.mapping), task)
        rec.status = "resumed" if task.resume else "trained"
        t0 = time.perf_counter()
        train_fn(config, task.run_dir, resume=task.resume)
        rec.train_s = time.perf_counter() - t0
        if not (task.run_dir / "finished.json").exists():
            raise RuntimeError(f"training {task.preset} returned without writing finished.json")
    if not (task.run_dir / "eval" / "summary.json").exists():
        t0 = time.perf_counter()
        evaluate_fn(task.run_dir, episodes=task.episodes, render_dir=task.render)
        rec.eval_s = time.perf_counter() - t0
    _accumulate_timing(task.run_dir, rec)
    return rec


def _with_threads(config, task: RunTask):
    """``config`` with at most ``task.max_threads`` torch threads, so that runs trained side by
    side do not oversubscribe the cores (a preset may ask for 2 to train alone in time).

    A resumed run keeps the count it started with, which its ``config.yaml`` records: resume
    checks the whole config, and another count could change float rounding.
    """
    if not is_dataclass(config) or not hasattr(config, "threads"):
        return config  # a caller's own make_config: its configs are its business
    threads = min(config.threads, task.max_threads)
    saved = task.run_dir / "config.yaml"
    if task.resume and saved.exists():
        try:
            threads = int(yamlio.load_path(saved).get("threads", threads))
        except (OSError, AttributeError, TypeError, ValueError, *yamlio.LOAD_ERRORS):
            pass  # a damaged config.yaml: the runner's own resume check reports it
    return config if threads == config.threads else replace(config, threads=threads)


def run_work(mapping: dict) -> float:
    """A run's rough cost in arbitrary units, for the ETA: per seed and iteration, the rows its
    updates push through the networks (times the squared hidden width, relative to 128) plus
    its env steps. Only ratios between runs matter."""
    try:
        c = _default_make_config(mapping)
    except UserError:
        return 1.0
    width = (c.hidden[0] / 128) ** 2 if c.hidden else 1.0
    per_iteration = c.updates_per_iteration * c.batch_size * width
    per_iteration += c.num_envs * c.steps_per_iteration
    return float(c.iterations * len(c.seeds) * per_iteration)


def seconds_to_finish(task: RunTask) -> float | None:
    """Seconds a started run still needs at its own pace so far: the iterations left times the
    mean wall time of those in its ``metrics.csv`` (None before its first iteration)."""
    try:
        with open(task.run_dir / "metrics.csv", newline="", encoding="utf-8") as f:
            walls = {int(r["iteration"]): float(r["wall_s"]) for r in csv.DictReader(f)}
    except (OSError, KeyError, ValueError, csv.Error):
        return None
    iterations = task.mapping.get("iterations")
    if not walls or not isinstance(iterations, int):
        return None
    return max(0, iterations - len(walls)) * sum(walls.values()) / len(walls)


class Progress:
    """One line per finished run: its time and a rough ETA for the rest.

    The ETA adds up, for every run not done yet, the time it still needs: a started run at its
    own pace so far ([`seconds_to_finish`][cptmarl.reproduction.scheduling.seconds_to_finish];
    runs differ several-fold in cost per unit of
    [`run_work`][cptmarl.reproduction.scheduling.run_work], e.g. quantile critics), any other
    run its work priced at the seconds per unit of work the finished runs took. That total is
    shared by ``jobs`` runs at a time; kept (already finished) runs cost nothing.
    """

    def __init__(self, tasks: list[RunTask], jobs: int, log: Callable[[str], None]) -> None:
        self.n, self.jobs, self.log = len(tasks), max(1, jobs), log
        self.left = [t for t in tasks if not t.finished]
        self.done = 0
        self.train_s = self.work_done = 0.0

    def finished(self, task: RunTask, rec: RunRecord) -> None:
        self.done += 1
        seconds = rec.train_s + rec.eval_s
        if not task.finished:
            self.left = [t for t in self.left if t is not task]
            self.train_s += seconds
            self.work_done += run_work(task.mapping)
        rate = self.train_s / self.work_done if self.work_done > 0 else None
        need = 0.0
        for t in self.left:
            own = seconds_to_finish(t)
            if own is None and rate is None:
                need = math.nan  # nothing to price it with yet
                break
            need += own if own is not None else run_work(t.mapping) * rate
        eta = ""
        if self.left and math.isfinite(need):
            eta = f"; about {_minutes(need / min(self.jobs, len(self.left)))} to go"
        took = "kept" if task.finished else f"{_minutes(seconds)}"
        self.log(f"[{self.done}/{self.n}] done {task.preset} ({took}){eta}")


def _minutes(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 90 else f"{seconds / 60:.1f} min"


def _run_parallel(tasks: list[RunTask], fns, jobs: int, log) -> list[RunRecord]:
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = multiprocessing.get_context("spawn")
    if fns[0] is _default_train:  # bars of runs trained at once would interleave
        fns = (functools.partial(_default_train, progress=False), *fns[1:])
    records: dict[str, RunRecord] = {}
    progress = Progress(tasks, jobs, log)
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx)
    try:
        # the longest first (by run_work), so that no long run starts last and runs alone
        order = sorted(tasks, key=lambda t: (not t.finished, run_work(t.mapping)), reverse=True)
        pending = {pool.submit(_run_task, t, *fns): t for t in order}
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                task = pending.pop(fut)
                records[task.preset] = fut.result()
                progress.finished(task, records[task.preset])
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
    return [records[t.preset] for t in tasks]


def _run_with_executor(tasks: list[RunTask], fns, executor, log) -> list[RunRecord]:
    """Run the tasks through ``executor`` (``{name: (fn, args, cpus)} -> {name: outcome}``,
    e.g. Ray Tune's [`run_calls`][cptmarl.sweeps.ray_backend.run_calls]); failures raise at
    the end."""
    calls = {t.preset: (_run_task, (t, *fns), 1) for t in tasks}
    outcomes = executor(calls)
    failed = {p: o.error for p, o in outcomes.items() if o.error}
    if failed:
        first = next(iter(failed.items()))
        raise TrainingError(
            f"{len(failed)} run(s) failed, e.g. {first[0]}: {first[1]}; finished runs are kept, "
            "run the same command again to retry the rest"
        )
    progress = Progress(tasks, len(tasks), log)
    for t in tasks:
        progress.finished(t, outcomes[t.preset].value)
    return [outcomes[t.preset].value for t in tasks]


def _accumulate_timing(run_dir: Path, rec: RunRecord) -> None:
    path = run_dir / "reproduce_timing.json"
    try:
        old = read_json(path) if path.exists() else {}
        train_s, eval_s = float(old.get("train_s", 0.0)), float(old.get("eval_s", 0.0))
    except (UserError, TypeError, ValueError):  # only timing: a damaged record restarts it
        train_s = eval_s = 0.0
    rec.train_s, rec.eval_s = train_s + rec.train_s, eval_s + rec.eval_s
    write_json(path, {"train_s": rec.train_s, "eval_s": rec.eval_s})
