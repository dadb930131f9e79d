"""Learned best responses (any env): a lower bound on an agent's CPT exploitability.

For the judged agent ``i`` of a finished run, one training run learns best responses for every
run seed at once: its stacked seeds are ``R`` fresh ones and one warm-started from agent ``i``'s
own weights per run seed, agent ``i`` carries the judge's profile with the ``distributional``
variant (whose actor ascends the CPT value of the episode's outcome), and every other agent
follows its frozen policy of that run seed (``{policy: {checkpoint: RUN, agent: NAME, seeds:
[...]}}``; fixed-rule agents keep their rule).

Then, on held-out episodes, the judge's outcome ``endowment + sum_t gamma^t r_t`` (the outcome a
distributional learner values, ``cpt_outcome: episode``) is drawn for each best-response
candidate and for the run's own policy, all on the same episode seeds. The best candidate is
picked on one set of episodes (A), the policy itself among the candidates, and scored with the
policy on an independent set (B):

    eps = CPT_B(best) - CPT_B(policy),

a lower bound on the true ε (no trained policy beats the true best response), with a percentile
bootstrap CI over set B's episodes (resampled jointly for both policies).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import torch

from cptmarl.cpt import CPTParams, cpt_estimate, inverse_utility
from cptmarl.cpt.params import TWO_PARAMETER
from cptmarl.envs.base import endowment
from cptmarl.verify.grid import is_mean_judge

F64 = torch.float64
#: Held-out episodes per set and run seed.
EPISODES = 1000
# env seeds of the two held-out sets (apart from training's and the grid's)
_SET_A, _SET_B = 7_770_011, 7_770_012


class LearnedEpsilon(NamedTuple):
    cpt_policy: float
    cpt_best: float
    epsilon: float
    epsilon_ce: float
    ci: tuple[float, float]
    ci_ce: tuple[float, float]
    epsilon_in_sample: float
    n_samples: int
    best_candidate: str  # "fresh-r", "warm" or "policy" (no best response beat it on set A)


def _profile_entry(params: CPTParams) -> Any:
    """The judge as an ``agents[i]`` config entry."""
    if is_mean_judge(params):
        return "neutral"
    keys = ("alpha", "beta", "lam", "gamma", "delta", "weighting", "ref")
    entry = {k: getattr(params, k) for k in keys}
    if params.weighting == "pwl":
        entry.update(pwl_gain=list(params.pwl_gain), pwl_loss=list(params.pwl_loss))
    if params.weighting in TWO_PARAMETER:
        entry.update(elevation_gain=params.elevation_gain, elevation_loss=params.elevation_loss)
    return {k: float(v) if isinstance(v, int | float) else v for k, v in entry.items()}


def best_response_config(
    run_dir: Path, config: Any, agent: int, params: CPTParams, iterations: int | None, fresh: int
) -> tuple[Any, list[int]]:
    """The training config of agent ``agent``'s best responses and, per stacked seed, the run
    seed it faces (``fresh`` fresh seeds, then one warm-started, per run seed)."""
    from cptmarl.training.agent_profiles import parse_agents
    from cptmarl.training.config import build_config

    names = _agent_names(config)
    risks = parse_agents(config.agents, names)
    per = fresh + 1
    faces = [s for s in config.seeds for _ in range(per)]
    agents: list[Any] = []
    for j, risk in enumerate(risks):
        if j == agent:
            agents.append(_profile_entry(params))
        elif risk.is_fixed:
            agents.append({"policy": risk.policy})
        else:
            agents.append(
                {"policy": {"checkpoint": str(run_dir), "agent": names[j], "seeds": faces}}
            )
    base = config.to_dict()
    base.update(
        variant="distributional",
        agents=agents,
        seeds=[100_000 + k for k in range(len(faces))],
        iterations=config.iterations if iterations is None else iterations,
        tensorboard=False,
    )
    base.pop("visibility", None)
    return build_config(base), faces


def _agent_names(config: Any) -> list[str]:
    from cptmarl.envs import make_env

    return list(make_env(config.env, 1, "cpu", 0, **dict(config.env_kwargs)).agent_names)


def _warm_start(learner: Any, run_policy: dict[str, Any], agent: int, positions, faces, run_seeds):
    """Copy agent ``agent``'s actor of each run seed into the warm-started stacked seeds."""
    from cptmarl.training.trainer import network_agents

    names = list(run_policy["agent_names"])
    run_owners = [names.index(n) for n in run_policy["network_agents"]]
    br_owners = network_agents(learner)
    src, dst = run_policy["actor"], learner.actor.state_dict()
    with torch.no_grad():
        for k in positions:
            g_src = run_seeds.index(faces[k]) * len(run_owners) + run_owners.index(agent)
            g_dst = k * len(br_owners) + br_owners.index(agent)
            for key, value in dst.items():
                value[g_dst].copy_(src[key][g_src])
    learner.target_actor.load_state_dict(learner.actor.state_dict())


