"""Fitting CPT to data: the least-squares and binomial fits, bootstrap CIs.

The minimiser and losses are in [`objective`][cptmarl.fit.objective], identifiability in
[`identify`][cptmarl.fit.identify], recovery in [`recovery`][cptmarl.fit.recovery]; the
likelihood of CEs with per-subject errors, per-subject fits and mixtures in
[`likelihood`][cptmarl.fit.likelihood], [`subjects`][cptmarl.fit.subjects] and
[`mixture`][cptmarl.fit.mixture].
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import torch

from cptmarl.cpt import CPTParams
from cptmarl.errors import UserError
from cptmarl.fit.data import FitData, split_by_problem
from cptmarl.fit.identify import (
    Identifiability,
    asymptotic,
    at_bound,
    correlation,
    jacobian,
    structural_check,
)
from cptmarl.fit.models import DEFAULTS, ModelSpec, observable, predict
from cptmarl.fit.objective import (
    BOOTSTRAP_TOL,
    Problem,
    check_loss,
    chunks,
    minimize,
    random_starts,
    row_weights,
)

__all__ = ["FitResult", "Identifiability", "fit", "jacobian", "structural_check"]

F64 = torch.float64
#: |correlation| of two estimates from which the report calls them a trade-off.
TRADEOFF_CORRELATION = 0.9


@dataclass
class FitResult:
    """A fit ([`fit`][cptmarl.fit.fitting.fit]).

    Attributes:
        spec, loss: what was fitted, and with which loss.
        data: all rows; ``train_index``/``test_index`` the split (long tensors).
        names: the fitted parameters (natural, in order).
        estimates: every parameter's value (fitted, fixed or held), by name; pwl knots by name.
        params: the fitted CPT parameters (a validated, plain [`CPTParams`][cptmarl.cpt.CPTParams]).
        phi: the choice rule's sensitivity (choice data), else None.
        predicted: ``[N]`` the prediction of every row: CE (money) or P(B).
        metrics: ``train_mse``, ``test_mse`` (None without a test set), ``n_train``,
            ``n_test``, ``train_loss``, ``wall_s`` (the fit without the bootstrap), ...
        identifiability: ``Identifiability``.
        bootstrap: ``[B, k]`` refitted parameters of the resamples (empty without bootstrap).
        ci95: name -> ``[lo, hi]``, the percentile interval of the bootstrap.
    """

    spec: ModelSpec
    loss: str
    data: FitData
    train_index: torch.Tensor
    test_index: torch.Tensor
    names: list[str]
    estimates: dict[str, float]
    params: CPTParams
    phi: float | None
    predicted: torch.Tensor
    metrics: dict
    identifiability: Identifiability
    natural: dict[str, torch.Tensor] = field(repr=False, default_factory=dict)
    bootstrap: torch.Tensor = field(repr=False, default_factory=lambda: torch.zeros(0, 0))
    ci95: dict[str, list[float]] = field(default_factory=dict)


def _count_at_best(losses: list[float]) -> int:
    """How many starts ended at the best loss (within 1e-7 relative): a check that the
    optimum is not one start's luck."""
    best = min(losses)
    return sum(v <= best + 1e-7 * (1.0 + abs(best)) for v in losses)


def _mse(pred: torch.Tensor, obs: torch.Tensor) -> float | None:
    return float(((pred - obs) ** 2).mean()) if pred.numel() else None


