"""What the project's own PettingZoo envs share (auction, lottery, casino): one scalar ``Box``
action per agent, spaces made once, ``reset``'s seeding, the ``step`` guard, the episode's end
and text rendering.

A subclass calls ``ScalarActionParallelEnv._setup`` in ``__init__`` (its agents, the bounds of
their observations) and writes four methods:
``_reset()`` (draw the episode's state; per-agent infos or None), ``_step(actions)`` (one float
per live agent, in ``agents`` order; returns rewards, infos and whether the episode is over),
``_obs()`` and ``_render_line()``.

Needs the optional extra ``pettingzoo`` (``pip install cptmarl[pettingzoo]``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

try:
    from gymnasium import spaces
    from pettingzoo import ParallelEnv
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError(
        "cptmarl's PettingZoo envs need pettingzoo and gymnasium: pip install 'cptmarl[pettingzoo]'"
    ) from exc

from cptmarl.errors import UserError

RENDER_MODES = (None, "human", "ansi")


class ScalarActionParallelEnv(ParallelEnv):
    """A ``ParallelEnv`` whose agents each act with one number in ``Box(-1, 1, (1,))``."""

    def _setup(
        self,
        possible_agents: list[str],
        render_mode: str | None,
        obs_low: float | np.ndarray,
        obs_high: float | np.ndarray,
        obs_shape: tuple[int, ...] | None = None,
    ) -> None:
        """Agents, render mode and spaces: every agent observes a float32 ``Box(obs_low,
        obs_high, obs_shape)`` (bounds as arrays: their shape) and acts in ``Box(-1, 1, (1,))``."""
        if render_mode not in RENDER_MODES:
            raise UserError(f"render_mode must be None, 'human' or 'ansi', got {render_mode!r}")
        self.render_mode = render_mode
        self.possible_agents = possible_agents
        self.agents: list[str] = []
        self._rng = np.random.default_rng()
        self._last: Any = None  # what the last step did, for rendering (None before one)
        # one space object per agent, returned every time (PettingZoo's API test checks it)
        self.action_spaces = {
            a: spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32) for a in possible_agents
        }
        self.observation_spaces = {
            a: spaces.Box(obs_low, obs_high, shape=obs_shape, dtype=np.float32)
            for a in possible_agents
        }

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.agents = list(self.possible_agents)
        self._last = None
        infos = self._reset()
        return self._obs(), infos if infos is not None else {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            return {}, {}, {}, {}, {}
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for {', '.join(missing)}")
        acts = [float(np.asarray(actions[a], dtype=np.float64).reshape(-1)[0]) for a in self.agents]
        live = list(self.agents)
        rewards, infos, done = self._step(acts)
        terms = {a: done for a in live}
        truncs = {a: False for a in live}
        if done:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return self._obs(), rewards, terms, truncs, infos

    def _reset(self) -> dict[str, dict] | None:
        """Draw a new episode's state (``self._rng`` is seeded); per-agent infos, or None."""
        raise NotImplementedError

    def _step(self, actions: list[float]) -> tuple[dict[str, float], dict[str, dict], bool]:
        """``(rewards, infos, done)`` after ``actions``, one float per agent of ``agents``."""
        raise NotImplementedError

    def _obs(self) -> dict[str, np.ndarray]:
        """Every agent's observation of the current state."""
        raise NotImplementedError

    def render(self) -> str | None:
        """A one-line text summary of the env's state (printed in "human" mode)."""
        if self.render_mode is None:
            return None
        line = self._render_line()
        if self.render_mode == "human":
            print(line)
        return line

    def _render_line(self) -> str:
        raise NotImplementedError

    def close(self) -> None:
        pass


def exposure(action: float) -> float:
    """The exposure ``theta = (a + 1) / 2`` of an action, clipped to [0, 1]."""
    return min(max((action + 1.0) / 2.0, 0.0), 1.0)
