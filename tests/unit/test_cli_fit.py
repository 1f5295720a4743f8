"""``demcg fit`` end to end on SYNTHETIC profile CSVs in the documented format, and the CSV reader.

The CSVs are synthetic (analytic laws with known parameters, optional seeded noise), written in the
format of ``demcg profile``: ``# key: value`` metadata, a header, one row per bin, ``_se`` columns.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import erf

from demcg.analysis.fits import bagnold, janssen, mu_of_i
from demcg.analysis.profiles import read_profile
from demcg.cli import main
from demcg.errors import InputError

D = 0.005
BASE, A, U0 = 0.005, 32.5, 0.06
SURF = 0.114  # 22.8 d
DY = 0.0025


def write_csv(path, meta, cols, rows):
    with open(path, "w") as f:
        for k, v in meta.items():
            f.write(f"# {k}: {v}\n")
        f.write(",".join(cols) + "\n")
        for r in rows:
            f.write(",".join(repr(float(v)) for v in r) + "\n")
    return path


def chute_csv(path, noise=0.0, seed=0):
    """Synthetic chute profile: smoothed-step density, Bagnold u_x, extra columns."""
    rng = np.random.default_rng(seed)
    y = SURF + DY / 2 + DY * np.arange(-45, 20)
    rho = 1480.0 * 0.5 * (1 - erf((y - SURF) / (np.sqrt(2) * 0.004)))
    u = bagnold(y - BASE, A, SURF - BASE, U0) + rng.normal(0, noise, y.size)
    zeros = np.zeros_like(y)
    cols = ["y", "rho", "phi", "u_x", "u_y", "u_z", "sigma_xx", "sigma_xy", "sigma_xz", "sigma_yy",
            "sigma_yz", "sigma_zz", "p", "tau", "T", "u_x_se", "rho_se"]
    rows = np.column_stack([y, rho, rho / 2500, u, zeros, zeros, -rho, 0.4 * rho, zeros, -rho, zeros, -rho,
                            rho, 0.4 * rho, zeros + 1e-4, zeros + 0.01, zeros + 1.0])
    meta = {"axis": "y", "sign": "tension-positive (Cauchy)", "kernel": "gaussian w=0.004 m", "dim": 3}
    return write_csv(path, meta, cols, rows)


def run(capsys, *args):
    code = main(list(map(str, args)))
    out, err = capsys.readouterr()
    return code, out, err


def test_fit_bagnold_json_end_to_end(tmp_path, capsys):
    csv = chute_csv(tmp_path / "chute.csv")
    code, out, err = run(capsys, "fit", "bagnold", csv, "--base", BASE, "--json")
    assert code == 0, err
    res = json.loads(out)
    for key in ("A", "A_se", "h", "U_min", "U_min_se", "r2", "rms", "n", "plot"):
        assert key in res
    assert res["A"] == pytest.approx(A, rel=1e-6)
    assert res["h"] == pytest.approx(SURF - BASE, rel=1e-6)
    assert res["U_min"] == pytest.approx(U0, rel=1e-6)
    assert res["r2"] == pytest.approx(1.0, abs=1e-9)
    png = tmp_path / "chute_bagnold.png"
    assert res["plot"] == str(png) and png.stat().st_size > 15_000


def test_fit_bagnold_with_raw_bins_and_table(tmp_path, capsys):
    csv = chute_csv(tmp_path / "chute.csv", noise=0.01)
    yr = np.arange(0.0075, 0.11, 0.005)
    ur = bagnold(yr - BASE, A, SURF - BASE, U0)
    raw = write_csv(tmp_path / "raw.csv", {}, ["y", "u_x", "n"], np.column_stack([yr, ur, yr * 0 + 20]))
    code, out, err = run(capsys, "fit", "bagnold", csv, "--base", BASE, "--raw", raw, "--json", "--no-plot")
    assert code == 0, err
    res = json.loads(out)
    assert res["raw"]["A"] == pytest.approx(A, rel=1e-6)
    assert res["raw"]["h"] == res["h"]  # the raw bins use the h of the coarse-grained profile
    assert res["A"] == pytest.approx(A, abs=5 * res["A_se"])
    assert "plot" not in res and not (tmp_path / "chute_bagnold.png").exists()
    code, out, err = run(capsys, "fit", "bagnold", csv, "--base", BASE, "--h", 0.1, "--no-plot")
    assert code == 0 and "Bagnold fit" in out and "0.1" in out


def silo_csv(path, times=(1.6, 1.8, 2.0), noise=0.0, seed=1):
    """Synthetic silo profile, long format (one block per time): rho step and Janssen pressure."""
    rng = np.random.default_rng(seed)
    y = 0.0025 + 0.005 * np.arange(70)
    rows = []
    for t in times:
        rho = 1480.0 * 0.5 * (1 - erf((y - 0.21) / (np.sqrt(2) * 0.004)))
        p = janssen(0.21 - y, 1480.0 * 9.81, 0.12) + rng.normal(0, noise, y.size)
        rows += [[t, a, b, c] for a, b, c in zip(y, rho, p, strict=True)]
    return write_csv(path, {"axis": "y", "dim": 2}, ["t", "y", "rho", "p"], rows)


def test_fit_janssen_json_end_to_end(tmp_path, capsys):
    csv = silo_csv(tmp_path / "silo.csv")
    code, out, err = run(capsys, "fit", "janssen", csv, "--silo-width", 0.075, "--rho-g", "free", "--json")
    assert code == 0, err
    res = json.loads(out)
    for key in ("rho_b_g", "y_s", "lambda", "lambda_se", "mu_w_K", "r2_hydrostatic", "r2_janssen",
                "depth_part", "r2", "rms"):
        assert key in res, key
    assert res["lambda"] == pytest.approx(0.12, rel=1e-6)
    assert res["y_s"] == pytest.approx(0.21, rel=1e-6)
    assert res["rho_b_g"] == pytest.approx(1480.0 * 9.81, rel=1e-6)
    assert res["mu_w_K"] == pytest.approx(0.075 / 0.24, rel=1e-6)
    assert res["r2_janssen"] == res["r2"] and res["r2_hydrostatic"] < res["r2"]
    assert (tmp_path / "silo_janssen.png").stat().st_size > 15_000


def test_fit_janssen_measured_density_with_noise(tmp_path, capsys):
    csv = silo_csv(tmp_path / "silo.csv", times=(1.6, 1.7, 1.8, 1.9, 2.0), noise=20.0)
    code, out, err = run(capsys, "fit", "janssen", csv, "--silo-width", 0.075, "--json", "--no-plot")
    assert code == 0, err
    res = json.loads(out)
    assert res["rho_b_g_source"] == "measured"
    assert res["rho_b_g"] == pytest.approx(1480.0 * 9.81, rel=1e-9)
    assert res["lambda"] == pytest.approx(0.12, abs=5 * res["lambda_se"])
    assert 0 < res["lambda_se"] < 0.01


def test_fit_mui_pairs_and_profile(tmp_path, capsys):
    inum = np.geomspace(0.005, 0.8, 25)
    mu = mu_of_i(inum, 0.38, 0.64, 0.28)
    pairs = write_csv(tmp_path / "pairs.csv", {}, ["I", "mu", "phi"], np.column_stack([inum, mu, 0.6 - 0.2 * inum]))
    code, out, err = run(capsys, "fit", "mui", pairs, "--json")
    assert code == 0, err
    res = json.loads(out)
    assert (res["mu_s"], res["mu_2"], res["I0"]) == pytest.approx((0.38, 0.64, 0.28), rel=1e-6)
    assert {"mu_s_se", "mu_2_se", "I0_se", "r2", "rms"} <= set(res)
    assert res["phi"]["phi_max"] == pytest.approx(0.6, rel=1e-6)
    assert (tmp_path / "pairs_mui.png").stat().st_size > 15_000
    # a profile needs d and rho_p
    csv = chute_csv(tmp_path / "chute.csv")
    code, out, err = run(capsys, "fit", "mui", csv, "--json")
    assert code == 2 and "--d" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "content, needle",
    [
        (None, "no such file"),
        ("# axis: y\n", "no header"),
        ("y,u_x\n0.01,0.1\n0.02\n", "row has 1 fields"),
        ("y,u_x\n0.01,abc\n", "non-numeric"),
        ("y,rho\n0.01,1\n0.02,1\n0.03,1\n", "no column 'u_x'"),
    ],
)
def test_bad_files_exit_2_with_one_line(tmp_path, capsys, content, needle):
    path = tmp_path / "bad.csv"
    if content is not None:
        path.write_text(content)
    code, out, err = run(capsys, "fit", "bagnold", path, "--json", "--no-plot")
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "bad.csv" in lines[0]
    assert "Traceback" not in err


def test_too_few_points_exit_2(tmp_path, capsys):
    csv = write_csv(tmp_path / "few.csv", {"axis": "y"}, ["y", "u_x"], [[0.01, 0.1], [0.02, 0.2]])
    code, out, err = run(capsys, "fit", "bagnold", csv, "--h", 0.1, "--base", 0.0, "--no-plot")
    assert code == 2 and "too few points" in err and len(err.strip().splitlines()) == 1


def test_read_profile_metadata_extra_columns_and_times(tmp_path):
    csv = silo_csv(tmp_path / "silo.csv", times=(2.0, 1.6))
    prof = read_profile(csv)
    assert prof.axis == "y" and prof.dim == 2 and prof.meta["axis"] == "y"
    assert prof.times() == [1.6, 2.0]
    assert len(prof.at_time(1.6)) == 70
    mean = prof.mean_over_times()
    assert len(mean) == 70 and "p_se" in mean
    np.testing.assert_allclose(mean.column("p"), prof.at_time(2.0).column("p"))
    # extra unknown columns are kept; the coordinate is the axis column even when it is not first
    path = tmp_path / "x.csv"
    path.write_text("# axis: y\n# note: a: b\nfoo,y,u_x\n1,0.02,0.5\n2,0.01,nan\n")
    p2 = read_profile(path)
    assert p2.axis == "y" and list(p2.coord) == [0.01, 0.02]
    assert np.isnan(p2.column("u_x")[0]) and list(p2.column("foo")) == [2.0, 1.0]
    assert p2.meta["note"] == "a: b"
    with pytest.raises(InputError, match="no column 'rho'"):
        p2.column("rho")


# ------------------------------------------------------------------ real profiles (demcg's own CSV output)
FIX = Path(__file__).parents[1] / "fixtures" / "fits"


def test_real_chute_profile_bagnold_cg_agrees_with_particles(tmp_path, capsys):
    """Paper Fig. 3b on the real chute: the coarse-grained and raw particle profiles give the same fit."""
    parts = read_profile(FIX / "chute_particles_y_ux.csv")
    edges = np.arange(0.0, 0.13 + 1e-12, D / 2)
    idx = np.digitize(parts.coord, edges) - 1
    n = np.bincount(idx, minlength=edges.size - 1)[: edges.size - 1]
    u = np.bincount(idx, weights=parts.column("u_x"), minlength=edges.size - 1)[: edges.size - 1]
    centres = 0.5 * (edges[1:] + edges[:-1])
    ok = n > 0
    raw = write_csv(tmp_path / "raw.csv", {}, ["y", "u_x"], np.column_stack([centres[ok], u[ok] / n[ok]]))
    csv = tmp_path / "chute_cg_profile.csv"
    csv.write_bytes((FIX / csv.name).read_bytes())
    # README of the case: base of the Bagnold layer at 3 d; compared above 10 d
    code, out, err = run(capsys, "fit", "bagnold", csv, "--base", 3 * D, "--from", 7 * D, "--raw", raw, "--json")
    assert code == 0, err
    res = json.loads(out)
    assert res["h_source"] == "density"
    assert res["h"] / D == pytest.approx(19.8, abs=0.15)  # README: surface ~22.8 d, h = 19.8 d
    assert res["r2"] > 0.98 and res["raw"]["r2"] > 0.98
    se = np.hypot(res["A_se"], res["raw"]["A_se"])
    assert abs(res["A"] - res["raw"]["A"]) < 2 * se
    assert abs(res["U_min"] - res["raw"]["U_min"]) < 2 * np.hypot(res["U_min_se"], res["raw"]["U_min_se"])
    assert (tmp_path / "chute_cg_profile_bagnold.png").stat().st_size > 15_000


def test_real_silo_profile_janssen_matches_the_bottom_load(tmp_path, capsys):
    """Janssen on the real silo: lambda agrees with the README's bottom-wall share of the weight (74 %).

    For Janssen's law the bottom carries lambda/H (1 - exp(-H/lambda)) of the weight, H the fill height.
    """
    csv = tmp_path / "silo_cg_profile.csv"
    csv.write_bytes((FIX / csv.name).read_bytes())
    code, out, err = run(capsys, "fit", "janssen", csv, "--silo-width", 0.075, "--json")
    assert code == 0, err
    res = json.loads(out)
    assert res["rho_b_g_source"] == "measured"
    assert res["y_s"] / D == pytest.approx(42.0, abs=1.5)  # README: fill height about 42 d
    assert res["r2_janssen"] > res["r2_hydrostatic"]
    H = res["y_s"]
    lam_load = brentq(lambda lam: lam / H * -np.expm1(-H / lam) - 0.74, 0.01, 100.0)
    assert abs(res["lambda"] - lam_load) < 2 * res["lambda_se"]
    assert res["mu_w_K"] == pytest.approx(0.075 / (2 * res["lambda"]), rel=1e-12)
    assert (tmp_path / "silo_cg_profile_janssen.png").stat().st_size > 15_000
