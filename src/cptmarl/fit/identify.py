"""What the data identify: structural checks, Jacobians, asymptotic standard errors."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import torch

from cptmarl.fit.data import FitData
from cptmarl.fit.models import DEFAULTS, ModelSpec, bounds, predict, tk_knots
from cptmarl.fit.objective import start_values

F64 = torch.float64
#: A column of the Jacobian this small relative to the largest (each scaled by its
#: parameter's size) means the predictions do not depend on that parameter.
SENSITIVITY_TOL = 1e-7


# ----------------------------------------------------------------------------- jacobian
def jacobian(
    spec: ModelSpec, nat: Mapping[str, torch.Tensor], names: tuple[str, ...], data: FitData
) -> torch.Tensor:
    """``[N, k]``: the derivative of each row's prediction (CE, or the logit) with respect to
    each natural parameter in ``names``, at the first set of ``nat``.

    Every row gets its own copy of the parameters (``predict(per_row=True)``), so one backward
    pass of the summed predictions gives each row's derivatives.
    """
    n = len(data)
    copies: dict[str, torch.Tensor] = {}
    leaves: dict[str, torch.Tensor] = {}
    for key, value in nat.items():
        first = value[:1].detach()
        copy = first.unsqueeze(1).expand(1, n, *first.shape[1:]).clone()
        wanted = key in names or (key in ("w+", "w-") and any(m.startswith(key) for m in names))
        if wanted:
            leaves[key] = copy.requires_grad_(True)
        copies[key] = copy
    if spec.model == "eu":
        copies["beta"] = copies["alpha"]
    if not leaves:
        return torch.zeros(n, 0, dtype=F64)
    with torch.enable_grad():
        out = predict(spec, copies, data, per_row=True)
        grads = torch.autograd.grad(out.sum(), list(leaves.values()), allow_unused=True)
    by_key = {
        key: (g if g is not None else torch.zeros_like(leaves[key]))[0]
        for key, g in zip(leaves, grads, strict=True)
    }
    cols = []
    for name in names:
        if name.startswith(("w+(", "w-(")):
            k = int(round(float(name[3:-1]) * spec.pwl_segments))
            cols.append(by_key[name[:2]][:, k])
        else:
            cols.append(by_key[name])
    return torch.stack(cols, dim=1).detach()


def domains(data: FitData, ref: float) -> tuple[bool, bool, bool]:
    """Whether any lottery has a gain (> ref), a loss (< ref), and whether one row mixes both
    (a CE lottery, or the two options of a choice together)."""
    lots = [data.a] + ([data.b] if data.b is not None else [])
    gain = torch.zeros(len(data), dtype=torch.bool)
    loss = torch.zeros(len(data), dtype=torch.bool)
    for lot in lots:
        live = lot.probs > 0
        gain |= ((lot.outcomes > ref) & live).any(1)
        loss |= ((lot.outcomes < ref) & live).any(1)
    return bool(gain.any()), bool(loss.any()), bool((gain & loss).any())


def structural_check(spec: ModelSpec, data: FitData) -> dict[str, str]:
    """Parameters these data cannot identify, each with the reason (they are then held at
    [`DEFAULTS`][cptmarl.fit.models.DEFAULTS], TK92's medians).

    First by the data's domains (lambda from CEs that are all gains or all losses; the loss
    parameters without losses, ...), then numerically: at a generic point (TK92's medians) a
    parameter whose Jacobian column is ~0, or a combination of the columns before it, changes
    no prediction independently of the others.
    """
    free = spec.free_scalars()
    ref = float(spec.ref)
    has_gain, has_loss, mixed = domains(data, ref)
    out: dict[str, str] = {}
    if not has_loss:
        for name in ("beta", "delta", "elevation_loss", "lam"):
            out[name] = "no lottery has a loss (an outcome below the reference point)"
    if not has_gain:
        for name in ("alpha", "gamma", "elevation_gain"):
            out[name] = "no lottery has a gain (an outcome above the reference point)"
    if "lam" not in out:
        if data.kind == "ce" and not mixed:
            out["lam"] = (
                "no lottery mixes gains and losses, and within one domain lambda cancels "
                "(CE = u^-1(V) scales V and u alike); TK92 estimated it from mixed prospects"
            )
        elif data.kind == "choice" and not has_gain:
            out["lam"] = "every outcome is a loss, so lambda only scales V, as phi does"
    out = {k: v for k, v in out.items() if k in free}
    held = {k: DEFAULTS[k] for k in out}
    names = spec.free_names(held)
    if not names:
        return out
    point = {k: torch.tensor([DEFAULTS[k]], dtype=F64) for k in spec.scalar_names}
    point["phi"] = start_values(spec, data, held).get("phi", torch.ones(1, dtype=F64))
    if spec.model == "eu":
        point["beta"] = point["alpha"]
    if spec.is_pwl:
        for side, g in (("w+", DEFAULTS["gamma"]), ("w-", DEFAULTS["delta"])):
            point[side] = tk_knots(spec, torch.tensor([g], dtype=F64))
    for name, value in spec.held().items():
        point[name] = torch.tensor([value], dtype=F64)
    jac = jacobian(spec, point, names, data)
    scale = torch.tensor(
        [1.0 if n.startswith("w") else float(point[n][0]) for n in names], dtype=F64
    )
    cols = jac * scale
    norms = cols.norm(dim=0)
    top = float(norms.max()) if norms.numel() else 0.0
    basis: list[torch.Tensor] = []
    kept: list[str] = []
    for j, name in enumerate(names):
        col = cols[:, j]
        if top == 0.0 or float(norms[j]) <= SENSITIVITY_TOL * top:
            if not name.startswith("w"):
                out[name] = "no prediction depends on it with these data"
            continue
        resid = col.clone()
        for b in basis:
            resid -= (resid @ b) * b
        if float(resid.norm()) <= 1e-6 * float(norms[j]):
            if not name.startswith("w"):
                out[name] = (
                    f"its effect on the predictions is a combination of those of {', '.join(kept)}"
                )
            continue
        basis.append(resid / resid.norm())
        kept.append(name)
    return out


@dataclass
class Identifiability:
    """What the data pin down (see [`fit`][cptmarl.fit.fit])."""

    #: parameter -> why the data cannot identify it (held at TK92's median).
    not_identified: dict[str, str]
    #: parameter -> the bound it ended at.
    at_bound: dict[str, str]
    #: the fitted parameters the rest refers to.
    names: list[str]
    #: asymptotic standard errors (Gauss-Newton / Fisher information), by name.
    standard_errors: dict[str, float]
    #: correlation matrices of the estimates ``[k][k]``: ``asymptotic`` and, with a bootstrap,
    #: ``bootstrap``.
    correlations: dict[str, list[list[float]]]
    #: pairs whose |correlation| is at least 0.9: ``[name, name, r]``.
    tradeoffs: list[list]
    #: condition number of the Jacobian (each column scaled by its parameter).
    condition_number: float

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def at_bound(spec: ModelSpec, names, values: torch.Tensor, nat=None) -> dict[str, str]:
    """Parameters at (within 0.1% of the range of) a bound; for pwl, knots where ``w`` stops
    rising (an increment below 1e-4: the edge of monotonicity)."""
    out = {}
    if spec.is_pwl and nat is not None:
        for side in ("w+", "w-"):
            knot_names = [m for m in names if m.startswith(side + "(")]  # inner knots 1..n-1
            steps = (nat[side][0, 1:] - nat[side][0, :-1]).tolist()  # piece k ends at knot k
            for k, step in enumerate(steps, start=1):
                if step < 1e-4 and knot_names:
                    name = knot_names[min(k, len(knot_names)) - 1]
                    out[name] = "monotonicity bound: w is flat on a piece next to this knot"
    for name, v in zip(names, values.tolist(), strict=True):
        if name.startswith("w"):
            continue
        lo, hi, scale = bounds(name, spec.cpt_weighting)
        span = (math.log(hi) - math.log(lo)) if scale == "log" else hi - lo
        pos = (math.log(v) - math.log(lo)) if scale == "log" else v - lo
        if pos <= 1e-3 * span:
            out[name] = f"lower bound {lo:g}"
        elif pos >= (1 - 1e-3) * span:
            out[name] = f"upper bound {hi:g}"
    return out


def correlation(cov: torch.Tensor) -> torch.Tensor:
    sd = cov.diagonal().clamp_min(0).sqrt()
    denom = sd.unsqueeze(0) * sd.unsqueeze(1)
    return torch.where(denom > 0, cov / denom, torch.zeros_like(cov))


def asymptotic(spec, loss, nat, names, data: FitData, k_free: int):
    """Standard errors and correlations from the curvature at the optimum."""
    jac = jacobian(spec, nat, tuple(names), data)
    pred = predict(spec, {k: v[:1] for k, v in nat.items()}, data)[0].detach()
    n = len(data)
    if data.kind == "choice":
        p = torch.sigmoid(pred)
        if loss == "binomial":
            info = jac.T @ (jac * (data.trials * p * (1 - p)).unsqueeze(1))
            cov = torch.linalg.pinv(info)
        else:
            jp = jac * (p * (1 - p)).unsqueeze(1)
            sigma2 = float(((p - data.observed) ** 2).sum()) / max(1, n - k_free)
            cov = sigma2 * torch.linalg.pinv(jp.T @ jp)
    else:
        sigma2 = float(((pred - data.observed) ** 2).sum()) / max(1, n - k_free)
        cov = sigma2 * torch.linalg.pinv(jac.T @ jac)
    scale = torch.tensor(
        [1.0 if m.startswith("w") else max(abs(float(nat[m][0])), 1e-12) for m in names],
        dtype=F64,
    )
    sv = torch.linalg.svdvals(jac * scale) if jac.numel() else torch.ones(1, dtype=F64)
    cond = float(sv.max() / sv.min()) if float(sv.min()) > 0 else math.inf
    return cov, cond
