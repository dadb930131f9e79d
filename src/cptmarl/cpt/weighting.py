"""Probability weighting functions ``w+`` (gains) and ``w-`` (losses).

Every function here is elementwise, takes probabilities ``p`` of any shape, and returns
``w(p)`` of the broadcast shape of ``p`` and the parameter. Values are guarded so that
``w(p) = 0`` exactly for ``p <= 0`` and ``w(p) = 1`` exactly for ``p >= 1`` (so out-of-range
grid points, as the masked estimator produces, get zero decision weight), and so that
gradients are finite everywhere, including ``p = 0`` and ``p = 1`` (where the derivative of the
inverse-S curves is infinite, the guard gives gradient 0 in ``p`` and in the parameter, which is
exact for the parameter because ``w(0)`` and ``w(1)`` do not depend on it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

from cptmarl.cpt.params import CPTParams


def _as_float_tensor(p: torch.Tensor | float | Sequence[float]) -> torch.Tensor:
    p = torch.as_tensor(p)
    if not torch.is_floating_point(p):
        p = p.to(torch.get_default_dtype())
    return p


def _edges(dtype: torch.dtype) -> tuple[float, float]:
    """Smallest and largest probabilities strictly inside (0, 1) in ``dtype``."""
    info = torch.finfo(dtype)
    return info.tiny, 1.0 - info.eps / 2


def _logs(p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(log p, log(1 - p))`` with ``p`` clamped strictly inside (0, 1) (finite everywhere)."""
    lo, hi = _edges(p.dtype)
    ps = p.clamp(lo, hi)
    return torch.log(ps), torch.log1p(-ps)


