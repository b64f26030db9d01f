"""The layout's rules (docs/architecture.md), read from the source with ``ast``.

Every import counts, including those inside functions (a lazy import is still a
dependency); imports under ``if TYPE_CHECKING:`` do not run and are left out.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("dem", "continuum", "workflows", "granflow_io", "lammps_inputs")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _imported(tree: ast.AST) -> list[str]:
    """Module names imported anywhere in ``tree`` (``from a import b`` gives a.b and a)."""
    names: list[str] = []

    def visit(node):
        if isinstance(node, ast.If) and _is_type_checking(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            names.extend(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.append(node.module)
            names.extend(f"{node.module}.{a.name}" for a in node.names)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return names


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        deps = set()
        for imp in _imported(ast.parse(path.read_text(), filename=str(path))):
            # the longest prefix that is one of our modules; packages' empty __init__ are not edges
            while imp and imp not in mods:
                imp = imp.rpartition(".")[0]
            if imp and imp != name and mods[imp].name != "__init__.py":
                deps.add(imp)
        graph[name] = deps
    return graph


def _external(path: Path) -> set[str]:
    return {n.split(".")[0] for n in _imported(ast.parse(path.read_text()))}


GRAPH = _graph()


def test_the_graph_sees_the_modules():
    # sanity check of the reader itself: a known edge of each kind is found
    assert "continuum.core.scheme" in GRAPH["continuum.core.solver"]          # module level
    assert "dem.analysis.figures" in GRAPH["dem.analysis.commands"]           # inside a function
    assert "continuum.cases.case" not in GRAPH["continuum.core.solver"]       # TYPE_CHECKING only


def test_no_import_cycles():
    # Tarjan's strongly connected components: any component of two or more is a circle
    index, low, on_stack, stack, cycles, counter = {}, {}, set(), [], [], [0]

    def strong(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in GRAPH[v]:
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in sorted(GRAPH):
        if v not in index:
            strong(v)
    assert cycles == []


def _deps_of(prefix: str) -> set[str]:
    return {d for m, ds in GRAPH.items() if m == prefix or m.startswith(prefix + ".") for d in ds}


@pytest.mark.parametrize("package, forbidden", [
    ("dem.simulation", ("dem.analysis", "continuum", "workflows")),
    ("dem.particles", ("dem.simulation", "dem.analysis", "continuum", "workflows")),
    ("dem.analysis", ("continuum", "workflows")),
    ("continuum.models", ("continuum.core", "continuum.cases", "continuum.verification", "dem", "workflows")),
    ("continuum.core", ("continuum.verification", "dem", "workflows")),
    ("continuum.cases", ("continuum.verification", "dem", "workflows")),
    ("continuum.verification", ("dem", "workflows")),
    ("granflow_io", ("dem", "continuum", "workflows")),
])
def test_stages_import_only_downstream_values(package, forbidden):
    bad = sorted(d for d in _deps_of(package) if any(d == f or d.startswith(f + ".") for f in forbidden))
    assert bad == [], f"{package} imports {bad}"


def test_only_the_dem_run_stage_imports_lammps():
    users = sorted(m for m, p in _modules().items() if "lammps" in _external(p))
    assert users and all(m.startswith("dem.simulation.") for m in users), users


def test_no_module_over_500_lines():
    long = {m: n for m, p in _modules().items() if (n := len(p.read_text().splitlines())) > 500}
    assert long == {}


def test_every_import_of_our_own_names_resolves():
    # lazy imports run only when their function does: check them all here, so a moved
    # module cannot leave a dangling import behind in a rarely used command
    import importlib

    missing = []
    for name, path in _modules().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module \
                    and node.module.split(".")[0] in PACKAGES:
                mod = importlib.import_module(node.module)
                for alias in node.names:
                    if not hasattr(mod, alias.name):
                        try:
                            importlib.import_module(f"{node.module}.{alias.name}")
                        except ImportError:
                            missing.append(f"{name}: from {node.module} import {alias.name}")
    assert missing == []
