"""Train a config into a run directory: logging, checkpoints and exact resume.

[`train`][cptmarl.training.runner.train] drives a [`Trainer`][cptmarl.training.trainer.Trainer]
(one iteration = a seeded reset, ``steps_per_iteration`` noisy steps, ``updates_per_iteration``
updates) and writes the run's files. Because each iteration starts from a seeded reset, a
resumed run reproduces an uninterrupted one exactly (CPU). With the default
``steps_per_iteration = max_steps`` (100) an iteration is one episode per env copy, as in the
authors' runs (10 envs x 100 steps = 1000 frames).

All seeds of a run train side by side as independent stacked copies: each seed has its own env
copies, replay rows, exploration noise and initial weights, each drawn from its own generator.
With tag and spread all seeds' copies are one batched env
([`seed_envs`][cptmarl.training.seed_envs]).

The run's pieces live beside this module, and are importable from here too: building a run
([`build`][cptmarl.training.setup.build], [`derive_seed`][cptmarl.training.setup.derive_seed]),
its schedules ([`cptmarl.training.schedules`][cptmarl.training.schedules]), its replay memory
([`make_buffer`][cptmarl.training.replay_memory.make_buffer]) and its iterations
([`Trainer`][cptmarl.training.trainer.Trainer]).
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable
from pathlib import Path

from cptmarl.errors import UserError
from cptmarl.training.agent_profiles import describe
from cptmarl.training.config import TrainConfig, compiles, dump_config
from cptmarl.training.io import (
    atomic_write_csv,
    atomic_write_json,
    load_checkpoint,
    save_checkpoint,
)
from cptmarl.training.replay_memory import make_buffer
from cptmarl.training.schedules import adaptive_due, averaging_due, averaging_start, sigma_at
from cptmarl.training.setup import Setup, build, derive_seed, resolve_device
from cptmarl.training.trainer import RECORD_ROWS, Rollout, Trainer, network_agents

__all__ = [
    "CHECKPOINT",
    "FINISHED",
    "RECORD_ROWS",
    "Rollout",
    "Setup",
    "Trainer",
    "adaptive_due",
    "averaging_due",
    "averaging_start",
    "build",
    "derive_seed",
    "make_buffer",
    "network_agents",
    "resolve_device",
    "resume_from",
    "same_config",
    "save_policy",
    "sigma_at",
    "train",
]

CHECKPOINT = "checkpoints/last.pt"
FINISHED = "finished.json"


def save_policy(trainer: Trainer, path: Path) -> None:
    """Actors only (small): what evaluation and fixed-policy agents need."""
    env, learner = trainer.setup.envs[0], trainer.setup.learner
    save_checkpoint(
        path,
        "policy",
        {
            "iteration": trainer.iteration,
            # the run's policy: the actors' average where one is kept (average_actor_from)
            "actor": learner.policy_actor.state_dict(),
            "averaged_iterations": learner.n_averaged,
            "config": trainer.config.to_dict(),
            "agent_names": list(trainer.setup.agent_names),
            # agents whose actors the stacked "actor" holds, per seed, in this order
            "network_agents": [trainer.setup.agent_names[i] for i in network_agents(learner)],
            "seeds": list(trainer.config.seeds),
            "obs_dims": [int(d) for d in env.obs_dims],
            "action_dims": [int(d) for d in env.action_dims],
        },
    )


def resume_from(trainer: Trainer, ckpt: Path) -> None:
    """Load ``ckpt`` into ``trainer``; a damaged or foreign file is a one-line UserError."""
    state = load_checkpoint(ckpt, "cpu")  # generator states must stay on the CPU
    if state["kind"] != "trainer":
        raise UserError(f"{str(ckpt)!r} is a {state['kind']} checkpoint, not a training state")
    if not same_config(state["config"], trainer.config):
        raise UserError(
            f"{str(ckpt)!r} was written with a different config; resume with "
            "the same settings (see its config.yaml)"
        )
    try:
        trainer.load_state_dict(state)
    except (KeyError, IndexError, RuntimeError, TypeError, ValueError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
        raise UserError(
            f"checkpoint {str(ckpt)!r} does not fit this run ({first}); train the run again "
            "into a new --out"
        ) from None


def same_config(saved: dict, config: TrainConfig) -> bool:
    """Whether a checkpoint's config dict is ``config``'s. Keys added after the checkpoint
    was written (absent from it) match when ``config`` leaves them at their defaults."""
    current = config.to_dict()
    defaults = {f.name: f.default for f in dataclasses.fields(TrainConfig)}
    return set(saved) <= set(current) and all(
        saved[k] == v if k in saved else v == defaults.get(k, object()) for k, v in current.items()
    )


def train(
    config: TrainConfig,
    out_dir: Path,
    resume: bool = False,
    progress: bool = True,
    on_iteration: Callable[[Trainer], None] | None = None,
) -> Path:
    """Train ``config`` into ``out_dir`` (see the module docstring); returns ``out_dir``.

    Writes ``config.yaml``, ``agents.json``, ``metrics.csv`` (rewritten atomically every
    iteration), ``checkpoints/last.pt`` (every ``checkpoint_every`` iterations and at the end),
    ``checkpoints/policy_iter_XXXXX.pt`` and, when done, ``finished.json``.

    ``on_iteration``, if given, is called with the trainer after every iteration, once its
    metrics and checkpoints are written: outside the iteration's ``wall_s``. It must not
    change the trainer (the benchmarks use it to time a floor beside each iteration).
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise UserError(f"--out {str(out_dir)!r} is a file, not a run directory")
    ckpt = out_dir / CHECKPOINT
    if (out_dir / FINISHED).exists() and resume:
        from cptmarl.training.config import load_config

        if load_config(out_dir / "config.yaml") != config:
            raise UserError(
                f"{str(out_dir)!r} is a finished run with other settings (see its "
                "config.yaml); train into another --out"
            )
        return out_dir
    if not resume and out_dir.exists() and any(out_dir.iterdir()):
        raise UserError(
            f"run directory {str(out_dir)!r} is not empty; pass --resume to continue "
            "it or choose another --out"
        )
    trainer = Trainer(config, out_dir)
    if resume:
        # half-written files of a killed run, also when it died writing its first checkpoint
        for folder in (out_dir, ckpt.parent):
            for stale in folder.glob(".*.tmp"):
                stale.unlink(missing_ok=True)
        if ckpt.exists():
            resume_from(trainer, ckpt)
    out_dir.mkdir(parents=True, exist_ok=True)
    dump_config(config, out_dir / "config.yaml")
    env0 = trainer.setup.envs[0]
    atomic_write_json(
        out_dir / "agents.json",
        describe(trainer.setup.risks, trainer.setup.agent_names, env0.obs_dims, env0.action_dims),
    )
    writer = _tensorboard(out_dir) if config.tensorboard else None
    if progress and config.compile == "auto" and compiles(config):
        updates = config.iterations * config.updates_per_iteration
        print(
            f"compile: auto: {updates} updates, so the update is compiled (the first update "
            "takes 10-60 s; --no-compile to train eagerly)",
            file=sys.stderr,
        )
    bar = _progress(config, trainer.iteration, progress)
    last_saved = trainer.iteration
    try:
        while trainer.iteration < config.iterations:
            rows = trainer.run_iteration()
            atomic_write_csv(out_dir / "metrics.csv", list(trainer.rows[0]), trainer.rows)
            if writer is not None:
                for key, value in rows[0].items():
                    if isinstance(value, int | float) and key not in ("iteration", "seed"):
                        writer.add_scalar(key, value, rows[0]["iteration"])
            done = trainer.iteration
            if done % config.checkpoint_every == 0 or done == config.iterations:
                save_checkpoint(ckpt, "trainer", trainer.state_dict())
                save_policy(trainer, out_dir / f"checkpoints/policy_iter_{done:05d}.pt")
                last_saved = done
            if on_iteration is not None:
                on_iteration(trainer)
            if bar is not None:
                bar.update(1)
                bar.set_postfix(reward=f"{sum(r['reward/mean'] for r in rows) / len(rows):.3g}")
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        raise KeyboardInterrupt(
            f"stopped in iteration {trainer.iteration}; the last checkpoint is at iteration "
            f"{last_saved}; continue with --resume"
        ) from None
    finally:
        if writer is not None:
            writer.close()
    if bar is not None:
        bar.close()
    if config.iterations == 0:
        save_checkpoint(ckpt, "trainer", trainer.state_dict())
        save_policy(trainer, out_dir / "checkpoints/policy_iter_00000.pt")
    atomic_write_json(
        out_dir / FINISHED,
        {
            "iterations": trainer.iteration,
            "frames_per_seed": trainer.frames,
            "seeds": list(config.seeds),
        },
    )
    return out_dir


def _progress(config: TrainConfig, start: int, enabled: bool):
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(
        total=config.iterations,
        initial=start,
        desc=f"{config.env}/{config.variant}",
        unit="it",
        dynamic_ncols=True,
    )


def _tensorboard(out_dir: Path):
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        raise UserError(
            "tensorboard is not installed: pip install 'cptmarl[tensorboard]'"
        ) from None
    return SummaryWriter(str(out_dir / "tensorboard"))
