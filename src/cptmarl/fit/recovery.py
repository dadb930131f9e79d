"""Parameter recovery: simulate data from known parameters on a real design, refit, compare."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import torch

from cptmarl.errors import UserError
from cptmarl.fit.data import FitData
from cptmarl.fit.fitting import FitResult, fit
from cptmarl.fit.identify import structural_check
from cptmarl.fit.models import DEFAULTS, ModelSpec, predict, tk_knots
from cptmarl.fit.objective import Problem, check_loss, chunks, minimize, random_starts, row_weights

F64 = torch.float64
#: The ranges recovery draws true parameters from (``phi``: a factor on the fitted phi).
RECOVERY_RANGES = {
    "alpha": (0.5, 1.0),
    "beta": (0.5, 1.0),
    "lam": (1.0, 3.0),
    "gamma": (0.4, 0.9),
    "delta": (0.4, 0.9),
    "phi": (0.5, 2.0),
}


@dataclass
class RecoveryResult:
    """Parameter recovery ([`recover`][cptmarl.fit.recovery.recover]).

    Attributes:
        names: the recovered parameters.
        truth, fitted: ``[K, k]`` true and refitted values per draw.
        errors: name -> ``{"bias", "mae", "rmse", "corr", "range"}``.
        reference: the fit to the real data the design and noise came from.
        noise: how the data were simulated (text).
        metrics: ``draws``, ``wall_s``, ...
    """

    names: list[str]
    truth: torch.Tensor
    fitted: torch.Tensor
    errors: dict[str, dict[str, float | list[float] | None]]
    reference: FitResult
    noise: str
    metrics: dict


def recover(
    data: FitData,
    spec: ModelSpec,
    *,
    loss: str | None = None,
    draws: int = 20,
    truth: Mapping[str, float] | None = None,
    seed: int = 0,
    noise_sd: float | None = None,
    starts: int = 2,
    max_iter: int = 200,
    chunk: int = 8,
    progress: Callable[[str], None] | None = None,
) -> RecoveryResult:
    """Simulate data from known parameters on the design of ``data``, refit, compare.

    The design is every row's lotteries (and, for choices, its number of choices). The true
    parameters of each of ``draws`` data sets are drawn uniformly from
    ``RECOVERY_RANGES`` (``phi``: 0.5-2 times the phi fitted
    to the real data, log-uniform),
    except those ``truth`` pins. Choices are drawn binomially (``trials`` per row, rounded);
    CEs are the true CE plus Gaussian noise of ``noise_sd`` (default: the residual RMSE of the
    fit to the real data). Each simulated set is refitted from ``starts`` starts that do not
    know the truth.
    """
    loss = check_loss(data.kind, loss)
    if not (isinstance(draws, int) and draws >= 1):
        raise UserError(f"--draws must be a whole number >= 1, got {draws!r}")
    if noise_sd is not None and (not math.isfinite(noise_sd) or noise_sd < 0):
        raise UserError(f"--noise-sd must be a finite number >= 0, got {noise_sd!r}")
    if noise_sd is not None and data.kind != "ce":
        raise UserError("--noise-sd applies to CE data (choices are drawn binomially)")
    not_identified = structural_check(spec, data)
    held = {k: DEFAULTS[k] for k in not_identified}
    names = list(spec.free_names(held))
    for name in truth or {}:
        if name in not_identified:
            raise UserError(
                f"--true {name}: these data cannot identify {name} ({not_identified[name]}), "
                "so it cannot be recovered"
            )
        if name not in names:
            raise UserError(
                f"--true {name}: not a fitted parameter of the {spec.describe()} model here; "
                f"fitted: {', '.join(names) or 'none'}"
            )
    say = progress or (lambda _msg: None)
    t0 = time.perf_counter()
    say("fitting the real data first (design, phi scale, noise)")
    reference = fit(data, spec, loss=loss, seed=seed, starts=starts, max_iter=max_iter)
    gen = torch.Generator().manual_seed(int(seed) + 15485863)
    k = draws
    values: dict[str, torch.Tensor] = {}
    for name in spec.free_scalars(held):
        if truth and name in truth:
            values[name] = torch.full((k,), float(truth[name]), dtype=F64)
            continue
        lo, hi = RECOVERY_RANGES[name]
        u = torch.rand(k, generator=gen, dtype=F64)
        if name == "phi":
            values[name] = reference.phi * torch.exp(math.log(lo) + (math.log(hi / lo)) * u)
        else:
            values[name] = lo + (hi - lo) * u
    if spec.is_pwl:
        for side in ("w+", "w-"):
            g = 0.4 + 0.5 * torch.rand(k, generator=gen, dtype=F64)
            values[side] = tk_knots(spec, g)
    nat_true = spec.natural(spec.to_z(values, held), held)
    nat_true.update(values)  # the drawn values themselves, not their round trip through z
    if spec.model == "eu":
        nat_true["beta"] = nat_true["alpha"]
    with torch.no_grad():
        pred = predict(spec, nat_true, data)
    if data.kind == "choice":
        n = data.trials.round().clamp_min(1.0)
        p = torch.sigmoid(pred)
        counts = torch.binomial(n.expand_as(p).contiguous(), p, generator=gen)
        observed = counts / n
        noise = "binomial choices: each row's number of choices (rounded), P(B) from the truth"
    else:
        sd = reference.metrics["train_rmse"] if noise_sd is None else float(noise_sd)
        observed = pred + sd * torch.randn(pred.shape, generator=gen, dtype=F64)
        noise = f"Gaussian noise of sd {sd:.4g} (money units) on the true CEs"
    say(f"refitting {k} simulated data sets")
    fitted_rows = []
    for part in chunks(k, max(1, chunk // starts)):
        size = part.stop - part.start
        z0 = random_starts(spec, data, held, starts, seed)  # [starts, k], the same for every draw
        z0 = z0.repeat(size, 1)
        obs = observed[part].repeat_interleave(starts, dim=0)
        prob = Problem(spec, loss, data, obs, row_weights(loss, data, None), held)
        z, vals, _, _ = minimize(prob, z0, max_iter)
        best = vals.reshape(size, starts).argmin(1) + torch.arange(size) * starts
        nat = spec.natural(z[best], held)
        fitted_rows.append(spec.flat(nat, tuple(names)).detach())
    fitted = torch.cat(fitted_rows, dim=0)
    truth_flat = spec.flat(nat_true, tuple(names)).detach()
    errors = {}
    for j, name in enumerate(names):
        t, f = truth_flat[:, j], fitted[:, j]
        diff = f - t
        corr = None
        if k > 2 and float(t.std()) > 0 and float(f.std()) > 0:
            corr = float(torch.corrcoef(torch.stack([t, f]))[0, 1])
        errors[name] = {
            "bias": float(diff.mean()),
            "mae": float(diff.abs().mean()),
            "rmse": float(diff.pow(2).mean().sqrt()),
            "corr": corr,
            "range": [float(t.min()), float(t.max())],  # of the true values drawn
        }
    metrics = {"draws": k, "wall_s": time.perf_counter() - t0, "starts": starts, "loss": loss}
    return RecoveryResult(names, truth_flat, fitted, errors, reference, noise, metrics)
