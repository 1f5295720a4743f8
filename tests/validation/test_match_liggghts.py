"""demcg's contact stress from LIGGGHTS's contact dumps vs LIGGGHTS's own per-atom stress (c_sa).

LIGGGHTS 3.8.0 (shared/data/liggghts/chute) writes ``compute stress/atom pair`` (c_sa, forces actually
integrated) in the particle dumps, while ``compute pair/gran/local`` re-evaluates the contact forces at
output time. The contact-file virial therefore differs from c_sa by the amount documented in
shared/data/liggghts/chute/check_liggghts_virial.txt (5 snapshots, whole box): xx 1.0003, yy 0.9971,
zz 1.0004, xz 1.0264 (xy, yz are near zero and not meaningful as ratios). demcg reproduces exactly these
ratios (the check passes through the engine: whole-box average and 5 mm slabs, ``contacts="particles"``),
i.e. the agreement is within the known 0.3 % (diagonal) and 2.6 % (shear).

Always run: the committed step-210000 snapshot (tests/fixtures/liggghts).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from demcg import validation as C
from demcg.kernels import Heaviside
from demcg.readers import lammps as L
from demcg.snapshot import Snapshot
from shared_data import shared_root

FIX = Path(__file__).parents[1] / "fixtures" / "liggghts"
DIAG = ("xx", "yy", "zz")


SHARED = shared_root()
CHUTE = SHARED / "data" / "liggghts" / "chute" if SHARED else None
needs_shared = pytest.mark.skipif(CHUTE is None or not (CHUTE / "post").is_dir(),
                                  reason="needs /work/shared/data/liggghts/chute")


def c_sa(snap: Snapshot) -> np.ndarray:
    """(N, 6) LIGGGHTS's per-atom stress x volume, order xx yy zz xy xz yz [Pa m^3]."""
    t = snap.metadata["atom_stress"]["sa"]
    return np.stack([t[:, a, b] for _, (a, b) in C.LAMMPS_SYM], axis=1)


def box_ratios(snaps: list[Snapshot]) -> dict[str, float]:
    """sum over snapshots of demcg's whole-box contact virial / sum of c_sa, per component."""
    ours = np.zeros(6)
    ref = np.zeros(6)
    for s in snaps:
        grid = C.mercurycg_grid("O", s.lower, s.upper)  # one cell: the whole box
        vol = float(np.prod(s.period))
        col = C.lammps_chunk_columns(grid.deposit(s, Heaviside(), contacts="particles"))
        ours += np.array([col["v_c" + n][0] for n, _ in C.LAMMPS_SYM]) * vol
        ref += c_sa(s).sum(axis=0)
    return {n: float(ours[q] / ref[q]) for q, (n, _) in enumerate(C.LAMMPS_SYM)}


def slab_deviation(snaps: list[Snapshot]) -> dict[str, float]:
    """max over 5 mm slabs of |demcg - binned c_sa| / max |binned c_sa| (all components), per component."""
    grid = C.lammps_slab_grid(snaps[0], 0.005, 60)
    ours = C.lammps_chunk_columns(C.mean_sums(grid.deposit(s, Heaviside(), contacts="particles")
                                              for s in snaps))
    ref = np.mean([C.bin_per_atom(grid, s, c_sa(s)) for s in snaps], axis=0)
    scale = np.abs(ref).max()
    return {n: float(np.abs(ours["v_c" + n] - ref[:, q]).max() / scale)
            for q, (n, _) in enumerate(C.LAMMPS_SYM)}


def test_fixture_snapshot_vs_lammps_stress_atom() -> None:
    path = FIX / "post" / "particles_210000.dump.gz"
    snap = next(L.read_series(path, L.list_times(path)))
    assert snap.format == "liggghts" and snap.contacts.n == 5514
    r = box_ratios([snap])
    # measured for this snapshot: xx 1.0005, yy 0.9962, zz 1.0011, xz 1.027
    for n in DIAG:
        assert abs(r[n] - 1.0) < 5e-3, (n, r[n])
    assert 1.01 < r["xz"] < 1.04
    dev = slab_deviation([snap])
    assert max(dev[n] for n in DIAG) < 1e-2 and dev["xz"] < 3e-2, dev


@needs_shared
@pytest.mark.shared
def test_shared_five_snapshots_vs_check_liggghts_virial() -> None:
    assert CHUTE is not None
    path = CHUTE / "post" / "particles_*.dump"
    snaps = list(L.read_series(path, L.list_times(path)))
    assert len(snaps) == 5
    r = box_ratios(snaps)
    # the figures of check_liggghts_virial.txt, computed there with numpy from the same files
    expected = {"xx": 1.0003, "yy": 0.9971, "zz": 1.0004, "xz": 1.0264}
    for n, v in expected.items():
        assert r[n] == pytest.approx(v, abs=6e-5), (n, r[n])
    for n in DIAG:
        assert abs(r[n] - 1.0) < 3.5e-3
    # per 5 mm slab (5-snapshot average): measured 0.31 / 0.41 / 0.26 % (xx yy zz) and 1.2 % (xz) of the
    # largest per-atom stress
    dev = slab_deviation(snaps)
    assert max(dev[n] for n in DIAG) < 5e-3 and dev["xz"] < 1.5e-2, dev
