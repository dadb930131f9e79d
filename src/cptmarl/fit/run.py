"""What ``cptmarl fit`` and ``cptmarl fit recover`` do, behind their argument parsing: read the
data, fit, and write the fit's files into the output folder (all computed first, then written
so that none is seen half-written). Each returns the lines the CLI prints."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

from cptmarl.errors import UserError

#: ``--errors``: ``none`` (the ``--loss`` of the data kind) or ``per-subject`` (Bruhin et
#: al.'s likelihood, [`likelihood`][cptmarl.fit.likelihood]).
ERRORS = ("none", "per-subject")
#: Upper bound of the utility exponents under ``--errors per-subject`` (people's exceed 1).
LIKELIHOOD_UTILITY_MAX = 4.0
LIMITS = {
    "threads": (1, 256),
    "starts": (1, 64),
    "seed": (0, 2**63 - 1),
    "pwl_segments": (1, 20),
    "bootstrap": (0, 100_000),
    "draws": (1, 10_000),
    "restarts": (1, 1000),
}


@dataclass
class FitOptions:
    """The options of ``cptmarl fit`` (see its ``--help``)."""

    data: str
    out: Path
    kind: str | None = None
    fmt: str | None = None
    all_problems: bool = False
    model: str = "cpt"
    weighting: str = "tk"
    pwl_segments: int = 4
    loss: str | None = None
    #: ``--fix`` words (``["lam=2.25"]``) or a mapping of name -> value
    fixed: list[str] | Mapping[str, float] = field(default_factory=dict)
    starts: int = 4
    seed: int = 0
    threads: int = 1
    test_fraction: float = 0.0
    bootstrap: int = 100
    errors: str = "none"
    per_subject: bool = False
    mixture: int | None = None
    restarts: int = 10
    where: str | None = None
    draws: int | None = None


def _assignment_words(text: str) -> list[str]:
    """``lam=2.25`` or ``lam=2.25,gamma=0.61`` -> the single assignments."""
    words = [w.strip() for w in text.split(",") if w.strip()]
    if not words:
        raise UserError("empty; write NAME=VALUE, e.g. lam=2.25")
    return words


def parse_assignments(words: list[str], flag: str) -> dict[str, float]:
    """``["lam=2.25", "gamma=0.61"]`` -> ``{"lam": 2.25, "gamma": 0.61}`` (numbers as people
    write them: ``3e-4``, ``1/3``); UserError naming the flag for anything else."""
    out: dict[str, float] = {}
    for group in words:
        for word in _assignment_words(group):
            name, sep, value = word.partition("=")
            name = name.strip()
            if not sep or not name or not value.strip():
                raise UserError(f"{flag} {word!r}: write NAME=VALUE, e.g. {flag} lam=2.25")
            try:
                number = float(Fraction(value.strip()))
            except (ValueError, ZeroDivisionError, OverflowError):
                try:
                    number = float(value)
                except ValueError:
                    raise UserError(f"{flag} {word!r}: {value!r} is not a number") from None
            if not math.isfinite(number):
                raise UserError(f"{flag} {word!r}: the value must be a finite number")
            if name in out:
                raise UserError(f"{flag} names {name} twice")
            out[name] = number
    return out


def write_outputs(out: Path, files: dict[str, bytes]) -> None:
    """Write ``files`` (name -> bytes) into ``out`` so that none is seen half-written.

    A new folder is filled under a temporary name next to it and renamed into place; in an
    existing folder each file is replaced atomically (``os.replace``). An error leaves the
    folder as it was before (the temporary copy is removed).
    """
    out = Path(out)
    parent = out.parent if str(out.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(dir=parent, prefix=f".{out.name}.", suffix=".tmp"))
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(staging, 0o777 & ~umask)  # mkdtemp makes it 0700; a new folder is 0777 - umask
    except OSError as exc:
        raise UserError(f"cannot write into {str(parent)!r}: {exc.strerror}") from None
    try:
        for name, data in files.items():
            _write_synced(staging / name, data)
        if not out.exists():
            os.rename(staging, out)
            return
        for name in files:
            os.replace(staging / name, out / name)
    except OSError as exc:
        raise UserError(f"cannot write {str(out)!r}: {exc.strerror}") from None
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)


def _write_synced(path: Path, data: bytes) -> None:
    """Write a file of the (private, fresh) staging folder and flush it to disk; the files
    become visible only by the rename or ``os.replace`` of
    [`write_outputs`][cptmarl.fit.run.write_outputs]."""
    with open(path, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def _json(obj) -> bytes:
    return (json.dumps(obj, indent=2, allow_nan=False) + "\n").encode()


def _csv(columns, rows) -> bytes:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), extrasaction="ignore", restval="")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue().encode()


def _plain(obj):
    """``obj`` with non-finite floats as None (JSON has no NaN)."""
    if isinstance(obj, float):
        return obj if obj == obj and abs(obj) != float("inf") else None
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    return obj


def prepare(opts: FitOptions):
    """Check the options, set threads, read (and select) the data, build the model."""
    import torch

    from cptmarl.fit import ModelSpec, load_data
    from cptmarl.fit.where import select_where

    if opts.out.exists() and not opts.out.is_dir():
        raise UserError(f"--out {str(opts.out)!r} is a file; name a folder")
    for name, (low, top) in LIMITS.items():
        value = getattr(opts, name, None)
        if value is not None and not low <= value <= top:
            flag = "--" + name.replace("_", "-")
            raise UserError(f"{flag} must be a whole number in {low}..{top}, got {value}")
    if opts.errors not in ERRORS:
        raise UserError(f"--errors {opts.errors}: choose one of {', '.join(ERRORS)}")
    if opts.errors != "per-subject" and (opts.per_subject or opts.mixture is not None):
        flag = "--per-subject" if opts.per_subject else "--mixture"
        raise UserError(f"{flag} needs --errors per-subject (the likelihood it maximises)")
    if opts.per_subject and opts.mixture is not None:
        raise UserError("--per-subject and --mixture are two analyses; run them one at a time")
    if opts.errors == "per-subject" and (opts.loss is not None or opts.test_fraction):
        what = "--loss" if opts.loss is not None else "--test-fraction"
        raise UserError(f"{what} does not apply to --errors per-subject")
    torch.set_num_threads(opts.threads)
    if opts.model != "cpt" and opts.weighting not in ("tk",):
        raise UserError(f"--weighting {opts.weighting} applies to --model cpt only")
    data = load_data(opts.data, opts.kind, opts.fmt, all_problems=opts.all_problems)
    if opts.all_problems and data.source == "tk92-table3":
        raise UserError("--all-problems applies to Choices13k only")
    if opts.where is not None:
        data = select_where(data, opts.where)
    fixed = (
        dict(opts.fixed)
        if isinstance(opts.fixed, Mapping)
        else parse_assignments(opts.fixed, "--fix")
    )
    ref = fixed.pop("ref", 0.0)
    spec = ModelSpec(
        kind=data.kind,
        model=opts.model,
        weighting=opts.weighting,
        pwl_segments=opts.pwl_segments,
        fixed=fixed,
        ref=ref,
        utility_max=LIKELIHOOD_UTILITY_MAX if opts.errors == "per-subject" else 2.0,
    )
    return data, spec


def _single_fit_files(result, params_path: str, extra_params: dict | None = None):
    from cptmarl.fit.figure import fit_figure
    from cptmarl.fit.profile import params_record
    from cptmarl.fit.report import fit_rows, metrics_record, report_markdown

    record = params_record(result)
    record.update(extra_params or {})
    return {
        "params.json": _json(_plain(record)),
        "fit.csv": _csv(*fit_rows(result)),
        "metrics.json": _json(_plain(metrics_record(result))),
        "identifiability.json": _json(_plain(result.identifiability.to_dict())),
        "report.md": report_markdown(result, params_path).encode(),
        "fit.png": fit_figure(result),
    }


def run_fit(opts: FitOptions, progress: Callable[[str], None] | None = None) -> list[str]:
    """``cptmarl fit``: fit, write the files into ``opts.out``, return the lines to print."""
    from cptmarl.fit import fit
    from cptmarl.fit import population_report as pop
    from cptmarl.fit.likelihood_fit import fit_likelihood
    from cptmarl.fit.report import summary_lines

    data, spec = prepare(opts)
    params_path = str(opts.out / "params.json")
    lines: list[str] = []
    if opts.errors == "none":
        result = fit(
            data,
            spec,
            loss=opts.loss,
            test_fraction=opts.test_fraction,
            seed=opts.seed,
            starts=opts.starts,
            bootstrap=opts.bootstrap,
            progress=progress,
        )
        files = _single_fit_files(result, params_path)
        lines += summary_lines(result)
    elif opts.mixture is not None:
        from cptmarl.fit.mixture import fit_mixture

        mix = fit_mixture(
            data,
            spec,
            opts.mixture,
            restarts=opts.restarts,
            seed=opts.seed,
            bootstrap=opts.bootstrap,
            progress=progress,
        )
        files = _single_fit_files(mix.single, params_path, {"types": pop.types_record(mix)})
        files["types.csv"] = _csv(*pop.types_rows(mix))
        files["mixture.json"] = _json(_plain(pop.mixture_record(mix)))
        files["report.md"] = (
            pop.mixture_markdown(mix) + "\n" + files["report.md"].decode()
        ).encode()
        files["types.png"] = pop.types_figure(mix)
        lines += pop.mixture_lines(mix)
    else:
        result = fit_likelihood(
            data,
            spec,
            seed=opts.seed,
            starts=opts.starts,
            bootstrap=opts.bootstrap,
            progress=progress,
        )
        files = _single_fit_files(result, params_path)
        lines += summary_lines(result)
        m = result.metrics
        lines.append(
            f"  log-likelihood {m['log_likelihood']:.2f}, BIC {m['bic']:.1f}, median sigma "
            + ", ".join(f"{d} {v:.3f}" for d, v in m["sigma_median"].items())
        )
        if opts.per_subject:
            from cptmarl.fit.subjects import fit_subjects

            fits = fit_subjects(
                data, spec, seed=opts.seed, starts=min(opts.starts, 3), progress=progress
            )
            files["subjects.csv"] = _csv(*pop.subjects_rows(fits))
            files["report.md"] += pop.subjects_markdown(fits).encode()
            lines += pop.subjects_summary(fits)
    write_outputs(opts.out, files)
    lines.append(f"written to {opts.out} (profile: agents: [{{fit: {params_path}}}])")
    return lines


def run_recover(
    opts: FitOptions,
    truth: list[str] | Mapping[str, float],
    noise_sd: float | None,
    progress: Callable[[str], None] | None = None,
) -> list[str]:
    """``cptmarl fit recover``: simulate, refit, write ``recovery.*`` into ``opts.out``."""
    from cptmarl.fit import recover
    from cptmarl.fit.figure import recovery_figure
    from cptmarl.fit.report import recovery_markdown

    if opts.errors != "none":
        raise UserError("fit recover simulates the least-squares and choice models only")
    data, spec = prepare(opts)
    if not isinstance(truth, Mapping):
        truth = parse_assignments(truth, "--true")
    rec = recover(
        data,
        spec,
        loss=opts.loss,
        draws=opts.draws or 20,
        truth=truth,
        seed=opts.seed,
        noise_sd=noise_sd,
        starts=opts.starts,
        progress=progress,
    )
    columns = [f"true_{n}" for n in rec.names] + [f"fitted_{n}" for n in rec.names]
    rows = [
        dict(zip(columns, [f"{v:.10g}" for v in t.tolist() + f.tolist()], strict=True))
        for t, f in zip(rec.truth, rec.fitted, strict=True)
    ]
    record = {
        "data": data.source,
        "model": spec.describe(),
        "noise": rec.noise,
        "errors": rec.errors,
        "not_identified": rec.reference.identifiability.not_identified,
        **rec.metrics,
    }
    files = {
        "recovery.md": recovery_markdown(rec).encode(),
        "recovery.json": _json(record),
        "recovery.csv": _csv(columns, rows),
        "recovery.png": recovery_figure(rec),
    }
    write_outputs(opts.out, files)
    lines = []
    for name in rec.names:
        e = rec.errors[name]
        corr = "n/a" if e["corr"] is None else f"{e['corr']:.3f}"
        lines.append(f"  {name:<9} MAE {e['mae']:.4g}  bias {e['bias']:+.4g}  corr {corr}")
    lines.append(f"written to {opts.out}")
    return lines
