"""Critic layouts that scale with the number of agents: mean pooling and one shared network.

The paper's critic (``critic_layout: default``) is one network per agent on every agent's
observation and action: with ``N`` agents whose observations grow with ``N`` (Spread sees every
landmark and teammate), each of the ``N`` first layers is ``O(N^2)`` wide, ``O(N^3)`` in all.
The layouts here change what a critic sees, or how many networks there are:

* ``pooled``: agent ``i``'s critic sees its own observation and action and the *mean* of the
  other agents' observations and actions (mean pooling, as in mean-field MARL): a fixed width
  ``2 (D + A)``, so ``O(N^2)`` in all (``D`` itself grows with ``N`` in Spread);
* ``shared``: one critic network per seed for all agents, its input the variant's usual one
  plus a one-hot agent id, one output (or one distribution) per agent evaluated; the agents
  share parameters (as BenchMARL's MADDPG does by default), the compute is the variant's;
* ``shared_pooled``: both, the cheapest: one network on the pooled input plus the agent id.

All need homogeneous agents (equal observation and action sizes: a mean of different kinds of
observation means nothing). All keep one actor per agent and the agent id (or the agent's own
network) tells the agents' values apart, so heterogeneous CPT agents (different profiles in one
team) train in every layout: CPT enters through each agent's actor loss, its ``Phi`` or its
target transform, never through weights that agents share.

Shapes: ``S`` seeds, ``N`` agents, ``L`` agents with critics (the learner's owners), ``B`` rows,
``D``/``A`` padded observation and action sizes.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from cptmarl.agents.networks import stacked_mlp

CRITIC_LAYOUTS = ("default", "pooled", "shared", "shared_pooled")


class CriticLayout:
    """Builds the critics' inputs for a non-default layout and evaluates the critics.

    Args:
        layout: one of ``CRITIC_LAYOUTS`` other than ``default``.
        owners: the agents that own critics (``L`` of them), in stacking order.
        obs_dims, action_dims: every agent's true sizes (all equal: homogeneous agents).
        central: without pooling, whether the variant's critic sees every agent (the MADDPG
            critic, ``critic_input: central``) or the agent alone (``critic_input: own``).
    """

    def __init__(
        self,
        layout: str,
        owners: Sequence[int],
        obs_dims: Sequence[int],
        action_dims: Sequence[int],
        central: bool,
        device: torch.device | str = "cpu",
    ) -> None:
        if layout not in CRITIC_LAYOUTS[1:]:
            raise ValueError(f"critic layout must be one of {CRITIC_LAYOUTS[1:]}, got {layout!r}")
        if len(set(obs_dims)) > 1 or len(set(action_dims)) > 1:
            raise ValueError(
                f"critic_layout {layout} needs agents of equal observation and action sizes "
                f"(homogeneous agents); these have observations {list(obs_dims)} and actions "
                f"{list(action_dims)}: use critic_layout: default"
            )
        self.shared, self.pooled = layout.startswith("shared"), layout.endswith("pooled")
        self.central = central and not self.pooled
        self.N, self.L = len(obs_dims), len(owners)
        self.D, self.A = obs_dims[0], action_dims[0]
        device = torch.device(device)
        self.owners = torch.tensor(list(owners), dtype=torch.long, device=device)
        if self.pooled:
            base = 2 * (self.D + self.A)
        elif self.central:
            base = self.N * (self.D + self.A)
        else:
            base = self.D + self.A
        self.width = base + (self.N if self.shared else 0)
        #: [L, N] one-hot ids of the owners, appended to a shared critic's input
        self.agent_id = torch.eye(self.N, device=device).index_select(0, self.owners)
        #: [1, L, 1, N, 1]: agent ``owners[l]``'s own slot among the N actions
        self.own_slot = self.agent_id.bool().view(1, self.L, 1, self.N, 1)

    def groups(self, n_seeds: int) -> int:
        """Stacked critic networks: one per seed when shared, else one per seed and owner."""
        return n_seeds if self.shared else n_seeds * self.L

    def inputs(self, obs: torch.Tensor, own: torch.Tensor, others: torch.Tensor) -> torch.Tensor:
        """Critic inputs ``[S, L, B, width]``.

        obs: ``[S, B, N, D]`` observations; own: ``[S, L, B, A]`` the action each owner is
        evaluated at; others: ``[S, B, N, A]`` the actions of everyone, whose owner's own
        entry ``own`` replaces.
        """
        S, B = obs.shape[:2]
        own_obs = obs.index_select(2, self.owners).transpose(1, 2)  # [S, L, B, D]
        if self.pooled:
            parts = [own_obs, own, *self._others_mean(obs, others)]
        elif self.central:
            x = obs.flatten(-2).unsqueeze(1).expand(S, self.L, B, self.N * self.D)
            mixed = torch.where(self.own_slot, own.unsqueeze(3), others.unsqueeze(1))
            parts = [x, mixed.flatten(-2)]  # [S, L, B, N * A]
        else:
            parts = [own_obs, own]
        if self.shared:
            parts.append(self.agent_id.view(1, self.L, 1, self.N).expand(S, self.L, B, self.N))
        return torch.cat(parts, dim=-1)

    def _others_mean(self, obs: torch.Tensor, others: torch.Tensor) -> list[torch.Tensor]:
        """The mean over the other agents of the observations and of the actions, each
        ``[S, L, B, D]`` / ``[S, L, B, A]`` (zeros for a lone agent)."""
        n_other = max(1, self.N - 1)
        out = []
        for x in (obs, others):  # the sum of all minus the owner's own, over N - 1
            own = x.index_select(2, self.owners)  # [S, B, L, K]
            out.append(((x.sum(2, keepdim=True) - own) / n_other).transpose(1, 2))
        return out

    def values(
        self, critic, obs: torch.Tensor, own: torch.Tensor, others: torch.Tensor
    ) -> torch.Tensor:
        """``critic``'s outputs ``[S, L, B, out]`` for the inputs of
        [`inputs`][cptmarl.agents.critic_layout.CriticLayout.inputs]."""
        if self.shared and self.pooled and self.N > 1 and hasattr(critic, "weights"):
            return self._shared_pooled_values(critic, obs, own, others)
        inp = self.inputs(obs, own, others)
        S, L, B, W = inp.shape
        if self.shared:  # one network per seed: every owner's rows in one batch
            return critic(inp.reshape(S, L * B, W)).view(S, L, B, -1)
        return critic(inp.reshape(S * L, B, W)).view(S, L, B, -1)

    def _shared_pooled_values(
        self, critic, obs: torch.Tensor, own: torch.Tensor, others: torch.Tensor
    ) -> torch.Tensor:
        """``values`` of the shared pooled critic with its first layer factored: the same
        function up to rounding. The others' mean is ``(sum - owner's) / (N - 1)``, and the sum
        is the same for every owner of a row, so its product with the first layer is taken
        once per row rather than once per owner, and the owner's own terms fold into one
        ``D + 2A`` wide product: ``L (D + 2A) + (D + A)`` first-layer columns per row instead
        of ``L (2 (D + A))`` (the id's product is a row of the weights)."""
        S, B = obs.shape[:2]
        D, A, L, n = self.D, self.A, self.L, self.N - 1
        weights, biases = list(critic.weights), list(critic.biases)
        w_obs, w_act, w_mean_obs, w_mean_act, w_id = weights[0].split([D, A, D, A, self.N], 1)
        own_obs = obs.index_select(2, self.owners).transpose(1, 2)  # [S, L, B, D]
        own_taken = others.index_select(2, self.owners).transpose(1, 2)  # [S, L, B, A]
        per_owner = torch.cat([own_obs, own, own_taken], dim=-1).reshape(S, L * B, D + 2 * A)
        w_owner = torch.cat([w_obs - w_mean_obs / n, w_act, -w_mean_act / n], dim=1)
        h = torch.bmm(per_owner, w_owner).view(S, L, B, -1)
        sums = torch.cat([obs.sum(2), others.sum(2)], dim=-1)  # [S, B, D + A]
        h_rows = torch.baddbmm(biases[0], sums, torch.cat([w_mean_obs, w_mean_act], 1) / n)
        h_id = w_id.index_select(1, self.owners)  # [S, L, H]
        h = (h + h_rows.unsqueeze(1) + h_id.unsqueeze(2)).reshape(S, L * B, -1)
        if len(weights) > 1:
            h = stacked_mlp(weights[1:], biases[1:], h.relu_())
        return h.view(S, L, B, -1)
