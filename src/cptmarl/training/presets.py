"""Named presets: the paper's Table 1 rows as training configs (YAML data under ``presets/``).

A preset is a training-config mapping (see ``cptmarl.training.config``) plus three
metadata keys that the config loader ignores:

* ``name`` — the preset's name (also its file name, ``presets/<name>.yaml``);
* ``description`` — one line for ``cptmarl presets``;
* ``paper_ref`` — where it comes from: ``table1_row``, ``figure``, ``source`` and
  ``provenance`` (``cpt_params``: "paper" or "our choice ...", ``setup``: what we chose around it).

A user's config file can name a preset as its base with ``base: <name>`` (resolved by
[`cptmarl.training.config.load_config`][]), or start from ``cptmarl presets NAME > my.yaml``.
"""

from __future__ import annotations

import copy
from functools import cache
from importlib import resources
from typing import Any

from cptmarl.errors import UserError
from cptmarl.training import yamlio

#: Keys of a preset file that are metadata, not training settings.
META_KEYS = ("name", "description", "paper_ref")


def _preset_dir():
    return resources.files("cptmarl.training").joinpath("presets")


@cache
def _load_all() -> dict[str, dict[str, Any]]:
    found: dict[str, dict[str, Any]] = {}
    for entry in sorted(_preset_dir().iterdir(), key=lambda p: p.name):
        if not entry.name.endswith(".yaml"):
            continue
        data = yamlio.loads(entry.read_text(encoding="utf-8"))
        stem = entry.name[: -len(".yaml")]
        if not isinstance(data, dict) or data.get("name") != stem:
            raise RuntimeError(f"preset file {entry.name} must be a mapping with name: {stem}")
        found[stem] = data
    return found


def list_presets() -> list[str]:
    """Names of all presets, sorted."""
    return sorted(_load_all())


def get_preset(name: str) -> dict[str, Any]:
    """The full preset mapping (metadata included); a fresh copy the caller may change."""
    presets = _load_all()
    if name not in presets:
        raise UserError(f"unknown preset {name!r}; known presets: {', '.join(sorted(presets))}")
    return copy.deepcopy(presets[name])


def preset_config(name: str) -> dict[str, Any]:
    """The preset's training settings only (metadata keys dropped)."""
    data = get_preset(name)
    for key in META_KEYS:
        data.pop(key, None)
    return data


def provenance(name: str) -> dict[str, str]:
    """``{"cpt_params": ..., "setup": ...}``: what comes from the paper and what is our choice."""
    return dict(get_preset(name).get("paper_ref", {}).get("provenance", {}))


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def merge(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """Deep-merge ``overrides`` over ``base`` (mappings key by key, other values replaced)."""
    return _merge(base, overrides)


def _profile_summary(profile: Any) -> str:
    if profile == "neutral" or profile is None:
        return "neutral"
    if isinstance(profile, str):
        return profile
    if "policy" in profile:
        return f"fixed policy {profile['policy']}"
    keys = ("alpha", "beta", "lam", "gamma", "delta", "ref")
    text = " ".join(f"{k}={profile[k]:g}" for k in keys if k in profile)
    if "w_plus_const" in profile:
        text += f" w+'={profile['w_plus_const']:g} w-'={profile['w_minus_const']:g}"
    return text


def agents_summary(agents: Any) -> list[str]:
    """One line per distinct agent profile, e.g. ``["agents 0-2: alpha=0.88 ...", ...]``."""
    if not isinstance(agents, list):
        return [f"all agents: {_profile_summary(agents)}"]
    lines: list[str] = []
    start = 0
    for i in range(1, len(agents) + 1):
        if i == len(agents) or agents[i] != agents[start]:
            who = f"agent {start}" if i - 1 == start else f"agents {start}-{i - 1}"
            lines.append(f"{who}: {_profile_summary(agents[start])}")
            start = i
    return lines
