"""Sorting along the last dim, fast on the CPU and traceable by ``torch.compile``.

Why: torch's CPU sort of many short rows (the 64 atoms of each of a batch's quantile
distributions) costs about 4x numpy's argsort (measured in benchmarks/results/learner.md), and
every distributional update sorts twice. [`sort_last`][cptmarl.cpt.sorting.sort_last] takes the
order from numpy on the
CPU (torch's ``argsort`` elsewhere) and gathers the values with torch, so gradients flow
through the gather as they would through ``torch.sort``. The order is a custom op with a fake
implementation, so that a compiled update calls it as one external kernel.
"""

from __future__ import annotations

import numpy as np
import torch


@torch.library.custom_op("cptmarl::argsort_last", mutates_args=())
def argsort_last(x: torch.Tensor) -> torch.Tensor:
    """Indices ``[..., n]`` (int64) that sort ``x`` ``[..., n]`` ascending along its last dim
    (ties in an unspecified order; nan last). Not differentiable (integer output)."""
    return torch.argsort(x, dim=-1).contiguous()


@argsort_last.register_kernel("cpu")
def _argsort_last_cpu(x: torch.Tensor) -> torch.Tensor:
    if x.dtype == torch.bfloat16:  # numpy has no bfloat16
        return torch.argsort(x, dim=-1).contiguous()
    return torch.from_numpy(np.argsort(x.contiguous().numpy(), axis=-1))


@argsort_last.register_fake
def _argsort_last_fake(x: torch.Tensor) -> torch.Tensor:
    # contiguous, as both kernels return it
    return x.new_empty(x.shape, dtype=torch.long)


def order_last(x: torch.Tensor) -> torch.Tensor:
    """``argsort_last(x)``, calling numpy directly in eager mode on the CPU.

    Why: the custom op's first call imports torch's compiler machinery, 3.5 s measured on the
    2-core machine, which a short command (a ``cptmarl fit`` of 0.6 s) would pay every time.
    Under ``torch.compile`` the custom op is used, as before.
    """
    if x.device.type == "cpu" and x.dtype != torch.bfloat16 and not torch.compiler.is_compiling():
        return torch.from_numpy(np.argsort(x.detach().contiguous().numpy(), axis=-1))
    return argsort_last(x)


def sort_last(x: torch.Tensor) -> torch.Tensor:
    """``x`` ``[..., n]`` sorted ascending along its last dim; differentiable in ``x`` (each
    sorted entry's gradient goes to the entry it came from), like ``torch.sort(x).values``."""
    if x.shape[-1] <= 1:
        return x
    return x.gather(-1, argsort_last(x.detach()))
