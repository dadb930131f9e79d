"""A straightforward MADDPG update with a Python loop over agents: the benchmark's baseline.

One ``nn.Sequential`` actor and critic (and targets, and Adam optimisers) per agent, updated one
agent after another — how most MADDPG code is written. It computes the same update as
``cptmarl.agents.maddpg.CPTMADDPG`` (variant ``maddpg``, one seed), which
``tests/test_benchmark_baseline.py`` checks, so the benchmark compares like with like.
"""

from __future__ import annotations

import copy

import torch
from torch import nn


def mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int, tanh: bool) -> nn.Sequential:
    layers: list[nn.Module] = []
    widths = [in_dim, *hidden]
    for a, b in zip(widths[:-1], widths[1:], strict=True):
        layers += [nn.Linear(a, b), nn.ReLU()]
    layers.append(nn.Linear(widths[-1], out_dim))
    if tanh:
        layers.append(nn.Tanh())
    return nn.Sequential(*layers)


class LoopMADDPG:
    """Per-agent networks; ``update(obs, actions, rewards, next_obs, terminated)``.

    Shapes: obs/next_obs ``[B, N, D]``, actions ``[B, N, A]``, rewards ``[B, N]``,
    terminated ``[B]`` (all agents share D and A here).
    """

    def __init__(
        self,
        n_agents,
        obs_dim,
        action_dim,
        hidden=(128, 128),
        lr_actor=1e-4,
        lr_critic=1e-3,
        gamma=0.99,
        tau=0.01,
    ):
        self.N, self.gamma, self.tau = n_agents, gamma, tau
        critic_in = n_agents * (obs_dim + action_dim)
        self.actors = [mlp(obs_dim, hidden, action_dim, True) for _ in range(n_agents)]
        self.critics = [mlp(critic_in, hidden, 1, False) for _ in range(n_agents)]
        self.target_actors = [copy.deepcopy(m) for m in self.actors]
        self.target_critics = [copy.deepcopy(m) for m in self.critics]
        self.actor_opts = [torch.optim.Adam(m.parameters(), lr=lr_actor) for m in self.actors]
        self.critic_opts = [torch.optim.Adam(m.parameters(), lr=lr_critic) for m in self.critics]

    def update(self, obs, actions, rewards, next_obs, terminated):
        B = obs.shape[0]
        x, x_next = obs.reshape(B, -1), next_obs.reshape(B, -1)
        a_joint = actions.reshape(B, -1)
        with torch.no_grad():
            a_next = torch.cat([self.target_actors[j](next_obs[:, j]) for j in range(self.N)], 1)
        not_done = (~terminated).float()
        losses = []
        for i in range(self.N):
            with torch.no_grad():
                q_next = self.target_critics[i](torch.cat([x_next, a_next], 1)).squeeze(1)
                y = rewards[:, i] + self.gamma * not_done * q_next
            q = self.critics[i](torch.cat([x, a_joint], 1)).squeeze(1)
            critic_loss = (q - y).pow(2).mean()
            self.critic_opts[i].zero_grad()
            critic_loss.backward()
            self.critic_opts[i].step()

            acts = [actions[:, j] for j in range(self.N)]
            acts[i] = self.actors[i](obs[:, i])
            actor_loss = -self.critics[i](torch.cat([x, *acts], 1)).mean()
            self.actor_opts[i].zero_grad()
            actor_loss.backward()
            self.actor_opts[i].step()
            losses.append((critic_loss.item(), actor_loss.item()))
        with torch.no_grad():
            for online, target in (
                (self.actors, self.target_actors),
                (self.critics, self.target_critics),
            ):
                for m, t in zip(online, target, strict=True):
                    for p, tp in zip(m.parameters(), t.parameters(), strict=True):
                        tp.lerp_(p, self.tau)
        return losses

    def load_from_stacked(self, learner) -> None:
        """Copy the weights of a one-seed ``CPTMADDPG`` into the per-agent networks."""
        with torch.no_grad():
            for nets, stacked in (
                (self.actors, learner.actor),
                (self.critics, learner.critic),
                (self.target_actors, learner.target_actor),
                (self.target_critics, learner.target_critic),
            ):
                for i, net in enumerate(nets):
                    linears = [m for m in net if isinstance(m, nn.Linear)]
                    for lin, w, b in zip(linears, stacked.weights, stacked.biases, strict=True):
                        lin.weight.copy_(w[i].T)
                        lin.bias.copy_(b[i, 0])
