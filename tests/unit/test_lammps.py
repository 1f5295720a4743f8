"""LAMMPS / LIGGGHTS dump reader.

Real slices (tests/fixtures/{lammps,liggghts}: step 210000 of the shared chute runs, gzipped as LAMMPS
writes ``*.gz`` dumps, plus the run logs) are checked against the numbers printed by the shared check
scripts (check_lammps.txt, check_liggghts.txt, check_liggghts_virial.txt). Synthetic dumps (labelled so)
test column variants whose answer is known by construction.
"""

from __future__ import annotations

import gzip
import shutil
from pathlib import Path

import numpy as np
import pytest

from demcg.errors import InputError
from demcg.readers import lammps as L
from demcg.snapshot import Snapshot, minimum_image
from shared_data import shared_root

FIX = Path(__file__).parents[1] / "fixtures"
LMP = FIX / "lammps"
LIG = FIX / "liggghts"
COMPS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


def read1(path: Path, **opts: object) -> Snapshot:
    t = L.list_times(path, **opts)
    return next(L.read_series(path, t[-1:], **opts))


def force_balance(s: Snapshot) -> np.ndarray:
    """|sum of contact + wall forces + m g - dumped f| per flowing particle [N]."""
    p, c, w = s.particles, s.contacts, s.walls
    fs = np.zeros((p.n, 3))
    np.add.at(fs, c.i, c.force)
    np.add.at(fs, c.j, -c.force)
    np.add.at(fs, w.i, w.force)
    assert s.gravity is not None
    fs += p.mass[:, None] * s.gravity
    fd = np.column_stack([s.metadata["per_atom"][k] for k in ("fx", "fy", "fz")])
    return np.abs(fs - fd)[~p.fixed]


def per_atom_virial(s: Snapshot) -> np.ndarray:
    """(N, 6) -1/2 sum_c b_a F_b per atom (LAMMPS stress/atom order xx yy zz xy xz yz) [N m]."""
    c = s.contacts
    out = np.zeros((s.particles.n, 6))
    for k, (a, b) in enumerate(COMPS):
        v = -0.5 * c.branch[:, a] * c.force[:, b]
        np.add.at(out[:, k], c.i, v)
        np.add.at(out[:, k], c.j, v)
    return out


def test_lammps_fixture_counts_time_box() -> None:
    s = read1(LMP / "post", fixed_types=[2])
    assert s.format == "lammps"
    assert s.time == pytest.approx(21.0, rel=1e-12)  # step 210000 x dt 1e-4 from log.lammps
    # check_lammps.txt: "step 210000: 5445 pp contacts, 79 wall contacts"
    assert (s.particles.n, s.contacts.n, s.walls.n) == (2770, 5445, 79)
    assert int(s.particles.fixed.sum()) == 70
    assert s.periodic == (True, True, False)
    np.testing.assert_allclose(s.bounds, [[0, 0, -0.002], [0.15, 0.105, 0.8]], rtol=1e-15)
    assert np.all(s.particles.position[:, :2] >= 0)
    assert np.all(s.particles.position[:, 0] < 0.15) and np.all(s.particles.position[:, 1] < 0.105)
    g = 9.81 * np.array([np.sin(np.radians(24)), 0, -np.cos(np.radians(24))])
    np.testing.assert_allclose(s.gravity, g, rtol=1e-12)
    assert s.wall_names == ("bottom",)
    assert np.all(np.diff(s.particles.id) > 0)


def test_lammps_force_balance_and_virial_match_check_lammps() -> None:
    s = read1(LMP / "post", fixed_types=[2])
    e = force_balance(s)
    # check_lammps.txt step 210000: "force balance max err 0.0134 N, median 0.00042 N"
    assert f"{e.max():.3g}" == "0.0134"
    assert f"{np.median(e):.3g}" == "0.00042"
    # "virial from contacts vs c_sp: max err 3.42e-05 (max |c_sp| 0.0108)"
    sp = s.metadata["atom_stress"]["sp"]
    sp6 = np.column_stack([sp[:, a, b] for a, b in COMPS])
    assert f"{np.abs(per_atom_virial(s) - sp6).max():.3g}" == "3.42e-05"
    assert f"{np.abs(sp6).max():.3g}" == "0.0108"
    # the global virial is the sum of the per-atom ones (each contact once, Newton's third law)
    v = s.contact_virial(walls=False)
    np.testing.assert_allclose([v[b, a] for a, b in COMPS], per_atom_virial(s).sum(0), rtol=1e-12, atol=1e-15)
    # wall contacts: force on the particle, point on z = 0, branch (0, 0, r - delta)
    assert np.all(s.walls.point[:, 2] == 0.0)
    np.testing.assert_allclose(s.walls.branch, s.particles.position[s.walls.i] - s.walls.point, atol=1e-15)