def fit(
    data: FitData,
    spec: ModelSpec,
    *,
    loss: str | None = None,
    test_fraction: float = 0.0,
    seed: int = 0,
    starts: int = 4,
    bootstrap: int = 0,
    max_iter: int = 200,
    chunk: int = 8,
    progress: Callable[[str], None] | None = None,
) -> FitResult:
    """Fit ``spec`` to ``data``.

    Args:
        data: the rows (``cptmarl.fit.data``).
        spec: the model ([`ModelSpec`][cptmarl.fit.models.ModelSpec]).
        loss: see the module docstring (default: ``sse`` for CEs, ``binomial`` for choices).
        test_fraction, seed: hold out this share of the problems (whole problems), drawn with
            ``seed`` ([`split_by_problem`][cptmarl.fit.data.split_by_problem]); the fit sees the
            rest.
        starts: optimiser starts (the first at linear utility and weighting, the others around
            it); the best is kept.
        bootstrap: number of resamples for the 95% percentile CIs: rows drawn with replacement
            (subjects, when the data names them), each refitted from the fit's optimum.
        max_iter: Levenberg-Marquardt steps per batch.
        chunk: parameter sets per batch (bounds the memory of bootstrap batches).
        progress: called with a short message between stages (the CLI prints them).

    Returns:
        [`FitResult`][cptmarl.fit.fitting.FitResult]. Parameters the data cannot identify
        (``structural_check``)
        are held at TK92's medians and named in ``identifiability.not_identified``.
    """
    loss = check_loss(data.kind, loss)
    if data.kind != spec.kind:
        raise UserError(f"the model is for {spec.kind} data, the data is {data.kind}")
    if not (isinstance(starts, int) and starts >= 1):
        raise UserError(f"--starts must be a whole number >= 1, got {starts!r}")
    if not (isinstance(bootstrap, int) and bootstrap >= 0):
        raise UserError(f"--bootstrap must be a whole number >= 0, got {bootstrap!r}")
    say = progress or (lambda _msg: None)
    t0 = time.perf_counter()
    train_index, test_index = split_by_problem(data, test_fraction, seed)
    train = data.subset(train_index)
    not_identified = structural_check(spec, train)
    held = {k: DEFAULTS[k] for k in not_identified}
    names = list(spec.free_names(held))
    problem = Problem(
        spec, loss, train, train.observed.unsqueeze(0), row_weights(loss, train, None), held
    )
    z0 = random_starts(spec, train, held, starts, seed)
    say(f"fitting {len(names)} parameters to {len(train)} rows from {starts} starts")
    z, values, grad_max, evals = minimize(problem, z0, max_iter)
    best = int(values.argmin())
    z_best = z[best : best + 1]
    nat = {k: v.detach() for k, v in spec.natural(z_best, held).items()}
    with torch.no_grad():
        predicted = observable(data.kind, predict(spec, nat, data)[0])
    wall = time.perf_counter() - t0
    flat = spec.flat(nat, tuple(names))[0] if names else torch.zeros(0, dtype=F64)
    estimates = {n: float(nat[n][0]) for n in spec.scalar_names}
    estimates.update({n: float(v) for n, v in zip(names, flat.tolist(), strict=True)})
    start_losses = values.tolist()
    metrics = {
        "train_mse": _mse(predicted[train_index], data.observed[train_index]),
        "test_mse": _mse(predicted[test_index], data.observed[test_index]),
        "n_train": int(len(train_index)),
        "n_test": int(len(test_index)),
        "wall_s": wall,
        "kind": data.kind,
        "model": spec.model,
        "weighting": spec.cpt_weighting,
        "loss": loss,
        "train_loss": float(values[best]),
        "starts": starts,
        "start_losses": start_losses,
        "starts_at_best": _count_at_best(start_losses),
        "max_abs_gradient": float(grad_max[best]),
        "iterations": evals,
        "test_fraction": test_fraction,
        "seed": seed,
        "n_problems_train": int(train.problem.unique().numel()),
        "n_problems_test": int(data.problem[test_index].unique().numel()),
    }
    if data.kind == "ce":
        metrics["train_rmse"] = math.sqrt(metrics["train_mse"])
        if metrics["test_mse"] is not None:
            metrics["test_rmse"] = math.sqrt(metrics["test_mse"])
    cov, cond = (
        asymptotic(spec, loss, nat, names, train, len(names))
        if names
        else (torch.zeros(0, 0, dtype=F64), 1.0)
    )
    corr = correlation(cov)
    ident = Identifiability(
        not_identified=not_identified,
        at_bound=at_bound(spec, names, flat, nat),
        names=names,
        standard_errors={n: float(cov[j, j].clamp_min(0).sqrt()) for j, n in enumerate(names)},
        correlations={"asymptotic": corr.tolist()},
        tradeoffs=[],
        condition_number=cond,
    )
    result = FitResult(
        spec=spec,
        loss=loss,
        data=data,
        train_index=train_index,
        test_index=test_index,
        names=names,
        estimates=estimates,
        params=spec.result_params(nat),
        phi=float(nat["phi"][0]) if data.kind == "choice" else None,
        predicted=predicted,
        metrics=metrics,
        identifiability=ident,
        natural=nat,
    )
    if bootstrap and names:
        say(f"bootstrap: refitting {bootstrap} resamples")
        t1 = time.perf_counter()
        draws = _bootstrap(problem, z_best, bootstrap, seed, max_iter, chunk)
        metrics["bootstrap"] = bootstrap
        metrics["bootstrap_wall_s"] = time.perf_counter() - t1
        metrics["bootstrap_unit"] = "subject" if train.subject is not None else "row"
        result.bootstrap = draws
        lo = torch.quantile(draws, 0.025, dim=0).tolist()
        hi = torch.quantile(draws, 0.975, dim=0).tolist()
        result.ci95 = {n: [a, b] for n, a, b in zip(names, lo, hi, strict=True)}
        if draws.shape[0] > 2:
            ident.correlations["bootstrap"] = (
                torch.corrcoef(draws.T).reshape(len(names), len(names)).nan_to_num(0.0).tolist()
            )
    key = "bootstrap" if "bootstrap" in ident.correlations else "asymptotic"
    matrix = ident.correlations[key]
    ident.tradeoffs = [
        [names[i], names[j], matrix[i][j]]
        for i in range(len(names))
        for j in range(i + 1, len(names))
        if abs(matrix[i][j]) >= TRADEOFF_CORRELATION
    ]
    return result


def _bootstrap(problem: Problem, z_best, n: int, seed: int, max_iter: int, chunk: int):
    """``[n, k]`` natural parameters refitted on ``n`` resamples (warm-started at the fit)."""
    data = problem.data
    gen = torch.Generator().manual_seed(int(seed) + 104729)
    rows = len(data)
    out = []
    for part in chunks(n, chunk):
        size = part.stop - part.start
        if data.subject is not None:
            n_subjects = int(data.subject.max()) + 1
            picks = torch.randint(n_subjects, (size, n_subjects), generator=gen)
            per_subject = torch.zeros(size, n_subjects, dtype=F64)
            per_subject.scatter_add_(1, picks, torch.ones_like(picks, dtype=F64))
            counts = per_subject[:, data.subject]
        else:
            picks = torch.randint(rows, (size, rows), generator=gen)
            counts = torch.zeros(size, rows, dtype=F64)
            counts.scatter_add_(1, picks, torch.ones_like(picks, dtype=F64))
        sub = Problem(
            problem.spec,
            problem.loss,
            data,
            problem.observed,
            row_weights(problem.loss, data, counts),
            problem.held,
        )
        # resamples need a few digits only: a looser stop than the fit's
        z, _, _, _ = minimize(sub, z_best.expand(size, -1).clone(), max_iter, BOOTSTRAP_TOL)
        nat = problem.spec.natural(z, problem.held)
        out.append(problem.spec.flat(nat, tuple(problem.spec.free_names(problem.held))).detach())
    return torch.cat(out, dim=0)
