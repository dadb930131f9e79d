"""Build a run from its config: every seed's envs, risk profiles and the learner.

Every random stream of a run is seeded by [`derive_seed`][cptmarl.training.setup.derive_seed]
from the run seed, the stream and the iteration, so that a seed's run does not depend on the
seeds stacked beside it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import torch

from cptmarl.agents.distributional import DistributionalCPTMADDPG
from cptmarl.agents.maddpg import CPTMADDPG, LearnerSpec
from cptmarl.agents.risk import build_profiles
from cptmarl.envs.base import is_one_shot
from cptmarl.errors import UserError
from cptmarl.training.agent_profiles import parse_agents, parse_visibility
from cptmarl.training.allocator import keep_freed_memory
from cptmarl.training.config import TrainConfig, compiles
from cptmarl.training.fixed_policies import resolve_fixed_policies
from cptmarl.training.seed_envs import SeedEnvs

# Streams of randomness, one generator each per seed (offsets keep them apart).
INIT, NOISE, REPLAY, ENV, SEARCH = 0, 1, 2, 3, 4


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
    if config.deterministic:
        # cuBLAS needs a fixed workspace to repeat its sums; read when CUDA first starts
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
        torch.use_deterministic_algorithms(True)
    keep_freed_memory()  # process-wide, like the thread count (see training.allocator)
    device = resolve_device(config.device)
    env_seeds = [derive_seed(s, ENV) for s in config.seeds]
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
        critic_layout=config.critic_layout,
        distribution=config.distribution,
        n_atoms=config.n_atoms,
        mixture_loss=config.mixture_loss,
        atom_probs=config.atom_probs,
        cpt_outcome=config.cpt_outcome,
        preact_limit=config.preact_limit,
        action_search=config.action_search,
        action_search_rows=config.action_search_rows,
        action_search_sigma=config.action_search_sigma,
        action_search_weight=config.action_search_weight,
        bootstrap=not is_one_shot(env),
        compile=compiles(config),
        compile_fallback=config.compile == "auto",
    )
    init_gens = [generator(derive_seed(s, INIT), "cpu") for s in config.seeds]
    learner_cls = DistributionalCPTMADDPG if config.variant == "distributional" else CPTMADDPG
    try:
        learner = learner_cls(spec, profiles, init_gens, device, fixed)
    except ValueError as exc:  # settings the env does not allow (critic_layout)
        raise UserError(str(exc)) from None
    return Setup(config, device, seed_envs.envs, seed_envs, learner, names, risks)


def generator(seed: int, device: torch.device | str) -> torch.Generator:
    g = torch.Generator(device=device)
    g.manual_seed(seed)
    return g