def test_liggghts_fixture_counts_force_balance_virial() -> None:
    s = read1(LIG / "post", fixed_types=[2])
    assert s.format == "liggghts"
    # check_liggghts.txt step 210000: "n pp contacts 5514 periodic 429  n pw 79"
    assert (s.particles.n, s.contacts.n, s.walls.n) == (2770, 5514, 79)
    e = force_balance(s)
    # "flow particles: max |sum(contact)+wall+mg - f_dump| = 0.20059801... median 0.00328055..."
    assert e.max() == pytest.approx(0.20059801089999996, rel=1e-6)
    assert np.median(e) == pytest.approx(0.0032805506088170442, rel=1e-6)
    # check_liggghts_virial.txt, 210000: max|diff| xx 3.84e-04 yy 5.01e-04 zz 3.62e-04 xy 7.38e-04 ...
    sa = s.metadata["atom_stress"]["sa"]
    sa6 = np.column_stack([sa[:, a, b] for a, b in COMPS])
    diff = np.abs(per_atom_virial(s) - sa6).max(0)
    assert [f"{x:.2e}" for x in diff] == ["3.84e-04", "5.01e-04", "3.62e-04", "7.38e-04", "6.00e-04", "5.31e-04"]
    assert [f"{x:.2e}" for x in np.abs(sa6).max(0)] == ["8.83e-03", "7.33e-03", "7.61e-03", "2.86e-03",
                                                          "4.45e-03", "3.18e-03"]
    c, p = s.contacts, s.particles
    # branch is minimum image and |b| <= 1.1 d; overlap = r1 + r2 - |b| (the file's delta) to 1e-9
    assert np.linalg.norm(c.branch, axis=1).max() / 0.01 == pytest.approx(1.0978758568835953, rel=1e-6)
    dist = np.linalg.norm(c.branch, axis=1)
    assert np.abs(s.metadata["contact_overlap"] - (p.radius[c.i] + p.radius[c.j] - dist)).max() < 2e-9
    # contact point (file's, moved next to our wrapped x_i) = x_i - r_i/(r_i+r_j) b
    ri, rj = p.radius[c.i], p.radius[c.j]
    expect = p.position[c.i] - (ri / (ri + rj))[:, None] * c.branch
    assert np.abs(c.point - expect).max() < 2e-9
    # wall contacts: point (x_i, y_i, 0) on the z = 0 mesh, branch (0, 0, z_i), force on the particle
    w = s.walls
    np.testing.assert_allclose(w.branch[:, :2], 0.0, atol=1e-12)
    np.testing.assert_allclose(w.branch[:, 2], p.position[w.i, 2], rtol=1e-12)
    assert np.all(w.force[:, 2] > 0) and np.all(w.branch[:, 2] < p.radius[w.i])


