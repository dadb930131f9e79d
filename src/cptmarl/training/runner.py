"""Train a config: rollouts, updates, logging, checkpoints and exact resume.

One iteration = reset every env copy (seeded from the run seed and the iteration), collect
``steps_per_iteration`` steps with Gaussian exploration noise, then ``updates_per_iteration``
learner updates. Because each iteration starts from a seeded reset, the state to save between
iterations is just the learner, the replay buffer and the learner's random generators — and a
resumed run reproduces an uninterrupted one exactly (CPU). With the default
``steps_per_iteration = max_steps`` (100) an iteration is one episode per env copy, as in the
authors' runs (10 envs x 100 steps = 1000 frames).

All seeds of a run train side by side as independent stacked copies: each seed has its own env
copies, replay rows, exploration noise and initial weights, each drawn from its own generator.
With tag and spread all seeds' copies are one batched env (:mod:`cptmarl.training.seed_envs`).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from cptmarl.agents.distributional import DistributionalCPTMADDPG
from cptmarl.agents.maddpg import CPTMADDPG, LearnerSpec
from cptmarl.agents.replay import ReplayBuffer
from cptmarl.agents.risk import build_profiles
from cptmarl.envs.base import is_one_shot
from cptmarl.errors import TrainingError, UserError
from cptmarl.training.agent_profiles import describe, parse_agents, parse_visibility
from cptmarl.training.allocator import keep_freed_memory
from cptmarl.training.config import TrainConfig, compiles, dump_config
from cptmarl.training.fixed_policies import resolve_fixed_policies
from cptmarl.training.io import (
    atomic_write_csv,
    atomic_write_json,
    load_checkpoint,
    save_checkpoint,
)
from cptmarl.training.seed_envs import SeedEnvs

CHECKPOINT = "checkpoints/last.pt"
FINISHED = "finished.json"
#: ``average_actor_of: actions``: rows of observations recorded per seed over all averaged
#: iterations (spread evenly over them); bounds the record in memory and in checkpoints.
RECORD_ROWS = 2**15

# Streams of randomness, one generator each per seed (offsets keep them apart).
_INIT, _NOISE, _REPLAY, _ENV = 0, 1, 2, 3


def derive_seed(seed: int, stream: int, iteration: int = 0) -> int:
    """A distinct 63-bit seed for (run seed, stream, iteration)."""
    return (seed * 1_000_003 + stream * 7_919 + iteration * 104_729 + 12345) % (2**63 - 1)


def resolve_device(name: str) -> torch.device:
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise UserError(f"device {name!r} requested but CUDA is not available; use --device cpu")
    return torch.device(name)


@dataclass
class Setup:
    """Everything a run builds from its config (also used by evaluation)."""

    config: TrainConfig
    device: torch.device
    envs: list[Any]  # seed_envs.envs: one env per seed, or one env of seed blocks
    seed_envs: SeedEnvs
    learner: CPTMADDPG
    agent_names: list[str]
    risks: list[Any]


def build(config: TrainConfig) -> Setup:
    """Every seed's env copies, risk profiles and the learner, freshly initialised."""
    torch.set_num_threads(config.threads)
    keep_freed_memory()  # process-wide, like the thread count (see training.allocator)
    device = resolve_device(config.device)
    env_seeds = [derive_seed(s, _ENV) for s in config.seeds]
    seed_envs = SeedEnvs(config.env, config.num_envs, device, env_seeds, dict(config.env_kwargs))
    env = seed_envs.envs[0]
    names = list(env.agent_names)
    risks = parse_agents(config.agents, names)
    visibility = parse_visibility(config.visibility, env.n_agents)
    try:
        profiles = build_profiles(risks, len(config.seeds), visibility, device)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if all(r.is_fixed for r in risks):
        raise UserError(
            "every agent follows a fixed policy, so nothing would learn; make one a learner"
        )
    fixed = resolve_fixed_policies(risks, env, max(env.obs_dims), max(env.action_dims), device)
    spec = LearnerSpec(
        n_seeds=len(config.seeds),
        obs_dims=tuple(env.obs_dims),
        action_dims=tuple(env.action_dims),
        variant=config.variant,
        hidden=tuple(config.hidden),
        lr_actor=config.lr_actor,
        lr_critic=config.lr_critic,
        gamma=config.gamma,
        tau=config.tau,
        nu=config.nu,
        min_terminal=config.min_terminal,
        exp_clip=config.exp_clip,
        grad_clip=config.grad_clip,
        adaptive_kappa=config.adaptive.kappa,
        adaptive_rho=config.adaptive.rho,
        adaptive_lr=config.adaptive.lr,
        n_quantiles=config.n_quantiles,
        huber_kappa=config.huber_kappa,
        critic_input=config.critic_input,
        distribution=config.distribution,
        n_atoms=config.n_atoms,
        mixture_loss=config.mixture_loss,
        cpt_outcome=config.cpt_outcome,
        preact_limit=config.preact_limit,
        bootstrap=not is_one_shot(env),
        compile=compiles(config),
        compile_fallback=config.compile == "auto",
    )
    init_gens = [_generator(derive_seed(s, _INIT), "cpu") for s in config.seeds]
    learner_cls = DistributionalCPTMADDPG if config.variant == "distributional" else CPTMADDPG
    learner = learner_cls(spec, profiles, init_gens, device, fixed)
    return Setup(config, device, seed_envs.envs, seed_envs, learner, names, risks)


