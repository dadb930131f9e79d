"""Small helpers shared by the environments: seeding, config validation, device parsing."""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import torch

from cptmarl.errors import UserError


def entropy_seed() -> int:
    """A fresh 63-bit seed from the operating system (never from torch's global generator)."""
    return int.from_bytes(os.urandom(8), "little") >> 1


def make_generator(seed: int | None) -> tuple[torch.Generator, int]:
    """A CPU ``torch.Generator`` seeded with ``seed`` (or OS entropy); returns it and the seed.

    Environments draw on the CPU and move the draws to their device, so the same seed gives the
    same episodes on every device.
    """
    if seed is None:
        seed = entropy_seed()
    seed = check_seed(seed)
    gen = torch.Generator(device="cpu")
    gen.manual_seed(seed)
    return gen, seed


def check_seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0 or seed >= 2**63:
        raise UserError(f"seed must be an integer in [0, 2**63) or None, got {seed!r}")
    return int(seed)


def check_num_envs(num_envs: Any) -> int:
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise UserError(f"num_envs must be an integer >= 1, got {num_envs!r}")
    return num_envs


def parse_device(device: Any) -> torch.device:
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise UserError(f"invalid device {device!r}: use e.g. 'cpu' or 'cuda'") from exc
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise UserError(f"device {device!r} asked for but CUDA is not available; use 'cpu'")
    return dev


def build_config(cls: type, kwargs: dict[str, Any], env_name: str) -> Any:
    """Instantiate the dataclass ``cls`` from ``kwargs``; unknown keys raise ``UserError``."""
    allowed = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(kwargs) - set(allowed))
    if unknown:
        raise UserError(
            f"unknown option(s) {', '.join(map(repr, unknown))} for env {env_name!r}; "
            f"allowed: {', '.join(allowed)}"
        )
    return cls(**kwargs)


def require_int(name: str, value: Any, low: int, high: int | None = None) -> None:
    ok = isinstance(value, int) and not isinstance(value, bool) and value >= low
    if ok and high is not None:
        ok = value <= high
    if not ok:
        rng = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise UserError(f"{name} must be an integer {rng}, got {value!r}")


def require_float(name: str, value: Any, low: float | None = None, strict: bool = True) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if ok:
        value_f = float(value)
        ok = value_f == value_f and abs(value_f) != float("inf")
        if ok and low is not None:
            ok = value_f > low if strict else value_f >= low
    if not ok:
        bound = "" if low is None else (f" > {low}" if strict else f" >= {low}")
        raise UserError(f"{name} must be a finite number{bound}, got {value!r}")


def require_choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise UserError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")


def require_bool(name: str, value: Any) -> None:
    if not isinstance(value, bool):
        raise UserError(f"{name} must be True or False, got {value!r}")


def check_finite_actions(names: list[str], actions: list) -> None:
    """Raise ``ValueError`` naming the first agent whose action contains NaN."""
    import torch as _torch

    for name, a in zip(names, actions, strict=True):
        if bool(_torch.isnan(a).any()):
            raise ValueError(f"action of agent {name!r} contains NaN")
