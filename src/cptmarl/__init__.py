"""cptmarl: multi-agent reinforcement learning with Cumulative Prospect Theory risk attitudes.

The stable entry points, importable from here (loaded on first use, so ``import cptmarl`` stays
light): [`train`][cptmarl.training.runner.train], [`evaluate`][cptmarl.training.evaluate.evaluate],
[`load_config`][cptmarl.training.config.load_config], [`make_env`][cptmarl.envs.make_env]. The CPT
math is [`cptmarl.cpt`][].
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_ENTRY_POINTS = {
    "train": "cptmarl.training.runner",
    "evaluate": "cptmarl.training.evaluate",
    "load_config": "cptmarl.training.config",
    "TrainConfig": "cptmarl.training.config",
    "make_env": "cptmarl.envs",
}


def __getattr__(name: str) -> Any:
    if name in _ENTRY_POINTS:
        return getattr(importlib.import_module(_ENTRY_POINTS[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["__version__", *_ENTRY_POINTS]
