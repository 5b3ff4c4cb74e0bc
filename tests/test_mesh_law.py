"""Gear-mesh backlash law (spec section 4)."""

import numpy as np
import pytest

from hbtool.model.backlash import GearMesh, mesh_force

K, B = 2.7e8, 1.0e-4


def test_exact_law_zones():
    r = np.array([-3e-4, -B / 2 - 1e-6, -1e-5, 0.0, 2e-5, B / 2 + 1e-6, 3e-4])
    f, k = mesh_force(r, K, B)
    expected = np.array([K * (-3e-4 + B / 2), -K * 1e-6, 0, 0, 0, K * 1e-6, K * (3e-4 - B / 2)])
    np.testing.assert_allclose(f, expected, rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(k, [K, K, 0, 0, 0, K, K])


def test_exact_law_is_continuous_at_the_flanks():
    for edge in (B / 2, -B / 2):
        lo, _ = mesh_force(edge - 1e-12, K, B)
        hi, _ = mesh_force(edge + 1e-12, K, B)
        assert abs(hi - lo) <= K * 3e-12


@pytest.mark.parametrize("s", [1e7, 1e10])
def test_tanh_law_approaches_exact_away_from_flanks(s):
    r = np.concatenate(
        [
            np.linspace(-4e-4, -B / 2 - 50 / s, 50),
            np.linspace(-B / 2 + 50 / s, B / 2 - 50 / s, 50),
            np.linspace(B / 2 + 50 / s, 4e-4, 50),
        ]
    )
    f_t, k_t = mesh_force(r, K, B, "tanh", s)
    f_e, k_e = mesh_force(r, K, B, "exact")
    np.testing.assert_allclose(f_t, f_e, atol=K * 1e-12)
    np.testing.assert_allclose(k_t, k_e, atol=K * 1e-12)


def test_tanh_law_derivative_against_finite_differences():
    s = 1e7
    rng = np.random.default_rng(0)
    r = np.concatenate(
        [B / 2 + rng.uniform(-3 / s, 3 / s, 20), -B / 2 + rng.uniform(-3 / s, 3 / s, 20), rng.uniform(-3e-4, 3e-4, 20)]
    )
    _, k = mesh_force(r, K, B, "tanh", s)
    h = 1e-12
    fd = (mesh_force(r + h, K, B, "tanh", s)[0] - mesh_force(r - h, K, B, "tanh", s)[0]) / (2 * h)
    np.testing.assert_allclose(k, fd, atol=1e-4 * K)


def test_scalar_exact_law_equals_the_array_law():
    from hbtool.eom.elements import Backlash, scalar_law

    mesh = Backlash([1.0], stiffness=K, gap=B / 2)
    law = scalar_law(mesh)
    r = np.concatenate([np.linspace(-3e-4, 3e-4, 601), [B / 2, -B / 2, 0.0]])
    got = np.array([law(x, 0.0) for x in r])
    f, k = mesh_force(r, K, B)
    np.testing.assert_array_equal(got, np.stack([f, k, np.zeros_like(f)], axis=1))
    # the smoothed laws keep their array law
    smooth = Backlash([1.0], stiffness=K, gap=B / 2, law_type="tanh", sharpness=1e10)
    assert scalar_law(smooth) == smooth.law


def test_zero_backlash_is_linear():
    r = np.linspace(-1e-4, 1e-4, 11)
    f, k = mesh_force(r, K, 0.0)
    np.testing.assert_allclose(f, K * r)


def test_gear_mesh_validation():
    from hbtool.exceptions import ModelError

    with pytest.raises(ModelError, match="driveline.mesh.backlash"):
        GearMesh(backlash=-1e-4)
    with pytest.raises(ModelError, match="driveline.mesh.law"):
        GearMesh(law="cubic")
    with pytest.raises(ModelError, match="driveline.mesh.stiffness"):
        GearMesh(stiffness=0.0)
