"""The likelihood of certainty equivalents with one error scale per subject and domain.

Bruhin, Fehr-Duda & Epper (2010) model each certainty equivalent as normal around the model's
CE, ``ce_r ~ N(CE(theta; lottery_r), (sigma_{i,d} * range_r)^2)``, where ``range_r = z_max -
z_min`` is the spread of the row's outcomes, ``i`` its subject and ``d`` its domain (gains or
losses: a lottery whose outcomes all lie at or below the reference point, one below it, is a
loss lottery; any other is a gain lottery). The fit is by maximum likelihood.

**The sigmas are profiled out.** For given CPT parameters ``theta`` the likelihood is largest at
``sigma_{i,d}^2 = mean over the group's rows of ((ce - CE) / range)^2``; putting that back gives
the profile negative log-likelihood

    nll(theta) = sum_g n_g / 2 * (log sigma_g^2(theta) + 1) + sum_r (log range_r + log(2 pi) / 2)

over the groups ``g = (i, d)``. Its maximiser is the joint maximum-likelihood estimate of theta
and the sigmas (profiling changes how it is found, not what is found). It is minimised by the
same batched Levenberg-Marquardt as the least-squares fits
([`minimize`][cptmarl.fit.objective.minimize]): the gradient of ``nll`` is that of the weighted
sum of squares with weights ``1 / (sigma_g^2 range_r^2)`` at the current sigmas, whose
Gauss-Newton matrix is the step's model; a step is kept only if the profile ``nll`` itself falls.
The objective reported is ``nll`` per certainty equivalent. Each sigma is floored at
``SIGMA_FLOOR`` (a group fitted exactly would otherwise
send the likelihood to infinity).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from cptmarl.errors import UserError
from cptmarl.fit.data import FitData, Lotteries
from cptmarl.fit.models import ModelSpec, predict

F64 = torch.float64
#: The two domains of the error model, in group order (group = 2 * subject + domain).
DOMAINS = ("gains", "losses")
#: Smallest error scale, as a share of the lottery's outcome range.
SIGMA_FLOOR = 1e-4
HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


def row_name(data: FitData, i: int) -> str:
    """How messages name row ``i``: the file and line when the reader kept them."""
    where = data.inputs.get("source_line")
    if where:
        return where[i]
    return f"row {i + 1} of {data.source}"


def subject_labels(data: FitData, subject: torch.Tensor) -> list[str]:
    """The label of each compact subject id (the data's ``subject`` column, else the id)."""
    texts = data.inputs.get("subject")
    labels: dict[int, str] = {}
    for i, s in enumerate(subject.tolist()):
        if s not in labels:
            labels[s] = texts[i].strip() if texts else str(s)
    return [labels[s] for s in range(len(labels))]


@dataclass(frozen=True)
class ErrorGroups:
    """The rows' error groups (one per subject and domain).

    Attributes:
        subject: ``[N]`` long, compact subject ids ``0..S-1`` (first appearance order).
        domain: ``[N]`` long, 0 gains, 1 losses.
        group: ``[N]`` long, ``2 * subject + domain``.
        scale: ``[N]`` float64, ``z_max - z_min`` of the row's lottery (money units, > 0).
        labels: ``S`` subject labels.
    """

    subject: torch.Tensor
    domain: torch.Tensor
    group: torch.Tensor
    scale: torch.Tensor
    labels: list[str]

    @property
    def n_subjects(self) -> int:
        return len(self.labels)

    @property
    def n_groups(self) -> int:
        return 2 * len(self.labels)

    def rows_per_group(self, counts: torch.Tensor | None = None) -> torch.Tensor:
        """``[S', G]`` (or ``[1, G]``): the (weighted) number of rows in each group."""
        c = torch.ones(1, len(self.group), dtype=F64) if counts is None else counts
        out = torch.zeros(c.shape[0], self.n_groups, dtype=F64)
        return out.index_add_(1, self.group, c)


def outcome_range(lot: Lotteries) -> tuple[torch.Tensor, torch.Tensor]:
    """``([N], [N])``: the smallest and largest outcome with probability > 0 of each lottery."""
    live = lot.probs > 0
    inf = torch.full_like(lot.outcomes, math.inf)
    lo = torch.where(live, lot.outcomes, inf).amin(1)
    hi = torch.where(live, lot.outcomes, -inf).amax(1)
    return lo, hi


def error_groups(data: FitData, ref: float = 0.0) -> ErrorGroups:
    """Group the rows by subject and domain, and check what the error model needs.

    Raises:
        UserError: not CE data; no subject ids; a CE outside its lottery's outcome range; a
            lottery with a single outcome (range 0, so no error scale).
    """
    if data.kind != "ce":
        raise UserError(f"--errors per-subject applies to --kind ce, not {data.kind} data")
    if data.subject is None:
        raise UserError(
            f"--errors per-subject needs subject ids, and {data.source!r} names none "
            "(add a 'subject' column, or read the data with --format bruhin2010)"
        )
    lo, hi = outcome_range(data.a)
    outside = (data.observed < lo) | (data.observed > hi)
    if bool(outside.any()):
        i = int(outside.nonzero()[0, 0])
        raise UserError(
            f"{row_name(data, i)}: CE {float(data.observed[i]):g} lies outside its lottery's "
            f"outcomes [{float(lo[i]):g}, {float(hi[i]):g}]"
        )
    flat = hi <= lo
    if bool(flat.any()):
        i = int(flat.nonzero()[0, 0])
        raise UserError(
            f"{row_name(data, i)}: the lottery has a single outcome ({float(lo[i]):g}); the "
            "error model scales each CE's sd by z_max - z_min, so it needs two outcomes"
        )
    _, subject = torch.unique(data.subject, sorted=False, return_inverse=True)
    subject = _first_appearance(subject)
    domain = ((hi <= ref) & (lo < ref)).long()
    return ErrorGroups(
        subject=subject,
        domain=domain,
        group=2 * subject + domain,
        scale=hi - lo,
        labels=subject_labels(data, subject),
    )


def _first_appearance(ids: torch.Tensor) -> torch.Tensor:
    """Renumber ids ``0..K-1`` in order of first appearance."""
    seen: dict[int, int] = {}
    return torch.tensor([seen.setdefault(s, len(seen)) for s in ids.tolist()], dtype=torch.long)


def group_variances(
    resid2: torch.Tensor, groups: ErrorGroups, counts: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(sigma^2 [S', G], rows [S', G])`` that maximise the likelihood for the residuals:
    ``resid2`` ``[S', N]`` holds ``((ce - CE) / range)^2``, ``counts`` ``[S' or 1, N]``."""
    c = counts.expand_as(resid2)
    ss = torch.zeros(resid2.shape[0], groups.n_groups, dtype=F64).index_add_(
        1, groups.group, c * resid2
    )
    n = torch.zeros_like(ss).index_add_(1, groups.group, c)
    var = torch.where(n > 0, ss / n.clamp_min(1e-300), torch.ones_like(ss))
    return var.clamp_min(SIGMA_FLOOR**2), n


def profile_nll(
    pred: torch.Tensor, observed: torch.Tensor, groups: ErrorGroups, counts: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(nll [S'], sigma^2 [S', G])``: the profile negative log-likelihood (the module
    docstring) of predictions ``[S', N]`` with row counts ``[S' or 1, N]``."""
    resid2 = ((pred - observed) / groups.scale) ** 2
    var, n = group_variances(resid2, groups, counts)
    c = counts.expand_as(pred)
    # n log sigma^2 + n when sigma^2 = ss / n; a floored sigma needs the exact form
    sq = torch.zeros_like(var).index_add_(1, groups.group, c * resid2)
    fit_term = 0.5 * (n * var.log() + sq / var).sum(1)
    const = (c * (groups.scale.log() + HALF_LOG_2PI)).sum(1)
    return fit_term + const, var


@dataclass(frozen=True)
class Design:
    """The distinct lotteries of the rows: predictions depend on the lottery only, so they
    (and their Jacobians) are computed once per distinct lottery and gathered to the rows
    (Bruhin et al.'s 17,800 CEs are of 118 lotteries).

    Attributes:
        lotteries: a [`FitData`][cptmarl.fit.data.FitData] of the ``P`` distinct lotteries.
        index: ``[N]`` long, each row's lottery in ``lotteries``.
    """

    lotteries: FitData
    index: torch.Tensor

    @classmethod
    def of(cls, data: FitData) -> Design:
        rows = torch.cat([data.a.outcomes, data.a.probs], dim=1)
        unique, index = torch.unique(rows, dim=0, return_inverse=True)
        m = data.a.outcomes.shape[1]
        lots = Lotteries(unique[:, :m].contiguous(), unique[:, m:].contiguous())
        p = len(unique)
        only = FitData(
            kind="ce",
            source=data.source,
            a=lots,
            b=None,
            observed=torch.zeros(p, dtype=F64),
            trials=torch.ones(p, dtype=F64),
            problem=torch.arange(p),
        )
        return cls(only, index)

    def predict(self, spec: ModelSpec, nat) -> torch.Tensor:
        """``[S, N]`` predicted CEs of the rows."""
        with torch.no_grad():
            return predict(spec, nat, self.lotteries)[:, self.index]

    def jacobian(self, spec: ModelSpec, z: torch.Tensor, held) -> tuple[torch.Tensor, torch.Tensor]:
        """``(pred [S, P], d pred / d z [S, P, k])`` on the distinct lotteries."""
        p = len(self.lotteries)
        copies = z.detach().unsqueeze(1).expand(-1, p, -1).clone().requires_grad_(True)
        with torch.enable_grad():
            pred = predict(spec, spec.natural(copies, held), self.lotteries, per_row=True)
            (jac,) = torch.autograd.grad(pred.sum(), copies)
        return pred.detach(), jac

    def gauss_newton(
        self, spec: ModelSpec, z: torch.Tensor, held, observed: torch.Tensor, weight: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """For ``sum_r weight_r (pred_r - observed_r)^2 / 2`` (``weight`` ``[S, N]``): the
        residuals ``[S, N]``, gradient ``[S, k]`` and Gauss-Newton matrix ``[S, k, k]``, the
        row sums done per distinct lottery first."""
        pred_u, jac = self.jacobian(spec, z, held)
        resid = pred_u[:, self.index] - observed
        p = len(self.lotteries)
        wr = torch.zeros(len(z), p, dtype=F64).index_add_(1, self.index, weight * resid)
        ww = torch.zeros(len(z), p, dtype=F64).index_add_(1, self.index, weight)
        grad = torch.einsum("sp,spk->sk", wr, jac)
        hess = torch.einsum("sp,spk,spl->skl", ww, jac, jac)
        return resid, grad, hess


@dataclass
class WeightedCE:
    """Weighted least squares of ``S`` sets, ``sum_r w_sr (CE_r - ce_r)^2 / sum_r w_sr``
    (``weights`` ``[S, N]``), for [`minimize`][cptmarl.fit.objective.minimize]; the mixture's
    M-step."""

    spec: ModelSpec
    design: Design
    observed: torch.Tensor
    held: dict[str, float]
    weights: torch.Tensor

    def values(self, z: torch.Tensor, sets: torch.Tensor) -> torch.Tensor:
        pred = self.design.predict(self.spec, self.spec.natural(z, self.held))
        w = self.weights[sets]
        return (w * (pred - self.observed) ** 2).sum(1) / w.sum(1)

    def derivatives(self, z: torch.Tensor, sets: torch.Tensor):
        w = self.weights[sets]
        w = w / w.sum(1, keepdim=True)
        resid, grad, hess = self.design.gauss_newton(self.spec, z, self.held, self.observed, w)
        return (w * resid**2).sum(1), 2.0 * grad, 2.0 * hess


@dataclass
class ProfiledCE:
    """The profile likelihood of ``S`` parameter sets on the same rows, for
    [`minimize`][cptmarl.fit.objective.minimize]: ``values`` and ``derivatives`` of the
    profile ``nll`` per certainty equivalent.

    ``counts`` ``[S or 1, N]``: each row's multiplicity (bootstrap resamples of subjects).
    """

    spec: ModelSpec
    data: FitData
    groups: ErrorGroups
    held: dict[str, float]
    counts: torch.Tensor
    design: Design | None = None

    def __post_init__(self) -> None:
        if self.design is None:
            self.design = Design.of(self.data)

    def _counts(self, sets: torch.Tensor) -> torch.Tensor:
        return self.counts if self.counts.shape[0] == 1 else self.counts[sets]

    def values(self, z: torch.Tensor, sets: torch.Tensor) -> torch.Tensor:
        pred = self.design.predict(self.spec, self.spec.natural(z, self.held))
        c = self._counts(sets)
        nll, _ = profile_nll(pred, self.data.observed, self.groups, c)
        return nll / c.sum(1)

    def derivatives(self, z: torch.Tensor, sets: torch.Tensor):
        """Objective ``[S']``, gradient ``[S', k]`` and Gauss-Newton matrix ``[S', k, k]`` (the
        weighted least-squares model at the current sigmas; see the module docstring)."""
        pred = self.design.predict(self.spec, self.spec.natural(z, self.held))
        c = self._counts(sets).expand_as(pred)
        nll, var = profile_nll(pred, self.data.observed, self.groups, c)
        total = c.sum(1, keepdim=True)
        weight = c / (var[:, self.groups.group] * self.groups.scale**2) / total
        _, grad, hess = self.design.gauss_newton(
            self.spec, z, self.held, self.data.observed, weight
        )
        return nll / total.squeeze(1), grad, hess


def information(jac: torch.Tensor, var_rows: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """``[k, k]`` Fisher information of the CPT parameters in the normal model with known
    sigmas: ``sum_r J_r J_r^T / (sigma_r^2 range_r^2)`` (``jac`` ``[N, k]`` in natural units).
    The sigmas and the CE model's parameters are orthogonal in a normal model (the expected
    cross derivative is 0), so this is also the profile information."""
    w = 1.0 / (var_rows * scale**2)
    return jac.T @ (jac * w.unsqueeze(1))
