"""Global maximisation over an exposure in [0, 1] by grid search and zooms (the casino solvers').

The casino's CPT values are neither concave nor smooth in one exposure (kinks where an outcome
crosses the reference point or two outcomes swap rank), so a local method could stop on the
wrong branch: a grid finds the candidate maxima, zooms refine them.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch

from cptmarl.theory.casino_lottery import F64, TIE_RTOL


def maximise_on_unit_interval(
    value_of: Callable[[torch.Tensor], torch.Tensor],
    n: int,
    grid: int,
    candidates: int,
    zoom_rounds: int,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Global maximiser over [0, 1] of ``n`` functions evaluated together.

    ``value_of(theta [n, k]) -> values [n, k]``. A ``grid``-point search, then ``zoom_rounds``
    21-point zooms (each 10-fold narrower) around the ``candidates`` best local grid maxima and
    around 0. Returns ``(theta [n], value [n])``; among values within
    ``TIE_RTOL`` of the best, the smallest theta.
    """
    t = torch.linspace(0.0, 1.0, grid, dtype=F64)
    vals = value_of(t.expand(n, grid))
    pad = torch.full((n, 1), -math.inf, dtype=F64)
    is_max = (vals >= torch.cat([pad, vals[:, :-1]], 1)) & (
        vals >= torch.cat([vals[:, 1:], pad], 1)
    )
    score = torch.where(is_max, vals, -math.inf)
    top = score.topk(min(candidates, grid), dim=1).indices
    top = torch.cat([torch.zeros_like(top[:, :1]), top], dim=1)  # theta = 0 always competes
    best_t, best_v = t[top], vals.gather(1, top)
    step = 1.0 / (grid - 1)
    lo, hi = (best_t - step).clamp_min(0.0), (best_t + step).clamp_max(1.0)
    u = torch.linspace(0.0, 1.0, 21, dtype=F64)
    for _ in range(zoom_rounds):
        pts = lo.unsqueeze(-1) + (hi - lo).unsqueeze(-1) * u  # [n, c, 21]
        pv = value_of(pts.reshape(n, -1)).reshape(pts.shape)
        j = pv.argmax(dim=-1, keepdim=True)
        cand_t, cand_v = pts.gather(-1, j).squeeze(-1), pv.gather(-1, j).squeeze(-1)
        better = cand_v > best_v
        best_t = torch.where(better, cand_t, best_t)
        best_v = torch.where(better, cand_v, best_v)
        width = (hi - lo) / 20
        lo, hi = (best_t - width).clamp_min(0.0), (best_t + width).clamp_max(1.0)
    return smallest_tied(best_t, best_v)


def smallest_tied(theta: torch.Tensor, value: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per row of ``[n, c]`` candidates: the smallest theta whose value is within
    ``TIE_RTOL`` of the row's best.

    Returns ``(theta [n], value [n])``.
    """
    top = value.max(dim=1, keepdim=True).values
    tied = value >= top - TIE_RTOL * top.abs().clamp_min(1.0)
    j = torch.where(tied, theta, math.inf).argmin(dim=1, keepdim=True)
    return theta.gather(1, j).squeeze(1), value.gather(1, j).squeeze(1)
