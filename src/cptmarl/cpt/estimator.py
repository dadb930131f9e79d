"""Batch CPT estimator: the CPT value of the empirical distribution of samples.

This is the quantile estimator of Prashanth et al. (2016) and what the paper's §4.3
``compute_cpt_integral`` computes with a segment sum over sorted unique utilities. With the
``n`` samples of a row sorted, ``X_(1) <= ... <= X_(n)``:

    C+ = sum_i u+(X_(i)) * [w+((n+1-i)/n) - w+((n-i)/n)]
    C- = sum_i u-(X_(i)) * [w-(i/n) - w-((i-1)/n)]
    C  = C+ - C-,        u+(x) = max(u(x - ref), 0),  u-(x) = max(-u(x - ref), 0)

(``ref = params.ref``, default 0: samples ``>= ref`` are gains).

Cost: one sort along the sample dim
([`cptmarl.cpt.sorting.sort_last`][cptmarl.cpt.sorting.sort_last]) plus elementwise
work; the weighting functions are evaluated once per row on the ``n+1`` grid probabilities
``k/n`` (once in total, and cached, when the weighting parameters are Python floats). Tied
samples get different per-position weights whose sum is the tie's decision weight, so the
result equals the exact CPT value of the empirical lottery
([`cptmarl.cpt.cpt_value`][cptmarl.cpt.cpt_value]).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from typing import NamedTuple

import torch

from cptmarl.cpt.params import NUMERIC_FIELDS, CPTParams
from cptmarl.cpt.sorting import sort_last
from cptmarl.cpt.utility import UTILITY_EPS, has_ref, utility
from cptmarl.cpt.weighting import (
    _logs,
    llo_from_logs,
    prelec2_from_log,
    prelec_from_log,
    tk_from_logs,
    weight_gain,
    weight_loss,
)
from cptmarl.errors import UserError

_FIELDS = NUMERIC_FIELDS
_CACHE: OrderedDict[tuple, tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]] = OrderedDict()
_CACHE_SIZE = 64


_CONSTS: dict[tuple, torch.Tensor] = {}


def _const(value: float, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """A cached 0-d tensor holding ``value`` (no grad), for use as a kernel operand."""
    key = (value, dtype, device)
    t = _CONSTS.get(key)
    if t is None and torch.compiler.is_compiling():
        # a tensor made while tracing (possibly inside torch.func.grad) must not outlive it
        return torch.tensor(value, dtype=dtype, device=device)
    if t is None:
        if len(_CONSTS) > 256:
            _CONSTS.clear()
        with torch.inference_mode(False):
            t = _CONSTS[key] = torch.tensor(value, dtype=dtype, device=device)
    return t


class CPTEstimate(NamedTuple):
    """``value = c_plus - c_minus``; each of shape ``samples.shape`` without ``dim``."""

    value: torch.Tensor
    c_plus: torch.Tensor
    c_minus: torch.Tensor


def _size_message(name: str, size: int, dim: int) -> str:
    return (
        f"tensor parameter {name} has size {size} along the sample dim (dim={dim}); it must "
        "be 1 (e.g. shape [G, 1] for samples [G, B])"
    )


def _align(
    samples: torch.Tensor, params: CPTParams, dim: int, mask: torch.Tensor | None
) -> tuple[torch.Tensor, CPTParams, torch.Tensor | None]:
    """Move ``dim`` last in the samples, the mask and every tensor parameter.

    Tensor parameters broadcast against ``samples`` in its original layout and must have
    size 1 along ``dim`` (e.g. ``[G, 1]`` for samples ``[G, B]`` and ``dim=-1``).
    """
    nd_x = samples.ndim
    if nd_x == 0:
        raise UserError("cpt_estimate needs samples with at least one dimension")
    if not -nd_x <= dim < nd_x:
        raise UserError(f"dim={dim} is out of range for samples of shape {tuple(samples.shape)}")
    tensors = {n: getattr(params, n) for n in _FIELDS}
    tensors = {n: t for n, t in tensors.items() if isinstance(t, torch.Tensor)}
    if dim == -1 or dim == nd_x - 1:
        # Sample dim already last: broadcasting needs no reshaping, only the size-1 check.
        for name, t in tensors.items():
            if t.ndim and t.shape[-1] != 1:
                raise UserError(_size_message(name, t.shape[-1], dim))
        return samples, params, mask
    nd = max([nd_x] + [t.ndim for t in tensors.values()])
    lead = nd - nd_x
    dim_pos = dim % nd_x + lead
    if lead:
        samples = samples.reshape((1,) * lead + samples.shape)
        if mask is not None:
            mask = mask.reshape((1,) * lead + mask.shape)
    samples = samples.movedim(dim_pos, -1)
    if mask is not None:
        mask = mask.movedim(dim_pos, -1)
    if tensors:
        changes = {}
        for name, t in tensors.items():
            t = t.reshape((1,) * (nd - t.ndim) + t.shape).movedim(dim_pos, -1)
            if t.shape[-1] != 1:
                raise UserError(_size_message(name, t.shape[-1], dim))
            changes[name] = t
        params = params.replace(validate=False, **changes)
    return samples, params, mask


def _grid_weights(
    n: int | torch.Tensor, B: int, params: CPTParams, dtype: torch.dtype, device: torch.device
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-position decision weights ``(wg, wl)``, shape ``[..., B]``, for rows of ``n`` kept
    samples sorted to the front. Positions ``i > n`` get weight 0 (their grid probabilities
    fall outside [0, 1], where ``w`` is pinned to 0 or 1).

    With ``r_j = j / n`` (``j = 0..B``) the loss weights use ``w-(r)`` and the gain weights
    ``w+(1 - r)``; for TK and Prelec both come from the same two logs ``log r``, ``log(1-r)``.
    """
    j = torch.arange(B + 1, dtype=dtype, device=device)
    r = j / n  # r[i] = i/n, r[i-1] = (i-1)/n;  1 - r[i-1] = (n+1-i)/n, 1 - r[i] = (n-i)/n
    kind = params.weighting
    if kind in ("tk", "prelec", "llo", "prelec2"):
        lr, l1r = _logs(r)
        if kind == "tk":
            wq = tk_from_logs(l1r, lr, params.gamma)
            wr = tk_from_logs(lr, l1r, params.delta)
        elif kind == "prelec":
            wq = prelec_from_log(l1r, params.gamma)
            wr = prelec_from_log(lr, params.delta)
        elif kind == "llo":
            wq = llo_from_logs(l1r, lr, params.gamma, params.elevation_gain)
            wr = llo_from_logs(lr, l1r, params.delta, params.elevation_loss)
        else:
            wq = prelec2_from_log(l1r, params.gamma, params.elevation_gain)
            wr = prelec2_from_log(lr, params.delta, params.elevation_loss)
        inside = (r > 0) & (r < 1)
        wq = torch.where(inside, wq, (r <= 0).to(wq.dtype))
        wr = torch.where(inside, wr, (r >= 1).to(wr.dtype))
    else:
        wq = weight_gain(1.0 - r, params)
        wr = weight_loss(r, params)
    return wq[..., :-1] - wq[..., 1:], wr[..., 1:] - wr[..., :-1]


