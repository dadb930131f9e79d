"""What changes over a run's iterations: exploration noise, actor averaging, adaptive steps."""

from __future__ import annotations

import math

from cptmarl.training.config import TrainConfig


def sigma_at(config: TrainConfig, iteration: int) -> float:
    """Exploration noise, annealed linearly from sigma_start to sigma_end over the run."""
    frac = iteration / max(1, config.iterations - 1)
    return config.sigma_start + (config.sigma_end - config.sigma_start) * min(1.0, frac)


def averaging_start(config: TrainConfig) -> int | None:
    """The first iteration (0-based) whose actors join their average,
    ``floor(average_actor_from * iterations)``; None without averaging."""
    start = config.average_actor_from
    return None if start is None else math.floor(start * config.iterations)


def averaging_due(config: TrainConfig, iteration: int) -> bool:
    """Whether the actors after ``iteration`` (0-based) join their average."""
    start = averaging_start(config)
    return start is not None and iteration >= start


def adaptive_due(config: TrainConfig, iteration: int) -> bool:
    """Adaptive parameters: frozen before ``freeze_iterations``, then every ``update_every``."""
    a = config.adaptive
    return (
        config.variant == "dynamic"
        and iteration >= a.freeze_iterations
        and (iteration - a.freeze_iterations) % a.update_every == 0
    )
