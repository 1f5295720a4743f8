"""MercuryDPM reader (.data, .fstat, .restart).

Real slice (tests/fixtures/mercury, gzipped): the first block (t = 32.5065) of the shared chute run's
chute.data and chute.fstat, its chute.restart with the Interactions section emptied ("Interactions 0"),
and the matching t = 32.5065 block of MercuryCG's chute.Z.Gauss_w0.5.stat. Counts are those of the
shared snapshot_summary.txt; the depth integrals of MercuryCG's Z profile are reproduced from our contacts.
"""

from __future__ import annotations

import gzip
import shutil
from pathlib import Path

import numpy as np
import pytest

from demcg.errors import InputError
from demcg.readers import mercury as M
from demcg.snapshot import Snapshot, minimum_image
from shared_data import shared_root

FIX = Path(__file__).parents[1] / "fixtures" / "mercury"
DATA = FIX / "chute.data.gz"


def read_all(path: Path, **opts: object) -> list[Snapshot]:
    return list(M.read_series(path, M.list_times(path, **opts), **opts))


def counts(s: Snapshot) -> tuple[int, ...]:
    """(N_part, N_fixed, N_fstat_lines, N_contacts, N_base_contacts, N_periodic_contacts, N_wall_lines)."""
    p, c = s.particles, s.contacts
    raw = np.linalg.norm(p.position[c.i] - p.position[c.j], axis=1)
    periodic = int(np.sum(raw > 2 * p.radius.max()))
    base = int(np.sum(p.fixed[c.i] | p.fixed[c.j]))
    return (p.n, int(p.fixed.sum()), s.metadata["fstat_lines"], c.n, base, periodic, s.walls.n)


def test_fixture_counts_match_snapshot_summary() -> None:
    assert M.guess_can_open(DATA) and M.guess_can_open(FIX) and M.guess_can_open(FIX / "chute.fstat.gz")
    (s,) = read_all(DATA)
    assert s.time == 32.5065 and s.format == "mercury"
    # snapshot_summary.txt, first row: 2296 296 3217 1679 141 129 0
    assert counts(s) == (2296, 296, 3217, 1679, 141, 129, 0)
    assert s.periodic == (True, True, False)
    np.testing.assert_allclose(s.bounds, [[0, 0, 0], [20, 10, 21.84138]])
    np.testing.assert_allclose(s.gravity, [np.sin(np.radians(24)), 0, -np.cos(np.radians(24))], rtol=1e-12)
    np.testing.assert_allclose(s.particles.mass, 1.0, rtol=1e-13)  # density 6/pi, d = 1
    # fixed (invMass 0 in the restart) == species 1 (column 14) in this set
    np.testing.assert_array_equal(s.particles.fixed, s.metadata["species"] == 1)


def test_contact_conventions_against_raw_lines() -> None:
    (s,) = read_all(DATA)
    p, c = s.particles, s.contacts
    # only pairs with j >= i or a fixed j were kept; i is never fixed
    assert not p.fixed[c.i].any()
    assert np.all((c.j >= c.i) | p.fixed[c.j])
    # branch (a_i + a_j - delta) n equals the minimum image x_i - x_j (periodic contacts included)
    mi = minimum_image(p.position[c.i] - p.position[c.j], s.period, s.periodic)
    assert np.abs(mi - c.branch).max() < 1e-8
    # force is repulsive along b for most contacts (force on i)
    assert np.mean(np.sum(c.force * c.branch, axis=1) > 0) > 0.95
    # the recomputed contact point (next to x_i) equals the written one (10 significant digits in the
    # file) up to a period: for periodic pairs MercuryDPM may write it next to the other image
    with gzip.open(FIX / "chute.fstat.gz", "rt") as fh:
        raw = np.loadtxt(fh, comments="#")
    key = {(int(a), int(b)): k for k, (a, b) in enumerate(raw[:, 1:3])}
    rows = np.array([key[(int(a), int(b))] for a, b in zip(c.i, c.j, strict=True)])
    dc = raw[rows, 3:6] - c.point
    assert np.abs(minimum_image(dc, s.period, s.periodic)).max() < 1e-7
    assert np.sum(np.abs(dc).max(1) > 1) > 0  # some are indeed written next to the other image
    # Newton's third law: the mirrored line (j, i) carries the opposite force
    pair = ~p.fixed[c.j]
    mirror = np.array([key[(int(b), int(a))] for a, b in zip(c.i[pair], c.j[pair], strict=True)])
    fm = raw[mirror, 8:9] * raw[mirror, 10:13] + raw[mirror, 9:10] * raw[mirror, 13:16]
    np.testing.assert_allclose(fm, -c.force[pair], atol=1e-8 * np.abs(c.force).max())


def test_depth_integrals_reproduce_mercurycg_z_profile() -> None:
    """Integrals over z of MercuryCG's Z/Gauss profile (t = 32.5065) equal our totals to print precision.

    MercuryCG (compression-positive): ContactStress = sum F (x) b psi, with b = x_i - c for contacts with a
    fixed particle; InteractionForce = sum of the base forces on the flow; Density = flowing mass.
    """
    (s,) = read_all(DATA)
    p, c = s.particles, s.contacts
    st = np.loadtxt(FIX / "chute.Z.Gauss_w0.5.first.stat", skiprows=2)
    assert np.all(st[:, 0] == s.time) and st.shape[0] == 160
    area_dz = 20 * 10 * 0.1
    fixj = p.fixed[c.j]
    b = np.where(fixj[:, None], p.position[c.i] - c.point, c.branch)
    ours = np.einsum("ca,cb->ab", c.force, b).ravel()
    theirs = st[:, 13:22].sum(0) * area_dz
    np.testing.assert_allclose(theirs, ours, atol=2e-5 * np.abs(ours).max())
    # tension-positive virial of the flowing-pair part is minus the compression-positive one
    flow = ~fixj
    assert np.allclose(-np.einsum("ca,cb->ab", c.force[flow], c.branch[flow]).ravel(),
                       -np.einsum("ca,cb->ab", c.force[flow], b[flow]).ravel())
    np.testing.assert_allclose(st[:, 22:25].sum(0) * area_dz, c.force[fixj].sum(0), atol=1e-2)
    assert st[:, 3].sum() * area_dz == pytest.approx(p.mass[~p.fixed].sum(), rel=1e-5)


