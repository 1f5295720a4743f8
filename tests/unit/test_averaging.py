"""Streaming time averages: mean from averaged sums, standard errors across snapshots (synthetic data)."""

from __future__ import annotations

import gc
import weakref
from collections.abc import Iterator

import numpy as np
import pytest
from test_fields import BoxMesh

import demcg
from demcg.api import coarse_grain
from demcg.engine.sums import Sums
from demcg.errors import ParameterError
from demcg.fields import derive
from demcg.series.averaging import TimeAverager

V = 0.1 * 0.1 * 0.1 / 2  # volume of one of the two boxes [m^3]


def mesh() -> BoxMesh:
    return BoxMesh([0, 0, 0], [0.1, 0.1, 0.1], (2, 1, 1))


# three synthetic snapshots: two particles in box 0 with known velocities, and a contact with force F
VEL = [
    ([1.0, 0.0, 0.0], [-1.0, 0.0, 2.0]),
    ([2.0, 1.0, 0.0], [0.0, 1.0, 0.0]),
    ([0.5, 0.0, -1.0], [0.5, 0.0, 3.0]),
]
FORCE = [10.0, 12.0, 17.0]
MASS = (1.0, 3.0)


def snapshot(k: int) -> demcg.Snapshot:
    v1, v2 = VEL[k]
    return demcg.Snapshot.from_arrays([[0.02, 0.05, 0.05], [0.03, 0.05, 0.05]], 0.01, mass=list(MASS),
                                      velocity=[v1, v2], contact_i=[0], contact_j=[1],
                                      contact_force=[[-FORCE[k], 0, 0]], bounds=[[0, 0, 0], [0.1, 0.1, 0.1]],
                                      time=0.5 * k)


def hand_values(k: int) -> dict[str, np.ndarray]:
    """Per-snapshot values in box 0, by hand (m v' v' about the mass-weighted mean)."""
    m = np.array(MASS)
    v = np.array(VEL[k])
    u = (m[:, None] * v).sum(0) / m.sum()
    vp = v - u
    flux = np.einsum("p,pi,pj->ij", m, vp, vp) / V
    return {"rho": np.array(m.sum() / V), "u": u, "sigma_k": -flux, "T": np.array(np.trace(flux) / 3 / (m.sum() / V)),
            "p_c": np.array(FORCE[k] * 0.01 / (3 * V)), "momentum": (m[:, None] * v).sum(0) / V,
            "flux_full": np.einsum("p,pi,pj->ij", m, v, v) / V}


