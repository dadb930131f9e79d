"""The objective of a fit and its batched Levenberg-Marquardt minimiser.

Every optimisation runs ``S`` parameter sets at once (starts, bootstrap resamples, recovery
draws or mixture types): the objective of set ``s`` is the weighted mean
``sum_i w_si l_si / sum_i w_si`` of per-row losses. Each set takes damped Gauss-Newton
(Levenberg-Marquardt) steps with its own damping and stops on its own
([`minimize`][cptmarl.fit.objective.minimize]); the Jacobian of every row's prediction comes
from one backward pass, each row holding its own copy of the parameters. (A first version ran
one L-BFGS over all sets' summed objectives: its shared line search let one slow start hold the
others back, 863 evaluations and 138 s on Choices13k against 35 steps and 5 s now.)

Losses (``loss``):

* ``ce`` data, ``"sse"``: ``(CE_pred - CE_obs)^2`` in money units squared, gains and losses
  together (nonlinear least squares).
* ``choice`` data, ``"binomial"`` (default): ``-(r log P + (1 - r) log(1 - P))`` weighted by the
  row's number of choices (the binomial likelihood of the counts); ``"mse"``: ``(P - r)^2``.

The heteroscedastic normal likelihood of CEs (``--errors per-subject``) has its own problem
classes in [`likelihood`][cptmarl.fit.likelihood]; they plug into the same minimiser.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import torch

from cptmarl.errors import UserError
from cptmarl.fit.data import FitData
from cptmarl.fit.models import ModelSpec, bounds, predict

F64 = torch.float64
LOSSES = {"ce": ("sse",), "choice": ("binomial", "mse")}
DEFAULT_LOSS = {"ce": "sse", "choice": "binomial"}
#: Stopping tolerance of the bootstrap refits (relative decrease the Gauss-Newton model still
#: predicts); the fit itself stops at 1e-12.
BOOTSTRAP_TOL = 1e-10


def check_loss(kind: str, loss: str | None) -> str:
    """The loss to use for ``kind`` (its default for None); UserError for one that does not
    apply."""
    if loss is None:
        return DEFAULT_LOSS[kind]
    if loss not in LOSSES[kind]:
        raise UserError(
            f"--loss {loss} does not apply to {kind} data; choose {' or '.join(LOSSES[kind])}"
        )
    return loss


# ----------------------------------------------------------------------------- objective
def row_terms(
    kind: str, loss: str, prediction: torch.Tensor, observed: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per-row loss ``l``, its derivative ``dl/dpred`` and its Gauss-Newton curvature
    ``c >= 0`` (each ``[S, N]``), for predictions (CE, or the logit) against the observed CE or
    rate (``[S or 1, N]``). For the binomial loss ``c = P(1 - P)`` is the exact second
    derivative in the logit (the Fisher information of a choice)."""
    if kind == "ce":
        resid = prediction - observed
        return resid**2, 2.0 * resid, torch.full_like(resid, 2.0)
    p = torch.sigmoid(prediction)
    slope = p * (1.0 - p)
    if loss == "binomial":
        value = -(
            observed * torch.nn.functional.logsigmoid(prediction)
            + (1.0 - observed) * torch.nn.functional.logsigmoid(-prediction)
        )
        return value, p - observed, slope
    resid = p - observed
    return resid**2, 2.0 * resid * slope, 2.0 * slope**2


def row_weights(loss: str, data: FitData, counts: torch.Tensor | None) -> torch.Tensor:
    """``[S or 1, N]``: bootstrap counts times, for the binomial loss, the number of choices."""
    base = data.trials if loss == "binomial" else torch.ones_like(data.trials)
    return base.unsqueeze(0) if counts is None else counts * base


@dataclass
class Problem:
    """One batched minimisation: ``S`` sets on the same rows; the objective of set ``s`` is
    ``sum_i w_si l_si / sum_i w_si``."""

    spec: ModelSpec
    loss: str
    data: FitData
    observed: torch.Tensor  # [S or 1, N]
    weights: torch.Tensor  # [S or 1, N]
    held: dict[str, float]

    def _rows(self, t: torch.Tensor, sets: torch.Tensor) -> torch.Tensor:
        return t if t.shape[0] == 1 else t[sets]

    def values(self, z: torch.Tensor, sets: torch.Tensor) -> torch.Tensor:
        """``[S']``: the objective of the sets ``sets`` at ``z`` ``[S', k]``."""
        with torch.no_grad():
            pred = predict(self.spec, self.spec.natural(z, self.held), self.data)
            value, _, _ = row_terms(
                self.data.kind, self.loss, pred, self._rows(self.observed, sets)
            )
            w = self._rows(self.weights, sets)
            return (value * w).sum(1) / w.sum(1)

    def derivatives(self, z: torch.Tensor, sets: torch.Tensor):
        """Objective ``[S']``, gradient ``[S', k]`` and Gauss-Newton Hessian ``[S', k, k]``.

        The Jacobian of every row's prediction with respect to ``z`` comes from one backward
        pass: each row gets its own copy of its set's ``z`` (``predict(per_row=True)``).
        """
        n = len(self.data)
        copies = z.detach().unsqueeze(1).expand(-1, n, -1).clone().requires_grad_(True)
        with torch.enable_grad():
            pred = predict(self.spec, self.spec.natural(copies, self.held), self.data, per_row=True)
            (jac,) = torch.autograd.grad(pred.sum(), copies)
        pred = pred.detach()
        value, slope, curv = row_terms(
            self.data.kind, self.loss, pred, self._rows(self.observed, sets)
        )
        w = self._rows(self.weights, sets)
        w = w / w.sum(1, keepdim=True)
        f = (value * w).sum(1)
        grad = torch.einsum("sn,snk->sk", w * slope, jac)
        hess = torch.einsum("sn,snk,snl->skl", w * curv, jac, jac)
        return f, grad, hess


