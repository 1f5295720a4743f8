"""No function of demcg is longer than 100 lines (house rule: split a long function into named steps that each
do one thing). Hot numba loops are exempt; every module and package is checked."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[2] / "src" / "demcg"
LIMIT = 100
#: every module and package of demcg (a new one is checked without being listed)
CHECKED = sorted(p.name for p in PKG.iterdir() if (p.suffix == ".py" or (p / "__init__.py").exists()))


def _is_numba(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    return any("jit" in ast.unparse(d) or "vectorize" in ast.unparse(d) for d in fn.decorator_list)


def long_functions(path: Path, limit: int = LIMIT) -> list[str]:
    """``file:line name (n lines)`` of every function of ``path`` longer than ``limit`` lines (numba exempt)."""
    out = []
    for f in sorted(path.rglob("*.py")) if path.is_dir() else [path]:
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and not _is_numba(node):
                n = (node.end_lineno or node.lineno) - node.lineno + 1
                if n > limit:
                    where = f.relative_to(PKG) if f.is_relative_to(PKG) else f.name
                    out.append(f"{where}:{node.lineno} {node.name} ({n} lines)")
    return out


@pytest.mark.parametrize("rel", CHECKED)
def test_no_function_longer_than_the_limit(rel: str) -> None:
    assert (PKG / rel).exists(), rel
    assert not long_functions(PKG / rel), long_functions(PKG / rel)


def test_the_checker_finds_a_long_function(tmp_path: Path) -> None:
    body = "\n".join(f"    x{k} = {k}" for k in range(LIMIT))
    (tmp_path / "m.py").write_text(f"def long():\n{body}\n\n\n@numba.njit\ndef hot():\n{body}\n\n\ndef short():\n    pass\n")
    found = long_functions(tmp_path / "m.py")
    assert len(found) == 1 and "long (101 lines)" in found[0]