def _cached_grid_weights(
    B: int, params: CPTParams, dtype: torch.dtype, device: torch.device
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """``(wg, wl, lam * wl)`` of ``_grid_weights`` for ``n = B``; cached when the weighting
    parameters are floats (the third item is ``None`` when ``lam`` is a tensor)."""
    lam = params.lam
    lam_key = None if isinstance(lam, torch.Tensor) else lam
    shape_fields = ("gamma", "delta", "elevation_gain", "elevation_loss")
    if any(isinstance(getattr(params, name), torch.Tensor) for name in shape_fields):
        wg, wl = _grid_weights(B, B, params, dtype, device)
        return wg, wl, None if lam_key is None else wl * lam_key
    key = (
        B,
        dtype,
        device,
        params.weighting,
        params.gamma,
        params.delta,
        params.elevation_gain,
        params.elevation_loss,
        params.pwl_gain,
        params.pwl_loss,
        lam_key,
    )
    hit = _CACHE.get(key)
    if hit is not None:
        _CACHE.move_to_end(key)
        return hit
    if torch.compiler.is_compiling():  # traced tensors must not enter the cache (see _const)
        with torch.no_grad():
            wg, wl = _grid_weights(B, B, params, dtype, device)
        return wg, wl, None if lam_key is None else wl * lam_key
    with torch.inference_mode(False), torch.no_grad():
        wg, wl = _grid_weights(B, B, params, dtype, device)
        entry = (wg, wl, None if lam_key is None else wl * lam_key)
    _CACHE[key] = entry
    if len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return entry


def _prepare(
    samples: torch.Tensor,
    params: CPTParams,
    dim: int,
    mask: torch.Tensor | None,
    min_count: int = 1,
):
    x = torch.as_tensor(samples)
    if not torch.is_floating_point(x):
        x = x.to(torch.get_default_dtype())
    if mask is not None:
        mask = torch.as_tensor(mask, device=x.device)
        if mask.dtype != torch.bool:
            raise UserError(f"mask must be a bool tensor, got dtype {mask.dtype}")
        if mask.shape != x.shape:
            raise UserError(
                f"mask must have the samples' shape {tuple(x.shape)}, got {tuple(mask.shape)}"
            )
    x, params, mask = _align(x, params, dim, mask)
    B = x.shape[-1]
    shift = has_ref(params)
    if mask is None:
        xs = sort_last(x)
        if shift:  # (after the sort: one ref per row keeps the order)
            xs = xs - params.ref
        wg, wl, wl_lam = _cached_grid_weights(B, params, x.dtype, x.device)
        nonempty = None if min_count <= B else torch.zeros_like(x[..., 0], dtype=torch.bool)
    else:
        key = torch.where(mask, x, torch.full_like(x, float("inf")))
        xs = sort_last(key)
        n = mask.sum(dim=-1, keepdim=True)
        kept = torch.arange(B, device=x.device) < n
        if shift:
            xs = xs - params.ref
        xs = torch.where(kept, xs, torch.zeros_like(xs))
        n_f = n.clamp_min(1).to(x.dtype)
        wg, wl = _grid_weights(n_f, B, params, x.dtype, x.device)
        wl_lam = None
        nonempty = n[..., 0] >= max(int(min_count), 1)
    if shift:  # xs now holds x - ref: the rest of the computation uses reference point 0
        params = params.replace(validate=False, ref=0.0)
    return xs, wg, wl, wl_lam, params, nonempty


def _check_result(value: torch.Tensor, samples: torch.Tensor, mask: torch.Tensor | None) -> None:
    """Raise if ``value`` is not finite (one sync on the small result tensor). A non-finite kept
    sample always makes its row's value non-finite (inf * weight is inf or nan), so checking the
    result is enough; the samples are inspected only to word the error."""
    value = value.detach()
    if math.isfinite(float(value.sum())) or bool(torch.isfinite(value).all()):
        return  # (the sum is one cheap kernel; the second test only guards its overflow)
    x = torch.as_tensor(samples)
    bad = ~torch.isfinite(x)
    if mask is not None:
        bad = bad & torch.as_tensor(mask, device=x.device)
    count = int(bad.sum())
    if count:
        raise UserError(
            f"cpt_estimate: {count} sample(s) are not finite (nan or inf); pass finite "
            "returns (or mask them out)"
        )
    raise UserError(
        f"cpt_estimate: the CPT value overflowed {value.dtype} (samples too large; "
        "use float64 or rescale)"
    )


def _weighted_sum(
    xs: torch.Tensor,
    wg: torch.Tensor,
    wl: torch.Tensor,
    params: CPTParams,
    eps: float,
    wl_lam: torch.Tensor | None = None,
) -> torch.Tensor:
    """``sum_i u(xs_i) * (wg_i if xs_i >= 0 else wl_i)`` along the last dim, with ``lam`` folded
    into the loss weights (same formula as ``cptmarl.cpt.utility``, fewer
    kernels)."""
    a, b = params.alpha, params.beta
    # 0-d constant tensors (cached per dtype/device): comparing or multiplying with a Python
    # scalar costs an extra dtype-conversion kernel per call on CPU.
    gain = xs >= _const(0.0, xs.dtype, xs.device)
    log_c = torch.log(xs.abs().clamp_min(eps))
    if not isinstance(a, torch.Tensor) and not isinstance(b, torch.Tensor):
        if a == b:
            k = None if a == 1.0 else log_c.mul_(_const(a - 1.0, xs.dtype, xs.device)).exp_()
        else:
            # (a 0-d python-scalar where would round the exponents to the default dtype)
            k = (log_c * torch.where(gain, torch.full_like(log_c, a - 1.0), b - 1.0)).exp_()
    elif a is b:  # one tensor for both curvatures (e.g. the learner's transforms)
        k = torch.exp(log_c * (a - 1.0))
    else:
        k = torch.where(gain, torch.exp(log_c * (a - 1.0)), torch.exp(log_c * (b - 1.0)))
    coef = torch.where(gain, wg, wl * params.lam if wl_lam is None else wl_lam)
    y = xs * coef
    return y.sum(dim=-1) if k is None else torch.linalg.vecdot(y, k)


def cpt_estimate(
    samples: torch.Tensor,
    params: CPTParams,
    dim: int = -1,
    mask: torch.Tensor | None = None,
    *,
    check_finite: bool = True,
    eps: float = UTILITY_EPS,
    min_count: int = 1,
) -> torch.Tensor:
    """CPT value of the empirical distribution of ``samples`` along ``dim``, batched.

    Args:
        samples: ``[..., B, ...]`` real outcomes (float32 or float64, any device); the ``B``
            samples of each row lie along ``dim``; all other dims are batch dims.
        params: [`CPTParams`][cptmarl.cpt.CPTParams]. Float fields apply to every row. Tensor
            fields broadcast
            against ``samples`` in its own layout and must have size 1 along ``dim``: for
            samples ``[G, B]`` (``dim=-1``) a field of shape ``[G, 1]`` gives row ``g`` its own
            parameter (see [`cptmarl.cpt.stack_params`][cptmarl.cpt.stack_params]); a field with
            more dims than the
            samples adds leading batch dims.
        dim: the sample dim.
        mask: optional bool tensor of the samples' shape: ``True`` = keep. Each row's value is
            that of the empirical distribution of its kept samples only (``n`` = the row's
            count of ``True``; masked-out entries get zero decision weight and zero gradient,
            and may hold anything, even nan). A row with no kept sample gives 0.0.
        check_finite: raise ``UserError`` if a kept sample is
            nan/inf (or the value
            overflows); costs one device sync on the result; ``False`` skips it.
        eps: the utility's linear region (see ``cptmarl.cpt.utility``).
        min_count: rows with fewer (kept) samples than this give 0.0, the neutral value
            (e.g. "too few terminal rows in the batch"). Default 1.

    Returns:
        ``C`` of shape ``broadcast(samples, params)`` with ``dim`` removed; dtype of the
        samples (promoted with tensor parameters). Differentiable in the samples and in every
        tensor parameter; gradients are finite everywhere, including at 0 and at ties.

    Cost: one sort, ``O(B log B)`` per row, no Python loop over samples.
    """
    xs, wg, wl, wl_lam, params, nonempty = _prepare(samples, params, dim, mask, min_count)
    value = _weighted_sum(xs, wg, wl, params, eps, wl_lam)
    if nonempty is not None:
        value = torch.where(nonempty, value, torch.zeros_like(value))
    if check_finite:
        _check_result(value, samples, mask)
    return value


def cpt_estimate_parts(
    samples: torch.Tensor,
    params: CPTParams,
    dim: int = -1,
    mask: torch.Tensor | None = None,
    *,
    check_finite: bool = True,
    eps: float = UTILITY_EPS,
    min_count: int = 1,
) -> CPTEstimate:
    """[`cpt_estimate`][cptmarl.cpt.estimator.cpt_estimate] split into gains and losses:
    ``CPTEstimate(value, c_plus, c_minus)``
    with ``value = c_plus - c_minus`` and ``c_plus, c_minus >= 0``; same arguments and shapes."""
    xs, wg, wl, _, params, nonempty = _prepare(samples, params, dim, mask, min_count)
    u = utility(xs, params, eps=eps)
    gain = xs >= 0
    zero = torch.zeros_like(u)
    c_plus = (torch.where(gain, u, zero) * wg).sum(dim=-1)
    c_minus = (torch.where(gain, zero, -u) * wl).sum(dim=-1)
    if nonempty is not None:
        c_plus = torch.where(nonempty, c_plus, torch.zeros_like(c_plus))
        c_minus = torch.where(nonempty, c_minus, torch.zeros_like(c_minus))
    value = c_plus - c_minus
    if check_finite:
        _check_result(value, samples, mask)
    return CPTEstimate(value, c_plus, c_minus)
