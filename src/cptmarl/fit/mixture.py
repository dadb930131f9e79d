"""Finite mixtures of CPT types (``cptmarl fit --errors per-subject --mixture C``).

Bruhin, Fehr-Duda & Epper's (2010) model: each subject ``i`` belongs to one of ``C`` types
with probability ``pi_c``; type ``c`` has its own CPT parameters ``theta_c``; the subject's
error scales ``sigma_{i,d}`` (one per domain, the sd of a CE being ``sigma_{i,d} * (z_max -
z_min)``, as in [`likelihood`][cptmarl.fit.likelihood]) are the same whatever the type. The
likelihood of subject ``i`` is ``sum_c pi_c prod_r N(ce_r; CE(theta_c; lottery_r),
(sigma_{i,d(r)} range_r)^2)``.

**Estimation: EM.** The E-step gives each subject's posterior type probabilities ``tau_ic``.
The M-step sets ``pi_c = mean_i tau_ic``, each ``sigma_{i,d}^2`` to the posterior-weighted
mean of ``((ce - CE_c) / range)^2``, and moves each type's ``theta_c`` by Levenberg-Marquardt
steps on its weighted least squares (weights ``tau_ic / (sigma^2 range^2)``): a few steps per
EM iteration (a generalised EM: every iteration raises the likelihood, none needs a full inner
optimisation). EM stops when the log-likelihood rises by less than ``tol`` (relative) in an
iteration. Bruhin et al. follow EM with direct maximisation of the likelihood; here EM runs to
that tolerance instead (no direct step), so the reported optimum is EM's.

The likelihood is multimodal, so ``restarts`` random starts run at once (each type's
parameters drawn around the single-type fit); the best is kept, and the report says how many
restarts reached it. Types are numbered by share, largest first. Criteria for choosing ``C``:
``BIC = -2 LL + p log N`` (``N`` CEs; ``p`` counts every type's parameters, the ``C - 1``
free shares and the sigmas), ``ICL = BIC + 2 EN`` and ``NEC = EN / (LL_C - LL_1)`` with the
entropy ``EN = -sum_ic tau_ic log tau_ic`` of the classification (Biernacki et al. 2000; Celeux
and Soromenho 1996; NEC < 1 favours ``C`` types over one).

Confidence intervals come from a bootstrap over subjects: each resample's EM starts at the
optimum (so types keep their numbers), and the percentile intervals of the refitted shares and
parameters are reported.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import torch

from cptmarl.errors import UserError
from cptmarl.fit.data import FitData
from cptmarl.fit.fitting import FitResult
from cptmarl.fit.likelihood import (
    HALF_LOG_2PI,
    SIGMA_FLOOR,
    Design,
    ErrorGroups,
    WeightedCE,
    error_groups,
)
from cptmarl.fit.likelihood_fit import check_likelihood_spec, fit_likelihood, subject_counts
from cptmarl.fit.models import DEFAULTS, ModelSpec
from cptmarl.fit.objective import chunks, minimize

F64 = torch.float64
#: Levenberg-Marquardt steps per M-step (a generalised EM).
M_STEPS = 2
#: Levenberg-Marquardt steps of the first M-step, on a random partition of the subjects.
INITIAL_M_STEPS = 10
#: Restarts whose log-likelihood is within this of the best (log-likelihood units) count as
#: reaching it.
SAME_OPTIMUM = 0.1
#: Smallest type share (a type that empties keeps this, so its log stays finite).
MIN_SHARE = 1e-8


@dataclass
class MixtureResult:
    """A fitted mixture ([`fit_mixture`][cptmarl.fit.mixture.fit_mixture]).

    Attributes:
        spec: the model each type follows; ``names`` its fitted parameters.
        shares: ``[C]`` type shares ``pi_c`` (largest first).
        types: ``C`` dicts of every parameter's value (fitted or held), by name.
        params: ``C`` validated [`CPTParams`][cptmarl.cpt.CPTParams], one per type.
        posterior: ``[S, C]`` each subject's posterior type probabilities.
        sigma: ``[S, 2]`` each subject's error scales (gains, losses; NaN without rows).
        labels: the ``S`` subject labels.
        log_likelihood, bic, icl, nec, entropy: the criteria (module docstring).
        restarts, restarts_at_best: how many restarts ran, how many reached the best.
        restart_log_likelihoods: each restart's final log-likelihood.
        ci95: name -> ``C`` intervals ``[lo, hi]`` (``"share"`` too), from the bootstrap.
        single: the one-type fit (the starting point and ``NEC``'s ``LL_1``).
        metrics: wall times, iterations, sizes.
    """

    spec: ModelSpec
    names: list[str]
    shares: torch.Tensor
    types: list[dict[str, float]]
    params: list
    posterior: torch.Tensor
    sigma: torch.Tensor
    labels: list[str]
    log_likelihood: float
    bic: float
    icl: float
    nec: float | None
    entropy: float
    restarts: int
    restarts_at_best: int
    restart_log_likelihoods: list[float]
    single: FitResult
    data: FitData
    metrics: dict = field(default_factory=dict)
    ci95: dict[str, list[list[float]]] = field(default_factory=dict)
    bootstrap: dict[str, torch.Tensor] = field(default_factory=dict, repr=False)


@dataclass
class _State:
    """EM state of ``K`` runs (restarts or resamples) of ``C`` types at once."""

    z: torch.Tensor  # [K * C, k], run-major
    log_share: torch.Tensor  # [K, C]
    var: torch.Tensor  # [K, G] sigma^2 per group
    weight: torch.Tensor  # [K, S] subject multiplicities (1, or bootstrap counts)


class _EM:
    """The EM of the module docstring for one data set, batched over runs."""

    def __init__(self, spec, data, groups: ErrorGroups, held, n_types: int):
        self.spec, self.data, self.groups, self.held, self.c = spec, data, groups, held, n_types
        self.log_scale = groups.scale.log()
        self.design = Design.of(data)

    def row_terms(self, st: _State) -> tuple[torch.Tensor, torch.Tensor]:
        """``(loglik per subject and type [K, S, C], resid^2/range^2 per row [K, C, N])``."""
        k_runs = st.log_share.shape[0]
        pred = self.design.predict(self.spec, self.spec.natural(st.z, self.held))
        r2 = (((pred - self.data.observed) / self.groups.scale) ** 2).reshape(k_runs, self.c, -1)
        var_rows = st.var[:, self.groups.group].unsqueeze(1)  # [K, 1, N]
        ll_rows = -0.5 * r2 / var_rows - 0.5 * var_rows.log() - self.log_scale - HALF_LOG_2PI
        per_subject = torch.zeros(k_runs, self.c, self.groups.n_subjects, dtype=F64)
        per_subject.index_add_(2, self.groups.subject, ll_rows)
        return per_subject.transpose(1, 2), r2

    def e_step(self, st: _State):
        """``(posterior [K, S, C], log-likelihood [K], resid^2 [K, C, N])``."""
        ll_sc, r2 = self.row_terms(st)
        joint = ll_sc + st.log_share.unsqueeze(1)
        norm = torch.logsumexp(joint, dim=2, keepdim=True)
        tau = (joint - norm).exp()
        loglik = (norm.squeeze(2) * st.weight).sum(1)
        return tau, loglik, r2

    def m_step(self, st: _State, tau: torch.Tensor, r2: torch.Tensor, steps: int) -> None:
        k_runs = tau.shape[0]
        wt = tau * st.weight.unsqueeze(2)  # [K, S, C]
        share = wt.sum(1) / st.weight.sum(1, keepdim=True)
        st.log_share = share.clamp_min(MIN_SHARE).log()
        # sigma^2 per group: posterior-weighted mean of the types' squared scaled residuals
        tau_rows = tau[:, self.groups.subject, :].transpose(1, 2)  # [K, C, N]
        ss = torch.zeros(k_runs, self.groups.n_groups, dtype=F64)
        ss.index_add_(1, self.groups.group, (tau_rows * r2).sum(1))
        n = self.groups.rows_per_group()
        st.var = torch.where(n > 0, ss / n.clamp_min(1), torch.ones_like(ss))
        st.var = st.var.clamp_min(SIGMA_FLOOR**2)
        w_rows = wt[:, self.groups.subject, :].transpose(1, 2)  # [K, C, N]
        w_rows = w_rows / (st.var[:, self.groups.group].unsqueeze(1) * self.groups.scale**2)
        w_rows = w_rows.reshape(k_runs * self.c, -1)
        w_rows = w_rows / w_rows.sum(1, keepdim=True).clamp_min(1e-300)
        problem = WeightedCE(self.spec, self.design, self.data.observed, self.held, w_rows)
        st.z, _, _, _ = minimize(problem, st.z, steps, tol=1e-14)

    def run(self, st: _State, max_iter: int, tol: float):
        """EM to convergence; returns ``(posterior, log-likelihood [K], iterations)``."""
        previous = None
        iterations = 0
        for iterations in range(1, max_iter + 1):  # noqa: B007 (reported)
            tau, loglik, r2 = self.e_step(st)
            if previous is not None:
                gain = (loglik - previous).abs() / (1.0 + loglik.abs())
                if bool((gain < tol).all()):
                    break
            previous = loglik
            self.m_step(st, tau, r2, M_STEPS)
        tau, loglik, _ = self.e_step(st)
        return tau, loglik, iterations


def fit_mixture(
    data: FitData,
    spec: ModelSpec,
    n_types: int,
    *,
    restarts: int = 10,
    seed: int = 0,
    bootstrap: int = 0,
    max_iter: int = 500,
    tol: float = 1e-9,
    spread: float = 1.0,
    progress: Callable[[str], None] | None = None,
) -> MixtureResult:
    """Fit a ``n_types``-type mixture by EM from ``restarts`` random starts.

    Args:
        data: CE rows with subject ids.
        spec: each type's model (a parametric weighting; ``alpha``/``beta`` up to
            ``spec.utility_max``).
        n_types: ``C`` >= 1, at most the number of subjects.
        restarts: random starts; each type's parameters start at the single-type fit plus
            Gaussian noise of sd ``spread`` on the optimiser's unconstrained scale.
        seed: seeds the starts and the bootstrap.
        bootstrap: resamples of subjects for the 95% CIs (0: none).
        max_iter, tol: EM iterations at most, and the relative rise of the log-likelihood
            below which EM stops.

    Raises:
        UserError: ``C`` < 1 or larger than the number of subjects, ``restarts`` < 1, or any
            problem [`error_groups`][cptmarl.fit.likelihood.error_groups] finds.
    """
    check_likelihood_spec(spec)
    groups = error_groups(data, float(spec.ref))
    if isinstance(n_types, bool) or not isinstance(n_types, int) or n_types < 1:
        raise UserError(f"--mixture must be a whole number >= 1, got {n_types!r}")
    if n_types > groups.n_subjects:
        raise UserError(
            f"--mixture {n_types}: more types than subjects ({groups.n_subjects} in {data.source})"
        )
    if isinstance(restarts, bool) or not isinstance(restarts, int) or restarts < 1:
        raise UserError(f"--restarts must be a whole number >= 1, got {restarts!r}")
    say = progress or (lambda _msg: None)
    t0 = time.perf_counter()
    say("fitting one type first (the restarts start around it)")
    single = fit_likelihood(data, spec, seed=seed, starts=2)
    held = {k: DEFAULTS[k] for k in single.identifiability.not_identified}
    names = list(spec.free_names(held))
    z_single = spec.to_z({k: v for k, v in single.natural.items() if k != "sigma"}, held)
    sigma_single = single.natural["sigma"].nan_to_num(1.0)
    gen = torch.Generator().manual_seed(int(seed) + 2_147_483)
    k_runs, c = restarts, n_types
    noise = torch.randn(k_runs * c, z_single.shape[1], generator=gen, dtype=F64) * spread
    state = _State(
        z=z_single.expand(k_runs * c, -1) + noise,
        log_share=torch.full((k_runs, c), -math.log(c), dtype=F64),
        var=(sigma_single**2).expand(k_runs, -1).clone(),
        weight=torch.ones(k_runs, groups.n_subjects, dtype=F64),
    )
    em = _EM(spec, data, groups, held, c)
    # each restart starts from a random soft partition of the subjects: an M-step on it
    # gives each type the parameters that fit its share of the subjects
    uniform = torch.rand(k_runs, groups.n_subjects, c, generator=gen, dtype=F64)
    tau0 = -torch.log(uniform)  # normalised: Dirichlet(1, ..., 1) draws
    tau0 = tau0 / tau0.sum(2, keepdim=True)
    _, _, r2 = em.e_step(state)
    em.m_step(state, tau0, r2, INITIAL_M_STEPS)
    say(f"EM: {restarts} restarts of {c} types on {len(data)} CEs of {groups.n_subjects} subjects")
    tau, loglik, iterations = em.run(state, max_iter, tol)
    best = int(loglik.argmax())
    best_ll = float(loglik[best])
    at_best = int((loglik >= best_ll - SAME_OPTIMUM).sum())
    order = torch.argsort(state.log_share[best], descending=True)
    z_best = state.z.reshape(k_runs, c, -1)[best][order]
    shares = state.log_share[best][order].exp()
    posterior = tau[best][:, order]
    var_best = state.var[best]
    n_rows = groups.rows_per_group()[0]
    sigma = torch.where(n_rows > 0, var_best.sqrt(), torch.nan).reshape(-1, 2)
    nat = {k: v.detach() for k, v in spec.natural(z_best, held).items()}
    types = [{n: float(nat[n][j]) for n in spec.scalar_names} for j in range(c)]
    params = [spec.result_params(nat, j) for j in range(c)]
    entropy = float(-(posterior * posterior.clamp_min(1e-300).log()).sum())
    n_params = c * len(names) + (c - 1) + int((n_rows > 0).sum())
    bic = -2.0 * best_ll + n_params * math.log(len(data))
    ll_single = single.metrics["log_likelihood"]
    nec = entropy / (best_ll - ll_single) if c > 1 and best_ll > ll_single else None
    result = MixtureResult(
        spec=spec,
        names=names,
        shares=shares,
        types=types,
        params=params,
        posterior=posterior,
        sigma=sigma,
        labels=groups.labels,
        log_likelihood=best_ll,
        bic=bic,
        icl=bic + 2.0 * entropy,
        nec=nec,
        entropy=entropy,
        restarts=restarts,
        restarts_at_best=at_best,
        restart_log_likelihoods=loglik.tolist(),
        single=single,
        data=data,
        metrics={
            "wall_s": time.perf_counter() - t0,
            "em_iterations": iterations,
            "n_parameters": n_params,
            "n_ces": len(data),
            "n_subjects": groups.n_subjects,
            "types": c,
            "m_steps": M_STEPS,
            "tol": tol,
            "seed": seed,
        },
    )
    if bootstrap:
        say(f"bootstrap: EM on {bootstrap} resamples of the subjects, from the optimum")
        t1 = time.perf_counter()
        _bootstrap(result, em, z_best, shares, var_best, bootstrap, seed, max_iter, tol)
        result.metrics["bootstrap"] = bootstrap
        result.metrics["bootstrap_wall_s"] = time.perf_counter() - t1
    return result


def _bootstrap(result, em: _EM, z_best, shares, var_best, n: int, seed, max_iter, tol) -> None:
    """Percentile CIs of shares and type parameters from ``n`` resamples of the subjects."""
    spec, held, c = em.spec, em.held, em.c
    gen = torch.Generator().manual_seed(int(seed) + 104729)
    draws_share, draws_params = [], []
    for part in chunks(n, 10):
        size = part.stop - part.start
        st = _State(
            z=z_best.repeat(size, 1),
            log_share=shares.log().expand(size, -1).clone(),
            var=var_best.expand(size, -1).clone(),
            weight=subject_counts(em.groups, size, gen),
        )
        em.run(st, max_iter, tol)
        draws_share.append(st.log_share.exp())
        nat = spec.natural(st.z, held)
        flat = spec.flat(nat, tuple(result.names)).reshape(size, c, -1)
        draws_params.append(flat.detach())
    share = torch.cat(draws_share)  # [B, C]
    flat = torch.cat(draws_params)  # [B, C, k]
    result.bootstrap = {"share": share, "params": flat}
    lo, hi = torch.quantile(share, 0.025, dim=0), torch.quantile(share, 0.975, dim=0)
    result.ci95["share"] = [[float(a), float(b)] for a, b in zip(lo, hi, strict=True)]
    lo, hi = torch.quantile(flat, 0.025, dim=0), torch.quantile(flat, 0.975, dim=0)
    for j, name in enumerate(result.names):
        result.ci95[name] = [[float(lo[t, j]), float(hi[t, j])] for t in range(c)]
