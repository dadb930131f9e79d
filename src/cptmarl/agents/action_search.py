"""Critic-guided action search: a global step beside the actor's local gradient.

A deterministic actor follows the gradient of its critic at its own action. Where the critic is
flat there (a bidder whose bids never win sees returns of 0 at every nearby bid) or has a local
maximum (a smoothed kink, such as the sure-win bid), the gradient keeps the actor where it is,
although the critic, trained on the whole replay, may know better actions elsewhere. So on
some rows of each batch the learner also scores candidate actions with the critic, by the
agent's own objective (its CPT value, or the mean), and pulls the actor toward the best one
where it beats the actor's own action. The critic's argmax is a policy improvement step, as in
the cross-entropy-method actors of QT-Opt and Greedy Actor-Critic; here it adds to the usual
actor loss rather than replacing it.

Pure functions; the random draws come in from the caller (the trainer's own generators, one
per seed), so a seed's run does not depend on the seeds beside it and resumes exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class SearchDraws:
    """One update's random numbers for the search, per seed ``S``, searched row ``R``.

    uniform: ``[S, R, Kg, A]`` global candidates, uniform in [-1, 1];
    normal: ``[S, R, Kl, A]`` standard normal offsets of the local candidates.
    """

    uniform: torch.Tensor
    normal: torch.Tensor

    @property
    def rows(self) -> int:
        return self.uniform.shape[1]


def draw_search(generators, rows: int, candidates: int, action_dim: int, device) -> SearchDraws:
    """Draws for one update: ``candidates`` per row, half global and half local (the global
    half rounded up), from ``generators[s]`` for seed ``s``."""
    n_global = (candidates + 1) // 2
    n_local = candidates - n_global
    uniform = torch.stack(
        [torch.rand(rows, n_global, action_dim, generator=g, device=device) for g in generators]
    )
    normal = torch.stack(
        [torch.randn(rows, n_local, action_dim, generator=g, device=device) for g in generators]
    )
    return SearchDraws(uniform * 2.0 - 1.0, normal)


def search_candidates(mu: torch.Tensor, draws: SearchDraws, sigma: float) -> torch.Tensor:
    """Candidate actions ``[S, L, R, 1 + K, A]`` for actions ``mu`` ``[S, L, R, A]`` of ``L``
    agents: the actor's own action first, then the global draws (shared by the agents of a
    seed), then ``mu + sigma * normal`` clipped to [-1, 1]."""
    S, L, R, A = mu.shape
    own = mu.unsqueeze(-2)
    far = draws.uniform.unsqueeze(1).expand(S, L, R, -1, A)
    near = (own + sigma * draws.normal.unsqueeze(1)).clamp(-1.0, 1.0)
    return torch.cat([own, far, near], dim=-2)


def best_candidate(
    candidates: torch.Tensor, values: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """The best of ``candidates`` ``[S, L, R, K, A]`` by ``values`` ``[S, L, R, K]`` and its
    gain over candidate 0 (the actor's own action): ``([S, L, R, A], [S, L, R])``, gain >= 0."""
    top = values.argmax(-1)  # [S, L, R]
    index = top[..., None, None].expand(*top.shape, 1, candidates.shape[-1])
    best = candidates.gather(-2, index).squeeze(-2)
    gain = values.gather(-1, top.unsqueeze(-1)).squeeze(-1) - values[..., 0]
    return best, gain


def pull_loss(mu: torch.Tensor, best: torch.Tensor, gain: torch.Tensor) -> torch.Tensor:
    """``mean_r 1[gain > 0] * |mu - best|^2`` per agent ``[S, L]``: the squared distance, in
    action units, from the actor's actions ``mu`` ``[S, L, R, A]`` to the best candidates where
    one beat them (``best`` and ``gain`` are constants here)."""
    better = (gain > 0).to(mu.dtype)
    return ((mu - best).square().sum(-1) * better).mean(-1)