def test_synthetic_wall_line_and_2d_blocks(tmp_path: Path) -> None:
    """SYNTHETIC: a wall line (j = -1) has the flipped sign; no restart -> density= needed."""
    (tmp_path / "w.data").write_text(
        "2 1.5 0 0 0 4 4 4\n"
        "1 1 0.45 0 0 0 0.5 0 0 0 0 0 0 0\n"
        "2 1 0.5 0 0 0 0.5 0 0 0 0 0 0 0\n")
    # particle 0 touches the wall z = 0 (overlap 0.05); written n = (0,0,-1), so force on 0 = +2 z
    (tmp_path / "w.fstat").write_text(
        "# 1.5 1\n# 0 0 0 4 4 4\n# 0.5 0.5 0 0 0 0\n"
        "1.5 0 -1 1 1 0.0 0.05 0 2 0 0 0 -1 1 0 0\n")
    with pytest.raises(InputError, match="pass density="):
        read_all(tmp_path / "w.data")
    (s,) = read_all(tmp_path / "w", density=6 / np.pi)
    assert s.contacts.n == 0 and s.walls.n == 1
    np.testing.assert_allclose(s.walls.force[0], [0, 0, 2.0])
    # contact point x_i - (a - delta/2) n_true, n_true = +z: the middle of the overlap region [-0.05, 0]
    np.testing.assert_allclose(s.walls.point[0], [1, 1, -0.025])
    np.testing.assert_allclose(s.walls.branch[0], [0, 0, 0.475])
    assert s.walls.wall[0] == 0 and s.periodic == (False, False, False)
    assert "notes" in s.metadata


def test_malformed_files_name_file_and_line(tmp_path: Path) -> None:
    for name in ("chute.data", "chute.fstat", "chute.restart"):
        with gzip.open(FIX / (name + ".gz"), "rb") as src, open(tmp_path / name, "wb") as dst:
            shutil.copyfileobj(src, dst)
    base = tmp_path / "chute"
    (s,) = read_all(base)  # plain files read like the gzipped ones
    assert s.contacts.n == 1679
    data = (tmp_path / "chute.data").read_text().splitlines(keepends=True)
    fstat = (tmp_path / "chute.fstat").read_text().splitlines(keepends=True)
    (tmp_path / "chute.data").write_text("".join(data[:-5]))
    with pytest.raises(InputError, match=r"chute\.data:2293: truncated block"):
        read_all(base)
    bad = data[:3] + [data[3].replace(data[3].split()[2], "x1", 1)] + data[4:]
    (tmp_path / "chute.data").write_text("".join(bad))
    with pytest.raises(InputError, match=r"chute\.data:4: non-numeric value 'x1'"):
        read_all(base)
    (tmp_path / "chute.data").write_text("".join(data))
    bad = fstat[:3] + [fstat[3].replace(" 349 771 ", " 349 5000 ", 1)] + fstat[4:]
    (tmp_path / "chute.fstat").write_text("".join(bad))
    with pytest.raises(InputError, match=r"chute\.fstat:4: contact names particle 349 / 5000") as ei:
        read_all(base)
    assert "\n" not in str(ei.value)
    (tmp_path / "chute.fstat").write_text("".join(fstat[:6] + [fstat[6][:40] + "\n"] + fstat[7:]))
    with pytest.raises(InputError, match=r"chute\.fstat:7: contact line has 5 values, expected 16"):
        read_all(base)


@pytest.mark.shared
def test_shared_all_snapshots_match_snapshot_summary() -> None:
    root = shared_root()
    if root is None:
        pytest.skip("/work/shared is absent")
    d = root / "data" / "mercury" / "chute"
    summary = np.loadtxt(d / "snapshot_summary.txt", skiprows=1)
    snaps = read_all(d / "chute.data")
    assert [s.time for s in snaps] == list(summary[:, 0])
    for s, row in zip(snaps, summary, strict=True):
        assert counts(s) == tuple(int(x) for x in row[2:])
    # O-average, time-averaged ContactStress and InteractionForce of chute.O.TA.stat (volume 3200)
    o = np.loadtxt(d / "chute.O.TA.stat", skiprows=2)
    cs = np.zeros(9)
    fi = np.zeros(3)
    for s in snaps:
        p, c = s.particles, s.contacts
        fixj = p.fixed[c.j]
        b = np.where(fixj[:, None], p.position[c.i] - c.point, c.branch)
        cs += np.einsum("ca,cb->ab", c.force, b).ravel() / 3200 / len(snaps)
        fi += c.force[fixj].sum(0) / 3200 / len(snaps)
    np.testing.assert_allclose(cs, o[12:21], rtol=2e-5, atol=1e-6)
    np.testing.assert_allclose(fi, o[21:24], rtol=2e-5, atol=1e-6)
