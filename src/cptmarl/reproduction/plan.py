"""What a reproduction runs: the figures asked for, their presets, seeds and training configs
under a profile, and how far each run falls short of its preset's declared budget (previews).

Pure bookkeeping on config mappings: nothing here trains or writes files.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from cptmarl.errors import UserError
from cptmarl.reproduction.profiles import EXPERIMENTS, PROFILES
from cptmarl.training import presets as presets_mod

#: Seeds of one run train stacked in one process; beyond this memory runs out first.
MAX_SEEDS = 1000


def _default_make_config(mapping: dict[str, Any]):
    from cptmarl.training.config import load_config

    return load_config(mapping)


def parse_only(text: str | Sequence[str] | None, profile: str | None = None) -> list[str]:
    """``"fig2,fig5"`` -> ``["fig2", "fig5"]`` (validated); None/empty -> every figure but the
    ``profile``'s ``skip_figures`` (named figures run whatever the profile)."""
    if text is None or text == "" or text == []:
        skip = PROFILES[profile].get("skip_figures", ()) if profile in PROFILES else ()
        return [f for f in EXPERIMENTS if f not in skip]
    items = text.split(",") if isinstance(text, str) else list(text)
    out = []
    for item in items:
        item = item.strip().lower()
        if not item:
            continue
        if item.isdigit():
            item = f"fig{item}"
        if item not in EXPERIMENTS:
            raise UserError(
                f"--only: unknown figure {item!r}; choose from {', '.join(EXPERIMENTS)}"
            )
        if item not in out:
            out.append(item)
    if not out:
        raise UserError("--only names no figure")
    return [f for f in EXPERIMENTS if f in out]


def is_theory(preset: str) -> bool:
    """Whether ``preset`` is one of our theory checks (not the paper's experiments)."""
    return preset.startswith("theory-")


def profile_seeds(profile: str, seeds: int | None = None) -> tuple[int, int]:
    """(seeds of the paper's runs, seeds of our theory checks) under ``profile``: ``seeds``
    (``--seeds``) for both if given, else the profile's ("theory_seeds" may give more)."""
    if seeds is not None:
        return int(seeds), int(seeds)
    prof = PROFILES[profile]
    return int(prof["seeds"]), int(prof.get("theory_seeds", prof["seeds"]))


def presets_for(figs: Sequence[str]) -> list[str]:
    """The presets the figures ``figs`` need, each once, in figure order."""
    out: list[str] = []
    for f in figs:
        out += [p for p in EXPERIMENTS[f][1] if p not in out]
    return out


def seeds_text(seeds: int, theory_seeds: int, first_seed: int = 0) -> str:
    """E.g. "5 seeds (10 for our theory checks)", or "20 seeds (10-29)" from seed 10 on."""
    span = "" if not first_seed else f" from seed {first_seed}"
    if seeds == theory_seeds:
        return f"{seeds} seeds{span}"
    return f"{seeds} seeds ({theory_seeds} for our theory checks){span}"


def run_kind(mapping: dict[str, Any], preset: str = "") -> list[str]:
    """The override groups of a profile that apply to ``preset``, in the order applied: the
    kinds, then the preset's own name (an override for one preset)."""
    if is_theory(preset):
        return ["theory", preset]
    kinds = ["all"]
    if mapping.get("env") in ("tag", "spread"):
        kinds.append("mpe")
    if mapping.get("variant") == "dynamic":
        kinds.append("dynamic")
    if mapping.get("env") == "auction":
        kinds.append("auction")
    return kinds + [preset] if preset else kinds


def run_mapping(preset: str, profile: str, seeds: int, first_seed: int = 0) -> dict[str, Any]:
    """The training config of one preset under a profile with ``seeds`` seeds
    (``first_seed``, ..., ``first_seed + seeds - 1``)."""
    if profile not in PROFILES:
        raise UserError(f"unknown profile {profile!r}; choose from {', '.join(PROFILES)}")
    mapping = presets_mod.preset_config(preset)
    overrides = PROFILES[profile]["overrides"]
    for kind in run_kind(mapping, preset):
        if kind in overrides:
            mapping = presets_mod.merge(mapping, overrides[kind])
    mapping["seeds"] = list(range(first_seed, first_seed + seeds))
    return mapping


#: The config keys that make up a run's training budget. A run below its preset's own value in
#: any of them, or on fewer seeds than the paper profile gives it, trained below the declared
#: budget of the checks that use it: their verdicts are previews.
BUDGET_KEYS = (
    "iterations",
    "num_envs",
    "steps_per_iteration",
    "updates_per_iteration",
    "batch_size",
)
#: Where the verdicts at the declared budgets are: the committed paper profile.
PAPER_REPORT = "docs/reproduction/report.md"


def paper_verdicts() -> dict[str, str]:
    """Each finding's verdict in the committed paper profile (at the declared budgets), from
    ``paper_verdicts.json`` (a copy of [`PAPER_REPORT`][cptmarl.reproduction.plan.PAPER_REPORT]'s
    ``findings.json`` that ships with the package; a test keeps the two equal). A preview's
    report and terminal put it beside the preview's own verdict."""
    import json
    from importlib import resources

    text = resources.files("cptmarl.reproduction").joinpath("paper_verdicts.json").read_text()
    return dict(json.loads(text)["verdicts"])


def budget_shortfall(preset: str, mapping: dict[str, Any]) -> list[str]:
    """How the run ``mapping`` (a config mapping, e.g. what
    [`run_mapping`][cptmarl.reproduction.plan.run_mapping] returns) falls short of ``preset``'s
    declared budget: the preset's own values of
    [`BUDGET_KEYS`][cptmarl.reproduction.plan.BUDGET_KEYS] and the paper profile's seed count.
    E.g. ``["iterations 30 < 100", "seeds 3 < 10"]``; empty if none."""
    declared = _default_make_config(presets_mod.preset_config(preset))
    actual = _default_make_config(mapping)
    short = [
        f"{key} {getattr(actual, key)} < {getattr(declared, key)}"
        for key in BUDGET_KEYS
        if getattr(actual, key) < getattr(declared, key)
    ]
    paper_seeds, paper_theory_seeds = profile_seeds("paper")
    want = paper_theory_seeds if is_theory(preset) else paper_seeds
    if len(actual.seeds) < want:
        short.append(f"seeds {len(actual.seeds)} < {want}")
    return short


def preview_reasons(findings_results, mappings: dict[str, dict]) -> dict[str, list[str]]:
    """Finding id -> the budget shortfalls of its runs (``"preset: iterations 30 < 100"``), for
    every finding evaluated on a run below its declared budget: its verdict is a preview."""
    from cptmarl.reproduction.findings import FINDINGS

    presets_of = {fd.id: fd.presets for fd in FINDINGS}
    shortfalls = {p: budget_shortfall(p, m) for p, m in mappings.items()}
    out: dict[str, list[str]] = {}
    for r in findings_results:
        reasons = [
            f"{p}: {', '.join(shortfalls[p])}"
            for p in presets_of.get(r.id, ())
            if shortfalls.get(p)
        ]
        if reasons:
            out[r.id] = reasons
    return out
