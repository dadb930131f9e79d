"""`cptmarl sweep`: validate a sweep, run its unfinished trials on Ray, write the results.

Layout of ``out_dir``::

    cptmarl.lock              while a sweep writes here: its pid, host and command
    sweep.json                the sweep file as given and its trials (name, swept values)
    status.json               per trial: finished / failed (with its error) / pending
    trials/<trial>/           one training run per trial (the runner's files; eval/ if needed)
    summary.md                what was swept, every trial, failures, figures
    results.csv               one row per trial (see cptmarl.sweeps.report); written last
    figures/                  heatmaps (PNG + PDF)
    ray/tune/                 Ray Tune's own experiment files (not needed to read results)

The run directories are the source of truth: a trial with ``finished.json`` (and, when a
metric needs it, ``eval/summary.json``) is not launched again; any other trial is launched and
continues its run directory with the runner's exact ``resume``. Every file is written
atomically (a kill or a full disk leaves the previous version or none), ``results.csv`` last.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cptmarl.errors import UserError
from cptmarl.sweeps import metrics as metrics_mod
from cptmarl.sweeps.report import TrialResult, figures, write_results_csv, write_summary
from cptmarl.sweeps.spec import SweepSpec, Trial
from cptmarl.training.io import atomic_write_json
from cptmarl.training.lock import LOCK_FILE, folder_lock
from cptmarl.training.results import bootstrap


@dataclass
class SweepResult:
    out_dir: Path
    results: list[TrialResult]
    launched: list[str]
    wall_s: float


def _default_train(config, run_dir: Path, resume: bool = False):
    from cptmarl.training.runner import train

    return train(config, run_dir, resume=resume, progress=False)


def _default_evaluate(run_dir: Path, episodes: int = 10):
    from cptmarl.training.evaluate import evaluate

    return evaluate(run_dir, episodes=episodes)


def is_done(run_dir: Path, needs_eval: bool) -> bool:
    if not (run_dir / "finished.json").exists():
        return False
    return not needs_eval or (run_dir / "eval" / "summary.json").exists()


def run_trial(
    mapping: dict[str, Any],
    run_dir: str,
    metrics: list[str],
    eval_episodes: int,
    train_fn: Callable | None = None,
    evaluate_fn: Callable | None = None,
) -> dict[str, list[float]]:
    """One trial (runs inside a Ray worker): train or resume, evaluate if needed, read metrics.

    Returns ``metric -> per-seed values`` (what Tune reports; the driver re-reads the disk).
    """
    from cptmarl.training.config import load_config

    run_dir_p = Path(run_dir)
    train_fn = train_fn or _default_train
    evaluate_fn = evaluate_fn or _default_evaluate
    config = load_config(mapping)
    if not (run_dir_p / "finished.json").exists():
        resume = run_dir_p.is_dir() and any(run_dir_p.iterdir())
        train_fn(config, run_dir_p, resume=resume)
    needs_eval = metrics_mod.needs_evaluation(metrics)
    if needs_eval and not (run_dir_p / "eval" / "summary.json").exists():
        evaluate_fn(run_dir_p, episodes=eval_episodes)
    return {m: metrics_mod.per_seed(m, run_dir_p).tolist() for m in metrics}


def _signature(config) -> str:
    """Trials with one signature produce the same metrics.csv columns (one probe each)."""
    agents = config.agents if isinstance(config.agents, list) else [config.agents]
    kinds = ["neutral" if a in (None, "neutral") else "cpt" for a in agents]
    return json.dumps(
        [config.env, config.env_kwargs, config.variant, config.visibility, kinds],
        sort_keys=True,
        default=str,
    )


def validate_trials(spec: SweepSpec, out_dir: Path, log: Callable[[str], None]) -> list:
    """Build every trial's config and check its metrics and its run directory up front."""
    from cptmarl.training.agent_profiles import parse_agents
    from cptmarl.training.config import load_config

    configs = []
    probes: dict[str, tuple[set[str], list[dict]]] = {}
    for t in spec.trials:
        try:
            config = load_config(t.mapping)
        except UserError as exc:
            raise UserError(f"trial {t.name!r}: {exc}") from None
        sig = _signature(config)
        if sig not in probes:
            try:
                probes[sig] = metrics_mod.probe(config)
            except UserError as exc:
                raise UserError(f"trial {t.name!r}: {exc}") from None
        columns, agents = probes[sig]
        try:
            parse_agents(config.agents, [a["name"] for a in agents])
        except UserError as exc:
            raise UserError(f"trial {t.name!r}: {exc}") from None
        metrics_mod.check_metrics(spec.metrics, columns, config.env, agents, f"trial {t.name!r}")
        run_dir = out_dir / "trials" / t.name
        if (run_dir / "config.yaml").is_file() and load_config(run_dir / "config.yaml") != config:
            raise UserError(
                f"{str(run_dir)!r} holds a run with other settings than trial {t.name!r} of "
                "this sweep file; use another --out"
            )
        configs.append(config)
    log(f"sweep {spec.name!r}: {len(spec.trials)} trial(s) valid ({len(probes)} probe(s))")
    return configs


