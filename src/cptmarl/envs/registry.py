"""Environments named by import path: your own batched env, any PettingZoo ``ParallelEnv``, or
any single-agent Gymnasium env with continuous actions.

Besides the built-in names (``auction``, ``tag``, ``spread``), [`cptmarl.envs.make_env`][] —
and therefore every config's ``env:``, ``cptmarl train --env``, ``evaluate`` and ``reproduce`` —
accepts three import-path forms:

* ``package.module:factory`` — ``factory(num_envs=..., device=..., seed=..., **env_kwargs)``
  returns an object on the batched interface
  ([`cptmarl.envs.base.MultiAgentEnv`][cptmarl.envs.MultiAgentEnv]). A class
  whose ``__init__`` takes those keywords is a factory too. ``factory`` may be dotted
  (``module:Class.build``).
* ``pettingzoo:package.module:env_fn`` — ``env_fn(**env_kwargs)`` returns a PettingZoo
  ``ParallelEnv``; ``num_envs`` copies of it run behind
  ``cptmarl.envs.pettingzoo_adapter.PettingZooVectorEnv``. The one key ``max_steps`` of
  ``env_kwargs`` goes to the adapter instead (episode length, for envs without ``max_cycles``).
* ``gymnasium:ENV_ID`` or ``gymnasium:package.module:ENV_ID`` — ``num_envs`` copies of
  ``gymnasium.make(ENV_ID, **env_kwargs)`` (``package.module`` imported first, to register
  ``ENV_ID``) as one agent, behind ``cptmarl.envs.gymnasium_adapter.GymnasiumVectorEnv``;
  ``max_steps`` of ``env_kwargs`` is the time limit (``max_episode_steps``).

The module is imported with the current working directory on ``sys.path`` (first, as
``python -m`` does), so ``--env examples.my_env:make`` works from the folder that holds
``examples/``. Mistakes are one-line ``UserError``\\ s: a module that is not
found, a name it lacks, a factory that does not take the keywords, or an object that is not a
``MultiAgentEnv`` (naming the attribute it lacks).
"""

from __future__ import annotations

import importlib
import inspect
import os
import re
import sys
from collections.abc import Sequence
from typing import Any

import torch

from cptmarl.errors import UserError

PETTINGZOO_PREFIX = "pettingzoo:"
GYMNASIUM_PREFIX = "gymnasium:"
_DOTTED = r"[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*"
_IMPORT_PATH = re.compile(rf"({_DOTTED}):({_DOTTED})")
_FORMS = "package.module:factory, pettingzoo:package.module:env_fn or gymnasium:ENV_ID"
#: A Gymnasium id: [namespace/]name[-vN] (gymnasium's own rule, loosely).
_GYMNASIUM_ID = re.compile(r"[A-Za-z0-9_][\w.\-]*(?:/[\w.\-]+)?")

#: Attributes and methods every batched env must have (see cptmarl.envs.base).
INTERFACE = (
    "num_envs",
    "n_agents",
    "agent_names",
    "obs_dims",
    "action_dims",
    "device",
    "max_steps",
    "reset",
    "step",
)


def is_import_path(name: Any) -> bool:
    """True if ``name`` is written in one of the import-path forms (``...:...``)."""
    return isinstance(name, str) and ":" in name


def split_import_path(name: str) -> tuple[bool, str, str]:
    """``(is_pettingzoo, module, attribute)`` of an import-path env name; UserError if malformed."""
    pettingzoo = name.startswith(PETTINGZOO_PREFIX)
    path = name[len(PETTINGZOO_PREFIX) :] if pettingzoo else name
    match = _IMPORT_PATH.fullmatch(path.strip())
    if match is None:
        raise UserError(f"env {name!r} is not an import path; write {_FORMS}")
    return pettingzoo, match.group(1), match.group(2)


def split_gymnasium(name: str) -> tuple[str | None, str]:
    """``(module or None, env_id)`` of a ``gymnasium:[package.module:]ENV_ID`` name; UserError
    if malformed."""
    parts = name[len(GYMNASIUM_PREFIX) :].strip().split(":")
    module = parts[0] if len(parts) == 2 else None
    env_id = parts[-1]
    ok = len(parts) <= 2 and _GYMNASIUM_ID.fullmatch(env_id) is not None
    if ok and module is not None:
        ok = re.fullmatch(_DOTTED, module) is not None
    if not ok:
        raise UserError(
            f"env {name!r} is not a Gymnasium id; write gymnasium:ENV_ID (e.g. "
            "gymnasium:Pendulum-v1) or gymnasium:package.module:ENV_ID"
        )
    return module, env_id


def check_env_spec(name: Any, builtin: Sequence[str]) -> None:
    """Check the *form* of an env name (nothing is imported); raise a one-line UserError."""
    if isinstance(name, str) and name in builtin:
        return
    if isinstance(name, str) and name.startswith(GYMNASIUM_PREFIX):
        split_gymnasium(name)
        return
    if is_import_path(name):
        split_import_path(name)
        return
    raise UserError(
        f"unknown env {name!r}; choose one of {', '.join(builtin)}, or name your own as {_FORMS}"
    )


