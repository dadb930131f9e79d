"""Adaptive CPT parameters (paper §5.2): alpha, lambda, gamma+, gamma- as learnable tensors.

Each parameter lives in an open interval by construction: ``x = lo + (hi - lo) * sigmoid(raw)``.
The intervals keep the utility finite and the Tversky-Kahneman weighting monotone
(its parameter must be >= 0.2792). beta stays fixed, as in the paper.

The secondary loss of one agent is ``d * kappa * L_b + rho * L_r`` with

* ``L_b`` = mean squared gap between the CPT-adjusted critic target (observability form) and the
  plain Bellman target on a sampled batch — how far the risk transform pulls values;
* ``L_r`` = ``-Phi``, minus the CPT value of the batch's terminal episode returns under the
  current parameters (our reading of the paper's return term: the parameters drift towards
  profiles that value the experienced returns more);
* ``d = 1 + |L_b^t - L_b^{t-1}|``, the change of ``L_b`` since the previous update (detached).

It is minimised by plain SGD so that kappa and rho really set the step size (Adam would
cancel them).
"""

from __future__ import annotations

import torch
from torch import nn

from cptmarl.cpt import CPTParams

#: Open intervals of the learnable parameters.
BOUNDS: dict[str, tuple[float, float]] = {
    "alpha": (0.05, 2.0),
    "lam": (0.05, 10.0),
    "gamma": (0.28, 2.0),
    "delta": (0.28, 2.0),
}


def _to_raw(x: torch.Tensor, lo: float, hi: float) -> torch.Tensor:
    eps = 1e-4
    frac = ((x - lo) / (hi - lo)).clamp(eps, 1 - eps)
    return torch.log(frac) - torch.log1p(-frac)


class AdaptiveParams(nn.Module):
    """Learnable stacked CPT parameters ``[S, N, 1]``; neutral agents stay at their values.

    Args:
        initial: stacked CPT parameters (tensor fields ``[S, N, 1]``).
        is_cpt: ``[S, N]`` bool; only these agents adapt.
    """

    def __init__(self, initial: CPTParams, is_cpt: torch.Tensor) -> None:
        super().__init__()
        self.weighting = initial.weighting
        # pwl weighting has no gamma/delta to learn: only alpha and lambda adapt.
        self.pwl = {"pwl_gain": initial.pwl_gain, "pwl_loss": initial.pwl_loss}
        names = ("alpha", "lam") if initial.weighting == "pwl" else tuple(BOUNDS)
        self.register_buffer("beta", initial.beta.detach().clone())
        self.ref = initial.ref  # the reference point does not adapt (a float or [S, N, 1])
        self.register_buffer("mask", is_cpt.unsqueeze(-1).clone())
        self.register_buffer("prev_bellman_gap", torch.full_like(initial.alpha, float("nan")))
        self.raw = nn.ParameterDict()
        for name, (lo, hi) in BOUNDS.items():
            value = getattr(initial, name).detach()
            self.register_buffer(f"fixed_{name}", value.clone())
            if name in names:
                self.raw[name] = nn.Parameter(_to_raw(value, lo, hi))

    def value(self, name: str) -> torch.Tensor:
        if name not in self.raw:
            return getattr(self, f"fixed_{name}")
        lo, hi = BOUNDS[name]
        learned = lo + (hi - lo) * torch.sigmoid(self.raw[name])
        return torch.where(self.mask, learned, getattr(self, f"fixed_{name}"))

    def params(self) -> CPTParams:
        """Current parameters, differentiable in the raw tensors."""
        return CPTParams(
            alpha=self.value("alpha"),
            beta=self.beta,
            ref=self.ref,
            lam=self.value("lam"),
            gamma=self.value("gamma"),
            delta=self.value("delta"),
            weighting=self.weighting,
            **(self.pwl if self.weighting == "pwl" else {}),
            validate=False,  # in range by construction; validating would sync every call
        )

    def secondary_loss(
        self, bellman_gap: torch.Tensor, phi: torch.Tensor, kappa: float, rho: float
    ) -> torch.Tensor:
        """``sum over CPT agents of d * kappa * L_b + rho * L_r`` with ``L_r = -Phi``.

        bellman_gap (``L_b``) and phi: ``[S, N]``, differentiable in the parameters. Also stores
        ``L_b`` for the next call's ``d``.
        """
        gap = bellman_gap.unsqueeze(-1)
        prev = self.prev_bellman_gap
        d = 1.0 + torch.where(torch.isnan(prev), torch.zeros_like(prev), (gap - prev).abs())
        loss = d.detach() * kappa * gap - rho * phi.unsqueeze(-1)
        self.prev_bellman_gap.copy_(gap.detach())
        return (loss * self.mask).sum()
