"""The 6-channel symmetric tensors mirror into (C, 3, 3) the same way in NumPy and compiled (above
``COMPILE_ABOVE`` cells), from strided accumulator columns as the meshes hold them (random numbers)."""

from __future__ import annotations

import numpy as np
import pytest

from demcg.engine import symmetric


@pytest.mark.parametrize("n", [7, symmetric.COMPILE_ABOVE + 3])
def test_mirror_is_the_symmetric_tensor_of_its_upper_triangle(n: int) -> None:
    acc = np.random.default_rng(n).random((n, 20))
    v = acc[:, 8:14]  # a strided view, as an accumulator's group columns are
    t = symmetric.mirror(v)
    assert t.shape == (n, 3, 3)
    np.testing.assert_array_equal(t, np.swapaxes(t, 1, 2))
    iu = np.triu_indices(3)
    np.testing.assert_array_equal(t[:, iu[0], iu[1]], v)  # xx, xy, xz, yy, yz, zz


@pytest.mark.parametrize("n", [7, symmetric.COMPILE_ABOVE + 3])
def test_two_tensors_mirrored_together_are_each_mirrored_alone(n: int) -> None:
    """``mirror_all`` of an accumulator's two 6-channel tensors (one pass over the cells when compiled) gives
    each one's :func:`mirror` bit for bit; a third tensor of other strides is mirrored on its own."""
    rng = np.random.default_rng(n + 1)
    acc = rng.random((n, 20))
    other = rng.random((n, 9))[:, 2:8]
    mf, fab, third = symmetric.mirror_all(acc[:, 7:13], acc[:, 14:20], other)
    for got, v in ((mf, acc[:, 7:13]), (fab, acc[:, 14:20]), (third, other)):
        assert got.shape == (n, 3, 3)
        assert got.tobytes() == symmetric.mirror(v).tobytes()