def _generator(seed: int, device: torch.device | str) -> torch.Generator:
    g = torch.Generator(device=device)
    g.manual_seed(seed)
    return g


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


def _free_memory(device: torch.device) -> int | None:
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


def make_buffer(S: int, capacity: int, N: int, D: int, A: int, device: torch.device):
    """The replay buffer, or a one-line UserError when ``buffer_size`` cannot fit in memory."""
    row_bytes = 4 * N * (2 * D + A + 2) + 2 + 8  # obs, next_obs, actions, reward, table; flags, id
    need, free = S * capacity * row_bytes, _free_memory(device)
    advice = f"lower buffer_size (now {capacity} rows x {S} seeds)"
    if free is not None and need > free:
        raise UserError(
            f"the replay buffer needs {need / 1e9:.3g} GB but about {free / 1e9:.3g} GB are "
            f"free on {device}; {advice}"
        )
    try:
        return ReplayBuffer(S, capacity, N, D, A, device)
    except (RuntimeError, MemoryError):
        raise UserError(f"the replay buffer ({need / 1e9:.3g} GB) does not fit; {advice}") from None


@dataclass
class Rollout:
    """Per-seed sums over the episodes that ended in an iteration's rollout.

    return_sum, return_sq_sum: ``[S, N]`` undiscounted returns (and squares); episodes: ``[S]``;
    metric_sum / metric_end: env metric name -> ``[S]`` sum over all steps / over episodes' last
    steps (metric_end is empty when no episode ended).
    """

    return_sum: torch.Tensor
    return_sq_sum: torch.Tensor
    episodes: torch.Tensor
    metric_sum: dict[str, torch.Tensor]
    metric_end: dict[str, torch.Tensor]


