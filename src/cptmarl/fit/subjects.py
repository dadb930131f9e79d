"""One CPT parameter set per subject (``cptmarl fit --errors per-subject --per-subject``).

Each subject's parameters maximise the likelihood of [`likelihood`][cptmarl.fit.likelihood]
on that subject's rows alone (their sigmas profiled, one per domain). All subjects are fitted
at once: every row carries its subject's parameters, one backward pass gives every row's
Jacobian, and each subject takes its own Levenberg-Marquardt steps
([`minimize`][cptmarl.fit.objective.minimize], one set per subject).

Intervals are Wald intervals, ``estimate +- 1.96 se`` from the subject's Fisher information
(``sum_r J_r J_r^T / (sigma^2 range_r^2)`` at the optimum; a subject's 40-50 CEs make a
bootstrap of its rows noisy). A subject is flagged, not dropped, when the data do not pin its
parameters down: a domain without rows, an information matrix that is singular or has a
condition number above ``MAX_CONDITION``, a parameter at
a bound, or an interval wider than the parameter's whole range.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import torch

from cptmarl.errors import UserError
from cptmarl.fit.data import FitData, Lotteries
from cptmarl.fit.identify import structural_check
from cptmarl.fit.likelihood import (
    DOMAINS,
    HALF_LOG_2PI,
    SIGMA_FLOOR,
    ErrorGroups,
    error_groups,
)
from cptmarl.fit.likelihood_fit import check_likelihood_spec
from cptmarl.fit.models import DEFAULTS, ModelSpec, bounds, predict
from cptmarl.fit.objective import minimize, random_starts

F64 = torch.float64
#: A subject whose scaled information matrix has a larger condition number is flagged.
MAX_CONDITION = 1e8
Z95 = 1.959963984540054


@dataclass
class SubjectFits:
    """Per-subject fits ([`fit_subjects`][cptmarl.fit.subjects.fit_subjects]).

    Attributes:
        names: the fitted parameters (the same for every subject).
        labels: the ``S`` subject labels.
        estimates: ``[S, k]`` natural parameter values.
        ci95: ``[S, k, 2]`` Wald intervals (NaN where the information is singular).
        sigma: ``[S, 2]`` error scales (gains, losses; NaN without rows).
        log_likelihood: ``[S]``.
        rows: ``[S]`` rows per subject.
        flags: per subject, the reasons it is not identified (empty: identified).
        held: parameters held for everyone (not identified by the design), by value.
        metrics: wall time, iterations, starts.
    """

    spec: ModelSpec
    names: list[str]
    labels: list[str]
    estimates: torch.Tensor
    ci95: torch.Tensor
    sigma: torch.Tensor
    log_likelihood: torch.Tensor
    rows: torch.Tensor
    flags: list[list[str]]
    held: dict[str, float]
    metrics: dict = field(default_factory=dict)

    @property
    def identified(self) -> list[bool]:
        return [not f for f in self.flags]


@dataclass
class PerSubjectCE:
    """The profile likelihood of each subject's rows under its own parameters (one set per
    subject), for [`minimize`][cptmarl.fit.objective.minimize]; objective per CE."""

    spec: ModelSpec
    data: FitData
    groups: ErrorGroups
    held: dict[str, float]

    def __post_init__(self) -> None:
        g = self.groups
        self.rows_of_subject = torch.zeros(g.n_subjects, dtype=F64).index_add_(
            0, g.subject, torch.ones(len(g.subject), dtype=F64)
        )
        self.const = torch.zeros(g.n_subjects, dtype=F64).index_add_(
            0, g.subject, g.scale.log() + HALF_LOG_2PI
        )

    def _evaluate(self, z: torch.Tensor, sets: torch.Tensor, grad: bool):
        g = self.groups
        pos = torch.full((g.n_subjects,), -1, dtype=torch.long)
        pos[sets] = torch.arange(len(sets))
        rows = (pos[g.subject] >= 0).nonzero().squeeze(1)
        owner = pos[g.subject[rows]]
        zr = z[owner].detach().clone()
        lots = FitData(
            kind="ce",
            source=self.data.source,
            a=Lotteries(self.data.a.outcomes[rows], self.data.a.probs[rows]),
            b=None,
            observed=self.data.observed[rows],
            trials=self.data.trials[rows],
            problem=self.data.problem[rows],
        )
        with torch.enable_grad():
            zr.requires_grad_(grad)
            pred = predict(
                self.spec, self.spec.natural(zr.unsqueeze(0), self.held), lots, per_row=True
            )
            pred = pred[0]
            jac = torch.autograd.grad(pred.sum(), zr)[0] if grad else None
        pred = pred.detach()
        scale = g.scale[rows]
        resid = pred - lots.observed
        r2 = (resid / scale) ** 2
        group = g.group[rows]
        ss = torch.zeros(g.n_groups, dtype=F64).index_add_(0, group, r2)
        n = torch.zeros(g.n_groups, dtype=F64).index_add_(0, group, torch.ones_like(r2))
        var = torch.where(n > 0, ss / n.clamp_min(1), torch.ones_like(ss)).clamp_min(SIGMA_FLOOR**2)
        nll_group = 0.5 * (n * var.log() + ss / var)
        nll = torch.zeros(g.n_subjects, dtype=F64).index_add_(
            0, torch.arange(g.n_groups) // 2, nll_group
        )
        f = (nll[sets] + self.const[sets]) / self.rows_of_subject[sets]
        return f, pred, resid, scale, var[group], owner, jac

    def values(self, z: torch.Tensor, sets: torch.Tensor) -> torch.Tensor:
        return self._evaluate(z, sets, grad=False)[0]

    def derivatives(self, z: torch.Tensor, sets: torch.Tensor):
        f, _, resid, scale, var_rows, owner, jac = self._evaluate(z, sets, grad=True)
        w = 1.0 / (var_rows * scale**2) / self.rows_of_subject[sets][owner]
        grad = torch.zeros(len(sets), z.shape[1], dtype=F64).index_add_(
            0, owner, (w * resid).unsqueeze(1) * jac
        )
        outer = (w.unsqueeze(1) * jac).unsqueeze(2) * jac.unsqueeze(1)
        hess = torch.zeros(len(sets), z.shape[1], z.shape[1], dtype=F64).index_add_(0, owner, outer)
        return f, grad, hess


def fit_subjects(
    data: FitData,
    spec: ModelSpec,
    *,
    seed: int = 0,
    starts: int = 3,
    max_iter: int = 200,
    progress: Callable[[str], None] | None = None,
) -> SubjectFits:
    """Fit one parameter set per subject (the module docstring).

    Raises:
        UserError: a subject with fewer rows than parameters (its CPT parameters plus one
            sigma per domain it has rows in), naming the subject; and what
            [`error_groups`][cptmarl.fit.likelihood.error_groups] rejects.
    """
    check_likelihood_spec(spec)
    groups = error_groups(data, float(spec.ref))
    not_identified = structural_check(spec, data)
    held = {k: DEFAULTS[k] for k in not_identified}
    names = list(spec.free_names(held))
    per_group = groups.rows_per_group()[0].reshape(-1, 2)
    rows = per_group.sum(1)
    needed = len(names) + (per_group > 0).sum(1)
    short = (rows < needed).nonzero()
    if len(short):
        i = int(short[0, 0])
        raise UserError(
            f"subject {groups.labels[i]!r} has {int(rows[i])} rows but {int(needed[i])} "
            f"parameters ({len(names)} CPT parameters and {int((per_group[i] > 0).sum())} "
            "sigmas); a per-subject fit needs at least as many rows"
        )
    say = progress or (lambda _msg: None)
    t0 = time.perf_counter()
    problem = PerSubjectCE(spec, data, groups, held)
    z_starts = random_starts(spec, data, held, starts, seed)
    say(f"fitting {len(names)} parameters to each of {groups.n_subjects} subjects")
    best_z, best_f = None, None
    iterations = 0
    for s in range(starts):
        z0 = z_starts[s : s + 1].expand(groups.n_subjects, -1).clone()
        z, f, _, it = minimize(problem, z0, max_iter)
        iterations += it
        if best_z is None:
            best_z, best_f = z, f
        else:
            better = f < best_f
            best_z = torch.where(better.unsqueeze(1), z, best_z)
            best_f = torch.where(better, f, best_f)
    everyone = torch.arange(groups.n_subjects)
    _, _, _, _, var_rows, owner, jac = problem._evaluate(best_z, everyone, grad=True)
    nat = spec.natural(best_z, held)
    estimates = spec.flat(nat, tuple(names)).detach()
    dnat = _natural_slopes(spec, best_z, held, names)  # [S, k]
    w = 1.0 / (var_rows * groups.scale**2)
    outer = (w.unsqueeze(1) * jac).unsqueeze(2) * jac.unsqueeze(1)
    k = len(names)
    info_z = torch.zeros(groups.n_subjects, k, k, dtype=F64).index_add_(0, owner, outer)
    # information in natural units: J_nat = J_z / (d nat / d z)
    info = info_z / (dnat.unsqueeze(2) * dnat.unsqueeze(1))
    ci = torch.full((groups.n_subjects, k, 2), math.nan, dtype=F64)
    flags: list[list[str]] = []
    scale = estimates.abs().clamp_min(1e-12)
    for i in range(groups.n_subjects):
        why = [f"no {DOMAINS[d]} rows" for d in range(2) if per_group[i, d] == 0]
        scaled = info[i] * scale[i].unsqueeze(0) * scale[i].unsqueeze(1)
        ev = torch.linalg.eigvalsh(scaled)
        if float(ev.min()) <= 0 or float(ev.max() / ev.min()) > MAX_CONDITION:
            why.append("information matrix singular or ill-conditioned")
        else:
            se = torch.linalg.inv(info[i]).diagonal().clamp_min(0).sqrt()
            ci[i, :, 0] = estimates[i] - Z95 * se
            ci[i, :, 1] = estimates[i] + Z95 * se
        for j, name in enumerate(names):
            lo, hi, sc = bounds(name, spec.cpt_weighting, spec.utility_max)
            v = float(estimates[i, j])
            span = math.log(hi / lo) if sc == "log" else hi - lo
            pos = math.log(v / lo) if sc == "log" else v - lo
            if pos <= 1e-3 * span or pos >= (1 - 1e-3) * span:
                why.append(f"{name} at a bound")
            width = float(ci[i, j, 1] - ci[i, j, 0])
            if math.isfinite(width) and width > hi - lo:
                why.append(f"{name}'s interval is wider than its range")
        flags.append(why)
    sig = _sigmas(problem, best_z, groups)
    sigma = torch.where(per_group > 0, sig, torch.nan)
    ll = -(best_f * problem.rows_of_subject)
    return SubjectFits(
        spec=spec,
        names=names,
        labels=groups.labels,
        estimates=estimates,
        ci95=ci,
        sigma=sigma,
        log_likelihood=ll,
        rows=rows,
        flags=flags,
        held=held,
        metrics={
            "wall_s": time.perf_counter() - t0,
            "iterations": iterations,
            "starts": starts,
            "n_subjects": groups.n_subjects,
            "n_identified": sum(not f for f in flags),
        },
    )


def _natural_slopes(spec, z: torch.Tensor, held, names) -> torch.Tensor:
    """``[S, k]``: d natural / d z of each (scalar) parameter (each depends on its own z)."""
    zz = z.detach().clone().requires_grad_(True)
    with torch.enable_grad():
        nat = spec.natural(zz, held)
        cols = []
        for j, name in enumerate(names):
            (g,) = torch.autograd.grad(nat[name].sum(), zz)
            cols.append(g[:, j])
    return torch.stack(cols, dim=1)


def _sigmas(problem: PerSubjectCE, z: torch.Tensor, groups: ErrorGroups) -> torch.Tensor:
    """``[S, 2]`` profiled sigmas at ``z``."""
    everyone = torch.arange(groups.n_subjects)
    _, _, resid, scale, _, _, _ = problem._evaluate(z, everyone, grad=False)
    r2 = (resid / scale) ** 2
    ss = torch.zeros(groups.n_groups, dtype=F64).index_add_(0, groups.group, r2)
    n = groups.rows_per_group()[0]
    return (ss / n.clamp_min(1)).clamp_min(SIGMA_FLOOR**2).sqrt().reshape(-1, 2)
