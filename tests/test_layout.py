"""The package's dependency direction: cli -> commands -> reproduction -> training -> agents -> cpt.

``envs`` stands beside the learning stack (training builds envs; envs know nothing of learning),
and so does ``theory`` (optimal CPT behaviour computed from ``cpt`` alone), and ``fit`` (CPT
fitted to people's data, from ``cpt`` alone; training loads its ``params.json`` profiles).
Every ``cptmarl.*`` import in a module, top-level or inside a function, must point down or
sideways into a layer that the module's layer may use, and no modules of one package may import
each other in a circle (a lazy import inside a function counts: it still ties the two jobs).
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


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _package_of(name: str) -> str:
    path = PACKAGE.parent.joinpath(*name.split("."))
    return name if path.is_dir() else name.rpartition(".")[0]


def import_graph() -> dict[str, set[str]]:
    """module -> the cptmarl modules it imports (``from pkg import mod`` counts as ``pkg.mod``
    when ``mod`` is a module, else as ``pkg``)."""
    names = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in names.items():
        out: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                for alias in node.names:
                    sub = f"{node.module}.{alias.name}"
                    out.add(sub if sub in names else node.module)
            elif isinstance(node, ast.Import):
                out.update(a.name for a in node.names)
        graph[name] = {m for m in out if m in names and m != name}
    return graph


def cycles_within_packages(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every import circle among the modules of one package (Tarjan's strongly connected
    components over the edges that stay inside a package), each as a sorted list."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if _package_of(w) != _package_of(v):
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_import_cycle_inside_a_package():
    assert cycles_within_packages(import_graph()) == []


def test_the_cycle_check_finds_a_circle():
    graph = import_graph()
    graph["cptmarl.reproduction.plan"] = graph["cptmarl.reproduction.plan"] | {
        "cptmarl.reproduction.reproduce"
    }
    pair = {"cptmarl.reproduction.plan", "cptmarl.reproduction.reproduce"}
    assert any(pair <= set(c) for c in cycles_within_packages(graph))


def test_no_source_file_over_600_lines():
    for path in PACKAGE.rglob("*.py"):
        lines = len(path.read_text().splitlines())
        assert lines <= 600, f"{path.relative_to(PACKAGE)} has {lines} lines: split it by its jobs"


def test_every_module_has_a_layer():
    top = {_layer(p) for p in PACKAGE.rglob("*.py")}
    assert top <= set(ALLOWED) | LEAVES, top - set(ALLOWED) - LEAVES


def test_stable_entry_points():
    import cptmarl
    from cptmarl.training import evaluate, runner

    assert cptmarl.train is runner.train
    assert cptmarl.evaluate is evaluate.evaluate
    assert callable(cptmarl.load_config) and callable(cptmarl.make_env)
