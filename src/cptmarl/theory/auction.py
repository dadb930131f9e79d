"""First-price auction theory for CPT bidders: best responses and the symmetric equilibrium.

Setting (DESIGN.md §4): private values ``v ~ U(0, v_max)``, the highest bid wins and pays its
bid. A bidder with value ``v`` who bids ``b`` faces the two-outcome lottery

    win:  v - b   with probability F(b)          lose:  0   with probability 1 - F(b)

and a CPT bidder ranks bids by the CPT value of that lottery relative to its reference point
``params.ref`` (with ``ref > 0`` losing is a loss, and so is a win worth less than ``ref``). All
values come from [`cptmarl.cpt.cpt_value_batched`][], the same exact lottery value as
[`cptmarl.cpt.cpt_value`][], so gains, losses and the reference point are handled by one code
path.

* [`best_response`][cptmarl.theory.best_response]: the global maximiser of that CPT value
  against ``n_opponents`` who bid ``slope * v``
  (``F(b) = min(1, b / (slope * v_max))^n_opponents``), by a grid search over
  ``[0, min(v, slope * v_max)]`` and a local refinement of the best candidates. Bids above ``v``
  or above the sure-win bid ``slope * v_max`` are dominated and never searched.
* [`symmetric_equilibrium`][cptmarl.theory.symmetric_equilibrium]:
  ``b(v) = v - int_0^v [w+(G(s)) / w+(G(v))]^(1/alpha) ds``, ``G(s) = (s / v_max)^(N-1)``, the
  symmetric equilibrium of ``N`` identical CPT bidders with reference point 0 (it solves
  ``b' = (v - b) / alpha * d/dv ln w+(G(v))``, ``b(0) = 0``), by tanh-sinh quadrature.
* [`bayes_nash_bid`][cptmarl.theory.bayes_nash_bid]: ``(N - 1) v / N``, the risk-neutral
  equilibrium.

Every function takes values as a float, a sequence or a tensor and returns float64 tensors of
the same shape.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import torch

from cptmarl.cpt import CPTParams, cpt_value_batched, weight_gain
from cptmarl.cpt.utility import has_ref
from cptmarl.errors import UserError

F64 = torch.float64


class BestResponse(NamedTuple):
    """Best responses, one per value (float64, the values' shape)."""

    bid: torch.Tensor
    #: CPT value of the lottery the best-response bid gives.
    cpt_value: torch.Tensor
    #: probability that the best-response bid wins.
    win_prob: torch.Tensor


def _values(values: Any, v_max: float) -> torch.Tensor:
    _check_positive("v_max", v_max)
    try:
        v = torch.as_tensor(values, dtype=F64)
    except (TypeError, ValueError, RuntimeError):
        raise UserError(f"values must be numbers, got {values!r}") from None
    if not bool(torch.isfinite(v).all()) or bool(((v < 0) | (v > v_max)).any()):
        raise UserError(f"values must lie in [0, v_max={v_max:g}], got {v.flatten().tolist()}")
    return v


def _check_positive(name: str, value: Any) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if not ok or not math.isfinite(value) or value <= 0:
        raise UserError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def _check_count(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise UserError(f"{name} must be an integer >= {low}, got {value!r}")
    return value


def _check_scalar_params(params: Any) -> CPTParams:
    if not isinstance(params, CPTParams):
        raise UserError(f"params must be a CPTParams, got {type(params).__name__}")
    if not params.is_scalar:
        raise UserError("the auction theory needs parameters holding one value each")
    return params


def bayes_nash_bid(values: Any, n_bidders: int, v_max: float = 100.0) -> torch.Tensor:
    """Risk-neutral symmetric Bayes–Nash bid ``(N - 1) v / N`` (values ~ U(0, v_max))."""
    _check_count("n_bidders", n_bidders, 2)
    return _values(values, v_max) * ((n_bidders - 1) / n_bidders)


def win_probability(
    bids: torch.Tensor, n_opponents: int, opponent_slope: float, v_max: float = 100.0
) -> torch.Tensor:
    """``F(b) = min(1, b / (slope * v_max))^n``: the probability that ``b`` beats ``n``
    opponents whose values are U(0, v_max) and who bid ``slope * value`` (ties have probability
    0). Args: ``bids`` any shape; returns the same shape."""
    cap = opponent_slope * v_max
    return (torch.as_tensor(bids, dtype=F64) / cap).clamp(0.0, 1.0) ** n_opponents


def bid_cpt_value(
    values: torch.Tensor,
    bids: torch.Tensor,
    params: CPTParams,
    n_opponents: int,
    opponent_slope: float,
    v_max: float = 100.0,
) -> torch.Tensor:
    """CPT value of bidding ``b`` with value ``v``: the lottery ``{v - b: F(b), 0: 1 - F(b)}``
    relative to ``params.ref``. ``values`` and ``bids`` broadcast; returns their shape."""
    v = torch.as_tensor(values, dtype=F64)
    v, b = torch.broadcast_tensors(v, torch.as_tensor(bids, dtype=F64))
    f = win_probability(b, n_opponents, opponent_slope, v_max)
    outcomes = torch.stack([v - b, torch.zeros_like(v)], dim=-1)
    probs = torch.stack([f, 1.0 - f], dim=-1)
    return cpt_value_batched(outcomes, probs, params)


def best_response(
    values: Any,
    params: CPTParams,
    n_opponents: int = 1,
    opponent_slope: float | None = None,
    v_max: float = 100.0,
    *,
    grid: int = 2001,
    candidates: int = 3,
    refine_rounds: int = 3,
    bisections: int = 40,
) -> BestResponse:
    """A CPT bidder's best response to ``n_opponents`` bidders who bid ``opponent_slope * v``.

    Args:
        values: the bidder's values in ``[0, v_max]``, any shape.
        params: its [`CPTParams`][cptmarl.cpt.CPTParams] (one value per field; ``ref`` any).
        n_opponents: number of opponents (>= 1).
        opponent_slope: opponents bid ``slope * value``; default the Bayes–Nash slope
            ``n / (n + 1)`` of ``N = n + 1`` bidders.
        v_max: values are U(0, v_max).
        grid: grid points over ``[0, min(v, slope * v_max)]`` (both ends included: bidding 0,
            and the bid that wins for sure or leaves nothing).
        candidates: how many of the best local grid maxima are refined (a best response can
            jump between branches; refining several keeps the global one).
        refine_rounds: each round searches 21 points over the bracket around a candidate and
            shrinks it 10-fold.
        bisections: then the bracket is bisected on the sign of ``dC/db`` this many times
            (40: the bid to about ``1e-12 * hi / grid``, far below float64's value resolution).

    Returns:
        [`BestResponse`][cptmarl.theory.BestResponse] ``(bid, cpt_value, win_prob)``, float64
        tensors of the values' shape. Where several bids are equally good (e.g. ``v = 0``) the
        smallest is returned.
    """
    params = _check_scalar_params(params)
    _check_count("n_opponents", n_opponents, 1)
    _check_count("grid", grid, 3)
    _check_count("candidates", candidates, 1)
    _check_count("refine_rounds", refine_rounds, 0)
    _check_count("bisections", bisections, 0)
    slope = n_opponents / (n_opponents + 1) if opponent_slope is None else opponent_slope
    _check_positive("opponent_slope", slope)
    # the bisection below needs autograd, also when called under no_grad / inference_mode
    with torch.inference_mode(False), torch.enable_grad():
        v = _values(values, v_max).clone()
        return _best_response(
            v, params, n_opponents, slope, v_max, grid, candidates, refine_rounds, bisections
        )


def _best_response(
    v: torch.Tensor,
    params: CPTParams,
    n_opponents: int,
    slope: float,
    v_max: float,
    grid: int,
    candidates: int,
    refine_rounds: int,
    bisections: int,
) -> BestResponse:
    shape = v.shape
    v = v.reshape(-1)

    def value_of(bids: torch.Tensor) -> torch.Tensor:  # bids [V, K] -> CPT [V, K]
        return bid_cpt_value(v.unsqueeze(1), bids, params, n_opponents, slope, v_max)

    hi = torch.minimum(v, torch.full_like(v, slope * v_max))  # [V]
    k = candidates if grid > candidates else grid
    t = torch.linspace(0.0, 1.0, grid, dtype=F64)
    bids = hi.unsqueeze(1) * t  # [V, K]
    vals = value_of(bids)
    # local maxima of the grid (endpoints count), best first
    left = torch.cat([torch.full_like(vals[:, :1], -math.inf), vals[:, :-1]], dim=1)
    right = torch.cat([vals[:, 1:], torch.full_like(vals[:, :1], -math.inf)], dim=1)
    is_max = (vals >= left) & (vals >= right)
    score = torch.where(is_max, vals, torch.full_like(vals, -math.inf))
    top = score.topk(k, dim=1).indices.sort(dim=1).values  # [V, k] ascending index (ties: low bid)
    step = hi.unsqueeze(1) / (grid - 1)
    centre = bids.gather(1, top)
    lo = (centre - step).clamp_min(0.0)
    up = torch.minimum(centre + step, hi.unsqueeze(1))
    u = torch.linspace(0.0, 1.0, 21, dtype=F64)
    best_b, best_val = centre, vals.gather(1, top)
    for _ in range(refine_rounds):
        pts = lo.unsqueeze(-1) + (up - lo).unsqueeze(-1) * u  # [V, k, 21]
        pv = value_of(pts.reshape(len(v), -1)).reshape(pts.shape)
        j = pv.argmax(dim=-1, keepdim=True)
        cand_b, cand_v = pts.gather(-1, j).squeeze(-1), pv.gather(-1, j).squeeze(-1)
        better = cand_v > best_val
        best_b = torch.where(better, cand_b, best_b)
        best_val = torch.where(better, cand_v, best_val)
        width = (up - lo) / 20
        lo = (best_b - width).clamp_min(0.0)
        up = torch.minimum(best_b + width, hi.unsqueeze(1))
    # Comparing values cannot place a smooth maximum closer than ~sqrt(eps) (the values are
    # equal to rounding there); bisecting on the sign of dC/db (exact to full precision, from
    # autograd) can. It also converges onto a kink (e.g. where v - b = ref) or an endpoint.
    for _ in range(bisections):
        mid = (0.5 * (lo + up)).detach().requires_grad_(True)
        (slope_b,) = torch.autograd.grad(value_of(mid).sum(), mid)
        rising = slope_b > 0
        lo = torch.where(rising, mid.detach(), lo)
        up = torch.where(rising, up, mid.detach())
    if bisections:
        b_bis = 0.5 * (lo + up)
        v_bis = value_of(b_bis)
        keep = v_bis >= best_val - 1e-13 * best_val.abs().clamp_min(1.0)
        best_b = torch.where(keep, b_bis, best_b)
        best_val = torch.where(keep, v_bis, best_val)
    pick = best_val.argmax(dim=1, keepdim=True)  # first maximum: the lowest candidate bid
    bid = best_b.gather(1, pick).squeeze(1).detach()
    value = best_val.gather(1, pick).squeeze(1).detach()
    win = win_probability(bid, n_opponents, slope, v_max)
    return BestResponse(bid.reshape(shape), value.reshape(shape), win.reshape(shape))


def _tanh_sinh(level: int = 6) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Nodes on (0, 1) as ``(t, 1 - t)`` (both kept exact near their ends) and weights of the
    tanh-sinh rule for ``int_0^1 f(t) dt``; step ``2^-level``."""
    h = 2.0**-level
    k = torch.arange(-int(6.5 / h), int(6.5 / h) + 1, dtype=F64) * h
    s = 0.5 * math.pi * torch.sinh(k)
    t = 1.0 / (1.0 + torch.exp(-2.0 * s))  # (1 + tanh s) / 2
    one_minus_t = 1.0 / (1.0 + torch.exp(2.0 * s))
    w = h * 0.5 * math.pi * torch.cosh(k) / torch.cosh(s) ** 2 / 2.0
    keep = (t > 0) & (one_minus_t > 0) & (w > 0)
    return t[keep], one_minus_t[keep], w[keep]


def symmetric_equilibrium(
    values: Any, params: CPTParams, n_bidders: int = 2, v_max: float = 100.0, *, level: int = 7
) -> torch.Tensor:
    """Symmetric equilibrium bid of ``N`` identical CPT bidders (reference point 0).

    ``b(v) = v - int_0^v [w+(G(s)) / w+(G(v))]^(1/alpha) ds`` with ``G(s) = (s / v_max)^(N-1)``
    (DESIGN.md §4), computed by tanh-sinh quadrature (``level``: step ``2^-level``; the default
    is accurate to about 1e-12 relative). With identity parameters it is ``(N - 1) v / N``.

    Args:
        values: values in ``[0, v_max]``, any shape.
        params: [`CPTParams`][cptmarl.cpt.CPTParams] with one value per field and ``ref = 0``
            (only ``alpha`` and ``w+`` enter: every outcome is a gain).
        n_bidders: ``N >= 2``.
        v_max: values are U(0, v_max).

    Returns:
        bids, float64, the values' shape.
    """
    params = _check_scalar_params(params)
    if has_ref(params) and float(params.ref) != 0.0:
        raise UserError(
            f"symmetric_equilibrium needs reference point 0 (params.ref = {float(params.ref):g}): "
            "the closed form holds only when every outcome is a gain"
        )
    _check_count("n_bidders", n_bidders, 2)
    v = _values(values, v_max)
    shape = v.shape
    v = v.reshape(-1, 1)
    alpha = float(params.alpha)
    t, _, w = _tanh_sinh(level)
    s = v * t  # [V, Q] nodes on (0, v)

    def log_w(x: torch.Tensor) -> torch.Tensor:
        return torch.log(weight_gain((x / v_max) ** (n_bidders - 1), params))

    with torch.no_grad():
        ratio = torch.exp((log_w(s) - log_w(v)) / alpha)  # exp(-inf) = 0 where w+(G(s)) = 0
        integral = v.squeeze(1) * (ratio * w).sum(dim=1)
    bid = torch.where(v.squeeze(1) > 0, v.squeeze(1) - integral, torch.zeros_like(integral))
    return bid.reshape(shape)
