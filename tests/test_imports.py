"""Layers import downward only: no import cycle between the modules of ``geods_cli``, nor between
its top-level packages and modules (``geods_cli.tables``, ``geods_cli.cli``, ...).

Every ``import`` / ``from ... import`` in the source counts, wherever it stands (inside a function,
under ``TYPE_CHECKING``, in a ``try``): the graph is read with :mod:`ast`, nothing is imported.
Relative imports are resolved against the importing module's package; ``from pkg import name``
is an edge to the submodule ``pkg.name`` when there is one, else to ``pkg``.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "geods_cli"
PACKAGE = ROOT.name


def _modules() -> dict[str, Path]:
    """Dotted module name → file, for every ``.py`` under ``geods_cli`` (``pkg/__init__.py`` is ``pkg``)."""
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        parts = (PACKAGE, *path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _owner(name: str, modules: dict[str, Path]) -> str | None:
    """The longest known module that ``name`` is or lies in (``a.b.attr`` → ``a.b``)."""
    while name not in modules and "." in name:
        name = name.rsplit(".", 1)[0]
    return name if name in modules else None


def module_graph() -> dict[str, set[str]]:
    """Module → the ``geods_cli`` modules it imports (self-imports dropped)."""
    modules = _modules()
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        targets: list[str] = []
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.Import):
                targets += [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    source = ".".join(base + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                for a in node.names:
                    sub = f"{source}.{a.name}"
                    targets.append(sub if sub in modules else source)
        for t in targets:
            if t == PACKAGE or t.startswith(PACKAGE + "."):
                owner = _owner(t, modules)
                if owner is not None and owner != name:
                    graph[name].add(owner)
    return graph


def package_graph(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """The module graph folded onto the top level: ``geods_cli.tables.jobs`` → ``tables``
    (``geods_cli`` itself, its ``__init__``, stays ``geods_cli``)."""

    def top(m: str) -> str:
        parts = m.split(".")
        return parts[1] if len(parts) > 1 else parts[0]

    out: dict[str, set[str]] = defaultdict(set)
    for a, targets in graph.items():
        out[top(a)]
        for b in targets:
            if top(a) != top(b):
                out[top(a)].add(top(b))
    return dict(out)


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle ``[a, b, ..., a]`` of ``graph``, or None (iterative depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    for start in sorted(graph):
        if start in state:
            continue
        path, stack = [start], [iter(sorted(graph[start]))]
        state[start] = 1
        while stack:
            nxt = next(stack[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                stack.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            elif nxt not in state:
                state[nxt] = 1
                path.append(nxt)
                stack.append(iter(sorted(graph.get(nxt, ()))))
    return None


def test_the_graph_sees_imports_inside_functions_and_relative_ones():
    graph = module_graph()
    assert "geods_cli.runs" in graph["geods_cli"]  # geods_cli.load imports it inside the function
    assert graph["geods_cli.data"] >= {"geods_cli.data.preprocess", "geods_cli.errors"}


def test_no_import_cycle_between_modules():
    cycle = find_cycle(module_graph())
    assert cycle is None, "import cycle between modules: " + " -> ".join(cycle)


def test_no_import_cycle_between_top_level_packages():
    cycle = find_cycle(package_graph(module_graph()))
    assert cycle is None, "import cycle between geods_cli's packages: " + " -> ".join(cycle)


def test_find_cycle_reports_one():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None
