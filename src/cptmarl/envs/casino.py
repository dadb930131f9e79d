"""Casino: repeated small bets with a house edge (after Barberis 2012, "A Model of Casino
Gambling"), whose sophisticated CPT policy is known exactly (``cptmarl.theory.casino``).

Each agent plays its own, independent casino. An episode starts with an endowment, the start
gain ``G_0`` drawn from ``U[start_gain[0], start_gain[1]]`` (one draw per copy and agent; a
single number fixes it), and lasts ``rounds`` rounds ``t = 0 .. T-1``. In round ``t`` the
action ``a`` in [-1, 1] sets the exposure ``theta = (a + 1) / 2`` in [0, 1] and the agent stakes
``theta * stake``; with probability ``p_win`` it wins ``odds * theta * stake``, otherwise it
loses ``theta * stake``. That gain or loss is the round's reward, and the accumulated gain is

    G_{t+1} = G_t + reward_t,        G_T = G_0 + sum of the rewards  (the final gain).

A CPT agent's objective is the CPT value of ``G_T`` relative to its reference point (default 0:
break-even). With ``p_win * odds < 1 - p_win`` (default 0.48 * 1 < 0.52) every bet loses money
on average, so a risk-neutral agent never bets.

* **Observation** of every agent, float32 ``[num_envs, 2]``: ``[t / T, G_t / gain_scale]`` (the
  round about to be played and the gain so far, endowment included). After the last round the
  terminal observation (``info["final_obs"]``) is ``[1, G_T / gain_scale]``.
* **Episodes** are exactly ``rounds`` steps long and end with ``terminated = True`` (the game is
  over: a true termination, not a time limit; ``truncated`` is always False). All copies run in
  lockstep, so they end together and auto-reset in the same step (new ``G_0``).
* **Endowment**: ``CasinoEnv.endowment`` returns the current episode's ``G_0``,
  ``[num_envs, n_agents]`` (the optional interface method of ``cptmarl.envs.base``), so a
  learner can value an action at step ``t`` as ``CPT(G_t + Z)`` with
  ``G_t = G_0 + rewards so far``.
* **Randomness**: ``G_0`` and the bets' outcomes come only from the env's own CPU generator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import torch

from cptmarl.envs._util import (
    check_finite_actions,
    check_num_envs,
    check_seed,
    make_generator,
    parse_device,
    require_int,
)
from cptmarl.envs.base import Obs, StepResult, check_actions
from cptmarl.envs.lottery import action_to_exposure, exposure_to_action
from cptmarl.errors import UserError

__all__ = [
    "CasinoConfig",
    "CasinoEnv",
    "action_to_exposure",
    "exposure_to_action",
    "max_abs_gain",
]


def _finite(name: str, value: Any) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if not ok or not math.isfinite(float(value)):
        raise UserError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def _start_gain(value: Any) -> tuple[float, float]:
    """``start_gain`` as ``(low, high)``: a number fixes ``G_0``, a pair is a uniform range."""
    if isinstance(value, int | float) and not isinstance(value, bool):
        g = _finite("start_gain", value)
        return (g, g)
    if isinstance(value, list | tuple) and len(value) == 2:
        low = _finite("start_gain[0]", value[0])
        high = _finite("start_gain[1]", value[1])
        if low > high:
            raise UserError(f"start_gain must be [low, high] with low <= high, got {list(value)}")
        return (low, high)
    raise UserError(
        f"start_gain must be a number or a pair [low, high] (G_0 ~ U[low, high]), got {value!r}"
    )


@dataclass(frozen=True)
class CasinoConfig:
    """Options of ``make_env("casino", ...)``."""

    #: Number of agents, each playing its own independent casino.
    n_agents: int = 1
    #: Rounds T per episode (one bet each).
    rounds: int = 4
    #: ``G_0 ~ U[low, high]`` per copy and agent; a single number fixes ``G_0``.
    start_gain: tuple[float, float] = (-40.0, 40.0)
    #: Largest stake h: exposure theta stakes ``theta * stake``.
    stake: float = 10.0
    #: Probability of winning a bet, in (0, 1).
    p_win: float = 0.48
    #: A won bet pays ``odds * theta * stake`` (a lost one costs ``theta * stake``).
    odds: float = 1.0
    #: The observation shows ``G_t / gain_scale``.
    gain_scale: float = 40.0

    def __post_init__(self) -> None:
        require_int("n_agents", self.n_agents, 1)
        require_int("rounds", self.rounds, 1)
        object.__setattr__(self, "start_gain", _start_gain(self.start_gain))
        for name in ("stake", "odds", "gain_scale"):
            if _finite(name, getattr(self, name)) <= 0:
                raise UserError(f"{name} must be a finite number > 0, got {getattr(self, name)!r}")
            object.__setattr__(self, name, float(getattr(self, name)))
        p = _finite("p_win", self.p_win)
        if not 0.0 < p < 1.0:
            raise UserError(f"p_win must lie strictly between 0 and 1, got {self.p_win!r}")
        object.__setattr__(self, "p_win", p)


def max_abs_gain(config: CasinoConfig) -> float:
    """The largest ``|G_t|`` any episode can reach:
    ``max(|low|, |high|) + rounds * stake * max(odds, 1)``."""
    low, high = config.start_gain
    return max(abs(low), abs(high)) + config.rounds * config.stake * max(config.odds, 1.0)


class CasinoEnv:
    """Batched casino env; implements
    [`cptmarl.envs.base.MultiAgentEnv`][cptmarl.envs.MultiAgentEnv] and the optional
    [`endowment`][cptmarl.envs.endowment]. See the module docstring for the rules."""

    def __init__(
        self,
        num_envs: int = 1,
        device: str | torch.device = "cpu",
        seed: int | None = None,
        config: CasinoConfig | None = None,
    ) -> None:
        self.config = config or CasinoConfig()
        self.num_envs = check_num_envs(num_envs)
        self.device = parse_device(device)
        self.n_agents = self.config.n_agents
        self.agent_names = [f"player_{i}" for i in range(self.n_agents)]
        self.obs_dims = [2] * self.n_agents
        self.action_dims = [1] * self.n_agents
        self.max_steps = self.config.rounds
        self.generator, self.seed = make_generator(seed)
        self._shape = (self.num_envs, self.n_agents)
        # state: the round about to be played (all copies in lockstep), G_0 and G_t per copy/agent
        self._round = 0
        self._start = torch.zeros(self._shape, device=self.device)
        self._gain = torch.zeros(self._shape, device=self.device)
        self._new_episode()

    def _new_episode(self) -> None:
        low, high = self.config.start_gain
        u = torch.rand(self._shape, generator=self.generator)
        start = (low + (high - low) * u) if high > low else torch.full(self._shape, low)
        self._start = start.to(self.device, torch.float32)
        self._gain = self._start.clone()
        self._round = 0

    def _obs(self) -> Obs:
        t = torch.full(self._shape, self._round / self.config.rounds, device=self.device)
        g = self._gain / self.config.gain_scale
        return [torch.stack([t[:, i], g[:, i]], dim=1) for i in range(self.n_agents)]

    def endowment(self) -> torch.Tensor:
        """The current episode's start gain ``G_0``, float32 ``[num_envs, n_agents]`` (after an
        auto-reset inside ``step``, the new episode's)."""
        return self._start.clone()

    def gain(self) -> torch.Tensor:
        """The accumulated gain ``G_t`` (endowment included), float32 ``[num_envs, n_agents]``."""
        return self._gain.clone()

    def reset(self, seed: int | None = None) -> Obs:
        if seed is not None:
            self.seed = check_seed(seed)
            self.generator.manual_seed(self.seed)
        self._new_episode()
        return self._obs()

    def step(self, actions: Obs) -> StepResult:
        check_actions(self, actions)
        check_finite_actions(self.agent_names, actions)
        acts = torch.cat([a.to(self.device, torch.float32) for a in actions], dim=1)
        theta = action_to_exposure(acts)  # [num_envs, n_agents]
        draw = torch.rand(self._shape, generator=self.generator)
        won = (draw < self.config.p_win).to(self.device, non_blocking=True)
        stake = theta * self.config.stake
        rewards = torch.where(won, stake * self.config.odds, -stake)
        self._gain = self._gain + rewards
        self._round += 1
        final_obs = self._obs()
        gain = self._gain
        done = self._round >= self.config.rounds
        if done:
            self._new_episode()
            obs = self._obs()
        else:
            obs = final_obs
        terminated = torch.full((self.num_envs,), done, dtype=torch.bool, device=self.device)
        truncated = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        info: dict[str, Any] = {
            "final_obs": final_obs,
            "exposure": theta,
            "won": won,
            # G after this round (before any auto-reset): the final gain G_T where terminated
            "gain": gain,
            "metrics": {
                "exposure": theta.mean(dim=1),
                "gain": gain.mean(dim=1),
            },
        }
        return obs, rewards, terminated, truncated, info
