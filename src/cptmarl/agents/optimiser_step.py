"""One optimiser step on a stacked network, eager or functional (for ``torch.compile``)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch

from cptmarl.agents.functional_adam import adam_step_
from cptmarl.agents.networks import StackedMLP, groupwise_clip_

#: ``objective(net) -> (losses, aux)``: per-network losses (``[S, N]`` or ``[S, L]``; their sum
#: is minimised) and anything to log.
Objective = Callable[[StackedMLP], tuple[torch.Tensor, object]]


def optimiser_step(
    net: StackedMLP,
    opt: torch.optim.Adam,
    objective: Objective,
    adam_tensors: Sequence[Sequence[torch.Tensor]] | None,
    grad_clip: float | None,
    step: bool = True,
):
    """One step of ``opt`` on ``net`` towards a lower ``objective``; returns its ``aux``
    (callers detach it). ``step=False`` evaluates the objective without gradients.

    Eager (``adam_tensors`` None): autograd for ``net``'s weights alone (other networks the
    loss passes through, such as the critic in an actor loss, get none and autograd skips
    their weight terms), then ``opt.step()``. Functional (``adam_tensors``: the weights and
    ``opt``'s state tensors, [`adam_state`][cptmarl.agents.functional_adam.adam_state]):
    ``torch.func`` gradients with respect to detached copies of the weights, then
    [`adam_step_`][cptmarl.agents.functional_adam.adam_step_] in place, so that
    ``torch.compile`` sees one graph. Gradients are clipped per network to ``grad_clip``.
    """
    if not step:
        with torch.no_grad():
            return objective(net)[1]
    if adam_tensors is None:
        loss, aux = objective(net)
        params = net.tensors()
        grads = torch.autograd.grad(loss.sum(), params)
        if grad_clip is not None:
            groupwise_clip_(grads, grad_clip)
        for p, g in zip(params, grads, strict=True):
            p.grad = g
        opt.step()
        return aux
    params, exp_avgs, exp_avg_sqs, steps = adam_tensors

    def total(tensors):
        loss, aux = objective(net.with_tensors(tensors))
        return loss.sum(), aux

    grads, aux = torch.func.grad(total, has_aux=True)([p.detach() for p in params])
    if grad_clip is not None:
        groupwise_clip_(grads, grad_clip)
    group = opt.param_groups[0]
    adam_step_(
        params,
        grads,
        exp_avgs,
        exp_avg_sqs,
        steps,
        lr=group["lr"],
        betas=group["betas"],
        eps=group["eps"],
    )
    return aux
