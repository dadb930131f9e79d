"""One parameter set for everyone, by the likelihood of [`likelihood`][cptmarl.fit.likelihood]
(``cptmarl fit --kind ce --errors per-subject``), with standard errors by a bootstrap over
subjects."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import torch

from cptmarl.errors import UserError
from cptmarl.fit.data import FitData
from cptmarl.fit.fitting import TRADEOFF_CORRELATION, FitResult, _count_at_best, _mse
from cptmarl.fit.identify import Identifiability, at_bound, correlation, jacobian, structural_check
from cptmarl.fit.likelihood import (
    DOMAINS,
    ErrorGroups,
    ProfiledCE,
    error_groups,
    information,
    profile_nll,
)
from cptmarl.fit.models import DEFAULTS, ModelSpec, predict
from cptmarl.fit.objective import BOOTSTRAP_TOL, chunks, minimize, random_starts

F64 = torch.float64
#: The name of this likelihood in reports and ``metrics.json``.
LOSS_NAME = "normal, sd sigma_{subject,domain} * (z_max - z_min) (profiled)"


def subject_counts(groups: ErrorGroups, size: int, gen: torch.Generator) -> torch.Tensor:
    """``[size, S]``: how often each subject is drawn in ``size`` resamples of the ``S``
    subjects with replacement."""
    s = groups.n_subjects
    picks = torch.randint(s, (size, s), generator=gen)
    out = torch.zeros(size, s, dtype=F64)
    return out.scatter_add_(1, picks, torch.ones_like(picks, dtype=F64))


def check_likelihood_spec(spec: ModelSpec) -> None:
    """The per-subject error model fits CPT with a parametric weighting."""
    if spec.is_pwl:
        raise UserError("--errors per-subject takes --weighting tk, prelec, llo or prelec2")


def fit_likelihood(
    data: FitData,
    spec: ModelSpec,
    *,
    seed: int = 0,
    starts: int = 4,
    bootstrap: int = 0,
    max_iter: int = 200,
    chunk: int = 8,
    progress: Callable[[str], None] | None = None,
) -> FitResult:
    """Fit one CPT parameter set to CEs with per-subject, per-domain error scales.

    Args:
        data: CE rows with subject ids.
        spec: the model; its ``gamma``/``delta`` and elevations are the weighting's per
            domain, ``alpha``/``beta`` the utility's (bounded by ``spec.utility_max``).
        seed, starts: the optimiser's starts (the first at linear utility and weighting).
        bootstrap: resamples of subjects (with replacement) for the 95% percentile CIs.
        max_iter, chunk: Levenberg-Marquardt steps per batch, resamples per batch.

    Returns:
        A [`FitResult`][cptmarl.fit.fitting.FitResult] whose ``metrics`` add
        ``log_likelihood``, ``n_parameters`` (CPT parameters plus one sigma per subject and
        domain with data), ``bic`` and ``sigma_median``; ``natural["sigma"]`` holds the
        ``[2 S]`` sigmas (subject ``i``'s gains at ``2 i``, losses at ``2 i + 1``).
    """
    check_likelihood_spec(spec)
    groups = error_groups(data, float(spec.ref))
    say = progress or (lambda _msg: None)
    t0 = time.perf_counter()
    not_identified = structural_check(spec, data)
    held = {k: DEFAULTS[k] for k in not_identified}
    names = list(spec.free_names(held))
    ones = torch.ones(1, len(data), dtype=F64)
    problem = ProfiledCE(spec, data, groups, held, ones)
    z0 = random_starts(spec, data, held, starts, seed)
    say(
        f"fitting {len(names)} parameters and {groups.n_groups} sigmas (profiled) to "
        f"{len(data)} CEs of {groups.n_subjects} subjects from {starts} starts"
    )
    z, values, grad_max, iterations = minimize(problem, z0, max_iter)
    best = int(values.argmin())
    z_best = z[best : best + 1]
    result = likelihood_result(spec, data, groups, held, not_identified, z_best)
    m = result.metrics
    m.update(
        wall_s=time.perf_counter() - t0,
        train_loss=float(values[best]),
        starts=starts,
        start_losses=values.tolist(),
        starts_at_best=_count_at_best(values.tolist()),
        max_abs_gradient=float(grad_max[best]),
        iterations=iterations,
        seed=seed,
    )
    if bootstrap and names:
        say(f"bootstrap: refitting {bootstrap} resamples of the {groups.n_subjects} subjects")
        t1 = time.perf_counter()
        gen = torch.Generator().manual_seed(int(seed) + 104729)
        draws = []
        for part in chunks(bootstrap, chunk):
            counts = subject_counts(groups, part.stop - part.start, gen)[:, groups.subject]
            sub = ProfiledCE(spec, data, groups, held, counts)
            zb, _, _, _ = minimize(
                sub, z_best.expand(len(counts), -1).clone(), max_iter, BOOTSTRAP_TOL
            )
            draws.append(spec.flat(spec.natural(zb, held), tuple(names)).detach())
        result.bootstrap = torch.cat(draws)
        lo = torch.quantile(result.bootstrap, 0.025, dim=0).tolist()
        hi = torch.quantile(result.bootstrap, 0.975, dim=0).tolist()
        result.ci95 = {n: [a, b] for n, a, b in zip(names, lo, hi, strict=True)}
        m.update(bootstrap=bootstrap, bootstrap_wall_s=time.perf_counter() - t1)
        m["bootstrap_unit"] = "subject"
        result.identifiability.standard_errors = {
            n: float(v) for n, v in zip(names, result.bootstrap.std(0).tolist(), strict=True)
        }
        if len(result.bootstrap) > 2:
            result.identifiability.correlations["bootstrap"] = (
                (torch.corrcoef(result.bootstrap.T).reshape(len(names), len(names)))
                .nan_to_num(0.0)
                .tolist()
            )
    _tradeoffs(result.identifiability)
    return result


def likelihood_result(
    spec: ModelSpec,
    data: FitData,
    groups: ErrorGroups,
    held: dict[str, float],
    not_identified: dict[str, str],
    z_best: torch.Tensor,
) -> FitResult:
    """The [`FitResult`][cptmarl.fit.fitting.FitResult] of parameters ``z_best`` ``[1, k]``:
    estimates, sigmas, log-likelihood, BIC and asymptotic (profile-information) SEs."""
    names = list(spec.free_names(held))
    nat = {k: v.detach() for k, v in spec.natural(z_best, held).items()}
    with torch.no_grad():
        predicted = predict(spec, nat, data)[0]
    nll, var = profile_nll(
        predicted.unsqueeze(0), data.observed, groups, torch.ones(1, len(data), dtype=F64)
    )
    var = var[0]
    has_rows = groups.rows_per_group()[0] > 0
    sigma = var.sqrt()
    flat = spec.flat(nat, tuple(names))[0] if names else torch.zeros(0, dtype=F64)
    estimates = {n: float(nat[n][0]) for n in spec.scalar_names}
    ll = -float(nll[0])
    n_params = len(names) + int(has_rows.sum())
    if names:
        jac = jacobian(spec, nat, tuple(names), data)
        info = information(jac, var[groups.group], groups.scale)
        cov = torch.linalg.pinv(info)
        scaled = jac * flat.abs().clamp_min(1e-12)
        sv = torch.linalg.svdvals(scaled)
        cond = float(sv.max() / sv.min()) if float(sv.min()) > 0 else math.inf
    else:
        cov, cond = torch.zeros(0, 0, dtype=F64), 1.0
    ident = Identifiability(
        not_identified=not_identified,
        at_bound=at_bound(spec, names, flat, nat),
        names=names,
        standard_errors={n: float(cov[j, j].clamp_min(0).sqrt()) for j, n in enumerate(names)},
        correlations={"asymptotic": correlation(cov).tolist()},
        tradeoffs=[],
        condition_number=cond,
    )
    mse = _mse(predicted, data.observed)
    sigma_median = {
        d: float(sigma[(torch.arange(groups.n_groups) % 2 == j) & has_rows].median())
        for j, d in enumerate(DOMAINS)
        if bool(((torch.arange(groups.n_groups) % 2 == j) & has_rows).any())
    }
    metrics = {
        "train_mse": mse,
        "test_mse": None,
        "n_train": len(data),
        "n_test": 0,
        "wall_s": 0.0,
        "kind": "ce",
        "model": spec.model,
        "weighting": spec.cpt_weighting,
        "loss": LOSS_NAME,
        "errors": "per-subject",
        "train_rmse": math.sqrt(mse),
        "log_likelihood": ll,
        "n_parameters": n_params,
        "n_subjects": groups.n_subjects,
        "bic": -2.0 * ll + n_params * math.log(len(data)),
        "sigma_median": sigma_median,
        "test_fraction": 0.0,
        "n_problems_train": int(data.problem.unique().numel()),
        "n_problems_test": 0,
    }
    empty = torch.zeros(0, dtype=torch.long)
    return FitResult(
        spec=spec,
        loss=LOSS_NAME,
        data=data,
        train_index=torch.arange(len(data)),
        test_index=empty,
        names=names,
        estimates=estimates,
        params=spec.result_params(nat),
        phi=None,
        predicted=predicted,
        metrics=metrics,
        identifiability=ident,
        natural={**nat, "sigma": torch.where(has_rows, sigma, torch.nan)},
    )


def _tradeoffs(ident: Identifiability) -> None:
    key = "bootstrap" if "bootstrap" in ident.correlations else "asymptotic"
    matrix, names = ident.correlations[key], ident.names
    ident.tradeoffs = [
        [names[i], names[j], matrix[i][j]]
        for i in range(len(names))
        for j in range(i + 1, len(names))
        if abs(matrix[i][j]) >= TRADEOFF_CORRELATION
    ]
