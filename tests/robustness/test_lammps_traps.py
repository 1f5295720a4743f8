"""LAMMPS/LIGGGHTS runs as users make them: the force balance of every snapshot, LAMMPS's zeroed JKR rows,
walls whose forces are in no file, gravity of every ``fix gravity`` style, paths given as '.'.

Fixtures (real runs of LAMMPS's own examples with Debian's lammps, 29 Sep 2021; see their README.md):
``tests/fixtures/lammps_jkr`` (examples/granular/in.pour.flatwall, 400 particles, pair_style granular with
jkr) and ``tests/fixtures/lammps_pour`` (examples/pour/in.pour, gran/hooke/history, fix wall/gran ...
contacts, fix gravity spherical).
"""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

import demcg
from demcg.readers.lammps.balance import missing_walls
from demcg.readers.script import parse_script

FIX = Path(__file__).parents[1] / "fixtures"
JKR = FIX / "lammps_jkr"
POUR = FIX / "lammps_pour"


def _virial(s: demcg.Snapshot) -> np.ndarray:
    """The contact-file virial -sum b (x) f [energy] in LAMMPS's component order (xx yy zz xy xz yz)."""
    w = -np.einsum("ca,cb->ab", s.contacts.branch, s.contacts.force)
    return np.array([w[0, 0], w[1, 1], w[2, 2], w[0, 1], w[0, 2], w[1, 2]])


def _atom_virial(s: demcg.Snapshot) -> np.ndarray:
    t = s.metadata["atom_stress"]["sa"].sum(axis=0)
    return np.array([t[0, 0], t[1, 1], t[2, 2], t[0, 1], t[0, 2], t[1, 2]])


def test_jkr_rows_zeroed_by_pair_local_are_found_flagged_and_warned() -> None:
    """REAL (in.pour.flatwall): 34 touching JKR rows with zero force are flagged, their branch vectors rebuilt
    from the positions, the balance fails, and one warning names the cause and the missing wall forces."""
    with pytest.warns(UserWarning, match=r"part_3000\.dump\.gz: dumped particle forces differ from the contacts "
                                         r"read .*34 pair rows of touching pairs carry zero force .*jkr.*"
                                         r"fix 3: wall/gran without the 'contacts' keyword") as rec:
        s = demcg.read(JKR, 3.0)
    assert len([r for r in rec if "dumped particle forces" in str(r.message)]) == 1
    md = s.metadata
    assert md["contact_zero_force"] == 34 and md["force_balance"] == "off"
    assert md["force_balance_error"] > 0.5 and md["force_balance_particles"] == "101 of 400"
    dead = md["contact_untrusted"]
    c, p = s.contacts, s.particles
    assert np.all(c.force[dead] == 0.0)
    # every zeroed row is a JKR pair (type 1 involved; pair_coeff 1 * jkr) and touching, its branch rebuilt
    types = md["types"]
    assert np.all((types[c.i[dead]] == 1) | (types[c.j[dead]] == 1))
    b = np.linalg.norm(c.branch[dead], axis=1)
    assert np.all(b > 0) and np.all(b < p.radius[c.i[dead]] + p.radius[c.j[dead]])
    # the contact route is wrong by O(1) against LAMMPS's own stress/atom: the trap the warning is for
    v, a = _virial(s), _atom_virial(s)
    assert abs(v[0] - a[0]) > abs(a[0]) and abs(v[2] - a[2]) > 0.5 * abs(a[2])
    # the imbalanced particles are those touching a zeroed row or the wall, but 4 (stretched cohesive pairs
    # that 'cutoff radius' drops)
    tot = np.column_stack([md["per_atom"][k] for k in ("fx", "fy", "fz")])
    summed = np.zeros_like(tot)
    np.add.at(summed, c.i, c.force)
    np.add.at(summed, c.j, -c.force)
    off = np.linalg.norm(tot - p.mass[:, None] * s.gravity - summed, axis=1) > 1e-6 * np.abs(tot).max()
    near = np.zeros(p.n, bool)
    near[c.i[dead]] = near[c.j[dead]] = True
    near |= p.position[:, 2] < 1.01 * p.radius
    assert off.sum() == 101 and (off & ~near).sum() == 4


def test_a_first_step_dump_balances_exactly() -> None:
    """REAL (in.pour, dumped on a run's first step): contacts + walls + m g equal the dumped forces to round-off
    (gravity from 'fix gravity 1.0 spherical 0.0 -180.0'); the contact virial equals stress/atom to 1e-11."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = demcg.read(POUR, demcg.list_times(POUR)[0])
    np.testing.assert_allclose(s.gravity, [0.0, 0.0, -1.0], atol=1e-15)
    assert s.metadata["force_balance"] == "exact" and s.metadata["force_balance_error"] < 1e-11
    assert len(s.walls.i) > 0 and "walls_missing" not in s.metadata
    v, a = _virial(s), _atom_virial(s)
    assert np.abs(v - a).max() < 1e-11 * np.abs(a).max()


def test_gravity_of_every_fix_gravity_style(tmp_path: Path) -> None:
    """LAMMPS's fix gravity styles: vector, spherical (phi, theta from +z), chute (angle), vertical."""
    cases = {"9.81 vector 0 0 -2": [0, 0, -9.81], "2.0 spherical 90 90": [0, 2.0, 0],
             "1.0 spherical 0.0 -180.0": [0, 0, -1.0], "1.0 chute 26.0": [np.sin(np.radians(26)), 0,
                                                                          -np.cos(np.radians(26))],
             "3.0 vertical": [0, 0, -3.0]}
    for k, (args, g) in enumerate(cases.items()):
        f = tmp_path / f"in.g{k}"
        f.write_text(f"fix 2 all gravity {args}\n")
        sc = parse_script([f])
        assert sc.gravity is not None, args
        np.testing.assert_allclose(sc.gravity, g, atol=1e-15, err_msg=args)