def _finish(p: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """Pin ``w = 0`` for ``p <= 0`` and ``w = 1`` for ``p >= 1`` (exact values, zero gradient)."""
    return torch.where(p <= 0, 0.0, torch.where(p >= 1, 1.0, w))


def tk_from_logs(
    log_p: torch.Tensor, log_1mp: torch.Tensor, g: float | torch.Tensor
) -> torch.Tensor:
    """Tversky–Kahneman ``w`` from ``log p`` and ``log(1-p)`` (no edge pinning):
    ``exp(g log p - logaddexp(g log p, g log(1-p)) / g)``."""
    a = log_p * g
    return torch.exp(a - torch.logaddexp(a, log_1mp * g) / g)


def prelec_from_log(log_p: torch.Tensor, a: float | torch.Tensor) -> torch.Tensor:
    """Prelec ``w = exp(-(-log p)^a)`` from ``log p`` (no edge pinning; ``log p < 0``)."""
    return torch.exp(-torch.exp(torch.log(-log_p) * a))


def llo_from_logs(
    log_p: torch.Tensor,
    log_1mp: torch.Tensor,
    g: float | torch.Tensor,
    e: float | torch.Tensor,
) -> torch.Tensor:
    """Linear-in-log-odds ``w`` from ``log p`` and ``log(1-p)`` (no edge pinning):
    ``exp(a - logaddexp(a, g log(1-p)))`` with ``a = log e + g log p``."""
    log_e = torch.log(e) if isinstance(e, torch.Tensor) else math.log(e)
    a = log_p * g + log_e
    return torch.exp(a - torch.logaddexp(a, log_1mp * g))


def prelec2_from_log(
    log_p: torch.Tensor, g: float | torch.Tensor, e: float | torch.Tensor
) -> torch.Tensor:
    """Two-parameter Prelec ``w = exp(-e (-log p)^g)`` from ``log p`` (no edge pinning)."""
    return torch.exp(-torch.exp(torch.log(-log_p) * g) * e)


def tk_weight(p: torch.Tensor, g: float | torch.Tensor) -> torch.Tensor:
    """Tversky–Kahneman (1992) ``w(p) = p^g / (p^g + (1-p)^g)^(1/g)``, computed in log space.

    Args:
        p: probabilities, shape ``[...]`` (values outside [0, 1] are clamped to w=0 / w=1).
        g: parameter (float or tensor broadcasting against ``p``); monotone for g >= 0.2792.
    """
    p = _as_float_tensor(p)
    lp, lq = _logs(p)
    return _finish(p, tk_from_logs(lp, lq, g))


def prelec_weight(p: torch.Tensor, a: float | torch.Tensor) -> torch.Tensor:
    """Prelec (1998) one-parameter ``w(p) = exp(-(-ln p)^a)``.

    Args:
        p: probabilities, shape ``[...]``.
        a: parameter > 0 (float or tensor broadcasting against ``p``).
    """
    p = _as_float_tensor(p)
    lo, hi = _edges(p.dtype)
    return _finish(p, prelec_from_log(torch.log(p.clamp(lo, hi)), a))


def llo_weight(
    p: torch.Tensor, g: float | torch.Tensor, e: float | torch.Tensor = 1.0
) -> torch.Tensor:
    """Goldstein–Einhorn (1987) / linear in log odds ``w(p) = e p^g / (e p^g + (1-p)^g)``.

    ``log(w / (1 - w)) = log e + g log(p / (1 - p))``: ``g`` sets the curvature (inverse S
    for ``g < 1``), ``e`` the elevation (``w(1/2) = e / (1 + e)``).

    Args:
        p: probabilities, shape ``[...]`` (values outside [0, 1] are clamped to w=0 / w=1).
        g: curvature > 0 (float or tensor broadcasting against ``p``).
        e: elevation > 0 (float or tensor broadcasting against ``p``).
    """
    p = _as_float_tensor(p)
    lp, lq = _logs(p)
    return _finish(p, llo_from_logs(lp, lq, g, e))


def prelec2_weight(
    p: torch.Tensor, g: float | torch.Tensor, e: float | torch.Tensor = 1.0
) -> torch.Tensor:
    """Prelec (1998) two-parameter ``w(p) = exp(-e (-ln p)^g)``.

    Args:
        p: probabilities, shape ``[...]``.
        g: curvature > 0 (float or tensor broadcasting against ``p``).
        e: elevation > 0 (larger ``e``: lower ``w``; ``e = 1`` is the one-parameter form).
    """
    p = _as_float_tensor(p)
    lo, hi = _edges(p.dtype)
    return _finish(p, prelec2_from_log(torch.log(p.clamp(lo, hi)), g, e))


def pwl_weight(p: torch.Tensor, L: Sequence[float]) -> torch.Tensor:
    """Piecewise-linear ``w_approx(L, p)``, ``L = [s1, i1, ..., sn, in, bp1, ..., bp(n-1)]``.

    Segment ``k`` is ``s_k * p + i_k`` on ``[bp(k-1), bp(k))`` (``bp0 = 0``, ``bpn = 1``; a
    point on a breakpoint belongs to the right-hand segment). Evaluated as
    ``s1 p + i1 + sum_k [p >= bp_k] ((s_{k+1} - s_k) p + (i_{k+1} - i_k))``: one term per
    segment, no search. Differentiable in ``p`` (the list is a constant).
    """
    p = _as_float_tensor(p)
    L = [float(v) for v in L]
    n = (len(L) + 1) // 3
    s, i, bps = L[0 : 2 * n : 2], L[1 : 2 * n : 2], L[2 * n :]
    w = p * s[0] + i[0]
    for k, bp in enumerate(bps):
        step = p * (s[k + 1] - s[k]) + (i[k + 1] - i[k])
        w = torch.where(p >= bp, w + step, w)
    return _finish(p, w)


def identity_weight(p: torch.Tensor) -> torch.Tensor:
    """``w(p) = p`` on [0, 1] (clamped outside)."""
    p = _as_float_tensor(p)
    return p.clamp(0.0, 1.0)


def _weight(p: torch.Tensor, params: CPTParams, gain: bool) -> torch.Tensor:
    kind = params.weighting
    if kind == "tk":
        return tk_weight(p, params.gamma if gain else params.delta)
    if kind == "prelec":
        return prelec_weight(p, params.gamma if gain else params.delta)
    if kind == "llo":
        if gain:
            return llo_weight(p, params.gamma, params.elevation_gain)
        return llo_weight(p, params.delta, params.elevation_loss)
    if kind == "prelec2":
        if gain:
            return prelec2_weight(p, params.gamma, params.elevation_gain)
        return prelec2_weight(p, params.delta, params.elevation_loss)
    if kind == "identity":
        return identity_weight(p)
    if kind == "pwl":
        return pwl_weight(p, params.pwl_gain if gain else params.pwl_loss)
    raise AssertionError(kind)  # CPTParams validates the kind


def weight_gain(p: torch.Tensor, params: CPTParams) -> torch.Tensor:
    """``w+(p)``: the weighting of gains (``gamma`` and, for ``llo``/``prelec2``,
    ``elevation_gain``; or ``pwl_gain``), elementwise.

    Args:
        p: probabilities, shape ``[...]``.
        params: [`CPTParams`][cptmarl.cpt.CPTParams]; tensor fields broadcast
            against ``p``.

    Returns:
        ``w+(p)``, shape ``broadcast(p, params)``; ``w(0) = 0`` and ``w(1) = 1`` exactly.
    """
    return _weight(p, params, gain=True)


def weight_loss(p: torch.Tensor, params: CPTParams) -> torch.Tensor:
    """``w-(p)``: the weighting of losses (``delta`` and ``elevation_loss``, or ``pwl_loss``);
    see [`weight_gain`][cptmarl.cpt.weighting.weight_gain]."""
    return _weight(p, params, gain=False)
