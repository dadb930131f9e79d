"""Turn the ``agents`` and ``visibility`` entries of a config into learner inputs."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch

from cptmarl.agents.risk import AgentRisk
from cptmarl.errors import UserError

_CPT_KEYS = ("alpha", "beta", "lam", "gamma", "delta", "weighting", "ref")
_CONST_KEYS = ("w_plus_const", "w_minus_const")
_PWL_KEYS = ("pwl_gain", "pwl_loss")  # the L lists of weighting: pwl (instead of gamma, delta)
_ELEVATION_KEYS = ("elevation_gain", "elevation_loss")  # of weighting: llo or prelec2
#: Every key of a CPT profile mapping (what ``agents[i].KEY`` may set).
PROFILE_KEYS = _CPT_KEYS + _CONST_KEYS + _PWL_KEYS + _ELEVATION_KEYS


def parse_agent(entry: Any, where: str) -> AgentRisk:
    """One profile: ``"neutral"``/None, a CPT preset name, a mapping of CPT parameters,
    ``{policy: ...}`` for a fixed-policy agent (see ``parse_policy``),
    ``{fit: path/to/params.json}``: the parameters ``cptmarl fit`` wrote (docs/fit.md), or
    ``{population: path/params.json}`` (``type: k``, ``seed: s``): a type of a mixture's fit,
    drawn by its share or chosen."""
    from cptmarl.cpt import PRESETS, CPTParams

    if entry is None or entry == "neutral":
        return AgentRisk(None)
    if isinstance(entry, Mapping) and "policy" in entry:
        return AgentRisk(None, policy=parse_policy(entry, where))
    if isinstance(entry, Mapping) and "fit" in entry:
        return AgentRisk(_fitted_params(entry, where))
    if isinstance(entry, Mapping) and "population" in entry:
        return _population_member(entry, where)
    if isinstance(entry, str):
        if entry not in PRESETS:
            raise UserError(
                f"{where}: unknown risk profile {entry!r}; use 'neutral', one of "
                f"{', '.join(sorted(PRESETS))}, or a mapping of CPT parameters"
            )
        return AgentRisk(PRESETS[entry])
    if not isinstance(entry, Mapping):
        raise UserError(
            f"{where}: a risk profile must be 'neutral', a preset name or a mapping, got {entry!r}"
        )
    unknown = set(entry) - set(PROFILE_KEYS)
    if unknown:
        raise UserError(
            f"{where}: unknown key(s) {sorted(unknown)}; allowed: {', '.join(PROFILE_KEYS)}"
        )
    needed = ("alpha", "beta", "lam")
    if entry.get("weighting") != "pwl":
        needed += ("gamma", "delta")
    missing = [k for k in needed if k not in entry]
    if missing:
        raise UserError(f"{where}: missing CPT parameter(s) {missing}")
    try:
        keys = _CPT_KEYS + _PWL_KEYS + _ELEVATION_KEYS
        params = CPTParams(**{k: entry[k] for k in keys if k in entry})
    except (TypeError, ValueError) as exc:
        raise UserError(f"{where}: {exc}") from None
    consts = {k: float(entry.get(k, 1.0)) for k in _CONST_KEYS}
    for k, v in consts.items():
        if not v > 0:
            raise UserError(f"{where}: {k} must be > 0, got {v}")
    return AgentRisk(params, **consts)


POPULATION_KEYS = ("population", "type", "seed")


def _population_member(entry: Mapping[str, Any], where: str) -> AgentRisk:
    """An agent of ``{population: path/params.json}`` (a mixture's fit): the type drawn by
    the shares, from a generator seeded by ``seed`` (default 0) and the agent's place in the
    config, so each agent draws on its own and a rerun draws the same; ``type: k`` picks type
    ``k`` (1-based, as in types.csv). ``origin`` records the draw for agents.json."""
    import random
    import zlib

    from cptmarl.fit.profile import load_population

    extra = set(entry) - set(POPULATION_KEYS)
    if extra:
        raise UserError(
            f"{where}: a population profile takes {', '.join(POPULATION_KEYS)}, got {sorted(extra)}"
        )
    path = entry["population"]
    if not isinstance(path, str) or not path.strip():
        raise UserError(f"{where}: population must be the path of a params.json, got {path!r}")
    try:
        types = load_population(path)
    except UserError as exc:
        raise UserError(f"{where}: {exc}") from None
    seed = entry.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise UserError(f"{where}: seed must be a whole number >= 0, got {seed!r}")
    if "type" in entry:
        k = entry["type"]
        if not isinstance(k, int) or isinstance(k, bool) or not 1 <= k <= len(types):
            raise UserError(f"{where}: type must be a whole number in 1..{len(types)}, got {k!r}")
        how = "chosen"
    else:
        rng = random.Random(zlib.crc32(f"{seed}|{where}".encode()))
        k = rng.choices(range(1, len(types) + 1), weights=[s for s, _ in types])[0]
        how = "drawn"
    share, params = types[k - 1]
    origin = {"population": path, "type": k, "share": share, "how": how, "seed": seed}
    return AgentRisk(params, origin=origin)


def _fitted_params(entry: Mapping[str, Any], where: str):
    """The CPT parameters of a ``{fit: path/to/params.json}`` profile (a path relative to the
    current directory); any problem with the file is a one-line UserError."""
    from cptmarl.fit import load_fit_params

    extra = set(entry) - {"fit"}
    if extra:
        raise UserError(f"{where}: a fitted profile takes only 'fit', got {sorted(extra)}")
    path = entry["fit"]
    if not isinstance(path, str) or not path.strip():
        raise UserError(f"{where}: fit must be the path of a params.json, got {path!r}")
    try:
        return load_fit_params(path)
    except UserError as exc:
        raise UserError(f"{where}: {exc}") from None


#: Fixed policies that any env supports; envs add their own (``env.fixed_policy``).
CHECKPOINT_POLICY_KEYS = ("checkpoint", "agent", "seed", "seeds")


def parse_policy(entry: Mapping[str, Any], where: str) -> Any:
    """Check the shape of a ``{policy: ...}`` entry; returns the policy spec.

    The spec is a name (``"bne"``), a one-key mapping (``{"linear": 0.5}``) or a checkpoint
    reference ``{"checkpoint": RUN_DIR, "agent": NAME, "seed": SEED}`` (seed optional: the run's
    first). Whether the env knows a named policy is checked when the env is built.
    """
    extra = set(entry) - {"policy"}
    if extra:
        raise UserError(f"{where}: a fixed-policy agent takes only 'policy', got {sorted(extra)}")
    spec = entry["policy"]
    if isinstance(spec, str) and spec:
        return spec
    if isinstance(spec, Mapping) and "checkpoint" in spec:
        unknown = set(spec) - set(CHECKPOINT_POLICY_KEYS)
        if unknown or "agent" not in spec or ("seed" in spec and "seeds" in spec):
            raise UserError(
                f"{where}: a checkpoint policy is {{checkpoint: RUN_DIR, agent: NAME}} "
                f"(optional seed, or seeds: one per training seed), got {dict(spec)!r}"
            )
        if "seeds" in spec and not (isinstance(spec["seeds"], list) and spec["seeds"]):
            raise UserError(
                f"{where}: seeds must be a list of the run's seeds, got {spec['seeds']!r}"
            )
        return dict(spec)
    if isinstance(spec, Mapping) and len(spec) == 1 and isinstance(next(iter(spec)), str):
        return dict(spec)
    raise UserError(
        f"{where}: policy must be a name (e.g. bne), a one-key mapping (e.g. {{linear: 0.5}}) "
        f"or {{checkpoint: RUN_DIR, agent: NAME}}, got {spec!r}"
    )


def parse_agents(spec: Any, agent_names: list[str]) -> list[AgentRisk]:
    """A single profile for every agent, or a list with one profile per agent."""
    n = len(agent_names)
    if isinstance(spec, list):
        if len(spec) != n:
            raise UserError(
                f"agents lists {len(spec)} profiles but the env has {n} agents "
                f"({', '.join(agent_names)})"
            )
        return [parse_agent(e, f"agents[{i}] ({agent_names[i]})") for i, e in enumerate(spec)]
    if isinstance(spec, Mapping) and "population" in spec and "type" not in spec:
        # one population for everyone: each agent draws its own type
        return [parse_agent(spec, f"agents ({name})") for name in agent_names]
    risk = parse_agent(spec, "agents")
    return [risk] * n


def parse_visibility(spec: Any, n_agents: int) -> torch.Tensor:
    """``"all"``, ``"self"``, or per agent the list of agent indices it sees -> ``[N, N]`` 0/1."""
    if spec == "all":
        return torch.ones(n_agents, n_agents)
    if spec == "self":
        return torch.eye(n_agents)
    if not isinstance(spec, list) or len(spec) != n_agents:
        raise UserError(
            f"visibility must be 'all', 'self' or a list of {n_agents} index lists, got {spec!r}"
        )
    vis = torch.eye(n_agents)
    for i, seen in enumerate(spec):
        for j in seen if isinstance(seen, list) else [seen]:
            if not isinstance(j, int) or not 0 <= j < n_agents:
                raise UserError(f"visibility[{i}] names agent {j!r}; agents are 0..{n_agents - 1}")
            vis[i, j] = 1.0
    return vis


def describe(
    risks: list[AgentRisk], agent_names: list[str], obs_dims: list[int], action_dims: list[int]
) -> list[dict[str, Any]]:
    """The ``agents.json`` records: name, "cpt"/"neutral"/"fixed", parameters or policy, and
    the agent's observation and action sizes."""
    out = []
    for name, r, o, a in zip(agent_names, risks, obs_dims, action_dims, strict=True):
        sizes = {"obs_dim": int(o), "action_dim": int(a)}
        params = None
        if r.params is not None:
            params = {k: _plain(getattr(r.params, k)) for k in _CPT_KEYS}
            if r.params.weighting == "pwl":
                params.update({k: list(getattr(r.params, k)) for k in _PWL_KEYS})
            if r.params.weighting in ("llo", "prelec2"):
                params.update({k: _plain(getattr(r.params, k)) for k in _ELEVATION_KEYS})
            params.update(w_plus_const=r.w_plus_const, w_minus_const=r.w_minus_const)
        if r.is_fixed:
            out.append({"name": name, "risk": "fixed", "params": None, "policy": r.policy, **sizes})
            continue
        risk = "cpt" if r.is_cpt else "neutral"
        record = {"name": name, "risk": risk, "params": params, **sizes}
        if r.origin is not None:
            record["population"] = dict(r.origin)
        out.append(record)
    return out


def _plain(v: Any) -> Any:
    return float(v) if isinstance(v, int | float | torch.Tensor) else v