def minimize(problem: Problem, z0: torch.Tensor, max_iter: int, tol: float = 1e-12):
    """Levenberg-Marquardt on each set's Gauss-Newton model, all sets batched.

    Each set keeps its own damping ``mu`` (a step that lowers its objective is taken and
    ``mu`` shrinks; otherwise ``mu`` grows) and stops on its own, when the decrease its model
    predicts falls below ``tol * (1 + f)``, or after ``max_iter`` steps; only the sets still
    running are evaluated. Steps are capped at 4 in ``z`` (the sigmoid reparameterisation
    saturates beyond that anyway).

    Returns:
        ``(z [S, k], objective [S], max |gradient| [S], iterations)``.
    """
    z = z0.detach().clone()
    s, k = z.shape
    everything = torch.arange(s)
    if k == 0:
        return z, problem.values(z, everything), torch.zeros(s, dtype=F64), 0
    f, grad, hess = problem.derivatives(z, everything)
    mu = torch.full((s,), 1e-3, dtype=F64)
    running = torch.ones(s, dtype=torch.bool)
    eye = torch.eye(k, dtype=F64)
    iterations = 0
    for iterations in range(1, max_iter + 1):  # noqa: B007 (reported)
        sets = everything[running]
        if sets.numel() == 0:
            break
        g, h = grad[sets], hess[sets]
        diag = h.diagonal(dim1=1, dim2=2)
        scale = diag + 1e-9 * (1.0 + diag.amax(1, keepdim=True))  # Marquardt's scaling
        system = h + mu[sets, None, None] * torch.diag_embed(scale) + 1e-12 * eye
        step = torch.linalg.solve(system, -g.unsqueeze(-1)).squeeze(-1)
        step = step * (4.0 / step.abs().amax(1, keepdim=True).clamp_min(4.0))
        predicted = -(step * g).sum(1) - 0.5 * torch.einsum("sk,skl,sl->s", step, h, step)
        trial = problem.values(z[sets] + step, sets)
        better = torch.isfinite(trial) & (trial < f[sets])
        done = predicted <= tol * (1.0 + f[sets].abs())
        mu[sets] = torch.where(better, (mu[sets] / 3.0).clamp_min(1e-12), mu[sets] * 5.0)
        moved = sets[better]
        if moved.numel():
            z[moved] = z[moved] + step[better]
            f_new, g_new, h_new = problem.derivatives(z[moved], moved)
            f[moved], grad[moved], hess[moved] = f_new, g_new, h_new
        stuck = mu[sets] > 1e12  # no step lowers it: a minimum to numerical precision
        running[sets[done | stuck]] = False
    if not bool(torch.isfinite(f).all()):
        raise UserError(
            "the fit's loss became NaN or infinite; check the data's outcomes and values "
            "(very large magnitudes?)"
        )
    return z, f, grad.abs().amax(1), iterations


def chunks(n: int, size: int):
    for start in range(0, n, size):
        yield slice(start, min(n, start + size))


# ----------------------------------------------------------------------------- starts
def start_values(spec: ModelSpec, data: FitData, held: Mapping[str, float]) -> dict:
    """The first start: utility and weighting linear (alpha = beta = lam = 1, w(p) = p) and, for
    choices, ``phi = 1 / median |EV(B) - EV(A)|`` (the logit then spans about +-1 per typical
    difference)."""
    values: dict[str, torch.Tensor] = {
        k: torch.ones(1, dtype=F64)
        for k in ("alpha", "beta", "lam", "gamma", "delta", "elevation_gain", "elevation_loss")
    }
    if data.kind == "choice":
        ev = (data.b.outcomes * data.b.probs).sum(1) - (data.a.outcomes * data.a.probs).sum(1)
        typical = float(ev.abs()[ev.abs() > 0].median()) if bool((ev != 0).any()) else 1.0
        lo, hi, _ = bounds("phi", spec.cpt_weighting)
        values["phi"] = torch.tensor([min(max(1.0 / typical, lo * 10), hi / 10)], dtype=F64)
    if spec.is_pwl:
        for side in ("w+", "w-"):
            values[side] = spec.knots.unsqueeze(0)
    return values


def random_starts(spec, data, held, starts: int, seed: int) -> torch.Tensor:
    """``[starts, k]``: the first start ([`start_values`][cptmarl.fit.objective.start_values]) and
    random ones around it."""
    z0 = spec.to_z(start_values(spec, data, held), held)
    gen = torch.Generator().manual_seed(int(seed) + 7919)
    noise = torch.randn(starts - 1, z0.shape[1], generator=gen, dtype=F64)
    return torch.cat([z0, z0 + noise], dim=0)
