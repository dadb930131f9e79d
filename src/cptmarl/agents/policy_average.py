"""The average of a learner's actors over iterations, as one network: of their actions.

Self-play learners circle an equilibrium instead of settling on it (docs/learner.md,
"Self-play"). What lies close to the equilibrium is the average of the iterates' *actions*, as in
fictitious play; the average of their *weights* is a cheaper stand-in that lands further off,
because a network is not linear in its weights. One network can hold the action average: record,
at each averaged iteration, the actors' noise-free actions on that iteration's observations, and
regress a network on the whole record. This is how NFSP (Heinrich and Silver, 2016) trains its
average-policy network. The mean squared error is minimised by the mean of the recorded actions
at each observation, i.e. by the action average.

Pure pieces: [`ActionRecord`][cptmarl.agents.policy_average.ActionRecord] holds the record,
[`fit_action_average`][cptmarl.agents.policy_average.fit_action_average] fits a network to it. Both
are deterministic (a fixed generator), so a resumed run fits the same network.
"""

from __future__ import annotations

import copy

import torch

from cptmarl.agents.networks import StackedMLP

#: Regression settings of [`fit_action_average`][cptmarl.agents.policy_average.fit_action_average].
#: On the self-play presets the fitted bid functions lie 0.08-0.32% of v_max from the record's mean
#: per 1-unit value bin, about the bins' own noise; 1000 steps gave 0.11-0.16% at 256 x 256
#: (docs/learner.md).
FIT_STEPS = 200
FIT_BATCH = 512
FIT_LR = 1e-3


class ActionRecord:
    """Observations ``[G, B, D]`` and the noise-free actions ``[G, B, A]`` the actors took on
    them, one block per averaged iteration (``G`` actor groups, as in
    [`StackedMLP`][cptmarl.agents.networks.StackedMLP])."""

    def __init__(self) -> None:
        self.obs: list[torch.Tensor] = []
        self.actions: list[torch.Tensor] = []

    def __len__(self) -> int:
        return len(self.obs)

    def add(self, obs: torch.Tensor, actions: torch.Tensor) -> None:
        if obs.shape[:2] != actions.shape[:2]:
            raise ValueError(f"obs {tuple(obs.shape)} and actions {tuple(actions.shape)} differ")
        self.obs.append(obs.detach().clone())
        self.actions.append(actions.detach().clone())

    def tensors(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Every block side by side: ``[G, R, D]`` and ``[G, R, A]``."""
        return torch.cat(self.obs, 1), torch.cat(self.actions, 1)

    def state_dict(self) -> dict:
        if not self.obs:
            return {"blocks": 0}
        obs, actions = self.tensors()
        return {"blocks": len(self.obs), "obs": obs.cpu(), "actions": actions.cpu()}

    def load_state_dict(self, state: dict, device: torch.device) -> None:
        n = int(state["blocks"])
        self.obs, self.actions = [], []
        if n:
            # blocks are equal in size: split the stored rows back into them
            self.obs = list(state["obs"].to(device).chunk(n, 1))
            self.actions = list(state["actions"].to(device).chunk(n, 1))


def fit_action_average(
    init: StackedMLP,
    obs: torch.Tensor,
    actions: torch.Tensor,
    steps: int = FIT_STEPS,
    batch: int = FIT_BATCH,
    lr: float = FIT_LR,
    seed: int = 0,
) -> StackedMLP:
    """A copy of ``init`` regressed onto ``actions`` ``[G, R, A]`` at ``obs`` ``[G, R, D]``.

    ``init`` must squash with ``tanh`` (an actor); the loss is the squared error of its actions,
    summed over groups, so each group fits its own record. Adam with a learning rate that
    decays linearly to 0, minibatches of ``batch`` rows per group drawn from a generator seeded
    with ``seed``. Returns the fitted network with gradients off.
    """
    net = copy.deepcopy(init).requires_grad_(True)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    schedule = torch.optim.lr_scheduler.LambdaLR(opt, lambda k: 1.0 - k / steps)
    gen = torch.Generator(device=obs.device)
    gen.manual_seed(seed)
    G, R, _ = obs.shape
    rows = torch.arange(G, device=obs.device).unsqueeze(1)
    for _ in range(steps):
        idx = torch.randint(R, (G, batch), generator=gen, device=obs.device)
        error = net(obs[rows, idx]) - actions[rows, idx]
        loss = error.square().mean(dim=(1, 2)).sum()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        schedule.step()
    return net.requires_grad_(False)
