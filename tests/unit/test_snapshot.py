"""The snapshot model: construction from arrays, minimum image, validation, virial."""

import numpy as np
import pytest

import demcg
from demcg.snapshot import minimum_image


def test_from_arrays_mass_and_branch_minimum_image():
    pos = np.array([[0.001, 0.5, 0.5], [0.099, 0.5, 0.5]])
    s = demcg.Snapshot.from_arrays(
        pos, 0.004, density=2500.0, contact_i=[0], contact_j=[1], contact_force=[[2.0, 0, 0]],
        bounds=[[0, 0, 0], [0.1, 1, 1]], periodic=(True, False, False),
    )
    np.testing.assert_allclose(s.particles.mass, 2500 * np.pi / 6 * 0.004**3, rtol=1e-15)
    # across the periodic x face the branch x_i - x_j is +0.002, not -0.098
    np.testing.assert_allclose(s.contacts.branch[0], [0.002, 0, 0], atol=1e-15)
    np.testing.assert_allclose(s.contacts.point[0], [0.001 - 0.002, 0.5, 0.5], atol=1e-15)
    assert s.contact_virial()[0, 0] == pytest.approx(-2.0 * 0.002)


def test_minimum_image_wraps_only_periodic_axes():
    d = minimum_image([[0.9, 0.9, 0.9]], [1, 1, 1], [True, False, True])
    np.testing.assert_allclose(d, [[-0.1, 0.9, -0.1]], atol=1e-15)


def test_validate_rejects_nan_and_bad_indices():
    with pytest.raises(demcg.ParameterError, match="not finite"):
        demcg.Snapshot.from_arrays([[np.nan, 0, 0]], 0.01, density=1.0)
    with pytest.raises(demcg.ParameterError, match="outside"):
        demcg.Snapshot.from_arrays([[0, 0, 0]], 0.01, density=1.0, contact_i=[0], contact_j=[3],
                                   contact_force=[[0, 0, 0]])