def test_walls_the_files_cannot_hold_are_named() -> None:
    fixes = {"3": ["all", "wall/gran", "granular", "hertz/material", "1e5", "zplane", "0", "NULL"],
             "zl": ["all", "wall/gran", "hooke/history", "2000", "zplane", "0", "2000", "contacts"],
             "w": ["all", "wall/gran", "model", "hertz", "primitive", "type", "1", "zplane", "0"],
             "m": ["all", "wall/gran", "model", "hertz", "mesh", "n_meshes", "1", "meshes", "cad"]}
    text = missing_walls(fixes, {"zl"}, wall_file=False)
    assert text == ("fix 3: wall/gran without the 'contacts' keyword; fix w: LIGGGHTS primitive wall, which no "
                    "compute can dump; fix m: mesh wall without a compute wall/gran/local dump")
    assert missing_walls({"zl": fixes["zl"]}, set(), False) == "fix zl: its f_zl[1..8] columns are not in the particle dump"
    assert missing_walls({"zl": fixes["zl"], "m": fixes["m"]}, {"zl"}, True) is None


def test_dot_in_the_dump_folder_finds_the_log_one_folder_up(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """`cd post && demcg info .`: the log one folder up is found as from an absolute path (times in time units)."""
    run = tmp_path / "run"
    (run / "post").mkdir(parents=True)
    shutil.copy(POUR / "log.lammps", run / "log.lammps")
    for f in POUR.glob("*.dump.gz"):
        shutil.copy(f, run / "post" / f.name)
    monkeypatch.chdir(run / "post")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rel = demcg.read(".", demcg.list_times(".")[0])
    ab = demcg.read(run / "post", demcg.list_times(run / "post")[0])
    assert rel.time == ab.time and "time_unit" not in rel.metadata
    assert len(rel.contacts.i) == len(ab.contacts.i) > 0


def test_without_a_log_the_step_numbers_and_the_ignored_contact_file_are_said(tmp_path: Path) -> None:
    """No log or input anywhere: one line says the times are step numbers (and where it looked), one that the
    gran/* contact file is ignored; the fields label their time 'step 8000', never seconds."""
    post = tmp_path / "run" / "post"
    post.mkdir(parents=True)
    for f in POUR.glob("*.dump.gz"):
        shutil.copy(f, post / f.name)
    with pytest.warns(UserWarning) as rec:
        times = demcg.list_times(post)
        s = demcg.read(post, times[0])
    text = [str(r.message) for r in rec]
    assert any(f"no log (log.*, *.log) or input script (in.*, *.in) in {post} or {post.parent}: times are step "
               "numbers" in t for t in text)
    assert any(t.startswith(str(post / "pair_8000.dump.gz") + ": dump local file ignored") for t in text)
    assert times == [8000.0] and s.metadata["time_unit"] == "timestep" and len(s.contacts.i) == 0
    f = demcg.coarse_grain(s, demcg.UniformGrid([-10, -10, 0], [10, 10, 16], (1, 1, 4)), demcg.Heaviside())
    assert f.time_unit == "step" and f.time_text(f.times[0]) == "step 8000"
    with_log = demcg.coarse_grain(demcg.read(POUR, 8.0), demcg.UniformGrid([-10, -10, 0], [10, 10, 16], (1, 1, 4)),
                                  demcg.Heaviside())
    assert with_log.time_text(with_log.times[0]) == "t = 8 T (lj units)"  # in.pour has no 'units': lj


def test_the_unit_system_comes_from_the_units_command(tmp_path: Path) -> None:
    """The log's 'units' (or LAMMPS's default lj) goes into the metadata, the fields and their unit labels."""
    s = demcg.read(POUR, 8.0)
    assert s.metadata["unit_system"] == "lj"
    f = demcg.coarse_grain(s, demcg.UniformGrid([-10, -10, 0], [10, 10, 16], (1, 1, 2)), demcg.Heaviside(),
                           fields="rho,sigma_c")
    assert f.unit_system == "lj" and f.unit("sigma_c") == "M L^-1 T^-2 (lj units)"
    run = tmp_path / "si"
    run.mkdir()
    (run / "log.lammps").write_text((POUR / "log.lammps").read_text().replace("atom_style", "units si\natom_style", 1))
    for g in POUR.glob("*.dump.gz"):
        shutil.copy(g, run / g.name)
    assert demcg.read(run, 8.0).metadata["unit_system"] == "si"
