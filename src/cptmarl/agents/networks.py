"""Stacked MLPs: G independent networks (agents x seeds) evaluated as one batched matmul.

A [`StackedMLP`][cptmarl.agents.networks.StackedMLP] holds, per layer, weights ``[G, in, out]`` and
biases ``[G, 1, out]``; ``forward(x)`` takes ``[G, B, in]`` and returns ``[G, B, out]``. Group ``g``
never sees another group's weights or inputs, so stacking is only a speed device: each group trains
exactly as a separate network would (Adam is elementwise, and losses are summed over groups).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn


class StackedMLP(nn.Module):
    """``G`` independent MLPs ``in_dim -> hidden... -> out_dim`` with ReLU between layers.

    Args:
        groups: number of independent networks ``G``.
        in_dim, out_dim: input and output widths.
        hidden: hidden layer widths (the paper uses ``(128, 128)``).
        out_tanh: squash the output with ``tanh`` (actors: actions in [-1, 1]).
        generators: one ``torch.Generator`` per block of consecutive groups (e.g. one per
            seed, each initialising that seed's ``G / len(generators)`` agent networks), so that
            a seed's initial weights do not depend on which other seeds are stacked beside it.
    """

    def __init__(
        self,
        groups: int,
        in_dim: int,
        hidden: Sequence[int],
        out_dim: int,
        out_tanh: bool = False,
        generators: Sequence[torch.Generator] | None = None,
        device: torch.device | str = "cpu",
    ) -> None:
        super().__init__()
        self.groups, self.out_tanh = groups, out_tanh
        widths = [in_dim, *hidden, out_dim]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(widths[:-1], widths[1:], strict=True):
            self.weights.append(nn.Parameter(torch.empty(groups, fan_in, fan_out, device=device)))
            self.biases.append(nn.Parameter(torch.empty(groups, 1, fan_out, device=device)))
        self.reset_parameters(generators)

    @torch.no_grad()
    def reset_parameters(self, generators: Sequence[torch.Generator] | None = None) -> None:
        """PyTorch's ``nn.Linear`` default: weights and biases ~ U(-1/sqrt(fan_in), +...)."""
        gens = list(generators) if generators else [None]
        if self.groups % len(gens):
            raise ValueError(f"{self.groups} groups do not split into {len(gens)} generator blocks")
        block = self.groups // len(gens)
        for k, gen in enumerate(gens):
            rows = slice(k * block, (k + 1) * block)
            for w, b in zip(self.weights, self.biases, strict=True):
                bound = 1.0 / math.sqrt(w.shape[1])
                # Draw on the CPU so that a seed's weights are the same on every device.
                w[rows] = _uniform(w[rows].shape, bound, gen).to(w.device)
                b[rows] = _uniform(b[rows].shape, bound, gen).to(b.device)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.pre_activation(x)
        return torch.tanh(out) if self.out_tanh else out

    def pre_activation(self, x: torch.Tensor) -> torch.Tensor:
        """The last layer's output before the ``tanh`` (``[G, B, out]``)."""
        return stacked_mlp(self.weights, self.biases, x)

    def tensors(self) -> list[torch.Tensor]:
        """The parameters in the order
        [`with_tensors`][cptmarl.agents.networks.StackedMLP.with_tensors] takes them (weights, then
        biases)."""
        return [*self.weights, *self.biases]

    def with_tensors(self, tensors: Sequence[torch.Tensor]) -> MLPTensors:
        """This network's computation on other tensors of the same shapes (for ``torch.func``:
        gradients with respect to ``tensors``, the parameters left untouched)."""
        n = len(self.weights)
        return MLPTensors(tuple(tensors[:n]), tuple(tensors[n:]), self.out_tanh)


def stacked_mlp(
    weights: Sequence[torch.Tensor], biases: Sequence[torch.Tensor], x: torch.Tensor
) -> torch.Tensor:
    """Pre-activation output ``[G, B, out]`` of stacked MLPs: ``x`` ``[G, B, in]``, weights
    ``[G, in_k, out_k]`` and biases ``[G, 1, out_k]`` per layer, ReLU between layers."""
    last = len(weights) - 1
    for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
        x = torch.baddbmm(b, x, w)
        if i < last:
            x = x.relu_()  # in place: baddbmm's backward does not need its output
    return x


def own_action_mlp(
    weights: Sequence[torch.Tensor],
    biases: Sequence[torch.Tensor],
    base_input: torch.Tensor,
    own_rows: torch.Tensor,
    own_change: torch.Tensor,
    repeats: int = 1,
) -> torch.Tensor:
    """[`stacked_mlp`][cptmarl.agents.networks.stacked_mlp] at ``base_input`` with a few input
    entries per network changed: ``[G, B * repeats, out]``.

    Args:
        weights, biases: the networks' layers (``[G, in_k, out_k]``, ``[G, 1, out_k]``).
        base_input: ``[G, B, in]`` the unchanged input (no gradient flows into it).
        own_rows: ``[G, A]`` long, the input entries each network's change adds to.
        own_change: ``[G, B * repeats, A]`` what is added there; row ``b * repeats + k`` changes
            base row ``b``.
        repeats: changes per base row (an action search's candidates).

    The same function as ``stacked_mlp`` on the changed input (up to rounding), with the first
    layer split as ``base_input @ W + own_change @ W[own_rows]``. Why: a MADDPG critic's input
    is every agent's observation and action, ``O(N^2)`` wide, and its actor step changes only
    the agent's own action. Backward to ``own_change`` then costs ``A x H`` per row instead of
    the whole width, and ``repeats`` candidates share one product of the wide part.
    """
    weights, biases = list(weights), list(biases)  # a ParameterList slices into a new module
    w1, b1 = weights[0], biases[0]
    G, _, H = w1.shape
    h = torch.baddbmm(b1, base_input, w1)
    if repeats > 1:
        h = h.repeat_interleave(repeats, dim=1)
    w_own = w1.gather(1, own_rows.unsqueeze(-1).expand(G, own_rows.shape[1], H))  # [G, A, H]
    h = h + torch.bmm(own_change, w_own)
    if len(weights) == 1:
        return h
    return stacked_mlp(weights[1:], biases[1:], h.relu_())


@dataclass(frozen=True)
class MLPTensors:
    """A [`StackedMLP`][cptmarl.agents.networks.StackedMLP] evaluated on given tensors; same call
    interface."""

    weights: tuple[torch.Tensor, ...]
    biases: tuple[torch.Tensor, ...]
    out_tanh: bool = False

    def pre_activation(self, x: torch.Tensor) -> torch.Tensor:
        return stacked_mlp(self.weights, self.biases, x)

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        out = self.pre_activation(x)
        return torch.tanh(out) if self.out_tanh else out


def _uniform(shape: torch.Size, bound: float, gen: torch.Generator | None) -> torch.Tensor:
    return (torch.rand(shape, generator=gen) * 2.0 - 1.0) * bound


@torch.no_grad()
def polyak_update(target: nn.Module, online: nn.Module, tau: float) -> None:
    """``target <- (1 - tau) * target + tau * online`` for every parameter, in one fused op."""
    tparams = list(target.parameters())
    torch._foreach_lerp_(tparams, list(online.parameters()), tau)


def groupwise_clip_(grads: Sequence[torch.Tensor], max_norm: float) -> torch.Tensor:
    """Clip each group's gradient norm separately (as per-network clipping would), in place.

    grads: the gradients ``[G, ...]`` of one stacked network's parameters. Returns the norms
    before clipping, ``[G]``. No host sync.
    """
    sq = torch.stack([g.pow(2).flatten(1).sum(1) for g in grads]).sum(0)  # [G]
    norms = sq.sqrt()
    factor = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(factor.view(-1, *([1] * (g.dim() - 1))))
    return norms
