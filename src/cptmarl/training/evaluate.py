"""Noise-free evaluation of a trained run: returns, env metrics, bid functions, final frames."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from cptmarl.errors import UserError
from cptmarl.training.config import load_config
from cptmarl.training.io import atomic_write_csv, atomic_write_json, latest_policy, load_checkpoint
from cptmarl.training.runner import build, derive_seed
from cptmarl.training.seed_envs import SeedEnvs

_EVAL = 11  # randomness stream of evaluation episodes (apart from training's)
#: Episodes per seed run side by side as env copies: one batch, so memory bounds it.
MAX_EPISODES = 1_000_000


def load_trained(run_dir: Path) -> tuple[Any, Any, dict[str, Any]]:
    """A run's config, a freshly built [`Setup`][cptmarl.training.setup.Setup] whose learner
    holds the run's latest policy, and that policy checkpoint; one-line errors for a directory
    that is not a run, has no policy, or whose policy does not fit its config."""
    run_dir = Path(run_dir)
    if not (run_dir / "config.yaml").is_file():
        raise UserError(f"{str(run_dir)!r} is not a run directory (no config.yaml)")
    config = load_config(run_dir / "config.yaml")
    setup = build(config)
    policy_path = latest_policy(run_dir)
    policy = load_checkpoint(policy_path, setup.device)
    try:
        setup.learner.actor.load_state_dict(policy["actor"])
    except (KeyError, RuntimeError, TypeError, ValueError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
        raise UserError(
            f"checkpoint {str(policy_path)!r} does not fit the run's config.yaml ({first}); "
            "was config.yaml edited? Restore it or train the run again"
        ) from None
    return config, setup, policy


@torch.no_grad()
def evaluate(run_dir: Path, episodes: int = 10, render_dir: Path | None = None) -> dict[str, Any]:
    """Play ``episodes`` noise-free episodes per seed with the run's latest policy.

    Writes ``run_dir/eval/summary.json``; for the auction also ``run_dir/eval/bids.csv``
    (seed, agent, value, bid on the grid 0, 1, ..., v_max); for the casino
    ``run_dir/eval/policy.csv`` (seed, agent, round, gain, theta; ``casino_policy_rows``);
    with ``render_dir`` (tag/spread) a PNG of the final state of one episode per seed,
    ``render_dir/final_seed{s}.png``.
    """
    run_dir = Path(run_dir)
    if not (run_dir / "config.yaml").is_file():
        raise UserError(f"{str(run_dir)!r} is not a run directory (no config.yaml)")
    if not 1 <= episodes <= MAX_EPISODES:
        raise UserError(f"episodes must be in [1, {MAX_EPISODES}], got {episodes}")
    if render_dir is not None and Path(render_dir).exists() and not Path(render_dir).is_dir():
        raise UserError(f"--render {str(render_dir)!r} is a file, not a directory")
    config, setup, policy = load_trained(run_dir)
    learner = setup.learner
    if render_dir is not None and not hasattr(setup.envs[0], "save_png"):
        raise UserError(f"--render: env {config.env!r} cannot draw frames (tag and spread can)")
    eval_seeds = [derive_seed(s, _EVAL) for s in config.seeds]
    envs = SeedEnvs(config.env, episodes, setup.device, eval_seeds, dict(config.env_kwargs))
    names = setup.agent_names
    obs = envs.reset(eval_seeds)
    S, E, N = len(config.seeds), episodes, len(names)
    returns = torch.zeros(S, E, N)
    done = torch.zeros(S, E, dtype=torch.bool)
    end_metrics: dict[str, torch.Tensor] = {}
    for _ in range(envs.envs[0].max_steps):
        step = envs.step(learner.act(obs, 0.0))
        live = (~done).unsqueeze(-1).float()
        returns += step.rewards.cpu() * live
        ended = (step.terminated | step.truncated).cpu()
        for name, m in step.metrics.items():
            m = m.cpu()
            end_metrics.setdefault(name, torch.zeros(S, E))
            end_metrics[name] += torch.where(ended & ~done, m, torch.zeros_like(m))
        done |= ended
        obs = step.obs
        if bool(done.all()):
            break
    if render_dir is not None and hasattr(envs.envs[0], "save_png"):
        for k, s in enumerate(config.seeds):
            env, copy = envs.copy_of(k)
            env.save_png(Path(render_dir) / f"final_seed{s}.png", env_index=copy, final=True)
    summary: dict[str, Any] = {
        "episodes_per_seed": episodes,
        "policy_iteration": policy["iteration"],
        "seeds": {},
    }
    for j, s in enumerate(config.seeds):
        summary["seeds"][str(s)] = {
            "return": {n: float(returns[j, :, i].mean()) for i, n in enumerate(names)},
            "metrics@end": {k: float(v[j].mean()) for k, v in end_metrics.items()},
        }
    out = run_dir / "eval"
    # summary.json marks the evaluation done (sweeps and reproduce skip an evaluated run), so
    # it is written last, with what it held before the CSV paths were added to the return value
    on_disk = dict(summary)
    if config.env == "auction":
        rows = bid_function_rows(learner, envs.envs[0], config.seeds, names)
        atomic_write_csv(out / "bids.csv", ["seed", "agent", "value", "bid"], rows)
        summary["bids_csv"] = str(out / "bids.csv")
    if config.env == "lottery":
        rows = lottery_rows(learner, envs.envs[0], config.seeds, setup.risks)
        atomic_write_csv(out / "lottery.csv", list(rows[0]), rows)
        summary["lottery_csv"] = str(out / "lottery.csv")
    if config.env == "casino":
        rows = casino_policy_rows(learner, envs.envs[0], config.seeds, names)
        atomic_write_csv(out / "policy.csv", list(rows[0]), rows)
        summary["policy_csv"] = str(out / "policy.csv")
    atomic_write_json(out / "summary.json", on_disk)
    return summary


#: The casino states ``eval/policy.csv`` reports: every round, and these gains (endowment
#: included), the grid of theory check T6.
CASINO_GAINS = tuple(range(-40, 41, 5))


def casino_policy_rows(learner, env, seeds, names) -> list[dict[str, Any]]:
    """Each agent's noise-free exposure ``theta`` at every state ``(round, gain)`` of the grid
    rounds ``0 .. T-1`` x ``CASINO_GAINS``, as the env would show it that state."""
    from cptmarl.envs.casino import action_to_exposure

    T, scale = env.config.rounds, env.config.gain_scale
    rounds = torch.arange(T, dtype=torch.float32).repeat_interleave(len(CASINO_GAINS))
    gains = torch.tensor(CASINO_GAINS, dtype=torch.float32).repeat(T)
    state = torch.stack([rounds / T, gains / scale], dim=-1).to(learner.device)  # [R*G, 2]
    S, N = len(seeds), len(names)
    obs = torch.nn.functional.pad(state, (0, learner.D - 2)).expand(S, N, -1, learner.D)
    theta = action_to_exposure(learner.act(obs, 0.0)[..., 0]).cpu()  # [S, N, R*G]
    return [
        {
            "seed": s,
            "agent": n,
            "round": int(rounds[k]),
            "gain": float(gains[k]),
            "theta": round(float(theta[j, i, k]), 6),
        }
        for j, s in enumerate(seeds)
        for i, n in enumerate(names)
        for k in range(rounds.numel())
    ]


def lottery_rows(learner, env, seeds, risks) -> list[dict[str, Any]]:
    """Each agent's noise-free exposure against the CPT optimum of its own parameters (the
    expected-value optimum for a neutral agent) and the expected-value optimum."""
    from cptmarl.envs.lottery import action_to_exposure, cpt_optimal_exposure, ev_optimal_exposure

    S, N = len(seeds), env.n_agents
    obs = torch.nn.functional.pad(torch.eye(N, device=learner.device), (0, learner.D - N))
    obs = obs.view(1, N, 1, learner.D).expand(S, N, 1, learner.D)
    theta = action_to_exposure(learner.act(obs, 0.0)[:, :, 0, 0]).cpu()  # [S, N]
    rows = []
    for i, (case, risk) in enumerate(zip(env.cases, risks, strict=True)):
        ev = ev_optimal_exposure(case)
        cpt = cpt_optimal_exposure(case, risk.params) if risk.is_cpt else ev
        for j, s in enumerate(seeds):
            rows.append(
                {
                    "seed": s,
                    "agent": env.agent_names[i],
                    "exposure": round(float(theta[j, i]), 6),
                    "cpt_optimal": round(cpt, 6),
                    "ev_optimal": ev,
                }
            )
    return rows


def bid_function_rows(learner, env, seeds, names) -> list[dict[str, Any]]:
    """Each agent's noise-free bid at every integer value 0..v_max."""
    from cptmarl.envs.auction import action_to_bid

    v_max = env.v_max
    values = torch.arange(0, int(v_max) + 1, dtype=torch.float32, device=learner.device)
    S, N = len(seeds), len(names)
    obs = (values / v_max).view(1, 1, -1, 1).expand(S, N, -1, 1)
    obs = torch.nn.functional.pad(obs, (0, learner.D - 1))
    bids = action_to_bid(learner.act(obs, 0.0)[..., 0], v_max).cpu()  # [S, N, V]
    return [
        {"seed": s, "agent": n, "value": float(v), "bid": round(float(bids[j, i, k]), 6)}
        for j, s in enumerate(seeds)
        for i, n in enumerate(names)
        for k, v in enumerate(values.tolist())
    ]
