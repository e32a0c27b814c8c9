"""The package's modules import each other one way: no cycles.

Reads every module's source (imports at module level and inside functions
alike: a function-level import hides a cycle, it does not remove it) and
fails on any cycle between cumulo's modules. ``from . import _core`` is an
edge to the extension module, not to the package; ``from . import name``
where ``name`` is not a module is an edge to the package's ``__init__``.
"""
from __future__ import annotations

import ast
from pathlib import Path
from typing import Dict, List, Set

PKG = Path(__file__).resolve().parents[2] / "python" / "cumulo"


def modules() -> Dict[str, Path]:
    out = {}
    for p in PKG.rglob("*.py"):
        parts = ("cumulo",) + p.relative_to(PKG).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def import_graph(mods: Dict[str, Path]) -> Dict[str, Set[str]]:
    """module → the cumulo modules it imports (anywhere in its source)."""
    extensions = {"cumulo._core", "cumulo._imageio"}
    known = set(mods) | extensions
    graph = {m: set() for m in mods}
    for mod, path in mods.items():
        pkg = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets: List[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names if a.name.split(".")[0] == "cumulo"]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                    base = ".".join(base + ([node.module] if node.module else []))
                else:
                    base = node.module or ""
                if base.split(".")[0] != "cumulo":
                    continue
                for a in node.names:
                    sub = f"{base}.{a.name}"
                    targets.append(sub if sub in known else base)
            for t in targets:
                # `import cumulo.x.y` imports cumulo.x too; the deepest known module is the edge
                while t not in known and "." in t:
                    t = t.rsplit(".", 1)[0]
                if t in mods and t != mod:
                    graph[mod].add(t)
    return graph


def find_cycle(graph: Dict[str, Set[str]]):
    """One cycle as a list of modules (first == last), or None."""
    state: Dict[str, int] = {}
    stack: List[str] = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for n in sorted(graph.get(m, ())):
            if state.get(n) == 1:
                return stack[stack.index(n):] + [n]
            if n not in state:
                c = visit(n)
                if c:
                    return c
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state:
            c = visit(m)
            if c:
                return c
    return None


def test_the_checker_sees_cycles():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_the_graph_reads_function_level_and_relative_imports():
    g = import_graph(modules())
    assert "cumulo.jobs" in g["cumulo.farm"]          # module level
    assert "cumulo.farm" in g["cumulo.shot"]          # inside render_shot
    assert "cumulo.render" in g["cumulo.jobs"]        # `from . import render as rn`
    assert "cumulo" not in g["cumulo.render"]         # `from . import _core` is the extension


def test_no_import_cycles():
    cycle = find_cycle(import_graph(modules()))
    assert cycle is None, "import cycle: " + " -> ".join(cycle)