class Trainer:
    """Holds a run's mutable state; :meth:`run_iteration` advances it by one iteration."""

    def __init__(self, config: TrainConfig) -> None:
        self.setup = build(config)
        self.config = config
        s = self.setup
        env = s.envs[0]
        self.S, self.N, self.E = len(config.seeds), env.n_agents, config.num_envs
        self.buffer = make_buffer(
            self.S, config.buffer_size, self.N, s.learner.D, s.learner.A, s.device
        )
        dev = s.device
        self.noise_gens = [_generator(derive_seed(x, _NOISE), dev) for x in config.seeds]
        self.replay_gens = [_generator(derive_seed(x, _REPLAY), dev) for x in config.seeds]
        self.episodes_started = 0  # per seed (lockstep), also the next episode id
        self.iteration = 0
        self.rows: list[dict[str, Any]] = []
        self.frames = 0

    # --------------------------------------------------------------------------- one iteration
    def run_iteration(self) -> list[dict[str, Any]]:
        """Collect one iteration's frames, run its updates, return its metrics rows.

        On the CPU the iteration runs with denormal floats flushed to zero (and the mode is
        turned off again after it): Adam's moments of weights whose gradients stay near 0 decay
        into denormals, which the CPU computes slowly. In the paper profile's spread-moderate,
        51951 of the 245760 first moments of one critic weight were denormal by the end, and
        its late compiled updates took 2.01-2.07 s per iteration with them, 1.74-1.88 s
        flushed."""
        flush = self.setup.device.type == "cpu" and torch.set_flush_denormal(True)
        try:
            return self._run_iteration()
        finally:
            if flush:
                torch.set_flush_denormal(False)

    def _run_iteration(self) -> list[dict[str, Any]]:
        it = self.iteration
        sigma = sigma_at(self.config, it)
        t0, cpu0 = time.perf_counter(), time.process_time()
        rollout = self._rollout(it, sigma)
        rollout_s = time.perf_counter() - t0
        self.frames += self.E * self.config.steps_per_iteration
        t1 = time.perf_counter()
        stats = self._updates(it)
        if averaging_due(self.config, it):
            self.setup.learner.add_to_average(self._recorded_obs())
        update_s = time.perf_counter() - t1
        cpu_s = time.process_time() - cpu0
        rows = self._rows(it, sigma, rollout, stats, rollout_s, update_s, cpu_s)
        self.iteration += 1
        self.rows.extend(rows)
        return rows

    def _recorded_obs(self) -> torch.Tensor | None:
        """For ``average_actor_of: actions``: observations ``[S, N, B, D]`` evenly spaced over
        the rows this iteration collected, at most ``RECORD_ROWS`` over the averaged
        iterations, so that the record stays a bounded size; None for a weight average."""
        cfg = self.config
        if cfg.average_actor_of != "actions":
            return None
        window = cfg.iterations - averaging_start(cfg)
        collected = self.E * cfg.steps_per_iteration
        obs = self.buffer.newest_obs(min(collected, self.buffer.capacity))
        keep = max(1, min(obs.shape[1], RECORD_ROWS // max(1, window)))
        rows = torch.linspace(0, obs.shape[1] - 1, keep, device=obs.device).round().long()
        return obs[:, rows].transpose(1, 2)  # [S, B, N, D] -> [S, N, B, D]

    def _rollout(self, it: int, sigma: float) -> Rollout:
        """``steps_per_iteration`` noisy steps of every seed's envs, stored in the buffer."""
        cfg, s = self.config, self.setup
        learner, dev = s.learner, s.device
        S, N, E = self.S, self.N, self.E
        envs = s.seed_envs
        obs = envs.reset([derive_seed(x, _ENV, it) for x in cfg.seeds])
        episode_id = self.episodes_started + torch.arange(E, device=dev).expand(S, E).clone()
        self.episodes_started += E
        # The episode's discounted gain so far (its return) and the env's endowment: the rows'
        # gain, which distributional CPT actors add to their return to go (cpt_outcome).
        endowment = envs.endowment()
        disc_return = torch.zeros(S, E, N, device=dev)
        undisc_return = torch.zeros(S, E, N, device=dev)
        discount = torch.ones(S, E, 1, device=dev)
        ep_sum = torch.zeros(S, N, device=dev)
        ep_sq = torch.zeros(S, N, device=dev)
        ep_count = torch.zeros(S, device=dev)
        metric_sum: dict[str, torch.Tensor] = {}
        metric_end: dict[str, torch.Tensor] = {}
        for _ in range(cfg.steps_per_iteration):
            actions = learner.act(obs, sigma, self.noise_gens)  # [S, N, E, A]
            step = envs.step(actions)
            next_obs, final_obs, rewards = step.obs, step.final_obs, step.rewards
            terminated = step.terminated  # [S, E]
            if not learner.spec.bootstrap and not bool(terminated.all()):
                raise TrainingError(
                    f"env {cfg.env!r} declares one_shot = True but a step returned terminated "
                    "False; a one-shot env must end every episode in one step (or drop one_shot)"
                )
            ended = terminated | step.truncated
            gain = disc_return.clone() if endowment is None else disc_return + endowment
            gain_discount = discount.squeeze(-1).clone()
            disc_return += discount * rewards
            undisc_return += rewards
            discount *= cfg.gamma
            self.buffer.add(
                obs.transpose(1, 2),
                actions.transpose(1, 2),
                rewards,
                final_obs.transpose(1, 2),
                terminated,
                ended,
                episode_id,
                gain,
                gain_discount,
            )
            for name, m in step.metrics.items():  # [S, E]
                metric_sum[name] = metric_sum.get(name, 0.0) + m.sum(1)
            obs = next_obs
            # Most steps end no episode: then what follows would add zeros and multiply by ones.
            if not bool(ended.any()):
                continue
            self.buffer.finish_episodes(ended, episode_id, disc_return)
            endf = ended.to(torch.float32)
            ep_sum += (undisc_return * endf.unsqueeze(-1)).sum(1)
            ep_sq += (undisc_return.pow(2) * endf.unsqueeze(-1)).sum(1)
            ep_count += endf.sum(1)
            for name, m in step.metrics.items():
                metric_end[name] = metric_end.get(name, 0.0) + (m * endf).sum(1)
            # Start new episodes where one ended (the env has already reset those copies).
            new_ids = self.episodes_started + torch.cumsum(ended.long(), dim=1) - 1
            self.episodes_started += int(ended.sum(1).max())
            episode_id = torch.where(ended, new_ids, episode_id)
            keep = (~ended).unsqueeze(-1).to(torch.float32)
            disc_return *= keep
            undisc_return *= keep
            discount = torch.where(ended.unsqueeze(-1), torch.ones_like(discount), discount)
            if endowment is not None:  # the new episodes' endowments
                endowment = envs.endowment()
        return Rollout(ep_sum, ep_sq, ep_count, metric_sum, metric_end)

    def _updates(self, it: int) -> dict[str, torch.Tensor]:
        cfg, learner = self.config, self.setup.learner
        S, N = self.S, self.N
        dev = self.setup.device
        acc = {
            k: torch.zeros(S, N, device=dev) for k in ("critic_loss", "actor_loss", "phi", "scale")
        }
        clipped = torch.zeros((), device=dev, dtype=torch.long)
        n = 0
        if self.buffer.size >= cfg.batch_size:
            batches = self.buffer.sample_batches(
                cfg.updates_per_iteration, cfg.batch_size, self.replay_gens
            )
            for batch in batches:
                out = learner.update(batch, train_actor=it >= cfg.actor_warmup)
                for k in acc:
                    acc[k] += out[k]
                clipped += out["clipped"]
                n += 1
        stats = {k: v / max(n, 1) for k, v in acc.items()}
        if n == 0:
            stats["scale"] = torch.ones(S, N, device=dev)
        stats["clipped"] = clipped
        stats["updates"] = torch.tensor(n)
        if adaptive_due(cfg, it) and self.buffer.size >= cfg.batch_size:
            learner.adapt(self.buffer.sample(cfg.batch_size, self.replay_gens))
        return stats

    def _rows(
        self,
        it: int,
        sigma: float,
        rollout: Rollout,
        stats: dict[str, torch.Tensor],
        rollout_s: float,
        update_s: float,
        cpu_s: float,
    ) -> list[dict[str, Any]]:
        cfg, s = self.config, self.setup
        names = s.agent_names
        ep_count = rollout.episodes
        count = ep_count.clamp(min=1).unsqueeze(-1)
        mean = rollout.return_sum / count
        std = (rollout.return_sq_sum / count - mean.pow(2)).clamp(min=0).sqrt()
        steps = cfg.num_envs * cfg.steps_per_iteration
        params = s.learner.current_params()
        n_updates = int(stats["updates"])
        cols: dict[str, torch.Tensor] = {}
        for i, name in enumerate(names):
            cols[f"reward/{name}"] = mean[:, i]
        cols["reward/mean"] = mean.mean(-1)
        for i, name in enumerate(names):
            cols[f"return_std/{name}"] = std[:, i]
        for m in rollout.metric_sum:
            cols[f"env/{m}"] = rollout.metric_sum[m] / steps
            # no entry when no episode ended this iteration
            cols[f"env/{m}@end"] = rollout.metric_end.get(m, 0.0) / ep_count.clamp(min=1)
        for key, prefix in (
            ("phi", "phi"),
            ("scale", "scale"),
            ("critic_loss", "loss/critic"),
            ("actor_loss", "loss/actor"),
        ):
            for i, name in enumerate(names):
                if not s.risks[i].is_fixed:  # fixed agents have reward columns only
                    cols[f"{prefix}/{name}"] = stats[key][:, i]
        for i, (name, risk) in enumerate(zip(names, s.risks, strict=True)):
            if risk.is_cpt:
                for p in ("alpha", "beta", "lam", "gamma", "delta"):
                    cols[f"cpt/{name}/{p}"] = getattr(params, p)[:, i, 0]
        host = {k: v.detach().to("cpu", torch.float64) for k, v in cols.items()}
        rows = []
        for j, seed in enumerate(cfg.seeds):
            row: dict[str, Any] = {
                "iteration": it,
                "seed": seed,
                "frames": self.frames,
                "episodes": int(ep_count[j]),
                "sigma": round(sigma, 10),
            }
            row.update({k: float(v[j]) for k, v in host.items()})
            row["clip_count"] = int(stats["clipped"])
            row["env_steps_per_s"] = self.S * steps / max(rollout_s, 1e-9)
            row["updates_per_s"] = n_updates / max(update_s, 1e-9) if n_updates else 0.0
            row["wall_s"] = rollout_s + update_s
            # CPU seconds of this process's threads over the same span: on a VM they leave out
            # what the host took (steal), so they compare the runs' own work; they leave out the
            # host's side of page faults and helper processes (a first compile's workers) too
            row["cpu_s"] = cpu_s
            rows.append(row)
        for row in rows:
            for k, v in row.items():
                if isinstance(v, float) and not math.isfinite(v):
                    raise TrainingError(
                        f"{k} became {v} at iteration {it} (seed {row['seed']}); "
                        "lower the learning rates or nu, or set grad_clip"
                    )
        return rows

    # --------------------------------------------------------------------------- state
    def state_dict(self) -> dict[str, Any]:
        return {
            "iteration": self.iteration,
            "frames": self.frames,
            "episodes_started": self.episodes_started,
            "learner": self.setup.learner.state_dict(),
            "buffer": self.buffer.state_dict(),
            "noise_gens": [g.get_state() for g in self.noise_gens],
            "replay_gens": [g.get_state() for g in self.replay_gens],
            "rows": self.rows,
            "config": self.config.to_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.iteration = int(state["iteration"])
        self.frames = int(state["frames"])
        self.episodes_started = int(state["episodes_started"])
        self.setup.learner.load_state_dict(state["learner"])
        self.buffer.load_state_dict(state["buffer"])
        for g, st in zip(self.noise_gens, state["noise_gens"], strict=True):
            g.set_state(st)
        for g, st in zip(self.replay_gens, state["replay_gens"], strict=True):
            g.set_state(st)
        self.rows = list(state["rows"])


def network_agents(learner: CPTMADDPG) -> list[int]:
    """Indices of the agents that own networks in ``learner`` (per seed, in stacking order)."""
    idx = learner.net_index
    return list(range(learner.N)) if idx is None else [int(i) for i in idx]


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
    if state["config"] != trainer.config.to_dict():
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
    trainer = Trainer(config)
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