def test_plain_equals_gz_and_fallback_without_log(tmp_path: Path) -> None:
    """Without the log the c_ID[k] meaning comes from the documented layouts; dt is then unknown."""
    for name in ("particles_210000.dump", "contacts_pp_210000.dump"):
        with gzip.open(LMP / "post" / (name + ".gz"), "rb") as src, open(tmp_path / name, "wb") as dst:
            shutil.copyfileobj(src, dst)
    ref = read1(LMP / "post")
    s = read1(tmp_path / "particles_210000.dump")
    assert s.time == 210000.0 and s.metadata["time_unit"] == "timestep"
    assert s.contacts.n == ref.contacts.n and s.walls.n == ref.walls.n
    np.testing.assert_array_equal(s.contacts.force, ref.contacts.force)
    np.testing.assert_array_equal(s.particles.position, ref.particles.position)
    # dt= option, and an explicit column mapping gives the same contacts
    cc = {"id1": "c_plid[1]", "id2": "c_plid[2]", "fnx": "c_pl[2]", "fny": "c_pl[3]", "fnz": "c_pl[4]",
          "ftx": "c_pl[5]", "fty": "c_pl[6]", "ftz": "c_pl[7]", "bx": "c_pl[9]", "by": "c_pl[10]", "bz": "c_pl[11]"}
    s2 = read1(tmp_path / "particles_210000.dump", dt=1e-4, contact_columns=cc)
    assert s2.time == pytest.approx(21.0)
    np.testing.assert_array_equal(s2.contacts.force, ref.contacts.force)
    np.testing.assert_array_equal(s2.contacts.branch, ref.contacts.branch)
    s3 = read1(tmp_path / "particles_210000.dump", contacts=False, walls=False)
    assert s3.contacts.n == 0 and s3.walls.n == 0
    s4 = read1(tmp_path / "particles_210000.dump", contacts=str(tmp_path / "contacts_pp_*.dump"))
    assert s4.contacts.n == 5445


# ------------------------------------------------------------------ synthetic dumps (known answers)
def _synthetic(n: int = 6, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "id": rng.permutation(np.arange(1, n + 1)) * 10,
        "type": rng.integers(1, 3, n),
        "x": rng.uniform(0, 1, (n, 3)) * [2.0, 1.0, 3.0] + [-1.0, 0.0, 0.0],
        "img": rng.integers(-3, 4, (n, 3)) * [1, 1, 0],
        "v": rng.normal(size=(n, 3)),
        "om": rng.normal(size=(n, 3)),
        "r": rng.uniform(0.05, 0.1, n),
        "rho": np.full(n, 2500.0),
    }


def _write_dump(path: Path, snaps: list[tuple[int, dict[str, np.ndarray]]], style: str) -> None:
    lo, hi = np.array([-1.0, 0.0, 0.0]), np.array([1.0, 1.0, 3.0])
    out = []
    for step, d in snaps:
        n = len(d["id"])
        cols: dict[str, np.ndarray] = {"id": d["id"], "type": d["type"]}
        if style == "scaled":
            xs = (d["x"] - lo) / (hi - lo)
            cols.update(xs=xs[:, 0], ys=xs[:, 1], zs=xs[:, 2])
        elif style == "unwrapped":
            xu = d["x"] + d["img"] * (hi - lo)
            cols.update(xu=xu[:, 0], yu=xu[:, 1], zu=xu[:, 2])
        else:
            cols.update(x=d["x"][:, 0], y=d["x"][:, 1], z=d["x"][:, 2])
        cols.update(vz=d["v"][:, 2], vx=d["v"][:, 0], vy=d["v"][:, 1])
        if style == "unwrapped":
            m = d["rho"] * 4 / 3 * np.pi * d["r"] ** 3
            am = 0.4 * m[:, None] * d["r"][:, None] ** 2 * d["om"]
            cols.update(angmomx=am[:, 0], angmomy=am[:, 1], angmomz=am[:, 2], diameter=2 * d["r"], density=d["rho"])
        else:
            cols.update(omegax=d["om"][:, 0], omegay=d["om"][:, 1], omegaz=d["om"][:, 2], radius=d["r"],
                        mass=d["rho"] * 4 / 3 * np.pi * d["r"] ** 3)
        out += ["ITEM: TIMESTEP", str(step), "ITEM: NUMBER OF ATOMS", str(n), "ITEM: BOX BOUNDS pp pp ff"]
        out += [f"{float(a)!r} {float(b)!r}" for a, b in zip(lo, hi, strict=True)]
        out.append("ITEM: ATOMS " + " ".join(cols) + " ")
        for k in range(n):
            out.append(" ".join(repr(float(v[k])) if v.dtype.kind == "f" else str(int(v[k])) for v in cols.values()))
    text = "\n".join(out) + "\n"
    if path.suffix == ".gz":
        with gzip.open(path, "wt") as fh:
            fh.write(text)
    else:
        path.write_text(text)