def collect(spec: SweepSpec, out_dir: Path, errors: dict[str, str]) -> list[TrialResult]:
    """Read every trial's run directory (no Ray needed) into
    [`TrialResult`][cptmarl.sweeps.report.TrialResult] records."""
    needs_eval = metrics_mod.needs_evaluation(spec.metrics)
    results = []
    for t in spec.trials:
        run_dir = out_dir / "trials" / t.name
        if not is_done(run_dir, needs_eval):
            status = "failed" if t.name in errors else "pending"
            results.append(TrialResult(t.name, t.params, status, error=errors.get(t.name, "")))
            continue
        rec = TrialResult(t.name, t.params, "finished")
        for m in spec.metrics:
            values = metrics_mod.per_seed(m, run_dir)
            rec.estimates[m] = bootstrap(values)
            rec.n_seeds = int(len(values))
        rec.train_s = metrics_mod.train_seconds(run_dir)
        results.append(rec)
    return results


def write_outputs(
    spec: SweepSpec,
    out_dir: Path,
    errors: dict[str, str],
    command: str = "",
    wall_s: float | None = None,
) -> list[TrialResult]:
    """status.json, figures, summary.md and, last, results.csv from the run directories.

    ``results.csv`` is the sweep's results table: written last and atomically, so that a
    folder with it has every other output of the same call (or of an earlier one)."""
    results = collect(spec, out_dir, errors)
    atomic_write_json(
        out_dir / "status.json",
        {r.name: {"status": r.status, "error": r.error} for r in results},
    )
    done = [r for r in results if r.status == "finished"]
    paths = figures(spec, done, out_dir / "figures") if done else []
    write_summary(spec, results, out_dir / "summary.md", paths, command, wall_s)
    write_results_csv(spec, results, out_dir / "results.csv")
    return results


