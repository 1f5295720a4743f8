"""The package's import graph has no circles: no module imports one that imports it back.

Every ``import``/``from ... import`` of ``src/demcg`` counts, at module level and inside functions (a lazy
import is still a dependency), except those under ``if TYPE_CHECKING:`` (annotations only). ``from pkg
import name`` is an edge to ``pkg.name`` when that is a module, else to ``pkg``; importing a package runs its
``__init__``, so the edges of ``pkg/__init__.py`` are followed too.
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[2] / "src"
PKG = SRC / "demcg"


def _modules() -> dict[str, Path]:
    out = {}
    for path in PKG.rglob("*.py"):
        rel = path.relative_to(SRC).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST) -> list[tuple[str | None, int, list[str]]]:
    """(module, level, names) of every import outside ``if TYPE_CHECKING:`` blocks."""
    found: list[tuple[str | None, int, list[str]]] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            found.extend((a.name, 0, []) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            found.append((node.module, node.level, [a.name for a in node.names]))
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return found


def import_graph() -> dict[str, set[str]]:
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for name, path in mods.items():
        is_pkg = path.name == "__init__.py"
        base = name.split(".") if is_pkg else name.split(".")[:-1]
        for module, level, names in _imports(ast.parse(path.read_text(encoding="utf-8"))):
            if level:
                anchor = base[: len(base) - (level - 1)]
                target = ".".join(anchor + ([module] if module else []))
            else:
                target = module or ""
            if not (target == "demcg" or target.startswith("demcg.")):
                continue
            subs = [f"{target}.{n}" for n in names if f"{target}.{n}" in mods]
            if subs:
                graph[name].update(subs)
            if len(subs) < len(names) or not names:
                if target in mods:
                    graph[name].add(target)
        graph[name].discard(name)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def strong(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strong(w)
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

    import sys

    sys.setrecursionlimit(10000)
    for v in sorted(graph):
        if v not in index:
            strong(v)
    return out


def test_the_checker_finds_a_circle() -> None:
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(g) == [["a", "b", "c"]]
    tree = ast.parse("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import demcg.x\n"
                     "def f():\n    from . import y\n")
    assert _imports(tree) == [("typing", 0, ["TYPE_CHECKING"]), (None, 1, ["y"])]


def test_no_import_circles() -> None:
    found = cycles(import_graph())
    assert not found, "import circles:\n" + "\n".join(" <-> ".join(c) for c in found)


def test_field_vocabulary_is_a_leaf() -> None:
    g = import_graph()
    assert g["demcg.fields.vocab"] <= {"demcg.errors"}, g["demcg.fields.vocab"]
    for writer in ("demcg.writers.csv", "demcg.writers.vtk", "demcg.writers.netcdf", "demcg.writers.openfoam"):
        assert "demcg.fields" not in g[writer] and "demcg.fields.core" not in g[writer], (writer, g[writer])


def _external_imports(path: Path) -> set[str]:
    """Top-level names of the non-demcg modules ``path`` imports (lazy imports included)."""
    out = set()
    for module, level, _names in _imports(ast.parse(path.read_text(encoding="utf-8"))):
        if not level and module:
            out.add(module)
    return out


def test_the_series_loop_sits_below_analysis_and_front_ends() -> None:
    """demcg.series (the one loop over snapshots) imports no analysis, API or front end, and nothing below it
    (fields, meshes, engine, readers) imports it; rich.progress (the progress bar) is imported by the runner only."""
    g = import_graph()
    above = ("demcg.analysis", "demcg.api", "demcg.cli", "demcg.plots", "demcg.demo", "demcg.validation")
    for mod, deps in g.items():
        if mod == "demcg.series" or mod.startswith("demcg.series."):
            assert not {d for d in deps if d.startswith(above)}, (mod, deps)
        if mod.startswith(("demcg.fields", "demcg.meshes", "demcg.engine", "demcg.readers", "demcg.writers")):
            assert not {d for d in deps if d.startswith("demcg.series")}, (mod, deps)
    bars = sorted(name for name, path in _modules().items() if "rich.progress" in _external_imports(path))
    assert bars == ["demcg.series.runner"], bars