@pytest.mark.parametrize("style", ["wrapped", "scaled", "unwrapped"])
def test_synthetic_column_variants_and_multi_snapshot_file(tmp_path: Path, style: str) -> None:
    """SYNTHETIC: two snapshots in one file; scaled, unwrapped + angmom + diameter/density variants."""
    a, b = _synthetic(seed=1), _synthetic(seed=2)
    f = tmp_path / ("dump.chute.gz" if style == "scaled" else "dump.chute")
    _write_dump(f, [(100, a), (200, b)], style)
    assert L.guess_can_open(f) and L.guess_can_open(tmp_path)
    assert L.list_times(f) == [100.0, 200.0]
    snaps = list(L.read_series(f, [50.0, 100.0], dt=0.5, fixed_types=[2]))
    assert [s.time for s in snaps] == [50.0, 100.0]
    for s, d in zip(snaps, (a, b), strict=True):
        o = np.argsort(d["id"])
        p = s.particles
        np.testing.assert_array_equal(p.id, d["id"][o])
        np.testing.assert_allclose(p.position, d["x"][o], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(p.velocity, d["v"][o], rtol=1e-15)
        np.testing.assert_allclose(p.angular_velocity, d["om"][o], rtol=1e-12)
        np.testing.assert_allclose(p.diameter, 2 * d["r"][o], rtol=1e-15)
        np.testing.assert_allclose(p.density, d["rho"][o], rtol=1e-12)
        np.testing.assert_array_equal(p.fixed, d["type"][o] == 2)


def test_synthetic_item_time_and_glob(tmp_path: Path) -> None:
    """SYNTHETIC: 'ITEM: TIME' (dump_modify time yes) gives the time; a glob selects one series."""
    for k, step in enumerate((10, 20)):
        _write_dump(tmp_path / f"p.{step}.dump", [(step, _synthetic(seed=k))], "wrapped")
        f = tmp_path / f"p.{step}.dump"
        f.write_text(f"ITEM: TIME\n{step * 0.25!r}\n" + f.read_text())
    _write_dump(tmp_path / "q_5.dump", [(5, _synthetic(seed=9))], "wrapped")
    with pytest.raises(InputError, match="several series of particle dumps"):
        L.list_times(tmp_path)
    pattern = tmp_path / "p.*.dump"
    assert L.guess_can_open(pattern)
    assert L.list_times(pattern) == [2.5, 5.0]
    s = next(L.read_series(pattern, [5.0]))
    assert s.metadata["timestep"] == 20 and "time_unit" not in s.metadata


def test_synthetic_columns_mapping(tmp_path: Path) -> None:
    """SYNTHETIC: a dump with non-standard names read through columns=."""
    d = _synthetic(seed=3)
    f = tmp_path / "odd.dump"
    _write_dump(f, [(0, d)], "wrapped")
    f.write_text(f.read_text().replace("radius", "c_rad").replace(" x y z ", " px py pz "))
    with pytest.raises(InputError, match="missing column"):
        read1(f)
    s = read1(f, columns={"radius": "c_rad", "x": "px", "y": "py", "z": "pz"})
    np.testing.assert_allclose(s.particles.diameter, 2 * d["r"][np.argsort(d["id"])])


# ------------------------------------------------------------------ malformed input
def _copy_plain(tmp_path: Path, src: Path, edit: object = None) -> Path:
    dst = tmp_path / src.name.removesuffix(".gz")
    with gzip.open(src, "rt") as fh:
        lines = fh.read().splitlines(keepends=True)
    if callable(edit):
        lines = edit(lines)
    dst.write_text("".join(lines))
    return dst


def test_malformed_dumps_name_file_and_line(tmp_path: Path) -> None:
    post = LMP / "post"
    # truncated snapshot
    p = _copy_plain(tmp_path, post / "particles_210000.dump.gz", lambda ls: ls[:-10])
    with pytest.raises(InputError, match=r"particles_210000\.dump:2770: truncated snapshot") as ei:
        read1(p)
    assert "\n" not in str(ei.value)
    # non-numeric entry in row 5 (file line 14)
    p = _copy_plain(tmp_path, post / "particles_210000.dump.gz",
                    lambda ls: ls[:13] + [ls[13].replace(ls[13].split()[4], "abc", 1)] + ls[14:])
    with pytest.raises(InputError, match=r"particles_210000\.dump:14: non-numeric value 'abc'"):
        read1(p)
    # contact id not in the particle file (row 3 of the contact file = line 12)
    p = _copy_plain(tmp_path, post / "particles_210000.dump.gz")
    _copy_plain(tmp_path, post / "contacts_pp_210000.dump.gz",
                lambda ls: ls[:11] + ["99999" + ls[11][ls[11].index(" "):]] + ls[12:])
    with pytest.raises(InputError, match=r"contacts_pp_210000\.dump:12: atom id1 99999 is not in the particle dump"):
        read1(p)
    # missing column
    p = _copy_plain(tmp_path, post / "particles_210000.dump.gz",
                    lambda ls: [ln.replace(" radius ", " rad ") for ln in ls])
    (tmp_path / "contacts_pp_210000.dump").unlink()
    with pytest.raises(InputError, match=r"particles_210000\.dump:9: missing column\(s\) for the size"):
        read1(p)
    # not a dump at all
    bad = tmp_path / "x.dump"
    bad.write_text("hello\n")
    assert not L.guess_can_open(bad)
    with pytest.raises(InputError, match="not a LAMMPS/LIGGGHTS particle dump"):
        L.list_times(bad)


# ------------------------------------------------------------------ whole shared runs
@pytest.mark.shared
def test_shared_virial_totals_match_check_scripts() -> None:
    root = shared_root()
    if root is None:
        pytest.skip("/work/shared is absent")
    # check_liggghts_virial.txt: sums over atoms and the 5 snapshots, contact file (ours) vs c_sa
    expect_lig = [(-12.7232, -12.7198), (-10.8458, -10.877), (-12.2533, -12.2483), (0.132958, 0.122099),
                  (5.46833, 5.3277), (-0.0261997, -0.0104137)]
    # check_lammps.txt: ratio contact-file virial / c_sp, 5 snapshots
    expect_lmp = [0.9994, 0.9994, 0.9995, 1.0016, 0.999, 0.9944]
    counts_lmp = {202000: (5300, 78), 204000: (5071, 77), 206000: (5323, 80), 208000: (5523, 79),
                  210000: (5445, 79)}
    for prog, key in (("liggghts", "sa"), ("lammps", "sp")):
        post = root / "data" / prog / "chute" / "post"
        tot = np.zeros((2, 6))
        for s in L.read_series(post, L.list_times(post)):
            v = s.contact_virial(walls=False)
            st = s.metadata["atom_stress"][key].sum(0)
            for k, (a, b) in enumerate(COMPS):
                tot[0, k] += v[b, a]
                tot[1, k] += st[a, b]
            if prog == "lammps":
                assert (s.contacts.n, s.walls.n) == counts_lmp[s.metadata["timestep"]]
        if prog == "liggghts":
            assert [(float(f"{x:.6g}"), float(f"{y:.6g}")) for x, y in tot.T] == expect_lig
        else:
            assert [round(x, 4) for x in tot[0] / tot[1]] == expect_lmp


@pytest.mark.shared
def test_shared_single_file_many_snapshots(tmp_path: Path) -> None:
    root = shared_root()
    if root is None:
        pytest.skip("/work/shared is absent")
    post = root / "data" / "lammps" / "chute" / "post"
    cat = tmp_path / "all.dump"
    cat.write_text("".join((post / f"particles_{k}.dump").read_text() for k in (202000, 204000)))
    loc = tmp_path / "pp.dump"
    loc.write_text("".join((post / f"contacts_pp_{k}.dump").read_text() for k in (202000, 204000)))
    snaps = list(L.read_series(cat, L.list_times(cat, dt=1e-4), contacts=loc, dt=1e-4))
    assert [s.contacts.n for s in snaps] == [5300, 5071]
    assert [s.walls.n for s in snaps] == [78, 77]
    b = snaps[1].contacts.branch
    np.testing.assert_allclose(minimum_image(b, snaps[1].period, snaps[1].periodic), b)
