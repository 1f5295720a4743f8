"""The compiled MercuryCG-identical path equals its reference formulas (engine.uniform.mercury_segments).

* the vectorised 3-D MercuryCG Gauss weight (``mercury_gauss3``) equals the per-cell formula
  (``kf.mercury_gauss_line`` through ``Kernel.line_weight``) at every visited cell, with and without
  MercuryCG's visiting rule, for segments that take it and for ones sent to the scalar loop;
* the erf polynomial it uses is within 1e-14 of libm's erf on its range;
* the compiled periodic-face emulation of ``validation.mercurycg_sums(images=False)`` (Gauss) equals the
  NumPy loop it replaced (kept for the other kernels) on the committed real chute snapshot;
* ``validation.mercurycg_mean_sums`` (one running accumulator of MercuryCG's sums, ``MERCURY_SUMS``) gives
  MercuryCG's columns of the mean of per-snapshot ``mercurycg_sums`` of every sum to 1e-14 (Gauss and Lucy:
  the compiled and the NumPy periodic-face loops both add into the accumulator).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from demcg import validation as C
from demcg.engine import dispatch
from demcg.engine.dispatch import VISIT_KERNEL, VISIT_MERCURYCG
from demcg.engine.uniform import mercury_segments as ms
from demcg.errors import ParameterError
from demcg.kernels import Gaussian, Kernel, Lucy
from demcg.meshes.uniform import UniformGrid
from demcg.readers import mercury as M
from demcg.snapshot import Contacts, Snapshot

FIX = Path(__file__).parents[1] / "fixtures"


def test_erf_poly30_accuracy() -> None:
    cf = ms.mercury_erf_coeffs()
    x = np.linspace(-ms.MERCURY_ERF_XMAX, ms.MERCURY_ERF_XMAX, 40001)
    got = np.array([ms._erf_poly30.py_func(v, cf) for v in x])
    ref = np.array([math.erf(v) for v in x])
    assert np.abs(got - ref).max() < 1e-14
    assert ms._erf_poly30.py_func(7.0, cf) == ms._erf_poly30.py_func(ms.MERCURY_ERF_XMAX, cf)  # clamped


@pytest.mark.parametrize("visit", [VISIT_KERNEL, VISIT_MERCURYCG])
def test_vectorised_mercury_gauss_equals_formula(visit: str) -> None:
    # synthetic: random contacts in a 3-D box, a few of them long (> (5 sqrt 2 - 3) w: the scalar loop)
    rng = np.random.default_rng(11)
    n = 40
    pos = rng.uniform([1, 1, 1], [7, 5, 5], size=(n, 3))
    ci = np.arange(0, n, 2)
    cj = ci + 1
    pos[cj[:16]] = pos[ci[:16]] + rng.normal(scale=0.35, size=(16, 3))  # short: the vectorised path
    f = rng.normal(size=(ci.size, 3))
    snap = Snapshot.from_arrays(pos, 1.0, density=1.0, contact_i=ci, contact_j=cj, contact_force=f,
                                bounds=[[-1, -1, -1], [9, 7, 7]])
    grid = UniformGrid([0, 0, 0], [8, 6, 6], (32, 24, 24))
    k = Gaussian(0.4, mercury_compatible=True)
    e = snap.contacts.branch
    rules = [r for r, _ in dispatch.segment_rules(k._params(), 3, e, 9, visit)]
    assert rules[0].startswith("mercury_gauss3") and len(rules) == 2  # both paths are exercised
    got = grid._deposit(snap, k, visit=visit).contact_stress
    X = grid.centers()
    ref = np.zeros_like(got)
    c = k.support
    for q in range(ci.size):
        a, b = pos[cj[q]], pos[ci[q]]
        w = k.line_weight(X, a, b)
        if visit == VISIT_MERCURYCG:
            lo, hi = np.minimum(a, b), np.maximum(a, b)
            w *= np.all((X > lo - c) & (X <= hi + c), axis=1)
        ref -= np.outer(f[q], b - a)[None] * w[:, None, None]
    scale = np.abs(ref).max()
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-13 * scale)


def test_compiled_periodic_emulation_equals_numpy() -> None:
    # the committed real chute snapshot (tests/fixtures/mercury): ~130 contacts across the periodic faces
    kernel = Gaussian(0.5, cutoff=3.0, mercury_compatible=True)
    path = FIX / "mercury" / "chute.data.gz"
    (snap,) = M.read_series(path, M.list_times(path))
    grid = C.mercurycg_grid("XYZ", [0, 0, -2], [20, 10, 14], (40, 20, 32))
    got = C.mercurycg_sums(snap, grid, kernel).contact_stress
    # the part without the periodic contacts, as mercurycg_sums deposits it, plus the NumPy loop (the
    # reference, which the other kernels use)
    c, fx = snap.contacts, snap.particles.fixed
    per = C.mercurycg._periodic_pairs(snap) & ~fx[c.i] & ~fx[c.j]
    assert per.sum() > 50
    keep = ~per
    flat = dataclasses.replace(snap, periodic=(False, False, False),
                               contacts=Contacts(c.i[keep], c.j[keep], c.force[keep], c.branch[keep], c.point[keep]))
    ref = grid._deposit(flat, kernel, exclude_fixed=True, visit=dispatch.mercurycg_visit(kernel)).contact_stress
    without = ref.copy()
    C.mercurycg._periodic_stress_numpy(snap, grid, kernel, np.flatnonzero(per), ref)
    assert np.abs(ref - without).max() > 1e-2 * np.abs(ref).max()  # the periodic contacts matter
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-13 * np.abs(ref).max())


@pytest.mark.parametrize("kernel", [Gaussian(0.5, cutoff=3.0, mercury_compatible=True), Lucy(1.5)],
                         ids=["gauss", "lucy"])
def test_running_mean_of_mercurycg_sums_equals_mean_of_snapshots(kernel: Kernel) -> None:
    # the committed real chute snapshot and a copy with other velocities and forces (a second, different
    # snapshot: every sum and the periodic contacts' stress change)
    path = FIX / "mercury" / "chute.data.gz"
    (snap,) = M.read_series(path, M.list_times(path))
    p, c = snap.particles, snap.contacts
    other = dataclasses.replace(
        snap, time=snap.time + 1.0,
        particles=dataclasses.replace(p, velocity=p.velocity[::-1].copy() * 1.5),
        contacts=dataclasses.replace(c, force=c.force * np.array([0.5, 2.0, 1.25])))
    grid = C.mercurycg_grid("XYZ", [0, 0, -2], [20, 10, 14], (40, 20, 32))
    ref = C.mean_sums(C.mercurycg_sums(s, grid, kernel, sums=None) for s in (snap, other))  # every sum
    got = C.mercurycg_mean_sums([snap, other], grid, kernel)  # one running accumulator of MercuryCG's sums
    assert got.present == C.MERCURY_SUMS
    assert not got.present & {"fabric", "contact_number"}
    cref, cgot = C.mercurycg_columns(ref), C.mercurycg_columns(got)
    for name in cref:
        scale = np.abs(cref[name]).max()
        assert scale > 0, name
        np.testing.assert_allclose(cgot[name], cref[name], rtol=0, atol=1e-14 * scale, err_msg=name)
    one = C.mercurycg_columns(C.mercurycg_sums(snap, grid, kernel))
    assert np.abs(one["ContactStress"] - cgot["ContactStress"]).max() > 1e-3 * np.abs(one["ContactStress"]).max()
    with pytest.raises(ParameterError, match="other sums"):
        C.mercurycg_sums(snap, grid, kernel, sums={"mass"}, out=grid.accumulator(C.MERCURY_SUMS))