def _outcomes(
    seed_envs, act: Callable[[torch.Tensor], torch.Tensor], seed: int, gamma: float
) -> torch.Tensor:
    """Every agent's outcome (endowment + discounted return) of one noise-free episode per env
    copy, ``[S, E, N]`` float64; every seed block reset with the same ``seed``."""
    S, E = seed_envs.S, seed_envs.E
    obs = seed_envs.reset([seed] * S)
    start = torch.stack([endowment(e) for e in seed_envs.envs]).reshape(S, E, -1).to(F64)
    total = torch.zeros_like(start)
    done = torch.zeros(S, E, 1, dtype=torch.bool)
    for t in range(seed_envs.envs[0].max_steps):
        step = seed_envs.step(act(obs))
        r = step.rewards.cpu().to(F64).reshape(S, E, -1)
        total += torch.where(done, torch.zeros_like(r), r * gamma**t)
        done |= (step.terminated | step.truncated).cpu().reshape(S, E, 1)
        obs = step.obs
        if bool(done.all()):
            break
    return start + total


class PolicyOutcomes(NamedTuple):
    """The run's own policy on the two held-out sets: every agent's outcomes, ``[S, E, N]``
    float64 each, computed once for all the agents judged."""

    set_a: torch.Tensor
    set_b: torch.Tensor


def policy_outcomes(run_dir: Path, config: Any, episodes: int = EPISODES) -> PolicyOutcomes:
    """[`PolicyOutcomes`][cptmarl.verify.learned.PolicyOutcomes] of the run's checkpointed
    policy, every seed stacked, noise-free."""
    from cptmarl.training.evaluate import load_trained
    from cptmarl.training.seed_envs import SeedEnvs

    _, setup, _ = load_trained(run_dir)
    kwargs, S = dict(config.env_kwargs), len(config.seeds)

    def on(seed: int) -> torch.Tensor:
        envs = SeedEnvs(config.env, episodes, setup.device, [seed] * S, kwargs)
        with torch.no_grad():
            return _outcomes(envs, lambda o: setup.learner.act(o, 0.0), seed, config.gamma)

    return PolicyOutcomes(on(_SET_A), on(_SET_B))


def learned_epsilon(
    run_dir: Path,
    config: Any,
    agent: int,
    params: CPTParams,
    iterations: int | None,
    fresh: int,
    log: Callable[[str], None],
    episodes: int = EPISODES,
    n_boot: int = 200,
    level: float = 0.95,
    policy: PolicyOutcomes | None = None,
) -> list[LearnedEpsilon]:
    """Learned ε of agent ``agent`` for every seed of the run (see the module docstring);
    ``policy``: the run policy's held-out outcomes, where the caller has them already."""
    from cptmarl.errors import UserError
    from cptmarl.training.io import latest_policy, load_checkpoint
    from cptmarl.training.seed_envs import SeedEnvs
    from cptmarl.training.trainer import Trainer

    if isinstance(fresh, bool) or not isinstance(fresh, int) or fresh < 1:
        raise UserError(f"--br-seeds must be an integer >= 1, got {fresh!r}")
    if iterations is not None and (isinstance(iterations, bool) or iterations < 1):
        raise UserError(f"--iterations must be an integer >= 1, got {iterations!r}")
    br_config, faces = best_response_config(run_dir, config, agent, params, iterations, fresh)
    run_policy = load_checkpoint(latest_policy(run_dir), "cpu")
    trainer = Trainer(br_config)
    per = fresh + 1
    warm = [k for k in range(len(faces)) if k % per == fresh]
    _warm_start(trainer.setup.learner, run_policy, agent, warm, faces, list(config.seeds))
    log(
        f"verify: training {len(faces)} best responses of agent {agent} "
        f"({br_config.iterations} iterations, {fresh} fresh + 1 warm per run seed)"
    )
    while trainer.iteration < br_config.iterations:
        trainer.run_iteration()
    S, device = len(config.seeds), trainer.setup.device
    br_learner, kwargs = trainer.setup.learner, dict(config.env_kwargs)
    if policy is None:
        policy = policy_outcomes(run_dir, config, episodes)

    def best_responses(seed: int) -> torch.Tensor:
        envs = SeedEnvs(config.env, episodes, device, [seed] * len(faces), kwargs)
        with torch.no_grad():
            x = _outcomes(envs, lambda o: br_learner.act(o, 0.0), seed, config.gamma)
        return x[..., agent].reshape(S, per, episodes)  # [S, R+1, E]

    xa_br, xa_pol = best_responses(_SET_A), policy.set_a[..., agent]
    xb_br, xb_pol = best_responses(_SET_B), policy.set_b[..., agent]
    gen = torch.Generator().manual_seed(0)
    results = []
    for s in range(S):
        va = _value(xa_br[s], params)  # [R+1]
        vpa = _value(xa_pol[s], params)
        best = int(va.argmax())
        # the policy itself is a candidate too: where it beats every best response on set A,
        # nothing better was found and eps is 0
        keep = bool(vpa >= va[best])
        x_pol = xb_pol[s]
        x_best = x_pol if keep else xb_br[s, best]
        vb, vp = _value(x_best, params), _value(x_pol, params)
        idx = torch.randint(episodes, (n_boot, episodes), generator=gen)
        bb, bp = _value(x_best[idx], params), _value(x_pol[idx], params)
        q = torch.tensor([(1 - level) / 2, (1 + level) / 2], dtype=F64)
        ce = lambda v: inverse_utility(v, params)  # noqa: E731
        results.append(
            LearnedEpsilon(
                cpt_policy=float(vp),
                cpt_best=float(vb),
                epsilon=float(vb - vp),
                epsilon_ce=float(ce(vb) - ce(vp)),
                ci=tuple(torch.quantile(bb - bp, q).tolist()),
                ci_ce=tuple(torch.quantile(ce(bb) - ce(bp), q).tolist()),
                epsilon_in_sample=float(torch.clamp(va.max() - vpa, min=0.0)),
                n_samples=episodes,
                best_candidate="policy" if keep else "warm" if best == fresh else f"fresh-{best}",
            )
        )
    return results


