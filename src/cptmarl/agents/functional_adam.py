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

import math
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
    [`init_adam_state`][cptmarl.agents.functional_adam.init_adam_state]), in parameter order."""
    (group,) = opt.param_groups
    params = list(group["params"])
    state = [opt.state[p] for p in params]
    return (
        params,
        [s["exp_avg"] for s in state],
        [s["exp_avg_sq"] for s in state],
        [s["step"] for s in state],
    )


@torch.library.custom_op("cptmarl::adam_scales", mutates_args=())
def adam_scales(
    step: torch.Tensor, lr: float, beta1: float, beta2: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Adam's step-dependent scalars after ``step`` steps: ``lr / (1 - beta1**step)`` and
    ``sqrt(1 - beta2**step)``, 0-d tensors.

    Why an opaque op: inductor fuses these 0-d computations into the loop over a parameter's
    entries and evaluates the two ``pow`` once per vector of 8 floats, which made a compiled
    Adam step 2.6x slower than torch's fused Adam (2.25 ms against 5.86 ms for the 706720
    weights of a theory auction's critics on one thread). Computed here, they are two
    buffers the loop only reads. In float64 (as torch's fused Adam on the CPU): ``1 - beta2**step``
    loses most of its float32 digits to cancellation in the first steps.
    """
    s = step.to(torch.float64)
    return (lr / (1.0 - beta1**s)).to(step.dtype), (1.0 - beta2**s).sqrt().to(step.dtype)


@adam_scales.register_kernel("cpu")
def _adam_scales_cpu(step, lr, beta1, beta2):
    # Python floats (float64) on the CPU, where reading the step costs no sync: the op's call
    # from a compiled update takes about 0.13 ms this way, 0.22 ms with the tensor ops above
    n = float(step)
    return (
        torch.tensor(lr / (1.0 - beta1**n), dtype=step.dtype),
        torch.tensor(math.sqrt(1.0 - beta2**n), dtype=step.dtype),
    )


@adam_scales.register_fake
def _adam_scales_fake(step, lr, beta1, beta2):
    return step.new_empty(()), step.new_empty(())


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
    """One Adam step of every ``params[k]`` along ``grads[k]``, all tensors updated in place.

    Every parameter must have taken the same number of steps, as torch's Adam steps all the
    parameters of a group together: the step-dependent scalars come from ``steps[0]``.
    """
    beta1, beta2 = betas
    for step in steps:
        step.add_(1.0)
    step_size, bias_correction2_sqrt = adam_scales(steps[0], lr, beta1, beta2)
    for p, g, m, v in zip(params, grads, exp_avgs, exp_avg_sqs, strict=True):
        m.lerp_(g, 1.0 - beta1)
        v.mul_(beta2).addcmul_(g, g, value=1.0 - beta2)
        denom = v.sqrt() / bias_correction2_sqrt + eps
        p.sub_(step_size * m / denom)
