"""Config keys: the one language that names a config value, in ``--set`` and in sweep files.

A key is

* a config field: ``nu``, ``iterations``, ``env_kwargs`` (the whole value);
* one entry of a mapping field, one level deep: ``env_kwargs.n_bidders``, ``adaptive.kappa``;
* some agents' profile or one CPT parameter of theirs: ``agents[2]`` (a whole profile: a CPT
  preset name, ``neutral`` or a mapping), ``agents[0].lam``, ``agents[0:3].gamma`` (a
  Python-style slice), ``agents[*].ref`` (every agent).

Setting an agent's parameter needs a per-agent list, so a config whose ``agents`` is one profile
for every agent is first expanded to one entry per agent (the agent count comes from building
one copy of the env), and a CPT preset name (``tk92``) to its parameter mapping, so that one
agent's parameter can change alone. ``apply_keys`` applies keys from the broadest to the
most specific (whole fields, then their entries, then agent profiles, then agent parameters),
so ``env_kwargs.n_bidders`` sets the agent count that ``agents[*].lam`` then spans, and
``agents[0].lam`` refines an ``agents`` given beside it in any order.

Bad keys are one-line ``UserError``\\ s naming the key and what is allowed.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import re
from collections.abc import Callable, Collection, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from cptmarl.errors import UserError

#: Config fields whose value may be a mapping, so that ``field.entry`` names one entry.
MAPPING_FIELDS = ("env_kwargs", "adaptive", "agents")
_SEGMENT = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[([^\]]*)\])?$")
_INDEX = re.compile(r"\*|\d+|\d*:\d*")
#: Examples for the "not of the form" message.
FORMS = "name, name.entry, agents[i], agents[i].param (i an index, a slice a:b, or *)"


@dataclass(frozen=True)
class ConfigKey:
    """A parsed key: the config ``field``, an optional agent selector, then a sub-key."""

    text: str
    field: str
    index: str | None  # "3", "0:3", "*" (agents only) or None
    rest: tuple[str, ...]  # the entry below the field (env_kwargs.n_bidders -> ("n_bidders",))

    @property
    def specificity(self) -> int:
        """0 a whole field, 1 a field's entry, 2 agents' whole profiles, 3 an agent parameter."""
        if self.index is not None:
            return 3 if self.rest else 2
        return 1 if self.rest else 0


def parse_key(text: Any, fields: Collection[str], what: str = "config key") -> ConfigKey:
    """Split ``text`` and check it against the config's ``fields``; a bad key is a UserError.

    ``what`` names the key's origin in messages (``"sweep key"``, ``"--set key"``).
    """
    if not isinstance(text, str) or not text.strip():
        raise UserError(f"{what} {text!r} must be a non-empty name such as 'nu'")
    text = text.strip()
    parts = text.split(".")
    m = _SEGMENT.match(parts[0])
    if m is None or any(not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", p) for p in parts[1:]):
        raise UserError(f"{what} {text!r} is not of the form {FORMS}")
    name, index = m.group(1), m.group(2)
    if name not in fields:
        where = "" if text == name else f" in {what} {text!r}"
        allowed = ", ".join(sorted(fields))
        raise UserError(f"unknown config key {name!r}{where}; allowed keys: {allowed}")
    if index is not None and name != "agents":
        raise UserError(f"{what} {text!r}: only agents[...] takes an index")
    if index is not None and not _INDEX.fullmatch(index.strip()):
        raise UserError(
            f"{what} {text!r}: the agent index must be an integer, a slice a:b or *, got {index!r}"
        )
    if name == "agents" and index is None and len(parts) > 1:
        raise UserError(f"{what} {text!r}: name the agents, e.g. agents[*].{parts[1]}")
    if len(parts) > 1 and name not in MAPPING_FIELDS:
        raise UserError(
            f"{what} {text!r}: config key {name!r} has no entries (only "
            f"{', '.join(MAPPING_FIELDS)} do)"
        )
    if len(parts) > 2:
        inner = "an agent's CPT parameter" if name == "agents" else f"{name}.entry"
        raise UserError(f"{what} {text!r}: keys go one level deep ({inner} has no sub-keys)")
    if name == "agents" and len(parts) == 2:
        from cptmarl.training.agent_profiles import PROFILE_KEYS

        if parts[1] not in PROFILE_KEYS:
            raise UserError(
                f"{what} {text!r}: {parts[1]!r} is not a CPT parameter; an agent's are "
                f"{', '.join(PROFILE_KEYS)}"
            )
    return ConfigKey(text, name, None if index is None else index.strip(), tuple(parts[1:]))


def selected_agents(index: str, n_agents: int, key: str) -> list[int]:
    """The agent indices that selector ``index`` (``"2"``, ``"0:3"``, ``"*"``) picks of
    ``n_agents``; a selection of none is a UserError naming the agent count."""
    if index == "*":
        chosen = list(range(n_agents))
    elif ":" in index:
        lo, hi = index.split(":")
        chosen = list(range(n_agents))[slice(int(lo) if lo else None, int(hi) if hi else None)]
    else:
        chosen = [int(index)] if int(index) < n_agents else []
    if not chosen:
        last = f" (0..{n_agents - 1})" if n_agents else ""
        raise UserError(f"key {key!r} selects no agent; the env has {n_agents} agents{last}")
    return chosen


def profile_mapping(entry: Any, where: str) -> dict[str, Any]:
    """An agent profile as a CPT parameter mapping: a preset name expands to its parameters."""
    from cptmarl.cpt import PRESETS

    if entry is None or entry == "neutral":
        raise UserError(
            f"{where} is risk-neutral, so it has no CPT parameter to set; give it CPT "
            "parameters first (a preset name such as tk92, or a mapping)"
        )
    if isinstance(entry, Mapping):
        return dict(entry)
    if isinstance(entry, str) and entry in PRESETS:
        params = PRESETS[entry]
        out: dict[str, Any] = {}
        for f in dataclasses.fields(params):
            value = getattr(params, f.name)
            # The five parameters and the weighting always; anything else only when set.
            required = f.name in ("alpha", "beta", "lam", "gamma", "delta", "weighting")
            if f.name != "validate" and (required or (value is not None and value != f.default)):
                out[f.name] = list(value) if isinstance(value, tuple) else value
        return out
    raise UserError(
        f"{where}: unknown risk profile {entry!r}; use a CPT preset name or a parameter mapping"
    )


def apply_key(
    mapping: dict[str, Any], key: ConfigKey, value: Any, n_agents: Callable[[], int]
) -> None:
    """Set ``key`` to ``value`` in the config ``mapping``, in place.

    ``n_agents()`` is the env's agent count; it is called only for an agent selector.
    """
    if key.field != "agents" or key.index is None:
        if not key.rest:
            mapping[key.field] = copy.deepcopy(value)
            return
        current = mapping.get(key.field) or {}
        if not isinstance(current, Mapping):
            raise UserError(
                f"key {key.text!r}: {key.field!r} is not a mapping (it is {current!r}); "
                f"set {key.field} itself instead"
            )
        mapping[key.field] = {**current, key.rest[0]: copy.deepcopy(value)}
        return
    n = n_agents()
    agents = mapping.get("agents", "neutral")
    if not isinstance(agents, list):
        agents = [copy.deepcopy(agents) for _ in range(n)]
    elif len(agents) != n:
        raise UserError(
            f"key {key.text!r}: the config lists {len(agents)} agent profiles but the env "
            f"has {n} agents"
        )
    else:
        agents = list(agents)
    for i in selected_agents(key.index, n, key.text):
        if not key.rest:
            agents[i] = copy.deepcopy(value)
            continue
        entry = profile_mapping(agents[i], f"key {key.text!r}: agents[{i}]")
        entry[key.rest[0]] = copy.deepcopy(value)
        agents[i] = entry
    mapping["agents"] = agents


def env_agent_count(env: Any, env_kwargs: Mapping[str, Any] | None) -> int:
    """The number of agents of ``env`` (one copy is built, on the CPU, to count them)."""
    from cptmarl.envs import make_env

    env_kwargs = env_kwargs or {}
    if not isinstance(env_kwargs, Mapping):
        raise UserError(f"env_kwargs must be a mapping, got {env_kwargs!r}")
    return int(make_env(env, 1, "cpu", 0, **dict(env_kwargs)).n_agents)


def apply_keys(
    mapping: dict[str, Any],
    items: Iterable[tuple[ConfigKey, Any]],
    n_agents_of: Callable[[dict[str, Any]], int],
) -> dict[str, Any]:
    """Apply ``(key, value)`` pairs to ``mapping`` in place, broadest key first (see the module
    docstring); returns ``mapping``.

    ``n_agents_of(mapping)`` counts the agents of the mapping's env; it is called once per env
    setting, and only when some key selects agents.
    """
    counts: dict[str, int] = {}

    def n_agents() -> int:
        settings = [mapping.get("env"), mapping.get("env_kwargs")]
        env = json.dumps(settings, sort_keys=True, default=str)
        if env not in counts:
            counts[env] = n_agents_of(mapping)
        return counts[env]

    for key, value in sorted(items, key=lambda kv: kv[0].specificity):
        apply_key(mapping, key, value, n_agents)
    return mapping