def _quiet(_msg: str) -> None:
    """The log of a best-response run on a Ray worker (its messages stay there)."""


def _timed(*args: Any, **kwargs: Any) -> tuple[list[LearnedEpsilon], float]:
    """``learned_epsilon(*args, **kwargs)`` and its wall time (s), at the run's torch threads
    (a Ray worker's own default may differ, and the threads change a run's numbers)."""
    torch.set_num_threads(int(args[1].threads))
    start = time.perf_counter()
    return learned_epsilon(*args, **kwargs), time.perf_counter() - start


def learned_epsilons(
    run_dir: Path,
    config: Any,
    judged: dict[int, CPTParams],
    iterations: int | None,
    fresh: int,
    log: Callable[[str], None],
    executor: Callable[[dict[str, tuple]], dict[str, Any]] | None = None,
) -> dict[int, tuple[list[LearnedEpsilon], float]]:
    """[`learned_epsilon`][cptmarl.verify.learned.learned_epsilon] of every judged agent
    (index -> judge), with each agent's wall time: one after another here, or each agent's
    best responses as one call of ``executor`` (``--backend ray``: one Ray Tune trial per
    agent, at the run's torch threads; on a cluster the run directory must be on a path every
    node reads). A failed call is a one-line UserError naming the agent. The run policy's
    held-out episodes are played once, here, for every judged agent; each agent's wall time
    includes its share of them."""
    from cptmarl.errors import UserError

    start = time.perf_counter()
    policy = policy_outcomes(run_dir, config)
    share = (time.perf_counter() - start) / max(len(judged), 1)
    if executor is None:
        timed = {
            i: _timed(run_dir, config, i, p, iterations, fresh, log, policy=policy)
            for i, p in judged.items()
        }
    else:
        calls = {
            f"agent-{i}": (
                functools.partial(_timed, policy=policy),
                (run_dir, config, i, p, iterations, fresh, _quiet),
                config.threads,
            )
            for i, p in judged.items()
        }
        log(f"verify: {len(calls)} agents' best responses as Ray trials")
        outcomes = executor(calls)
        for name, outcome in outcomes.items():
            if outcome.error is not None:
                raise UserError(
                    f"verify --method learned: {name}'s best responses failed: {outcome.error}"
                )
        timed = {i: outcomes[f"agent-{i}"].value for i in judged}
    return {i: (rows, wall + share) for i, (rows, wall) in timed.items()}


def _value(x: torch.Tensor, params: CPTParams) -> torch.Tensor:
    if is_mean_judge(params):
        return x.mean(dim=-1)
    return cpt_estimate(x, params, dim=-1)
