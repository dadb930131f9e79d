"""Sweep files: a base config, a grid and/or random draws over config keys, and the metrics.

A sweep file is YAML (read with ``cptmarl.training.config.read_yaml``)::

    name: auction-lambda-gamma          # optional; default: the file's stem
    base: auction-cpt                   # a preset name, a config file, or a config mapping
    seeds: [0, 1, 2]                    # optional: the seeds of every trial (or a count)
    grid:                               # every combination is one trial
      agents[0:3].lam: [1.0, 2.25]
      agents[0:3].gamma: [0.4, 0.61, 1.0]
    random:                             # optional: draws per grid point, reproducible
      trials: 4
      seed: 0
      params:
        nu: {uniform: [0.5, 2.0]}       # also loguniform: [lo, hi], choice: [a, b, ...]
    metrics: [reward/mean, bid_shading/cpt]
    evaluate: {episodes: 10}            # optional: the noise-free evaluation of each trial
    retries: 1                          # optional: reruns of a failing trial

A key addresses a config value as ``cptmarl train --set`` does (one parser,
``cptmarl.training.config_keys``): ``nu``; a nested one with dots, ``env_kwargs.n_bidders``,
``adaptive.kappa``; a CPT parameter of some agents, ``agents[0].lam``, ``agents[0:3].lam``
(a Python-style slice) or ``agents[*].lam``; a whole agent profile, ``agents[1]`` (a CPT preset
name, ``neutral`` or a mapping). When ``agents`` of the base is one profile for all agents it is
expanded to one entry per agent (the agent count comes from building the env), and a CPT
preset name (``tk92``) to its parameter mapping, so that one agent's parameter can change alone.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cptmarl.errors import UserError
from cptmarl.training import config_keys

#: The keys a sweep file may hold.
FILE_KEYS = (
    "name",
    "description",
    "base",
    "seeds",
    "grid",
    "random",
    "metrics",
    "evaluate",
    "retries",
)
DISTRIBUTIONS = ("uniform", "loguniform", "choice")


@dataclass(frozen=True)
class Trial:
    """One point of the sweep: its swept values and its full training-config mapping."""

    name: str  # also its run directory, DIR/trials/<name>
    params: dict[str, Any]  # swept key -> value, in the sweep's key order
    mapping: dict[str, Any]  # the training config (base resolved, params applied, seeds)


@dataclass(frozen=True)
class SweepSpec:
    """A parsed, validated sweep file (see the module docstring)."""

    name: str
    grid_keys: list[str]
    random_keys: list[str]
    trials: list[Trial]
    metrics: list[str]
    eval_episodes: int = 10
    retries: int = 1
    source: dict[str, Any] = field(default_factory=dict)

    @property
    def keys(self) -> list[str]:
        return self.grid_keys + self.random_keys


# --------------------------------------------------------------------------- values
def _values(key: str, raw: Any) -> list[Any]:
    if not isinstance(raw, list):
        raise UserError(f"grid key {key!r}: give a list of values, got {raw!r}")
    if not raw:
        raise UserError(f"grid key {key!r} has an empty list of values")
    return raw


def _draw(key: str, dist: Any, rng: np.random.Generator) -> Any:
    if not isinstance(dist, Mapping) or len(dist) != 1 or next(iter(dist)) not in DISTRIBUTIONS:
        raise UserError(
            f"random key {key!r}: give one of {', '.join(f'{d}: [...]' for d in DISTRIBUTIONS)}, "
            f"got {dist!r}"
        )
    kind, args = next(iter(dist.items()))
    if kind == "choice":
        if not isinstance(args, list) or not args:
            raise UserError(f"random key {key!r}: choice needs a non-empty list, got {args!r}")
        return copy.deepcopy(args[int(rng.integers(len(args)))])
    ok = (
        isinstance(args, list)
        and len(args) == 2
        and all(isinstance(a, int | float) and not isinstance(a, bool) for a in args)
        and args[0] < args[1]
        and (kind == "uniform" or args[0] > 0)
    )
    if not ok:
        need = "0 < lo < hi" if kind == "loguniform" else "lo < hi"
        raise UserError(f"random key {key!r}: {kind} needs [lo, hi] with {need}, got {args!r}")
    lo, hi = float(args[0]), float(args[1])
    if kind == "uniform":
        return float(rng.uniform(lo, hi))
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, str | int):
        return str(value)
    return re.sub(r"[\s{}'\"]", "", str(value))


def _short_names(keys: list[str]) -> dict[str, str]:
    """Name fragment of each key: its last part (``lam``) where that is unambiguous."""
    last = {k: re.split(r"[.\]]", k)[-1] or k for k in keys}
    counts = {v: list(last.values()).count(v) for v in last.values()}
    return {k: (last[k] if counts[last[k]] == 1 else k) for k in keys}


def trial_name(params: Mapping[str, Any], short: Mapping[str, str]) -> str:
    """A readable, filesystem-safe name: ``lam=2.25,gamma=0.61``."""
    if not params:
        return "base"
    text = ",".join(f"{short[k]}={_fmt(v)}" for k, v in params.items())
    text = re.sub(r"[^A-Za-z0-9._=,+-]", "-", text)
    return text[:120]


# --------------------------------------------------------------------------- the file
def _seeds(raw: Any) -> list[int]:
    if isinstance(raw, int) and not isinstance(raw, bool):
        if raw < 1:
            raise UserError(f"sweep seeds: a count must be >= 1, got {raw}")
        return list(range(raw))
    if isinstance(raw, list) and raw and all(isinstance(s, int) for s in raw):
        return list(raw)
    raise UserError(f"sweep seeds must be a list of integers or a count, got {raw!r}")


def _base_mapping(base: Any, here: Path | None) -> dict[str, Any]:
    """The base config as a full mapping (defaults filled in, ``base:`` chains resolved)."""
    from cptmarl.training.config import load_config

    if base is None:
        return load_config(None).to_dict()
    if isinstance(base, Mapping):
        return load_config(dict(base)).to_dict()
    if not isinstance(base, str):
        raise UserError(f"sweep base must be a preset name, a config file or a mapping: {base!r}")
    if here is not None and base.endswith((".yaml", ".yml")) and (here / base).is_file():
        base = str(here / base)
    return load_config(base).to_dict()


def parse_sweep(
    data: Mapping[str, Any],
    name: str = "sweep",
    here: Path | None = None,
    seeds: list[int] | None = None,
    n_agents_of=None,
) -> SweepSpec:
    """Turn a sweep mapping into a ``SweepSpec`` (checks the file's shape and keys).

    Args:
        data: the sweep file's mapping.
        name: default name (the file's stem).
        here: directory that a relative ``base`` config file is looked up in.
        seeds: seeds that override the file's (``--seeds``).
        n_agents_of: ``f(mapping) -> int``, the env's agent count of a config mapping
            (default: build the env, see ``env_agent_count``).
    """
    from cptmarl.training.config import TrainConfig

    n_agents_of = n_agents_of or env_agent_count
    unknown = sorted(set(data) - set(FILE_KEYS))
    if unknown:
        raise UserError(f"unknown sweep file key(s) {unknown}; allowed: {', '.join(FILE_KEYS)}")
    config_fields = {f.name: f for f in dataclasses.fields(TrainConfig)}
    grid = data.get("grid") or {}
    rand = data.get("random") or {}
    if not isinstance(grid, Mapping):
        raise UserError(f"sweep grid must be a mapping of key: [values], got {grid!r}")
    if not isinstance(rand, Mapping):
        raise UserError("sweep random must be a mapping with trials, seed and params")
    unknown = sorted(set(rand) - {"trials", "seed", "params"})
    if unknown:
        raise UserError(f"unknown sweep random key(s) {unknown}; allowed: trials, seed, params")
    rand_params = rand.get("params") or {}
    if not isinstance(rand_params, Mapping):
        raise UserError("sweep random.params must be a mapping of key: {distribution: args}")
    if not grid and not rand_params:
        raise UserError("the sweep's grid is empty: give grid (and/or random.params) keys")
    grid_keys = [config_keys.parse_key(k, config_fields, "sweep key") for k in grid]
    rand_keys = [config_keys.parse_key(k, config_fields, "sweep key") for k in rand_params]
    dup = {k.text for k in grid_keys} & {k.text for k in rand_keys}
    if dup:
        raise UserError(f"sweep key(s) {sorted(dup)} appear in both grid and random")
    n_draws = rand.get("trials", 1 if rand_params else 0)
    if rand_params and not (isinstance(n_draws, int) and n_draws >= 1):
        raise UserError(f"sweep random.trials must be an integer >= 1, got {n_draws!r}")
    rng_seed = rand.get("seed", 0)
    if not isinstance(rng_seed, int):
        raise UserError(f"sweep random.seed must be an integer, got {rng_seed!r}")

    metrics = data.get("metrics")
    if not isinstance(metrics, list) or not metrics or not all(isinstance(m, str) for m in metrics):
        raise UserError(f"sweep metrics must be a non-empty list of metric names, got {metrics!r}")
    evaluate = data.get("evaluate") or {}
    episodes = evaluate.get("episodes", 10) if isinstance(evaluate, Mapping) else None
    if not (isinstance(episodes, int) and episodes >= 1):
        raise UserError(f"sweep evaluate must be {{episodes: N >= 1}}, got {evaluate!r}")
    retries = data.get("retries", 1)
    if not (isinstance(retries, int) and not isinstance(retries, bool) and retries >= 0):
        raise UserError(f"sweep retries must be an integer >= 0, got {retries!r}")

    base = _base_mapping(data.get("base"), here)
    if seeds is not None:
        base["seeds"] = list(seeds)
    elif data.get("seeds") is not None:
        base["seeds"] = _seeds(data["seeds"])
    counts: dict[str, int] = {}

    def n_agents(mapping: dict[str, Any]) -> int:
        # One env build per env setting of the whole sweep (a swept env_kwargs.n_bidders may
        # change the agent count, so it is keyed by the env's settings).
        env = json.dumps([mapping.get("env"), mapping.get("env_kwargs")], sort_keys=True)
        if env not in counts:
            counts[env] = n_agents_of(mapping)
        return counts[env]

    grid_values = [_values(k.text, grid[k.text]) for k in grid_keys]
    rng = np.random.default_rng(rng_seed)
    short = _short_names([k.text for k in grid_keys + rand_keys])
    trials: list[Trial] = []
    names: set[str] = set()
    for point in itertools.product(*grid_values):
        for _ in range(max(1, n_draws)):
            params = {k.text: copy.deepcopy(v) for k, v in zip(grid_keys, point, strict=True)}
            for k in rand_keys:
                params[k.text] = _draw(k.text, rand_params[k.text], rng)
            mapping = copy.deepcopy(base)
            items = [(k, params[k.text]) for k in grid_keys + rand_keys]
            config_keys.apply_keys(mapping, items, n_agents)
            tname = trial_name(params, short)
            if tname in names:
                tname = f"{tname}-{len(trials)}"
            names.add(tname)
            trials.append(Trial(tname, params, mapping))
    return SweepSpec(
        name=str(data.get("name") or name),
        grid_keys=[k.text for k in grid_keys],
        random_keys=[k.text for k in rand_keys],
        trials=trials,
        metrics=list(metrics),
        eval_episodes=episodes,
        retries=retries,
        source=copy.deepcopy(dict(data)),
    )


def env_agent_count(mapping: Mapping[str, Any]) -> int:
    """The number of agents of a config mapping's env (one env copy is built to count them)."""
    return config_keys.env_agent_count(mapping["env"], mapping.get("env_kwargs"))


def load_sweep(path: str | Path, seeds: list[int] | None = None) -> SweepSpec:
    """Read and parse a sweep file (see the module docstring)."""
    from cptmarl.training.config import read_yaml

    path = Path(path)
    return parse_sweep(read_yaml(path), name=path.stem, here=path.parent, seeds=seeds)