def run_sweep(
    spec: SweepSpec,
    out_dir: Path | str,
    address: str | None = None,
    max_concurrent: int | None = None,
    retries: int | None = None,
    num_cpus: int | None = None,
    train_fn: Callable | None = None,
    evaluate_fn: Callable | None = None,
    command: str = "",
    log: Callable[[str], None] = print,
    resume: bool = False,
) -> SweepResult:
    """Validate ``spec``, run its unfinished trials as Ray Tune trials, write the results.

    Args:
        spec: the parsed sweep ([`load_sweep`][cptmarl.sweeps.spec.load_sweep]).
        out_dir: the sweep directory (see the module docstring); reuse it to resume.
        address: a Ray cluster to join (``HOST:PORT``); default: a local Ray instance.
        max_concurrent: at most this many trials at once (default: as the CPUs allow).
        retries: reruns of a failing trial (default: the file's ``retries``, else 1).
        num_cpus: CPUs of the local Ray instance (default: the machine's cores).
        train_fn, evaluate_fn: replace [`train`][cptmarl.training.runner.train] and
            [`evaluate`][cptmarl.training.evaluate.evaluate] (picklable; used by tests).
        command: the command line, recorded in summary.md and in the folder's lock.
        resume: insist that ``out_dir`` holds an earlier sweep (``--resume``); without it an
            earlier sweep there is continued all the same.

    While it runs, ``out_dir`` holds a lock naming this process: a second sweep (or train or
    reproduce) aimed at it is refused (see [`folder_lock`][cptmarl.training.lock.folder_lock]).
    """
    from cptmarl.sweeps.ray_backend import import_ray, run_calls

    t0 = time.perf_counter()
    import_ray()  # the one-line "install the extra" error before any work
    out_dir = Path(out_dir)
    if resume and not (out_dir / "sweep.json").is_file():
        raise UserError(f"--resume: {str(out_dir)!r} holds no sweep to continue (no sweep.json)")
    entries = [p for p in out_dir.iterdir() if p.name != LOCK_FILE] if out_dir.is_dir() else []
    if out_dir.exists() and not (
        out_dir.is_dir() and (not entries or (out_dir / "sweep.json").exists())
    ):
        raise UserError(
            f"--out {str(out_dir)!r} is neither new, empty nor an earlier sweep's directory "
            "(no sweep.json); choose another --out"
        )
    if max_concurrent is not None and max_concurrent < 1:
        raise UserError(f"--max-concurrent must be >= 1, got {max_concurrent}")
    if num_cpus is not None and num_cpus < 1:  # Ray would start and never schedule a trial
        raise UserError(f"--num-cpus must be >= 1, got {num_cpus}")
    if retries is not None and retries < 0:
        raise UserError(f"--retries must be >= 0, got {retries}")
    if address is not None:
        from cptmarl.sweeps.ray_backend import check_address

        check_address(address)
    configs = validate_trials(spec, out_dir, log)  # reads only: a bad file leaves no folder
    with folder_lock(out_dir, command or None):
        atomic_write_json(
            out_dir / "sweep.json",
            {
                "name": spec.name,
                "file": spec.source,
                "trials": [{"name": t.name, "params": t.params} for t in spec.trials],
                # for `cptmarl check`, which reads folders without knowing the metrics
                "needs_evaluation": metrics_mod.needs_evaluation(spec.metrics),
            },
        )
        needs_eval = metrics_mod.needs_evaluation(spec.metrics)
        pending: list[tuple[Trial, Any]] = [
            (t, c)
            for t, c in zip(spec.trials, configs, strict=True)
            if not is_done(out_dir / "trials" / t.name, needs_eval)
        ]
        log(f"sweep: {len(spec.trials) - len(pending)} finished, {len(pending)} to run")
        errors: dict[str, str] = {}
        if pending:
            calls = {
                t.name: (
                    run_trial,
                    (
                        t.mapping,
                        str((out_dir / "trials" / t.name).resolve()),
                        spec.metrics,
                        spec.eval_episodes,
                        train_fn,
                        evaluate_fn,
                    ),
                    max(c.threads for _, c in pending),
                )
                for t, c in pending
            }
            outcomes = run_calls(
                calls,
                out_dir / "ray",
                retries=spec.retries if retries is None else retries,
                max_concurrent=max_concurrent,
                address=address,
                num_cpus=num_cpus,
                log=log,
            )
            errors = {n: o.error for n, o in outcomes.items() if o.error}
            for name, err in errors.items():
                log(f"trial {name} failed: {err}")
        wall_s = time.perf_counter() - t0
        results = write_outputs(spec, out_dir, errors, command, wall_s)
        log(f"results: {out_dir / 'results.csv'}  summary: {out_dir / 'summary.md'}")
        return SweepResult(out_dir, results, [t.name for t, _ in pending], wall_s)
