"""What the project's own PettingZoo envs share (auction, lottery, casino): one scalar ``Box``
action per agent, spaces made once, the ``step`` guard and text rendering.

A subclass sets ``possible_agents`` and ``observation_spaces`` in ``__init__`` (after calling
:meth:`ScalarActionParallelEnv._setup`), and writes ``_step(actions)`` (one float per live agent,
in ``agents`` order) and ``_render_line()``.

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

    def _setup(self, possible_agents: list[str], render_mode: str | None) -> None:
        if render_mode not in RENDER_MODES:
            raise UserError(f"render_mode must be None, 'human' or 'ansi', got {render_mode!r}")
        self.render_mode = render_mode
        self.possible_agents = possible_agents
        self.agents: list[str] = []
        self._rng = np.random.default_rng()
        # one space object per agent, returned every time (PettingZoo's API test checks it)
        self.action_spaces = {
            a: spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32) for a in possible_agents
        }

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            return {}, {}, {}, {}, {}
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for {', '.join(missing)}")
        acts = [float(np.asarray(actions[a], dtype=np.float64).reshape(-1)[0]) for a in self.agents]
        result = self._step(acts)
        if self.render_mode == "human":
            self.render()
        return result

    def _step(self, actions: list[float]):
        """(observations, rewards, terminations, truncations, infos) after ``actions``."""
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
