"""Channels on demand: ``coarse_grain(fields=...)`` deposits only the sums its fields need (issue 21 item 2).

Every field set is compared with the full computation (every sum deposited) on the bundled demo chute (real
OpenFOAM v1912 output) and on a synthetic packing (a jittered lattice with random contact and wall forces: the
answer is the full computation, not a stored number). The channel counts are read from the engine (the items
it is handed and the accumulator it allocates), not timed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial import cKDTree

import demcg
from demcg.api import coarse_grain, time_smooth
from demcg.engine import dispatch
from demcg.engine.items import FULL, N_PARTICLE_CHANNELS, channel_layout, prepare_items
from demcg.engine.sums import SUM_NAMES, Sums
from demcg.errors import ParameterError
from demcg.fields import FIELD_NAMES, check_names, derive
from demcg.fields.derive import FIELD_SUMS, sums_needed
from demcg.kernels import Gaussian, Heaviside
from demcg.meshes.uniform import UniformGrid
from demcg.snapshot import Snapshot

DEMO = Path(demcg.__file__).parent / "data" / "demo_chute"
STANDARD = list(check_names(None))
#: the field sets of the issue, and the sums (channels per cell) each deposits
FIELD_SETS: dict[str, tuple[list[str], int]] = {
    "density": (["rho"], 1),
    "velocity": (["u"], 4),
    "kinetic": (["sigma_k", "p_k", "T"], 10),
    "contact": (["sigma_c", "p_c"], 9),
    "walls": (["sigma_w", "wall_force"], 12),
    "structure": (["coordination", "fabric", "phi", "d_mean"], 10),
    "all": (STANDARD, FULL.n_channels - 9),  # every sum but the per-particle virials (atom_stress)
}


def packing(n: int = 6, seed: int = 1, t: float = 0.0) -> Snapshot:
    """A jittered cubic lattice (periodic in x, y) with contacts between neighbours, random forces, velocities
    and a few wall contacts at the base."""
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3) + 0.5
    pos = g + rng.normal(0, 0.05, g.shape)
    pairs = cKDTree(pos).query_pairs(1.2, output_type="ndarray")
    wi = np.flatnonzero(pos[:, 2] < 1.0)[:8]
    return Snapshot.from_arrays(pos, 1.0, density=2.0, velocity=rng.normal(size=pos.shape) + [1.0, 0, 0],
                                contact_i=pairs[:, 0], contact_j=pairs[:, 1], contact_force=rng.normal(size=(len(pairs), 3)),
                                wall_i=wi, wall_force=rng.normal(size=(wi.size, 3)),
                                wall_point=pos[wi] - [0.0, 0.0, 0.5], bounds=[[0, 0, 0], [n, n, n]],
                                periodic=(True, True, False), time=t)


@pytest.fixture(scope="module")
def demo() -> list[Snapshot]:
    if not (DEMO / "5").is_dir():
        pytest.skip("demo_chute not bundled")
    return list(demcg.read_series(DEMO, "4.75,5"))


def _grids(snap: Snapshot) -> list[tuple[UniformGrid, Any]]:
    """A 3-D grid (a map averaged along z for the thin demo chute) with a point-mode Gaussian and with cell
    binning, and a depth profile with a cell-mode Gaussian."""
    d = float(np.median(snap.particles.diameter))
    full = UniformGrid.from_snapshot(snap, spacing=d, average=("z",) if snap.period[2] < 5 * d else ())
    prof = UniformGrid(snap.lower, snap.upper, (1, 12, 1), average=("x", "z"))
    return [(full, Gaussian(0.5 * d)), (full, Heaviside()), (prof, Gaussian(0.5 * d, mode="cell"))]


def _check_equal(sub: Any, full: Any, names: list[str], se: bool = False) -> None:
    for name in names:
        np.testing.assert_array_equal(sub[name], full[name], err_msg=name)  # bit for bit
        if se and name != "occupied":
            np.testing.assert_array_equal(sub.se[name], full.se[name], err_msg=name + "_se")


@pytest.mark.parametrize("which", list(FIELD_SETS))
def test_each_field_set_equals_the_full_computation(which: str, demo: list[Snapshot]) -> None:
    names, _ = FIELD_SETS[which]
    for snap in (packing(), demo[-1]):
        for grid, kernel in _grids(snap):
            full = coarse_grain(snap, grid, kernel)
            sub = coarse_grain(snap, grid, kernel, fields=names)
            _check_equal(sub, full, names)
            assert sorted(sub.variables) == sorted(names)
            assert set(sub._data) == set(names)  # only the requested fields are held
            assert float(np.abs(np.asarray(full[names[0]], dtype=np.float64)).max()) > 0  # not a test of zeros


@pytest.mark.parametrize("which", ["density", "velocity", "kinetic", "contact", "all"])
def test_time_average_and_standard_errors_of_a_field_set(which: str, demo: list[Snapshot]) -> None:
    names, _ = FIELD_SETS[which]
    series = [packing(seed=s, t=float(s)) for s in range(3)]
    for snaps in (series, demo):
        grid, kernel = _grids(snaps[0])[2]
        full = coarse_grain(snaps, grid, kernel)
        sub = coarse_grain(snaps, grid, kernel, fields=names)
        assert sub.n_snapshots == len(snaps)
        _check_equal(sub, full, names, se=True)
        # without standard errors: one running sum on the grid, of the selected channels
        fast = coarse_grain(snaps, grid, kernel, fields=names, standard_errors=False)
        for name in names:
            np.testing.assert_allclose(fast[name], full[name], rtol=1e-12, atol=1e-12 * float(
                np.abs(np.asarray(full[name], dtype=np.float64)).max()), err_msg=name)


def test_time_smoothing_of_a_field_set() -> None:
    snaps = [packing(seed=s, t=float(s)) for s in range(4)]
    grid, kernel = _grids(snaps[0])[2]
    full = list(time_smooth(snaps, grid, kernel, 1.0))
    sub = list(time_smooth(snaps, grid, kernel, 1.0, fields=["rho", "p_c"]))
    assert len(sub) == len(full) == 4
    for a, b in zip(sub, full, strict=True):
        _check_equal(a, b, ["rho", "p_c"])


def _deposited(monkeypatch: pytest.MonkeyPatch) -> list[list[tuple[str, int]]]:
    """Record the items each uniform deposit is handed: (kind, values per item) per batch."""
    calls: list[list[tuple[str, int]]] = []
    real = dispatch.deposit_uniform

    def spy(g: Any, items: Any, *a: Any, **kw: Any) -> None:
        calls.append([("points", v.shape[1]) for _, v, _ in items.points]
                     + [("segments", v.shape[1]) for _, _, v, _ in items.segments])
        real(g, items, *a, **kw)

    monkeypatch.setattr(dispatch, "deposit_uniform", spy)
    return calls


def test_density_alone_deposits_one_particle_channel(monkeypatch: pytest.MonkeyPatch) -> None:
    snap = packing()
    grid, kernel = _grids(snap)[0]
    calls = _deposited(monkeypatch)
    coarse_grain(snap, grid, kernel, fields="rho")
    assert calls == [[("points", 1)]]  # one value per particle, no contact or wall item
    calls.clear()
    coarse_grain(snap, grid, kernel, fields=["sigma_c"])
    assert calls == [[("segments", 9)]]  # the pair contacts only (b f is not symmetric: 9 channels)
    calls.clear()
    coarse_grain(snap, grid, kernel)
    assert calls == [[("points", N_PARTICLE_CHANNELS), ("points", 3), ("segments", 9), ("segments", 9)]]
    acc = grid.accumulator({"mass"})
    grid.deposit(snap, kernel, out=acc)
    assert acc.n_channels == 1 and list(acc.groups) == [0]


@pytest.mark.parametrize("which", list(FIELD_SETS))
def test_channels_per_field_set(which: str) -> None:
    names, n_channels = FIELD_SETS[which]
    layout = channel_layout(sums_needed(names))
    assert layout.n_channels == n_channels
    items = prepare_items(packing(), "line", False, layout)
    widths = sum(v.shape[1] for _, v, _ in items.points) + sum(v.shape[1] for _, _, v, _ in items.segments)
    # wall_force and wall_stress both written per wall contact; the particle channels once
    assert widths == n_channels


def test_symmetric_tensors_take_six_channels() -> None:
    assert N_PARTICLE_CHANNELS == 20  # 26 with the 3x3 m v v and fabric
    for name, width in (("momentum_flux", 6), ("fabric", 6), ("contact_stress", 9), ("wall_stress", 9)):
        assert FULL.channels[name][1] == width
    snap = packing()
    grid, kernel = _grids(snap)[0]
    s = grid.deposit(snap, kernel)
    np.testing.assert_array_equal(s.momentum_flux, np.swapaxes(s.momentum_flux, 1, 2))
    np.testing.assert_array_equal(s.fabric, np.swapaxes(s.fabric, 1, 2))
    assert np.abs(s.contact_stress - np.swapaxes(s.contact_stress, 1, 2)).max() > 1e-3  # not symmetric


def _particle_values(snap: Snapshot) -> dict[str, np.ndarray]:
    """The per-particle values of the particle sums, written out with NumPy (the definitions of
    :mod:`demcg.engine.sums`: m, V, 1, d, m v, m v_a v_b, contact number, sum of n_a n_b over the contacts)."""
    p, c = snap.particles, snap.contacts
    mv = p.mass[:, None] * p.velocity
    nrm = c.normal
    iu = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]

    def per_particle(w: np.ndarray) -> np.ndarray:
        return np.bincount(c.i, weights=w, minlength=p.n) + np.bincount(c.j, weights=w, minlength=p.n)

    return {"mass": p.mass, "volume": p.volume, "number": np.ones(p.n), "diameter": p.diameter, "momentum": mv,
            "momentum_flux": np.stack([mv[:, a] * p.velocity[:, b] for a, b in iu], 1),
            "contact_number": per_particle(np.ones(c.n)),
            "fabric": np.stack([per_particle(nrm[:, a] * nrm[:, b]) for a, b in iu], 1)}


@pytest.mark.parametrize("one_contact", [False, True])
def test_particle_items_are_the_per_particle_values(one_contact: bool) -> None:
    """The particle items (built channel by channel into a transposed array, the normals from the branch
    columns) carry exactly the values of the definitions, for every sum and for a selection, and leave the
    snapshot untouched (one contact: a (1, 3) branch whose transpose is contiguous, once divided in place)."""
    snap = packing()
    if one_contact:
        p, c = snap.particles, snap.contacts
        snap = Snapshot.from_arrays(p.position, 1.0, density=2.0, velocity=p.velocity, contact_i=c.i[:1],
                                    contact_j=c.j[:1], contact_force=c.force[:1], bounds=[[0, 0, 0], [6, 6, 6]])
    before = {name: getattr(snap.contacts, name).copy() for name in ("i", "j", "force", "branch", "point")}
    ref = _particle_values(snap)
    for sel in (None, ["fabric", "mass"], ["momentum_flux"], ["contact_number", "volume"]):
        layout = channel_layout(sel)
        items = prepare_items(snap, layout=layout)
        vals = items.points[0][1]
        g0 = layout.groups[0][0]
        assert vals.flags.c_contiguous and vals.dtype == np.float64
        assert vals.shape == (snap.particles.n, layout.groups[0][1] - g0)
        for name, (c0, width) in layout.channels.items():
            if c0 < layout.groups[0][1]:
                got = vals[:, c0 - g0:c0 - g0 + width]
                assert got.tobytes() == np.ascontiguousarray(ref[name].reshape(len(got), width)).tobytes(), name
    for name, arr in before.items():
        assert getattr(snap.contacts, name).tobytes() == arr.tobytes(), name


def test_unknown_field_and_fields_not_computed() -> None:
    snap = packing()
    grid, kernel = _grids(snap)[0]
    with pytest.raises(ParameterError, match=r"unknown field\(s\) rhoo; known: rho, phi"):
        coarse_grain(snap, grid, kernel, fields=["rhoo"])
    f = coarse_grain(snap, grid, kernel, fields=["rho", "u"])
    assert "rho" in f and "p" not in f
    with pytest.raises(KeyError, match="field 'p' was not computed: these fields were coarse-grained with "
                                       "fields=rho,u"):
        f["p"]
    with pytest.raises(AttributeError, match="was not computed"):
        f.sigma  # noqa: B018
    with pytest.raises(ParameterError, match="need the sums contact_stress, momentum_flux, wall_stress"):
        derive(f.sums, names=["p"])


def test_dependency_table() -> None:
    assert set(FIELD_SUMS) == set(FIELD_NAMES)
    assert all(set(v) <= set(SUM_NAMES) for v in FIELD_SUMS.values())
    assert sums_needed(STANDARD) == frozenset(SUM_NAMES) - {"atom_stress"}
    assert sums_needed(["p"]) == {"mass", "momentum", "momentum_flux", "contact_stress", "wall_stress"}
    assert sums_needed(["sigma_atom"]) == {"atom_stress"}
    # each field derives from its sums alone: the other sums set to NaN change nothing
    snap = packing()
    grid, kernel = _grids(snap)[0]
    full = grid.deposit(snap, kernel)
    ref = derive(full)
    for name, needs in FIELD_SUMS.items():
        poisoned = Sums(**{k: v if k in needs else np.full_like(v, np.nan) for k, v in full.as_dict().items()})
        np.testing.assert_array_equal(derive(poisoned, names=[name])[name], ref[name], err_msg=name)


def test_sums_of_different_selections_are_not_added() -> None:
    a, b = Sums.zeros(4, {"mass"}), Sums.zeros(4)
    with pytest.raises(ParameterError, match="different selections"):
        a + b
    assert (a + a).present == {"mass"} and a.scaled(2.0).present == {"mass"}


def test_cli_fields_option_deposits_only_its_sums(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    import pandas as pd

    import demcg.readers
    from demcg.cli import main

    def read_series(path: Any, times: Any = "all", **kw: Any) -> Any:
        yield from (packing(seed=s, t=float(s)) for s in range(2))

    monkeypatch.setattr(demcg.readers, "read_series", read_series)
    calls = _deposited(monkeypatch)
    out = tmp_path / "p.csv"
    args = ["profile", str(tmp_path), "--axis", "z", "--bins", "6", "-w", "0.5", "--fields", "rho", "-o", str(out), "-q"]
    assert main(args) == 0, capsys.readouterr().err
    assert calls == [[("points", 1)]] * 2  # one channel per particle for each snapshot, nothing else
    df = pd.read_csv(out, comment="#")
    assert [c for c in df.columns if not c.startswith("z")] == ["rho", "rho_se"]
    calls.clear()
    full = tmp_path / "full.csv"
    assert main(args[:-5] + ["-o", str(full), "-q"]) == 0
    np.testing.assert_array_equal(df["rho"], pd.read_csv(full, comment="#")["rho"])
    assert calls[0][0] == ("points", N_PARTICLE_CHANNELS)
    assert main(args[:-4] + ["rhoo", "-o", str(out), "-q"]) != 0
    assert "unknown field(s) rhoo; known: rho" in capsys.readouterr().err


def test_unstructured_mesh_keeps_the_selected_sums() -> None:
    import pyvista as pv

    from demcg.meshes import Mesh

    snaps = [packing(seed=s, t=float(s)) for s in range(2)]
    mesh = Mesh(pv.ImageData(dimensions=(4, 4, 4), spacing=(2.0, 2.0, 2.0)))
    for kernel in (Heaviside(), Gaussian(0.5)):
        full = coarse_grain(snaps, mesh, kernel)
        sub = coarse_grain(snaps, mesh, kernel, fields=["u", "p_c"])
        assert sub.sums.present == {"mass", "momentum", "contact_stress"} and set(sub._data) == {"u", "p_c"}
        _check_equal(sub, full, ["u", "p_c"], se=True)


def test_spatial_blocks_and_dask_tasks_deposit_the_selection() -> None:
    from demcg.series import deposit_blocks

    snaps = [packing(seed=s, t=float(s)) for s in range(3)]
    grid, kernel = _grids(snaps[0])[0]
    full = grid.deposit(snaps[0], kernel)
    blocks = deposit_blocks(grid, snaps[0], kernel, sums={"mass", "contact_stress"}, n_blocks=3)
    assert blocks.present == {"mass", "contact_stress"}
    np.testing.assert_allclose(blocks.mass, full.mass, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(blocks.contact_stress, full.contact_stress, rtol=1e-12, atol=1e-14)
    ref = coarse_grain(snaps, grid, kernel)
    got = coarse_grain(snaps, grid, kernel, fields=["rho", "sigma_c"], scheduler="threads")
    assert got.sums.present == {"mass", "contact_stress"}
    for name in ("rho", "sigma_c"):
        np.testing.assert_allclose(got[name], ref[name], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(got.se[name], ref.se[name], rtol=1e-9, atol=1e-14)
