"""The state of a training run and one iteration of it: rollout, updates, metrics rows.

One iteration = reset every env copy (seeded from the run seed and the iteration), collect
``steps_per_iteration`` steps with Gaussian exploration noise, then ``updates_per_iteration``
learner updates. Because each iteration starts from a seeded reset, the state to save between
iterations is just the learner, the replay buffer and the learner's random generators (see
[`Trainer.state_dict`][cptmarl.training.trainer.Trainer.state_dict]).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from cptmarl.agents.action_search import draw_search
from cptmarl.agents.maddpg import CPTMADDPG
from cptmarl.errors import TrainingError
from cptmarl.training.config import TrainConfig
from cptmarl.training.replay_memory import grow_failed, make_buffer
from cptmarl.training.schedules import adaptive_due, averaging_due, averaging_start, sigma_at
from cptmarl.training.setup import ENV, NOISE, REPLAY, SEARCH, build, derive_seed, generator

#: ``average_actor_of: actions``: rows of observations recorded per seed over all averaged
#: iterations (spread evenly over them); bounds the record in memory and in checkpoints.
RECORD_ROWS = 2**15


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
    """Holds a run's mutable state;
    [`run_iteration`][cptmarl.training.trainer.Trainer.run_iteration] advances it by one
    iteration."""

    def __init__(self, config: TrainConfig, run_dir: Path | None = None) -> None:
        """``run_dir``: where ``replay_storage: disk`` keeps its files (None: a temporary
        directory)."""
        self.setup = build(config)
        self.config = config
        s = self.setup
        env = s.envs[0]
        self.S, self.N, self.E = len(config.seeds), env.n_agents, config.num_envs
        self.buffer = make_buffer(
            config,
            self.N,
            s.learner.D,
            s.learner.A,
            s.device,
            run_dir,
            bootstrap=s.learner.spec.bootstrap,
        )
        dev = s.device
        self.noise_gens = [generator(derive_seed(x, NOISE), dev) for x in config.seeds]
        self.replay_gens = [generator(derive_seed(x, REPLAY), dev) for x in config.seeds]
        # the action search's own stream, so that turning it on leaves the others' draws alone
        self.search_gens = [generator(derive_seed(x, SEARCH), dev) for x in config.seeds]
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
        obs = envs.reset([derive_seed(x, ENV, it) for x in cfg.seeds])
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
        for t in range(cfg.steps_per_iteration):
            actions = learner.act(obs, sigma, self.noise_gens, cfg.explore_uniform)  # [S, N, E, A]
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
            any_ended = bool(ended.any())
            try:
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
                    # the iteration's last step: the next one starts from a reset
                    last=t == cfg.steps_per_iteration - 1,
                    any_ended=any_ended,
                    id_bound=self.episodes_started,
                )
            except (RuntimeError, MemoryError) as exc:
                if "alloc" not in str(exc) and not isinstance(exc, MemoryError):
                    raise
                raise grow_failed(cfg, exc) from None
            for name, m in step.metrics.items():  # [S, E]
                metric_sum[name] = metric_sum.get(name, 0.0) + m.sum(1)
            obs = next_obs
            # Most steps end no episode: then what follows would add zeros and multiply by ones.
            if not any_ended:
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
                search = None
                if cfg.action_search > 0:
                    rows = min(cfg.action_search_rows, cfg.batch_size)
                    search = draw_search(self.search_gens, rows, cfg.action_search, learner.A, dev)
                out = learner.update(batch, train_actor=it >= cfg.actor_warmup, search=search)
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
            "search_gens": [g.get_state() for g in self.search_gens],
            "rows": self.rows,
            "config": self.config.to_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.iteration = int(state["iteration"])
        self.frames = int(state["frames"])
        self.episodes_started = int(state["episodes_started"])
        self.setup.learner.load_state_dict(state["learner"])
        self.buffer.load_state_dict(state["buffer"], rows_per_step=self.E)
        for g, st in zip(self.noise_gens, state["noise_gens"], strict=True):
            g.set_state(st)
        for g, st in zip(self.replay_gens, state["replay_gens"], strict=True):
            g.set_state(st)
        # checkpoints written before the action search existed have no search stream
        for g, st in zip(self.search_gens, state.get("search_gens", ()), strict=False):
            g.set_state(st)
        self.rows = list(state["rows"])


def network_agents(learner: CPTMADDPG) -> list[int]:
    """Indices of the agents that own networks in ``learner`` (per seed, in stacking order)."""
    idx = learner.net_index
    return list(range(learner.N)) if idx is None else [int(i) for i in idx]
