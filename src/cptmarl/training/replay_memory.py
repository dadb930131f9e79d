"""A run's replay buffer, sized for what the run will store, or one line saying why it cannot be.

The buffer grows with use (``replay_storage: memory``) or maps files under the run directory
(``replay_storage: disk``), see [`ReplayBuffer`][cptmarl.agents.replay.ReplayBuffer]. A run of
``iterations`` iterations writes ``iterations * steps_per_iteration * num_envs`` rows per seed,
so it never needs more than that many of its ``buffer_size`` rows: the checks before training
compare what the run will need at least (those rows, and one episode-table slot per env copy and
iteration) with the free memory, or the free disk space, and stop with one line naming the
setting to change.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import torch

from cptmarl.agents.replay import ReplayBuffer, episode_bytes, row_bytes
from cptmarl.errors import UserError
from cptmarl.training.config import TrainConfig


def free_memory(device: torch.device) -> int | None:
    """Bytes that can still be allocated on ``device`` (None where we cannot tell)."""
    try:
        if device.type == "cuda":
            return int(torch.cuda.mem_get_info(device)[0])
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, RuntimeError, ValueError):
        pass
    return None


def free_disk(directory: Path) -> int | None:
    """Bytes free on the file system that holds ``directory`` (or its nearest parent)."""
    path = Path(directory).absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    try:
        return shutil.disk_usage(path).free
    except OSError:
        return None


def buffer_need(config: TrainConfig, N: int, D: int, A: int) -> int:
    """Bytes the run's replay will hold at least by its end, over all seeds: the rows it writes
    (at most ``buffer_size`` per seed) and one table slot per env copy and iteration (every
    iteration starts ``num_envs`` episodes; ended episodes start more)."""
    steps = config.iterations * config.steps_per_iteration * config.num_envs
    rows = min(config.buffer_size, max(steps, config.num_envs))
    slots = config.buffer_size + config.num_envs * (config.steps_per_iteration + 2)
    episodes = min(slots, max(1, config.iterations) * config.num_envs)
    dtype = config.replay_obs_dtype
    per_seed = rows * row_bytes(N, D, A, dtype) + episodes * episode_bytes(N, D, dtype)
    return len(config.seeds) * per_seed


def make_buffer(
    config: TrainConfig,
    N: int,
    D: int,
    A: int,
    device: torch.device,
    run_dir: Path | None = None,
    bootstrap: bool = True,
) -> ReplayBuffer:
    """The run's replay buffer (``N`` agents, padded sizes ``D``, ``A``), or a one-line
    UserError when it cannot fit. ``disk`` keeps its files in ``run_dir/replay`` (None: a
    temporary directory, for trainers outside ``train``). ``bootstrap`` False (one-shot envs):
    no successor observations are stored."""
    S, C = len(config.seeds), config.buffer_size
    storage = config.replay_storage
    need = buffer_need(config, N, D, A)
    advice = (
        f"lower buffer_size (now {C} rows x {S} seeds)"
        + (", or set replay_obs_dtype: float16" if config.replay_obs_dtype == "float32" else "")
        + (", or set replay_storage: disk" if storage == "memory" and device.type == "cpu" else "")
    )
    if storage == "disk":
        if device.type != "cpu":
            raise UserError(
                f"replay_storage: disk maps files into CPU memory, but device is {device}; "
                "use replay_storage: memory"
            )
        directory = (
            Path(run_dir) / "replay" if run_dir is not None else Path(tempfile.mkdtemp("-replay"))
        )
        free = free_disk(directory)
        if free is not None and need > free:
            raise UserError(
                f"the replay buffer needs {need / 1e9:.3g} GB on disk but about "
                f"{free / 1e9:.3g} GB are free under {str(directory)!r}; lower buffer_size "
                f"(now {C} rows x {S} seeds) or free disk space"
            )
    else:
        directory = None
        free = free_memory(device)
        if free is not None and need > free:
            raise UserError(
                f"the replay buffer needs {need / 1e9:.3g} GB but about {free / 1e9:.3g} GB are "
                f"free on {device}; {advice}"
            )
    try:
        return ReplayBuffer(
            S,
            C,
            N,
            D,
            A,
            device,
            storage=storage,
            obs_dtype=config.replay_obs_dtype,
            directory=directory,
            store_next_obs=bootstrap,
            # episodes never outlast an iteration (each starts from a reset): see the
            # ReplayBuffer docstring for why these slots outlast every row of their episode
            episode_slots=C + config.num_envs * (config.steps_per_iteration + 2),
        )
    except (RuntimeError, MemoryError, OSError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:120]
        raise UserError(
            f"the replay buffer ({need / 1e9:.3g} GB) does not fit ({first}); {advice}"
        ) from None


def grow_failed(config: TrainConfig, exc: BaseException) -> UserError:
    """The one line for a buffer that could not grow during the run (memory ran out)."""
    S = len(config.seeds)
    return UserError(
        f"the replay buffer could not grow to hold more rows ({type(exc).__name__}); lower "
        f"buffer_size (now {config.buffer_size} rows x {S} seeds), set replay_obs_dtype: "
        "float16 or replay_storage: disk, and train again into a new --out"
    )
