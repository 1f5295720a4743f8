"""Raw particle slab averages (synthetic data with a known answer) and the particle-profile command."""

import numpy as np
import pytest

import demcg
from demcg.analysis.binning import binned_particle_mean
from demcg.analysis.profiles import read_profile
from demcg.cli import main
from demcg.readers.openfoam import demo_case


def test_binned_mean_is_the_slab_average_pooled_over_snapshots():
    # synthetic: particles at y = 0.05, 0.15, 0.25, 0.35 with u_x = 10 y, in two snapshots with u_x shifted by +-1
    y = np.array([0.05, 0.15, 0.25, 0.35])
    pos = np.column_stack([np.zeros(4), y, np.zeros(4)])
    snaps = [demcg.Snapshot.from_arrays(pos, 0.01, density=1.0,
                                        velocity=np.column_stack([10 * y + s, np.zeros(4), np.full(4, s)]))
             for s in (-1.0, 1.0)]
    c, v, n = binned_particle_mean(snaps, 0.0, 0.5, 5)
    np.testing.assert_allclose(c, [0.05, 0.15, 0.25, 0.35, 0.45])
    np.testing.assert_allclose(v[:4, 0], 10 * y, rtol=1e-14)
    np.testing.assert_allclose(v[:4, 2], 0.0, atol=1e-15)
    assert np.isnan(v[4]).all() and n.tolist() == [2, 2, 2, 2, 0]
    with pytest.raises(demcg.ParameterError):
        binned_particle_mean(snaps, 0.5, 0.0, 5)


def test_particle_profile_cli_on_demo_case(tmp_path):
    out = tmp_path / "pp.csv"
    assert main(["particle-profile", str(demo_case()), "--bins", "50", "-o", str(out)]) == 0
    prof = read_profile(out)
    n = prof.column("n")
    assert n.sum() == 4 * 720  # every particle of the 4 times, once
    ux = prof.column("u_x")
    ok = n > 20
    # the chute flows along +x faster at the top of the bed than at the base
    assert ux[ok][-1] > 0.8 > 0.2 > ux[ok][0]
