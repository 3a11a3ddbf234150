"""The package's layout: no import cycles, no long modules without a stated reason.

The import graph is read from the source with ast (no module is imported): every ``import`` and
``from ... import`` of a twinbody module, at module level and inside functions alike (a
function-level import that closes a cycle only hides it). ``from .pkg import name`` is an edge to
the submodule ``pkg.name`` when that is a module, else to ``pkg`` itself; importing a submodule
runs its packages' ``__init__`` too, but that is Python's doing and not a dependency of the
importer, so it draws no edge.
"""
from __future__ import annotations

import ast
import functools
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "python" / "twinbody"
MAX_LINES = 600
# modules allowed above MAX_LINES, each with the reason it stays one module
LONG_MODULES: dict[str, str] = {}


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PACKAGE.rglob("*.py")):
        parts = list(p.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = p
    return out


@functools.lru_cache(maxsize=1)
def import_graph() -> dict[str, dict[str, int]]:
    """module -> {imported module: line of the first such import} (read once; callers do not modify it)."""
    mods = _modules()
    graph: dict[str, dict[str, int]] = {}
    for name, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        edges = graph.setdefault(name, {})
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[:len(package.split(".")) - node.level + 1]
                    source = ".".join(base + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                subs = [f"{source}.{a.name}" for a in node.names if f"{source}.{a.name}" in mods]
                targets = subs if len(subs) == len(node.names) else subs + [source]
            else:
                continue
            for t in targets:
                while t not in mods and "." in t:
                    t = t.rpartition(".")[0]
                if t in mods and t != name and t != "twinbody":  # "twinbody": `from . import _core`
                    edges.setdefault(t, node.lineno)
    return graph


def _cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, {}):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_graph_sees_imports_at_both_levels():
    """The reader finds a module-level and a function-level import of a known module (so an empty
    list of cycles below means no cycle, not a reader that sees nothing)."""
    g = import_graph()
    assert "twinbody.errors" in g["twinbody.solvers.ida"]             # module level
    assert "twinbody.studies.compare" in g["twinbody.cli"]            # inside cmd_compare


def test_the_cycle_finder_finds_a_cycle():
    """Tarjan's components on a graph with a known 3-cycle and a tail."""
    g = {"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1, "d": 1}, "d": {}}
    assert _cycles(g) == [["a", "b", "c"]]


def test_no_import_cycles():
    graph = import_graph()
    cycles = _cycles(graph)
    described = ["; ".join(f"{a} -> {b} (line {graph[a][b]})" for a in c for b in c if b in graph[a]) for c in cycles]
    assert not cycles, "import cycles: " + " | ".join(described)


def test_no_long_modules_without_a_reason():
    long = {name: n for name, p in _modules().items()
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES and name not in LONG_MODULES}
    assert not long, (f"modules over {MAX_LINES} lines: {long}: split them by concept, or name the reason in "
                      "LONG_MODULES")
    stale = sorted(set(LONG_MODULES) - set(_modules()))
    assert not stale, f"LONG_MODULES names modules that do not exist: {stale}"
