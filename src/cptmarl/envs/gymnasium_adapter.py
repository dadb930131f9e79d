"""Run ``num_envs`` copies of a single-agent Gymnasium env behind the batched interface (N = 1).

``make_env("gymnasium:Pendulum-v1", num_envs, ...)`` (and ``--env gymnasium:ID``) builds the
copies with ``gymnasium.make(ID, **env_kwargs)`` and steps them in a
``gymnasium.vector.SyncVectorEnv``, so the learners (MADDPG with one agent is DDPG, ``cpt`` is
CPT-DDPG, ``distributional`` its distributional-critic variant) train any Gymnasium env whose
actions are continuous. ``gymnasium:package.module:ID`` imports ``package.module`` first
(Gymnasium's own ``module:ID`` form: a module that registers its envs on import).

The batched interface (``cptmarl.envs.base``) from the Gymnasium one:

* one agent, ``agent_0``; observations flattened to float32 vectors (a ``Box`` is reshaped;
  other flattenable spaces, e.g. ``Discrete`` or ``Dict``, go through Gymnasium's
  ``FlattenObservation``, ``Discrete`` becoming one-hot);
* actions: the action space must be a bounded ``Box`` (any shape; flattened). The learner's
  actions in [-1, 1] are mapped affinely onto ``[low, high]`` (``-1 -> low``, ``1 -> high``)
  and clipped. ``Discrete``, ``MultiDiscrete`` and other spaces are refused with a one-line
  error naming the space;
* auto-reset in the same step: the vector env runs with ``AutoresetMode.SAME_STEP``
  (Gymnasium >= 1.1; its default, ``NEXT_STEP``, would hand back one step with no action
  applied after every episode end); a copy whose episode ended is reset inside ``step``,
  ``obs`` is its next episode's first observation and ``info["final_obs"]`` the true last one;
* ``terminated`` and ``truncated`` as Gymnasium reports them, made exclusive (a step that
  terminates at the time limit counts as terminated: there is nothing to bootstrap from);
* ``max_steps``: the env's time limit (``spec.max_episode_steps``, e.g. 200 for Pendulum-v1);
  the key ``max_steps`` of ``env_kwargs`` sets it (``gymnasium.make(..., max_episode_steps=)``)
  and is needed for envs registered without one;
* seeds: ``reset(seed)`` resets copy ``k`` with a seed derived from ``(seed, k)`` by numpy's
  ``SeedSequence``; the automatic resets pass none, so each copy continues its own
  ``np_random`` stream, and the same seed gives the same episodes for the same actions.

``info["gymnasium"]`` is the vector env's own info (per-copy arrays with their ``_key`` masks;
the ending step's info of a copy that reset is under ``final_info``); ``info["metrics"]`` is
empty. Copies step one after the other in Python: for convenience, not speed.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from cptmarl.envs._gym_spaces import BoxRescale, box_bounds, copy_seeds, import_gymnasium
from cptmarl.envs._util import (
    check_finite_actions,
    check_num_envs,
    check_seed,
    entropy_seed,
    parse_device,
)
from cptmarl.envs.base import Obs, StepResult, check_actions
from cptmarl.errors import UserError

#: The one agent's name (metrics columns: reward/agent_0, ...).
AGENT_NAME = "agent_0"
_BOX_HINT = (
    "cptmarl's learners act continuously: use an env with a bounded Box action space (e.g. "
    "Pendulum-v1, MountainCarContinuous-v0, or continuous=True where an env offers it)"
)


def _episode_limit(env: Any) -> int | None:
    """The time limit of a Gymnasium env: its spec's, else an outer ``TimeLimit``'s."""
    spec = getattr(env, "spec", None)
    limit = getattr(spec, "max_episode_steps", None)
    while limit is None and env is not None:
        limit = getattr(env, "_max_episode_steps", None)
        env = getattr(env, "env", None)
    return limit


class GymnasiumVectorEnv:
    """``num_envs`` copies of ``env_fn()`` (a single-agent ``gymnasium.Env``) as one
    [`MultiAgentEnv`][cptmarl.envs.MultiAgentEnv] with one agent (see the module docstring).

    Args:
        env_fn: builds one copy.
        num_envs: copies.
        device: where the tensors handed out live.
        seed: the first reset's seed (None: fresh OS entropy).
        max_steps: the episode cap; None: the env's own time limit. A cap other than the env's
            wraps each copy in ``TimeLimit(max_steps)``.
        label: names the env in messages.
    """

    n_agents = 1

    def __init__(
        self,
        env_fn: Callable[[], Any],
        num_envs: int = 1,
        device: str | torch.device = "cpu",
        seed: int | None = None,
        max_steps: int | None = None,
        label: str = "the Gymnasium env",
    ) -> None:
        gym = import_gymnasium(label)
        from gymnasium import spaces
        from gymnasium.wrappers import FlattenObservation, TimeLimit

        autoreset = getattr(gym.vector, "AutoresetMode", None)
        if autoreset is None:  # gymnasium 1.0: next-step autoreset only
            raise UserError(
                f"{label} needs gymnasium >= 1.1 (same-step autoreset), found "
                f"{gym.__version__}: pip install 'gymnasium>=1.1'"
            )
        self.num_envs = check_num_envs(num_envs)
        self.device = parse_device(device)
        if max_steps is not None and (
            isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1
        ):
            raise UserError(f"max_steps must be an integer >= 1, got {max_steps!r}")
        first = env_fn()
        # Check the spaces of one copy before building the others.
        self._rescale = BoxRescale(*box_bounds(first.action_space, label, _BOX_HINT))
        self._action_shape = tuple(first.action_space.shape)
        self._action_dtype = first.action_space.dtype
        flatten = not isinstance(first.observation_space, spaces.Box)
        if flatten:
            try:
                spaces.flatdim(first.observation_space)
            except (NotImplementedError, ValueError, TypeError):
                raise UserError(
                    f"{label} has a {type(first.observation_space).__name__} observation space "
                    f"({first.observation_space}) that cannot be flattened to a vector"
                ) from None
        limit = _episode_limit(first)
        if max_steps is None and limit is None:
            raise UserError(
                f"{label} has no episode limit (spec.max_episode_steps); pass one as "
                "env_kwargs.max_steps"
            )
        cap = max_steps is not None and max_steps != limit

        def wrap(env: Any) -> Any:
            env = TimeLimit(env, max_steps) if cap else env
            return FlattenObservation(env) if flatten else env

        built = [wrap(first)]

        def make_copy() -> Any:
            if built:  # the copy already built and checked
                return built.pop()
            return wrap(env_fn())

        self.vector_env = gym.vector.SyncVectorEnv(
            [make_copy] * self.num_envs, autoreset_mode=autoreset.SAME_STEP
        )
        self.max_steps = int(max_steps if max_steps is not None else limit)
        self.agent_names = [AGENT_NAME]
        self.action_dims = [self._rescale.dim]
        self.obs_dims = [int(np.prod(self.vector_env.single_observation_space.shape))]
        self.seed = check_seed(seed) if seed is not None else entropy_seed()
        self._seeded = False

    def _obs(self, batch: Any) -> np.ndarray:
        """The vector env's batched observations -> ``[num_envs, obs_dim]`` float32 (a copy)."""
        return np.array(batch, dtype=np.float32).reshape(self.num_envs, -1)

    def reset(self, seed: int | None = None) -> Obs:
        if seed is not None:
            self.seed = check_seed(seed)
        if seed is not None or not self._seeded:
            obs, _ = self.vector_env.reset(seed=copy_seeds(self.seed, self.num_envs))
            self._seeded = True
        else:
            obs, _ = self.vector_env.reset()
        return [torch.from_numpy(self._obs(obs)).to(self.device)]

    def step(self, actions: Obs) -> StepResult:
        if not self._seeded:
            self.reset()
        check_actions(self, actions)
        check_finite_actions(self.agent_names, actions)
        act = self._rescale(actions[0]).reshape(self.num_envs, *self._action_shape)
        obs, reward, term, trunc, gym_info = self.vector_env.step(act.astype(self._action_dtype))
        next_obs = [torch.from_numpy(self._obs(obs)).to(self.device)]
        ended = gym_info.get("_final_obs")
        if ended is None or not np.any(ended):
            final_obs = next_obs  # no copy reset: the same list (base.py)
        else:
            final = self._obs(obs)
            for k in np.flatnonzero(ended):
                final[k] = np.asarray(gym_info["final_obs"][k], dtype=np.float32).reshape(-1)
            final_obs = [torch.from_numpy(final).to(self.device)]
        terminated = np.asarray(term, dtype=bool)
        truncated = np.asarray(trunc, dtype=bool) & ~terminated
        rewards = np.asarray(reward, dtype=np.float32).reshape(self.num_envs, 1)
        info = {"final_obs": final_obs, "metrics": {}, "gymnasium": gym_info}
        return (
            next_obs,
            torch.from_numpy(rewards).to(self.device),
            torch.from_numpy(terminated).to(self.device),
            torch.from_numpy(truncated).to(self.device),
            info,
        )

    def close(self) -> None:
        self.vector_env.close()


