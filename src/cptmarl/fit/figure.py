"""Figures of a fit and of a recovery, drawn headless (matplotlib's Agg canvas, no pyplot
state), returned as PNG bytes so the caller writes them atomically with the other outputs."""

from __future__ import annotations

import io
import math

import torch

from cptmarl.cpt import utility
from cptmarl.fit.models import weighting_curves

TRAIN, TEST, CURVE, LOSS_CURVE = "#1f77b4", "#ff7f0e", "#d62728", "#2ca02c"


def _png(fig) -> bytes:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()


def fit_figure(result) -> bytes:
    """Three panels: observed against predicted (train and test rows), the fitted utility
    ``u(x)`` over the data's outcomes, and the fitted ``w+(p)``, ``w-(p)``.

    Args:
        result: a [`FitResult`][cptmarl.fit.fitting.FitResult].
    """
    from matplotlib.figure import Figure

    data = result.data
    fig = Figure(figsize=(13.5, 4.2))
    ax_fit, ax_u, ax_w = fig.subplots(1, 3)
    obs, pred = data.observed, result.predicted
    small = len(data) <= 200
    for index, color, label in (
        (result.train_index, TRAIN, "train"),
        (result.test_index, TEST, "test"),
    ):
        if index.numel():
            ax_fit.scatter(
                pred[index].numpy(),
                obs[index].numpy(),
                s=14 if small else 3,
                alpha=0.8 if small else 0.25,
                color=color,
                label=f"{label} ({index.numel()})",
                lw=0,
            )
    lo = float(torch.minimum(obs.min(), pred.min()))
    hi = float(torch.maximum(obs.max(), pred.max()))
    ax_fit.plot([lo, hi], [lo, hi], color="0.4", lw=0.8, ls="--")
    what = "certainty equivalent" if data.kind == "ce" else "P(choose B)"
    ax_fit.set_xlabel(f"predicted {what}")
    ax_fit.set_ylabel(f"observed {what}")
    mse = result.metrics["train_mse"]
    title = f"train MSE {mse:.4g}"
    if result.metrics["test_mse"] is not None:
        title += f", test MSE {result.metrics['test_mse']:.4g}"
    ax_fit.set_title(title, fontsize=10)
    ax_fit.legend(fontsize=8, loc="upper left")

    lots = [data.a] + ([data.b] if data.b is not None else [])
    live = torch.cat([lot.outcomes[lot.probs > 0] for lot in lots])
    x_lo, x_hi = float(live.min()), float(live.max())
    x_lo, x_hi = min(x_lo, -1e-9), max(x_hi, 1e-9)
    x = torch.linspace(x_lo, x_hi, 401, dtype=torch.float64)
    params = result.params
    ax_u.plot(x.numpy(), utility(x, params).numpy(), color=CURVE, label="fitted u(x)")
    ax_u.plot(x.numpy(), x.numpy(), color="0.5", lw=0.8, ls="--", label="u(x) = x")
    ax_u.axhline(0, color="0.8", lw=0.6)
    ax_u.axvline(0, color="0.8", lw=0.6)
    ax_u.set_xlabel("outcome x")
    ax_u.set_ylabel("u(x)")
    desc = f"alpha={result.estimates['alpha']:.3g} beta={result.estimates['beta']:.3g} "
    desc += f"lambda={result.estimates['lam']:.3g}"
    ax_u.set_title(desc, fontsize=10)
    ax_u.legend(fontsize=8, loc="upper left")

    p = torch.linspace(0.0, 1.0, 401, dtype=torch.float64)
    w_plus, w_minus = weighting_curves(result.spec, result.natural, p)
    ax_w.plot(p.numpy(), w_plus.numpy(), color=CURVE, label="w+ (gains)")
    ax_w.plot(p.numpy(), w_minus.numpy(), color=LOSS_CURVE, label="w- (losses)")
    ax_w.plot([0, 1], [0, 1], color="0.5", lw=0.8, ls="--")
    ax_w.set_xlabel("probability p")
    ax_w.set_ylabel("w(p)")
    ax_w.set_title(f"weighting: {result.params.weighting}", fontsize=10)
    ax_w.legend(fontsize=8, loc="upper left")
    fig.suptitle(f"{result.spec.describe()} fitted to {data.source}", fontsize=11)
    fig.tight_layout()
    return _png(fig)


def recovery_figure(recovery) -> bytes:
    """One panel per parameter: refitted against true values, with the identity line.

    Args:
        recovery: a [`RecoveryResult`][cptmarl.fit.fitting.RecoveryResult].
    """
    from matplotlib.figure import Figure

    k = max(1, len(recovery.names))
    cols = min(k, 4)
    rows = math.ceil(k / cols)
    fig = Figure(figsize=(3.4 * cols, 3.2 * rows))
    axes = fig.subplots(rows, cols, squeeze=False).flatten()
    for j, name in enumerate(recovery.names):
        ax = axes[j]
        t = recovery.truth[:, j].numpy()
        f = recovery.fitted[:, j].numpy()
        ax.scatter(t, f, s=14, color=TRAIN, lw=0)
        lo, hi = min(t.min(), f.min()), max(t.max(), f.max())
        ax.plot([lo, hi], [lo, hi], color="0.4", lw=0.8, ls="--")
        err = recovery.errors[name]
        ax.set_title(f"{name}: MAE {err['mae']:.3g}", fontsize=10)
        ax.set_xlabel("true")
        ax.set_ylabel("refitted")
    for ax in axes[len(recovery.names) :]:
        ax.set_visible(False)
    fig.tight_layout()
    return _png(fig)
