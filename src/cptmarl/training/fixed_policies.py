"""Fixed-policy agents: turn ``{policy: ...}`` config entries into callables the learner runs.

A named policy (``bne``, ``{linear: SLOPE}``) comes from the env (``env.fixed_policy(agent,
spec)``, e.g. the auction's Bayes-Nash bidder); ``{checkpoint: RUN_DIR, agent: NAME}`` replays
the actor of agent NAME of another run (its first seed unless ``seed`` is given), for any env
whose observation and action sizes match; with ``seeds: [s_0, s_1, ...]`` instead, training
seed ``k`` faces that run's seed ``s_k`` (one entry per training seed).

Each callable maps the learner's padded observations ``[..., D]`` to padded actions ``[..., A]``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import torch

from cptmarl.agents.networks import StackedMLP
from cptmarl.agents.risk import AgentRisk
from cptmarl.errors import UserError


def resolve_fixed_policies(
    risks: list[AgentRisk], env: Any, obs_width: int, action_width: int, device: torch.device
) -> dict[int, Callable[[torch.Tensor], torch.Tensor]]:
    """``{agent index: padded policy}`` for the fixed agents among ``risks``."""
    out = {}
    for i, risk in enumerate(risks):
        if not risk.is_fixed:
            continue
        name = env.agent_names[i]
        spec = risk.policy
        if isinstance(spec, Mapping) and "checkpoint" in spec:
            policy = checkpoint_policy(spec, env.obs_dims[i], env.action_dims[i], device)
        else:
            make = getattr(env, "fixed_policy", None)
            if make is None:
                raise UserError(
                    f"agent {name!r}: env {type(env).__name__} has no named fixed policies "
                    f"(asked for {spec!r}); use {{policy: {{checkpoint: RUN_DIR, agent: NAME}}}}"
                )
            policy = make(i, spec)
        out[i] = _padded(policy, env.obs_dims[i], action_width)
    return out


def _padded(policy, obs_dim: int, action_width: int):
    def run(obs: torch.Tensor) -> torch.Tensor:
        action = policy(obs[..., :obs_dim])
        return torch.nn.functional.pad(action, (0, action_width - action.shape[-1]))

    return run


def checkpoint_policy(
    spec: Mapping[str, Any], obs_dim: int, action_dim: int, device: torch.device
) -> Callable[[torch.Tensor], torch.Tensor]:
    """The actor of ``spec["agent"]`` in run ``spec["checkpoint"]`` as a frozen policy."""
    from cptmarl.training.io import load_checkpoint

    run_dir = Path(str(spec["checkpoint"]))
    where = f"policy checkpoint {str(run_dir)!r}"
    if not run_dir.is_dir():
        raise UserError(f"{where} does not exist; give the directory of a finished training run")
    state = load_checkpoint(run_dir, device)  # a run directory: its latest policy file
    if "agent_names" not in state:
        raise UserError(f"{where} was written by cptmarl 0.1; train it again to use its policy")
    names, seeds = list(state["agent_names"]), list(state["seeds"])
    owners = list(state.get("network_agents", names))
    agent = str(spec["agent"])
    if agent not in names:
        raise UserError(f"{where} has no agent {agent!r}; its agents: {', '.join(names)}")
    if agent not in owners:
        raise UserError(f"{where}: agent {agent!r} follows a fixed policy there; it has no actor")
    # ``seeds``: one of the run's seeds per training seed (stacked seed k follows seeds[k])
    wanted = list(spec["seeds"]) if "seeds" in spec else [spec.get("seed", seeds[0])]
    for seed in wanted:
        if seed not in seeds:
            raise UserError(f"{where} has no seed {seed!r}; its seeds: {seeds}")
    i = names.index(agent)
    src_obs, src_act = int(state["obs_dims"][i]), int(state["action_dims"][i])
    if (src_obs, src_act) != (obs_dim, action_dim):
        raise UserError(
            f"{where}: agent {agent!r} observes {src_obs} and acts with {src_act} numbers, "
            f"but this env's agent needs {obs_dim} and {action_dim}"
        )
    groups = [seeds.index(s) * len(owners) + owners.index(agent) for s in wanted]
    actor = state["actor"]
    layers = sum(1 for k in actor if k.startswith("weights."))
    in_dim, out_dim = actor["weights.0"].shape[1], actor[f"weights.{layers - 1}"].shape[2]
    G = len(groups)
    net = StackedMLP(G, in_dim, tuple(state["config"]["hidden"]), out_dim, True, None, device)
    net.load_state_dict({k: v[groups] for k, v in actor.items()})
    net.requires_grad_(False)

    def run(obs: torch.Tensor) -> torch.Tensor:
        x = torch.nn.functional.pad(obs, (0, in_dim - obs.shape[-1]))
        lead = x.shape[:-1]
        if G == 1:
            return net(x.reshape(1, -1, in_dim)).reshape(*lead, out_dim)[..., :action_dim]
        if x.ndim < 2 or x.shape[0] != G:  # observations lead with the training seeds
            raise UserError(f"{where}: seeds lists {G} seeds, but {x.shape[0]} seeds train")
        return net(x.reshape(G, -1, in_dim)).reshape(*lead, out_dim)[..., :action_dim]

    return run