def make_gymnasium(
    env_id: str,
    num_envs: int,
    device: str | torch.device = "cpu",
    seed: int | None = None,
    **env_kwargs: Any,
) -> GymnasiumVectorEnv:
    """``num_envs`` copies of the registered Gymnasium env ``env_id`` (``gymnasium.make(env_id,
    **env_kwargs)``; the key ``max_steps`` becomes ``max_episode_steps``); see the module docs.

    ``cptmarl/...`` ids (``cptmarl/Lottery-v0``) are registered on demand.
    """
    gym = import_gymnasium(f"env 'gymnasium:{env_id}'")
    if env_id.startswith("cptmarl/"):
        from cptmarl.envs import gymnasium_lottery

        gymnasium_lottery.register()
    max_steps = env_kwargs.pop("max_steps", None)
    if max_steps is not None:
        if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
            raise UserError(f"max_steps must be an integer >= 1, got {max_steps!r}")
        env_kwargs["max_episode_steps"] = max_steps

    def env_fn() -> Any:
        try:
            return gym.make(env_id, **env_kwargs)
        except UserError:  # the env's own one-line message (cptmarl/Lottery-v0's case)
            raise
        except (gym.error.Error, TypeError, ValueError, ImportError, AttributeError) as exc:
            first = (str(exc).strip().splitlines() or [""])[0][:300]
            what = f"gymnasium.make({', '.join([repr(env_id), *(f'{k}=...' for k in env_kwargs)])})"
            raise UserError(f"{what} failed: {type(exc).__name__}: {first}") from None

    return GymnasiumVectorEnv(env_fn, num_envs, device, seed, max_steps, label="the env")
