"""The package's dependency direction: cli -> commands -> reproduction -> training -> agents -> cpt.

``envs`` stands beside the learning stack (training builds envs; envs know nothing of learning),
and so does ``theory`` (optimal CPT behaviour computed from ``cpt`` alone), and ``fit`` (CPT
fitted to people's data, from ``cpt`` alone; training loads its ``params.json`` profiles).
Every ``cptmarl.*`` import in a module, top-level or inside a function, must point down or
sideways into a layer that the module's layer may use.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "cptmarl"

#: layer -> the layers it may import (besides itself and the leaf modules below).
ALLOWED = {
    "cpt": set(),
    "envs": {"cpt"},
    "theory": {"cpt"},
    "agents": {"cpt"},
    "fit": {"cpt"},  # CPT fitted to people's data; training reads its params.json profiles
    "training": {"agents", "cpt", "envs", "theory", "fit"},
    "reproduction": {"training", "agents", "cpt", "envs", "theory"},
    "sweeps": {"training", "agents", "cpt", "envs", "theory"},
    # how far learned agents are from their CPT best responses: trains and evaluates through
    # training, checks against theory
    "verify": {"training", "agents", "cpt", "envs", "theory"},
    "commands": {
        "reproduction",
        "sweeps",
        "verify",
        "training",
        "agents",
        "cpt",
        "envs",
        "theory",
        "fit",
    },
    "cli": {"commands"},
}
#: Modules every layer may import.
LEAVES = {"errors", "__init__"}


def _layer(path: Path) -> str:
    rel = path.relative_to(PACKAGE)
    return rel.parts[0].removesuffix(".py") if len(rel.parts) > 1 else rel.stem


def _imports(path: Path) -> list[str]:
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append(node.module)
        elif isinstance(node, ast.Import):
            out.extend(a.name for a in node.names)
    return [m for m in out if m == "cptmarl" or m.startswith("cptmarl.")]


MODULES = sorted(p for p in PACKAGE.rglob("*.py") if _layer(p) in ALLOWED)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_follow_the_layers(path):
    layer = _layer(path)
    for module in _imports(path):
        parts = module.split(".")
        target = parts[1] if len(parts) > 1 else "__init__"
        ok = target == layer or target in LEAVES or target in ALLOWED[layer]
        assert ok, f"{path.relative_to(PACKAGE)} ({layer}) imports {module} ({target})"


def test_every_module_has_a_layer():
    top = {_layer(p) for p in PACKAGE.rglob("*.py")}
    assert top <= set(ALLOWED) | LEAVES, top - set(ALLOWED) - LEAVES


def test_stable_entry_points():
    import cptmarl
    from cptmarl.training import evaluate, runner

    assert cptmarl.train is runner.train
    assert cptmarl.evaluate is evaluate.evaluate
    assert callable(cptmarl.load_config) and callable(cptmarl.make_env)
