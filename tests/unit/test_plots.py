"""PNG figures: written atomically, non-trivial (size, not blank), from SYNTHETIC profiles."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from matplotlib.image import imread

from demcg.analysis.fits import bagnold, fit_bagnold, fit_janssen, fit_mui, fit_phi_i, janssen, mu_of_i
from demcg.errors import ParameterError
from demcg.plots import (
    field_label,
    plot_bagnold,
    plot_map,
    plot_mui,
    plot_pressure,
    plot_profile,
    plot_space_time,
)


def assert_nontrivial_png(path, min_bytes=15_000):
    assert path.is_file()
    assert path.stat().st_size > min_bytes
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 300
    rgb = img[..., :3]
    # not blank: many distinct colours and a real spread of intensities
    assert rgb.std() > 0.05
    q = np.round(rgb * 255).astype(np.int64)
    assert np.unique(q[..., 0] * 65536 + q[..., 1] * 256 + q[..., 2]).size > 50
    # no temporary files left behind by the atomic write
    assert not [p for p in path.parent.iterdir() if p.name.startswith(".")]


def test_plot_bagnold_side_by_side(tmp_path):
    rng = np.random.default_rng(0)
    y = np.linspace(0.005, 0.104, 40)
    u = bagnold(y - 0.005, 32.0, 0.099, 0.05) + rng.normal(0, 0.01, y.size)
    yr = np.linspace(0.0075, 0.1, 20)
    ur = bagnold(yr - 0.005, 32.0, 0.099, 0.05) + rng.normal(0, 0.02, yr.size)
    f = fit_bagnold(y, u, h=0.099, base=0.005)
    fr = fit_bagnold(yr, ur, h=0.099, base=0.005)
    out = plot_bagnold(tmp_path / "b.png", y, u, f, u_se=np.full(y.size, 0.01), raw_y=yr, raw_u=ur, raw_fit=fr)
    assert_nontrivial_png(out)
    one = plot_bagnold(tmp_path / "b1.png", y, u, f)
    assert_nontrivial_png(one)
    # two panels make a wider image
    assert imread(out).shape[1] > 1.5 * imread(one).shape[1]


def test_plot_pressure_with_scatter(tmp_path):
    rng = np.random.default_rng(1)
    y = 0.0025 + 0.005 * np.arange(60)
    p = janssen(0.21 - y, 14500.0, 0.12)
    f = fit_janssen(y, p, rho_b_g="free", width=0.075)
    scatter = [(y, p * (1 + rng.normal(0, 0.02, y.size))) for _ in range(4)]
    out = plot_pressure(tmp_path / "p.png", y, p, f, p_se=0.01 * p, scatter=scatter, units="N/m")
    assert_nontrivial_png(out)


def test_plot_map_dataset_and_mapping(tmp_path):
    x = np.linspace(0.0025, 0.0725, 15)
    y = np.linspace(0.0025, 0.3475, 70)
    X, Y = np.meshgrid(x, y, indexing="ij")
    p = np.where(Y < 0.21, 14500.0 * (0.21 - Y), 0.0) * (1 + 0.1 * np.cos(40 * X))
    ds = xr.Dataset(
        {"u_x": (("x", "y"), 0.01 * X), "sigma_xx": (("x", "y"), -0.6 * p), "sigma_yy": (("x", "y"), -1.4 * p),
         "p": (("x", "y"), p)},
        coords={"x": x, "y": y},
    )
    assert_nontrivial_png(plot_map(tmp_path / "m.png", ds))
    # the layout of Fields.to_xarray: vectors with a trailing dim i, tensors with i, j
    sig = np.zeros((x.size, y.size, 3, 3))
    sig[..., 0, 0], sig[..., 1, 1] = -0.6 * p, -1.4 * p
    ds2 = xr.Dataset(
        {"u": (("x", "y", "i"), np.stack([0.01 * X, 0 * X, 0 * X], axis=-1), {"units": "m/s"}),
         "sigma": (("x", "y", "i", "j"), sig, {"units": "Pa"}), "p": (("x", "y"), p, {"units": "Pa"})},
        coords={"x": x, "y": y, "i": ["x", "y", "z"], "j": ["x", "y", "z"]},
    )
    assert_nontrivial_png(plot_map(tmp_path / "m1.png", ds2))
    from demcg.plots import _component

    np.testing.assert_array_equal(_component(ds2, "sigma_yy").values, -1.4 * p)
    np.testing.assert_array_equal(_component(ds2, "u_x").values, 0.01 * X)
    arrays = {"x": x, "y": y, "p": p}
    assert_nontrivial_png(plot_map(tmp_path / "m2.png", arrays, names=("p",)))
    with pytest.raises(ParameterError, match="no variable"):
        plot_map(tmp_path / "m3.png", ds, names=("rho",))
    with pytest.raises(ParameterError, match="shape"):
        plot_map(tmp_path / "m4.png", {"x": x, "y": y, "p": p.T}, names=("p",))


def test_plot_mui(tmp_path):
    rng = np.random.default_rng(2)
    inum = np.geomspace(0.005, 0.8, 30)
    mu = mu_of_i(inum, 0.38, 0.64, 0.28) + rng.normal(0, 0.005, inum.size)
    phi = 0.6 - 0.2 * inum + rng.normal(0, 0.003, inum.size)
    out = plot_mui(tmp_path / "mu.png", inum, mu, fit_mui(inum, mu), phi=phi, phi_fit=fit_phi_i(inum, phi))
    assert_nontrivial_png(out)


def test_field_labels_carry_units():
    assert field_label("sigma_xx") == r"$\sigma_{xx}$ [Pa]"
    assert field_label("p", "N/m") == "$p$ [N/m]"
    assert field_label("sigma_c_yy") == r"$\sigma^c_{yy}$ [Pa]"
    assert field_label("u_x") == "$u_{x}$ [m/s]"
    assert field_label("rho") == r"$\rho$ [kg/m$^3$]"


def test_plot_profile_and_space_time(tmp_path):
    y = np.linspace(0.0025, 0.1275, 26)
    u = 27.6 * (0.13**1.5 - (0.13 - y) ** 1.5)  # a Bagnold profile (synthetic)
    assert_nontrivial_png(plot_profile(tmp_path / "p.png", y, u, se=0.02 * u, name="u_x", title="synthetic"))
    t = np.linspace(3.0, 5.0, 9)
    field = np.outer(1.0 + 0.1 * np.sin(3 * t), u)  # (times, positions)
    assert_nontrivial_png(plot_space_time(tmp_path / "st.png", t, y, field, name="u_x"), min_bytes=10_000)
    with pytest.raises(ParameterError, match="positions"):
        plot_profile(tmp_path / "bad.png", y, u[:-1])
    with pytest.raises(ParameterError, match="expected"):
        plot_space_time(tmp_path / "bad.png", t, y, field.T)
    assert not (tmp_path / "bad.png").exists()
