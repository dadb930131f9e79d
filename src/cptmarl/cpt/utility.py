"""The CPT value function (utility) ``u`` and its inverse.

``u(x) = x^alpha`` for ``x >= 0`` and ``u(x) = -lam * (-x)^beta`` for ``x < 0`` (losses keep
their negative sign). With a reference point ``ref`` ([`CPTParams`][cptmarl.cpt.CPTParams] field,
default 0) an
outcome ``x`` is valued ``u(x - ref)``: [`utility`][cptmarl.cpt.utility.utility] returns ``u(x -
ref)`` and
[`inverse_utility`][cptmarl.cpt.utility.inverse_utility] its inverse ``ref + u^{-1}(v)``; below,
``x`` stands for ``x - ref``.

The derivative of ``x^alpha`` is infinite at 0 when ``alpha < 1``; to keep gradients finite
everywhere, ``u`` is evaluated as

    u(x) = x * c^(alpha - 1)           (gains),     c = max(|x|, eps)
    u(x) = lam * x * c^(beta - 1)      (losses),

which equals the power law exactly for ``|x| >= eps`` and is the straight line through 0 and
``u(+-eps)`` for ``|x| < eps`` (``eps = 1e-35`` by default: far below any return, above
float32's smallest normal number). ``u(0) = 0`` exactly, and at ``x = 0`` the gradient is the
gains-side slope ``eps^(alpha-1)``: large but finite, never NaN. The power is computed as
``exp((alpha - 1) * log c)``, whose backward pass never forms ``c^(alpha-2)`` (which overflows
float32 for tiny ``c``; ``torch.pow``'s backward does form it), and which is also several times
faster than ``torch.pow`` on CPU.
"""

from __future__ import annotations

import torch

from cptmarl.cpt.params import CPTParams

#: Below this magnitude the utility is linear (see the module docstring).
UTILITY_EPS = 1e-35


def _power_factor(log_c: torch.Tensor, exponent: float | torch.Tensor) -> torch.Tensor:
    """``c^exponent`` from ``log c`` (``exp(exponent * log c)``); 1 when the exponent is 0."""
    if isinstance(exponent, torch.Tensor):
        return torch.exp(log_c * exponent)
    if exponent == 0.0:
        return torch.ones_like(log_c)
    return torch.exp(log_c * exponent)


def has_ref(params: CPTParams) -> bool:
    """True when the reference point is not the float 0 (a tensor ``ref`` always counts)."""
    ref = params.ref
    return isinstance(ref, torch.Tensor) or ref != 0.0


def utility(x: torch.Tensor, params: CPTParams, *, eps: float = UTILITY_EPS) -> torch.Tensor:
    """Elementwise CPT utility ``u(x - ref)`` (``ref = params.ref``, default 0).

    Args:
        x: outcomes, any shape ``[...]``, floating point.
        params: [`CPTParams`][cptmarl.cpt.CPTParams]; tensor fields must broadcast against ``x``.
        eps: magnitude below which ``u`` is linear (keeps ``du/dx`` finite at ``x = ref``).

    Returns:
        ``u(x - ref)``, shape ``broadcast(x, params)``; differentiable in ``x`` and in every
        tensor parameter (``ref`` included), with finite gradients everywhere (also at
        ``x = ref``).
    """
    x = torch.as_tensor(x)
    if not torch.is_floating_point(x):
        x = x.to(torch.get_default_dtype())
    if has_ref(params):
        x = x - params.ref
    log_c = torch.log(x.abs().clamp_min(eps))
    gain = x >= 0
    a, b, lam = params.alpha, params.beta, params.lam
    same = a is b or (
        not isinstance(a, torch.Tensor) and not isinstance(b, torch.Tensor) and a == b
    )
    if same:
        u = x * _power_factor(log_c, a - 1.0)
        return torch.where(gain, u, u * lam)
    k_gain = _power_factor(log_c, a - 1.0)
    k_loss = _power_factor(log_c, b - 1.0) * lam
    return x * torch.where(gain, k_gain, k_loss)


def inverse_utility(v: torch.Tensor, params: CPTParams) -> torch.Tensor:
    """Elementwise inverse of [`utility`][cptmarl.cpt.utility.utility]: ``ref + v^(1/alpha)`` for
    ``v >= 0``,
    ``ref - (-v/lam)^(1/beta)`` else.

    Used for certainty equivalents. Args: ``v`` any shape; returns the same shape.
    """
    v = torch.as_tensor(v)
    if not torch.is_floating_point(v):
        v = v.to(torch.get_default_dtype())
    gain = v >= 0
    one = torch.ones_like(v)
    pos = torch.where(gain, v, one).pow(1.0 / params.alpha)
    neg = -(torch.where(gain, one, -v) / params.lam).pow(1.0 / params.beta)
    out = torch.where(gain, pos, neg)
    return out + params.ref if has_ref(params) else out
