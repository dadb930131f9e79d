"""Adam as tensor arithmetic on a ``torch.optim.Adam``'s own state, for the compiled update.

Why: ``torch.compile`` cannot trace through ``loss.backward()`` and ``optimizer.step()``
without breaking the graph, and each break adds guards and calls instead of removing them.
The compiled update therefore takes gradients with ``torch.func`` and steps with this function,
which reads and writes the optimiser's ``exp_avg``, ``exp_avg_sq`` and ``step`` tensors in
place, so that checkpoints, ``--resume`` and the eager path see one and the same optimiser.
The arithmetic is that of PyTorch's fused Adam (no weight decay, no AMSGrad); results agree
with it up to float rounding.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch


def init_adam_state(opt: torch.optim.Adam) -> None:
    """Create the state a fused ``Adam`` creates at its first step, where it has none yet."""
    for group in opt.param_groups:
        for p in group["params"]:
            if opt.state[p]:
                continue
            opt.state[p] = {
                "step": torch.zeros((), dtype=torch.float32, device=p.device),
                "exp_avg": torch.zeros_like(p, memory_format=torch.preserve_format),
                "exp_avg_sq": torch.zeros_like(p, memory_format=torch.preserve_format),
            }


def adam_state(opt: torch.optim.Adam) -> tuple[list[torch.Tensor], ...]:
    """``(params, exp_avgs, exp_avg_sqs, steps)`` of a one-group ``Adam`` (after
    :func:`init_adam_state`), in parameter order."""
    (group,) = opt.param_groups
    params = list(group["params"])
    state = [opt.state[p] for p in params]
    return (
        params,
        [s["exp_avg"] for s in state],
        [s["exp_avg_sq"] for s in state],
        [s["step"] for s in state],
    )


@torch.no_grad()
def adam_step_(
    params: Sequence[torch.Tensor],
    grads: Sequence[torch.Tensor],
    exp_avgs: Sequence[torch.Tensor],
    exp_avg_sqs: Sequence[torch.Tensor],
    steps: Sequence[torch.Tensor],
    *,
    lr: float,
    betas: tuple[float, float],
    eps: float,
) -> None:
    """One Adam step of every ``params[k]`` along ``grads[k]``, all tensors updated in place."""
    beta1, beta2 = betas
    for p, g, m, v, step in zip(params, grads, exp_avgs, exp_avg_sqs, steps, strict=True):
        step.add_(1.0)
        m.lerp_(g, 1.0 - beta1)
        v.mul_(beta2).addcmul_(g, g, value=1.0 - beta2)
        step_size = lr / (1.0 - beta1**step)
        denom = v.sqrt() / (1.0 - beta2**step).sqrt() + eps
        p.sub_(step_size * m / denom)
