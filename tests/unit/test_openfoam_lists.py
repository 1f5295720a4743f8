"""The ASCII list parser (synthetic inputs written in the OpenFOAM grammar; labelled synthetic)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from demcg.errors import InputError
from demcg.readers.openfoam.lists import read_field_field, read_list

HDR = "FoamFile\n{{\n    version 2.0;\n    format {fmt};\n    class {cls};\n    object x;\n}}\n// * * //\n\n"


def _write(tmp_path: Path, body: str, cls: str = "vectorField", fmt: str = "ascii") -> Path:
    p = tmp_path / "f"
    p.write_text("/* banner */\n" + HDR.format(fmt=fmt, cls=cls) + body + "\n\n// ***** //\n")
    return p


def test_flat_lists(tmp_path: Path) -> None:
    """Synthetic: vectors with -0 and exponents, uniform lists, cloud position lines."""
    a = read_list(_write(tmp_path, "3\n(\n(1 -0 2.5e-3)\n(4 5 6)\n(-1e-300 0 1)\n)"), 3)
    assert a.shape == (3, 3) and a[0, 2] == 2.5e-3 and a[2, 0] == -1e-300
    u = read_list(_write(tmp_path, "4{(0 1 2)}"), 3)
    assert u.shape == (4, 3) and np.all(u[:, 2] == 2)
    s = read_list(_write(tmp_path, "624{2500}", "scalarField"), 1)
    assert s.shape == (624, 1) and np.all(s == 2500)
    p = read_list(_write(tmp_path, "2\n(\n(0.1 0.2 0.3) 7\n(0.4 0.5 0.6) 11\n)", "Cloud<x>"), 4)
    assert p[:, 3].tolist() == [7, 11]
    e = read_list(_write(tmp_path, "0\n(\n)"), 3)
    assert e.shape == (0, 3)
    # correct rounding: bit-identical to Python's float()
    v = "0.00262207576066465"
    assert read_list(_write(tmp_path, f"1\n(\n{v}\n)", "scalarField"), 1)[0, 0] == float(v)


def test_field_fields(tmp_path: Path) -> None:
    """Synthetic: k(...), k{v}, 0(), and a long sub-list on several lines."""
    body = "5\n(\n0()\n3(17 3 18)\n2{0}\n12\n(\n" + "\n".join(str(k) for k in range(12)) + "\n)\n1(5)\n)"
    c, v = read_field_field(_write(tmp_path, body, "labelFieldField"), 1)
    assert c.tolist() == [0, 3, 2, 12, 1]
    assert v[:, 0].tolist() == [17, 3, 18, 0, 0, *range(12), 5]
    body = "3\n(\n1((-0 -0.00262 0))\n0()\n2{(1 2 3)}\n)"
    c, v = read_field_field(_write(tmp_path, body, "vectorFieldField"), 3)
    assert c.tolist() == [1, 0, 2] and v.shape == (3, 3) and v[0, 1] == -0.00262 and v[2].tolist() == [1, 2, 3]


def test_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="binary"):
        read_list(_write(tmp_path, "1\n(\n(1 2 3)\n)", fmt="binary"), 3)
    with pytest.raises(InputError, match="announces 3 entries"):
        read_list(_write(tmp_path, "3\n(\n(1 2 3)\n(4 5 6)\n)"), 3)
    with pytest.raises(InputError, match="not closed|malformed|announces"):
        read_list(_write(tmp_path, "2\n(\n(1 2 3)\n(4 5 x)\n)"), 3)
    with pytest.raises(InputError, match=r"f:14: entry 1: the sub-list announces 2 numbers but holds 1"):
        read_field_field(_write(tmp_path, "2\n(\n1(3)\n2(4)\n)", "labelFieldField"), 1)
    with pytest.raises(InputError, match="missing"):
        read_list(tmp_path / "nope", 3)
    with pytest.raises(InputError, match="FoamFile"):
        (tmp_path / "g").write_text("hello\n")
        read_list(tmp_path / "g", 1)
