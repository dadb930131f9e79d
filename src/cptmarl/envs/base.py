"""The batched multi-agent environment interface that the learner drives.

Every environment in cptmarl (and any user environment) is a
[`MultiAgentEnv`][cptmarl.envs.MultiAgentEnv]:

* ``num_envs`` copies run in lockstep on one torch ``device``;
* there are ``n_agents`` agents, named ``agent_names``; agent ``i`` observes a float32 vector of
  ``obs_dims[i]`` entries and acts with a float32 vector of ``action_dims[i]`` entries in [-1, 1];
* observations and actions are **lists with one tensor per agent**, shaped
  ``[num_envs, obs_dims[i]]`` and ``[num_envs, action_dims[i]]`` (agents may differ in size,
  e.g. predators and prey); rewards are stacked, ``[num_envs, n_agents]`` float32;
* ``terminated`` and ``truncated`` are ``[num_envs]`` bool tensors;
* **same-step auto-reset**: an env copy whose episode ended in this step is reset inside
  ``step``; the returned ``obs`` is then the first observation of its next episode, and the true
  successor observation of the step is in ``info["final_obs"]`` (a list like ``obs``, equal to
  ``obs`` for copies that did not end). A learner stores ``info["final_obs"]`` as ``next_obs``.
* ``reset(seed)`` seeds the environment's own random generator(s): the same seed gives bitwise
  identical trajectories on the CPU for the same actions. Environments draw randomness only from
  their own ``torch.Generator``, never from torch's global generator, so several environments
  (e.g. one per training seed) never share randomness.

Optional: **endowment**. An env whose episodes start with a stake already won or lost (the
``casino``'s start gain ``G_0``) reports it with a method ``endowment() -> Tensor``, float32
``[num_envs, n_agents]`` on ``device``: the current episode's starting endowment of each copy and
agent (after ``reset`` and after each same-step auto-reset inside ``step``, the new episode's).
A learner that values an action at step ``t`` by the CPT value of the episode's outcome,
``CPT(G_t + Z)``, takes ``G_t`` = endowment + rewards so far in the episode. Envs without the
method have endowment 0; [`endowment`][cptmarl.envs.endowment] reads it either way.

Optional: **one-shot**. An env each of whose steps ends its episode with ``terminated`` True (the
auction, the lottery) says so with a class attribute ``one_shot = True``. A learner's critic targets
are then the rewards alone (the next state's value would be multiplied by 0), so the target networks
are not evaluated. Envs without the attribute are not one-shot
([`is_one_shot`][cptmarl.envs.is_one_shot]); training stops with a one-line error if an env that
declares it returns ``terminated`` False.

Optional: **grid verification** (``cptmarl verify --method grid``). A one-shot env in which each
agent acts once on one private observation can declare two methods:

* ``verify_grid(agent) -> ActionGrid``: a grid of the agent's observations with their
  probabilities (a quadrature of the observation distribution) and a grid of candidate actions;
* ``condition(agent, obs) -> Obs``: called right after ``reset``, sets the agent's observation
  in every copy to the rows of ``obs`` (``[num_envs, obs_dims[agent]]``) and returns the
  observations of all agents. It must not draw from the env's generator, so that a ``reset``
  with the same seed followed by the same ``condition`` replays the same randomness (the
  verifier scores every candidate action on common random numbers).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import torch

Obs = list[torch.Tensor]
StepResult = tuple[Obs, torch.Tensor, torch.Tensor, torch.Tensor, dict[str, Any]]


@runtime_checkable
class MultiAgentEnv(Protocol):
    """Structural type of a batched multi-agent environment (see the module docstring)."""

    num_envs: int
    n_agents: int
    agent_names: list[str]
    obs_dims: list[int]
    action_dims: list[int]
    device: torch.device
    #: Episode length in steps (episodes always end by then; 1 for the one-shot auction).
    max_steps: int

    def reset(self, seed: int | None = None) -> Obs:
        """Reset every env copy; returns the first observations, one tensor per agent."""
        ...

    def step(self, actions: Obs) -> StepResult:
        """Apply one action per agent (``[num_envs, action_dims[i]]`` in [-1, 1]).

        Returns ``(obs, rewards, terminated, truncated, info)`` with ``info["final_obs"]``.
        """
        ...


@dataclass(frozen=True)
class ActionGrid:
    """What a grid best response searches for one agent (see the module docstring).

    observations: ``[K, obs_dim]`` float32, the agent's observations to condition on.
    weights: ``[K]`` float64, their probabilities (sum 1): the quadrature weights of the
        observation distribution, for ex-ante means.
    actions: ``[J, action_dim]`` float32 candidate actions in [-1, 1].
    obs_label, obs_values: a name and ``[K]`` readable values of the observations (e.g.
        ``"value"`` and the private values 0.5 ... 99.5), for reports.
    action_label, action_values: the same for the actions (e.g. ``"bid"``), ``[J]``.
    """

    observations: torch.Tensor
    weights: torch.Tensor
    actions: torch.Tensor
    obs_label: str
    obs_values: torch.Tensor
    action_label: str
    action_values: torch.Tensor

    def __post_init__(self) -> None:
        K, J = self.observations.shape[0], self.actions.shape[0]
        if self.weights.shape != (K,) or self.obs_values.shape != (K,):
            raise ValueError("ActionGrid: weights and obs_values need one entry per observation")
        if self.action_values.shape != (J,):
            raise ValueError("ActionGrid: action_values need one entry per action")
        if abs(float(self.weights.sum()) - 1.0) > 1e-9 or bool((self.weights < 0).any()):
            raise ValueError("ActionGrid: weights must be >= 0 and sum to 1")


def has_action_grid(env: Any) -> bool:
    """Whether ``env`` supports grid verification (one-shot, ``verify_grid`` and ``condition``)."""
    return (
        is_one_shot(env)
        and callable(getattr(env, "verify_grid", None))
        and callable(getattr(env, "condition", None))
    )


def check_actions(env: MultiAgentEnv, actions: Obs) -> None:
    """Raise a clear ``ValueError`` if ``actions`` does not fit ``env`` (count and shapes)."""
    if len(actions) != env.n_agents:
        raise ValueError(
            f"expected {env.n_agents} action tensors (one per agent), got {len(actions)}"
        )
    for i, (a, dim) in enumerate(zip(actions, env.action_dims, strict=False)):
        if tuple(a.shape) != (env.num_envs, dim):
            raise ValueError(
                f"action of agent {env.agent_names[i]!r} has shape {tuple(a.shape)}, "
                f"expected ({env.num_envs}, {dim})"
            )


def is_one_shot(env: MultiAgentEnv) -> bool:
    """Whether every step of ``env`` ends its episode (``one_shot = True``; False if absent)."""
    return getattr(env, "one_shot", False) is True


def endowment(env: MultiAgentEnv) -> torch.Tensor:
    """The current episodes' starting endowments, float32 ``[num_envs, n_agents]`` on
    ``env.device``: ``env.endowment()`` where the env has that method, else zeros.

    Raises:
        ValueError: the env's ``endowment()`` does not return a ``[num_envs, n_agents]`` tensor.
    """
    method = getattr(env, "endowment", None)
    shape = (env.num_envs, env.n_agents)
    if method is None:
        return torch.zeros(shape, device=env.device)
    value = method()
    if not isinstance(value, torch.Tensor) or tuple(value.shape) != shape:
        got = tuple(value.shape) if isinstance(value, torch.Tensor) else type(value).__name__
        raise ValueError(f"env.endowment() must return a tensor of shape {shape}, got {got}")
    return value.to(env.device, torch.float32)