def _import_module(module: str, name: str) -> Any:
    cwd = os.getcwd()
    if cwd not in sys.path and "" not in sys.path:
        sys.path.insert(0, cwd)  # like `python -m`: modules next to where the user runs us
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        missing = exc.name or ""
        if module == missing or module.startswith(missing + "."):
            raise UserError(
                f"env {name!r}: no module named {missing!r} (looked in the current directory "
                "and sys.path; run from the folder that holds it, set PYTHONPATH, or install it)"
            ) from None
        raise UserError(
            f"env {name!r}: importing {module!r} failed: it needs the module {missing!r}, "
            "which is not installed"
        ) from None


def resolve(name: str) -> tuple[bool, Any]:
    """Import the object an import-path env name points to: ``(is_pettingzoo, object)``."""
    pettingzoo, module_name, attr = split_import_path(name)
    obj = _import_module(module_name, name)
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise UserError(f"env {name!r}: {module_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise UserError(f"env {name!r}: {attr!r} is a {type(obj).__name__}, not a callable")
    return pettingzoo, obj


def _check_call(fn: Any, name: str, kwargs: dict[str, Any], what: str) -> None:
    try:
        signature = inspect.signature(fn)
    except (TypeError, ValueError):  # builtins without a signature: let the call decide
        return
    try:
        signature.bind(**kwargs)
    except TypeError as exc:
        raise UserError(
            f"env {name!r}: {what} cannot be called with {', '.join(kwargs) or 'no arguments'} "
            f"({exc})"
        ) from None


def check_interface(env: Any, name: str, num_envs: int) -> None:
    """Raise a one-line UserError unless ``env`` has the batched interface with ``num_envs``."""
    kind = type(env).__name__
    for attr in INTERFACE:
        if not hasattr(env, attr):
            raise UserError(
                f"env {name!r} built a {kind} that is not a cptmarl MultiAgentEnv: it has no "
                f"attribute {attr!r} (needs {', '.join(INTERFACE)}; see docs/envs.md)"
            )
    for attr in ("reset", "step"):
        if not callable(getattr(env, attr)):
            raise UserError(f"env {name!r}: {kind}.{attr} must be a method")

    def is_count(x: Any) -> bool:
        return isinstance(x, int) and not isinstance(x, bool) and x >= 1

    n = env.n_agents
    problems = []
    if not is_count(n):
        problems.append(f"n_agents must be an integer >= 1, got {n!r}")
    else:
        for attr in ("agent_names", "obs_dims", "action_dims"):
            value = getattr(env, attr)
            if not isinstance(value, Sequence) or len(value) != n:
                problems.append(f"{attr} must be a list of n_agents={n} entries, got {value!r}")
            elif attr != "agent_names" and not all(is_count(d) for d in value):
                problems.append(f"{attr} must hold integers >= 1, got {list(value)!r}")
    if env.num_envs != num_envs:
        problems.append(f"num_envs is {env.num_envs!r} but {num_envs} copies were asked for")
    if not is_count(env.max_steps):
        problems.append(f"max_steps must be an integer >= 1, got {env.max_steps!r}")
    if not isinstance(env.device, torch.device):
        problems.append(f"device must be a torch.device, got {env.device!r}")
    if problems:
        raise UserError(f"env {name!r} built a {kind} that does not fit: {problems[0]}")


def make_from_import_path(
    name: str,
    num_envs: int,
    device: str | torch.device = "cpu",
    seed: int | None = None,
    **kwargs: Any,
) -> Any:
    """Build ``num_envs`` copies of the env an import-path ``name`` points to (module docs)."""
    gymnasium = name.startswith(GYMNASIUM_PREFIX)
    if gymnasium:
        module, env_id = split_gymnasium(name)
        if module is not None:
            _import_module(module, name)  # it registers env_id with Gymnasium
        pettingzoo, fn = False, None
    else:
        pettingzoo, fn = resolve(name)
    try:
        if gymnasium:
            from cptmarl.envs.gymnasium_adapter import make_gymnasium

            env = make_gymnasium(env_id, num_envs, device, seed, **kwargs)
        elif pettingzoo:
            from cptmarl.envs.pettingzoo_adapter import from_pettingzoo

            max_steps = kwargs.pop("max_steps", None)  # the adapter's episode cap, not env_fn's
            _check_call(fn, name, kwargs, "the env function")
            env = from_pettingzoo(lambda: fn(**kwargs), num_envs, device, seed, max_steps)
        else:
            call = {"num_envs": num_envs, "device": device, "seed": seed, **kwargs}
            _check_call(fn, name, call, "the factory")
            env = fn(**call)
    except UserError as exc:
        message = str(exc)
        if not message.startswith(f"env {name!r}"):
            hint = ""
            if pettingzoo and "continuous_actions" in message:
                hint = " (set env_kwargs.continuous_actions=true)"
            message = f"env {name!r}: {message}{hint}"
        raise UserError(message) from None
    check_interface(env, name, num_envs)
    return env
