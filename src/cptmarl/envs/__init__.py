"""Batched multi-agent environments: the first-price auction, Simple Tag, Simple Spread, the
risky-choice lottery and the casino (repeated bets).

Use [`make_env`][cptmarl.envs.make_env]; ``env_options(name)`` lists an env's options with their
defaults.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import torch

from cptmarl.envs.auction import AuctionConfig
from cptmarl.envs.base import MultiAgentEnv, check_actions, endowment, is_one_shot
from cptmarl.envs.casino import CasinoConfig
from cptmarl.envs.lottery import LotteryConfig
from cptmarl.errors import UserError

#: The names [`make_env`][cptmarl.envs.make_env] accepts.
ENV_NAMES: tuple[str, ...] = ("auction", "tag", "spread", "lottery", "casino")


def _mpe_configs() -> dict[str, type]:
    from cptmarl.envs.spread import SpreadConfig
    from cptmarl.envs.tag import TagConfig

    return {"tag": TagConfig, "spread": SpreadConfig}


def env_config_class(name: str) -> type:
    """The dataclass holding the options of env ``name`` (fields = kwargs of
    [`make_env`][cptmarl.envs.make_env])."""
    _check_name(name)
    if name == "auction":
        return AuctionConfig
    if name == "lottery":
        return LotteryConfig
    if name == "casino":
        return CasinoConfig
    return _mpe_configs()[name]


def env_options(name: str) -> dict[str, Any]:
    """``{option: default}`` for env ``name``, in declaration order."""
    return {f.name: f.default for f in dataclasses.fields(env_config_class(name))}


def _check_name(name: Any) -> None:
    if name not in ENV_NAMES:
        raise UserError(f"unknown env {name!r}; available: {', '.join(ENV_NAMES)}")


def make_env(
    name: str,
    num_envs: int,
    device: str | torch.device = "cpu",
    seed: int | None = None,
    **kwargs: Any,
) -> MultiAgentEnv:
    """Build ``num_envs`` batched copies of env ``name`` on ``device``.

    ``name`` is a built-in name or an import path (``package.module:factory``,
    ``pettingzoo:package.module:env_fn``; see ``cptmarl.envs.registry``). ``seed`` seeds the
    env's own generator (None: fresh OS entropy). ``kwargs`` are the env's options (see
    [`env_options`][cptmarl.envs.env_options]); unknown or invalid ones raise ``UserError``.
    """
    from cptmarl.envs import registry

    if registry.is_import_path(name):
        return registry.make_from_import_path(name, num_envs, device, seed, **kwargs)
    _check_name(name)
    if name == "auction":
        from cptmarl.envs._util import build_config
        from cptmarl.envs.auction import FirstPriceAuctionEnv

        cfg = build_config(AuctionConfig, kwargs, name)
        return FirstPriceAuctionEnv(num_envs, device, seed, cfg)
    if name == "lottery":
        from cptmarl.envs._util import build_config
        from cptmarl.envs.lottery import LotteryEnv

        return LotteryEnv(num_envs, device, seed, build_config(LotteryConfig, kwargs, name))
    if name == "casino":
        from cptmarl.envs._util import build_config
        from cptmarl.envs.casino import CasinoEnv

        return CasinoEnv(num_envs, device, seed, build_config(CasinoConfig, kwargs, name))
    if name == "tag":
        from cptmarl.envs.tag import make_tag

        return make_tag(num_envs, device, seed, **kwargs)
    from cptmarl.envs.spread import make_spread

    return make_spread(num_envs, device, seed, **kwargs)


def __getattr__(name: str) -> Any:
    # TagConfig/SpreadConfig live in modules that import VMAS: load it on demand.
    if name in ("TagConfig", "SpreadConfig"):
        return _mpe_configs()["tag" if name == "TagConfig" else "spread"]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "ENV_NAMES",
    "AuctionConfig",
    "CasinoConfig",
    "LotteryConfig",
    "SpreadConfig",
    "TagConfig",
    "MultiAgentEnv",
    "check_actions",
    "endowment",
    "is_one_shot",
    "env_config_class",
    "env_options",
    "make_env",
]
