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

from cptmarl.agents.networks import StackedMLP, polyak_update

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


class ActorAveraging:
    """The learner's average of its actors over iterations (mixed into
    [`CPTMADDPG`][cptmarl.agents.maddpg.CPTMADDPG]): it uses the learner's ``actor``,
    ``net_index``, ``G``, ``average_actor``, ``n_averaged``, ``action_record`` and
    ``_fitted_average``."""

    @torch.no_grad()
    def add_to_average(self, obs: torch.Tensor | None = None) -> None:
        """Add the actors' current weights to their running uniform average, and with ``obs``
        (padded observations ``[S, N, B, D]``) record their noise-free actions there too.

        Why: in self-play the learners' bid functions keep circling the equilibrium instead of
        settling on it (each critic chases the other's last bids), and the time average of
        such dynamics lies far closer to the equilibrium than the last iterate does
        (docs/learner.md). Rollouts keep using the online actors; the average is the policy
        that is saved for evaluation (``policy_actor``): the weight average, or, where actions
        were recorded, a network fitted to the recorded actions (``agents.policy_average``).
        """
        if obs is not None:
            B, D = obs.shape[2:]
            x = obs if self.net_index is None else obs.index_select(1, self.net_index)
            x = x.reshape(self.G, B, D)
            self.action_record.add(x, self.actor(x))
        self._fitted_average = None
        if self.average_actor is None:
            self.average_actor = copy.deepcopy(self.actor).requires_grad_(False)
            self.n_averaged = 1
            return
        self.n_averaged += 1
        polyak_update(self.average_actor, self.actor, 1.0 / self.n_averaged)

    @property
    def policy_actor(self) -> StackedMLP:
        """The actors a run's policy is: the fit to their recorded actions where actions were
        recorded, else their weight average where one was kept, else the online ones."""
        if self.average_actor is None:
            return self.actor
        if not len(self.action_record):
            return self.average_actor
        if self._fitted_average is None:  # fitted once per averaged iteration, on demand
            with torch.enable_grad():
                self._fitted_average = fit_action_average(
                    self.average_actor, *self.action_record.tensors()
                )
        return self._fitted_average