def test_three_snapshots_mean_and_standard_error_by_hand() -> None:
    f = coarse_grain([snapshot(k) for k in range(3)], mesh(), None)
    hv = [hand_values(k) for k in range(3)]
    assert f.n_snapshots == 3 and f.times == (0.0, 0.5, 1.0) and f.time_averaged
    # means are fields of the averaged sums (MercuryCG -timeaverage): u = <momentum>/<rho>, not <u>
    rho = np.mean([h["rho"] for h in hv])
    mom = np.mean([h["momentum"] for h in hv], axis=0)
    flux = np.mean([h["flux_full"] for h in hv], axis=0)
    u = mom / rho
    sig_k = -(flux - rho * np.outer(u, u))
    np.testing.assert_allclose(f["rho"][0], rho, rtol=1e-12)
    np.testing.assert_allclose(f["u"][0], u, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(f["sigma_k"][0], sig_k, rtol=1e-12, atol=1e-12 * np.abs(sig_k).max())
    np.testing.assert_allclose(f["p_c"][0], np.mean([h["p_c"] for h in hv]), rtol=1e-12)
    # <sigma_k> of the per-snapshot fields differs: the averaged sums also count the mean flow's changes
    assert not np.allclose(f["sigma_k"][0], np.mean([h["sigma_k"] for h in hv], axis=0), rtol=1e-3)
    # standard errors of the per-snapshot derived fields: std(ddof=1)/sqrt(3)
    for name in ("rho", "u", "sigma_k", "T", "p_c"):
        vals = np.array([h[name] for h in hv])
        se = vals.std(axis=0, ddof=1) / np.sqrt(3)
        scale = max(float(np.abs(vals).max()), 1.0)
        np.testing.assert_allclose(f.se[name][0], se, rtol=1e-12, atol=1e-12 * scale)
        np.testing.assert_allclose(f[f"{name}_se"][0], se, rtol=1e-12, atol=1e-12 * scale)
    assert f.se["rho"][0] == 0.0  # the same mass every time
    assert f.se["p_c"][0] > 0
    # empty box: all zeros, standard errors 0
    assert f["rho"][1] == 0 and f.se["u"][1].tolist() == [0, 0, 0]
    ds = f.to_xarray()
    assert "sigma_k_se" in ds and ds.attrs["n_snapshots"] == 3 and ds.attrs["time_averaged"] == 1
    assert "occupied_se" not in ds


def test_without_standard_errors_the_same_means_and_no_derivation(monkeypatch: pytest.MonkeyPatch) -> None:
    with_se = coarse_grain([snapshot(k) for k in range(3)], mesh(), None)
    calls = []
    import demcg.series.averaging as averaging

    real = averaging.derive
    monkeypatch.setattr(averaging, "derive", lambda *a, **k: calls.append(1) or real(*a, **k))
    no_se = coarse_grain([snapshot(k) for k in range(3)], mesh(), None, standard_errors=False)
    assert calls == []  # the per-snapshot fields are never derived
    assert no_se.se == {} and no_se.time_averaged and no_se.n_snapshots == 3
    for name in ("rho", "u", "sigma_k", "sigma", "p", "T"):
        np.testing.assert_array_equal(no_se[name], with_se[name])
    ds = no_se.to_xarray()
    assert not any(str(v).endswith("_se") for v in ds.data_vars) and ds.attrs["time_averaged"] == 1


def test_streaming_holds_one_snapshot_at_a_time() -> None:
    refs: list[weakref.ref[demcg.Snapshot]] = []

    def series() -> Iterator[demcg.Snapshot]:
        for k in range(3):
            gc.collect()
            # every snapshot yielded before the previous one must already be freed
            assert all(r() is None for r in refs[:-1]), "coarse_grain kept old snapshots"
            s = snapshot(k)
            refs.append(weakref.ref(s))
            yield s
            del s

    f = coarse_grain(series(), mesh(), None, fields="rho,u")
    assert f.n_snapshots == 3 and set(f.se) == {"rho", "u"}


def test_one_snapshot_series_has_nan_standard_errors_and_empty_series_fails() -> None:
    f = coarse_grain(iter([snapshot(0)]), mesh(), None)
    assert f.n_snapshots == 1
    assert np.all(np.isnan(f.se["p"]))
    np.testing.assert_allclose(f["p"], coarse_grain(snapshot(0), mesh(), None)["p"], rtol=1e-15)
    with pytest.raises(ParameterError, match="empty"):
        coarse_grain(iter([]), mesh(), None)
    with pytest.raises(ParameterError, match="Snapshot"):
        coarse_grain([1, 2], mesh(), None)


def test_sign_flip_in_averages_and_dim_mismatch() -> None:
    t = coarse_grain([snapshot(k) for k in range(3)], mesh(), None)
    c = coarse_grain([snapshot(k) for k in range(3)], mesh(), None, sign="compression")
    np.testing.assert_array_equal(c["sigma"], -t["sigma"])
    np.testing.assert_array_equal(c["p"], t["p"])
    np.testing.assert_allclose(c.se["sigma_c"], t.se["sigma_c"], rtol=1e-15)
    avg = TimeAverager(2, dim=3)
    avg.add(Sums.zeros(2))
    with pytest.raises(ParameterError, match="2-D"):
        avg.add(Sums.zeros(2), dim=2)
    with pytest.raises(ParameterError, match="cells"):
        avg.add(Sums.zeros(3))


def test_welford_matches_numpy_on_random_sums() -> None:
    rng = np.random.default_rng(7)
    n_snap, n_cells = 9, 5
    sums = []
    for _ in range(n_snap):
        s = Sums.zeros(n_cells)
        s.mass[:] = rng.uniform(1, 2, n_cells) * 1e3
        s.number[:] = rng.uniform(1, 2, n_cells) * 1e6
        s.momentum[:] = rng.normal(size=(n_cells, 3)) * 1e3
        a = rng.normal(size=(n_cells, 3, 3))
        s.momentum_flux[:] = np.einsum("cij,ckj->cik", a, a) * 1e4
        s.contact_stress[:] = rng.normal(size=(n_cells, 3, 3)) * 1e3
        sums.append(s)
    avg = TimeAverager(n_cells)
    for s in sums:
        avg.add(s)
    per = [derive(s) for s in sums]
    se = avg.standard_errors()
    for name in ("u", "sigma", "T", "tau", "p"):
        vals = np.array([d[name] for d in per])
        ref = vals.std(axis=0, ddof=1) / np.sqrt(n_snap)
        np.testing.assert_allclose(se[name], ref, rtol=1e-10, atol=1e-13 * np.abs(vals).max())
    mean = avg.mean_sums()
    np.testing.assert_allclose(mean.mass, np.mean([s.mass for s in sums], axis=0), rtol=1e-14)


def test_progress_bar_runs(capsys: pytest.CaptureFixture[str]) -> None:
    f = coarse_grain((snapshot(k) for k in range(3)), mesh(), None, progress=True)
    g = coarse_grain(snapshot(0), mesh(), None, progress=True)
    assert f.n_snapshots == 3 and g.n_snapshots == 1
