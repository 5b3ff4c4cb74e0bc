"""Linear analysis of the LTI driveline (spec section 2)."""

import numpy as np
import pytest

from hbtool.driveline.linear import driveline_mobility, driveline_modes
from hbtool.eom.damping import undamped_modes
from hbtool.eom.driveline import damping_matrix, mass_matrix, rigid_body_mode, stiffness_matrix
from hbtool.solvers.linear import modal_analysis, receptance


def test_published_natural_frequencies(vehicle):
    f = driveline_modes(vehicle.driveline, vehicle.damping).frequencies_hz
    for ours, paper in zip(f[:3], (7.6, 60.6, 273.0)):
        assert ours == pytest.approx(paper, rel=0.005)


def test_four_times_clutch_stiffness_moves_the_clutch_mode_to_about_102_hz():
    from hbtool.config import load_vehicle

    v = load_vehicle(overrides=["driveline.stiffness.clutch=7352"])
    f = driveline_modes(v.driveline, v.damping).frequencies_hz
    assert f[1] == pytest.approx(102.0, rel=0.01)


def test_relative_modes_equal_the_flexible_absolute_modes(vehicle):
    dl = vehicle.driveline
    w, _ = undamped_modes(mass_matrix(dl), stiffness_matrix(dl))
    f_abs = w[1:] / (2 * np.pi)
    f_rel = driveline_modes(dl, vehicle.damping).frequencies_hz
    np.testing.assert_allclose(f_rel, f_abs, rtol=1e-7)
    assert w[0] / w[-1] < 1e-6  # the rigid-body mode


def test_mode_shapes_are_mass_normalised_and_orthogonal_to_the_rigid_mode(vehicle):
    dl = vehicle.driveline
    res = driveline_modes(dl, vehicle.damping)
    m = mass_matrix(dl)
    np.testing.assert_allclose(res.shapes.T @ m @ res.shapes, np.eye(5), atol=1e-8)
    r = rigid_body_mode(dl)
    np.testing.assert_allclose(res.shapes.T @ m @ r, 0.0, atol=1e-8)


def test_modal_damping_ratios_are_five_percent(vehicle):
    z = driveline_modes(vehicle.driveline, vehicle.damping).damping_ratios
    np.testing.assert_allclose(z, 0.05, rtol=1e-9)


def test_receptance_matches_modal_superposition(vehicle):
    """Independent reference: rigid-body term plus the damped flexible-mode sum."""
    dl = vehicle.driveline
    m, k, c = mass_matrix(dl), stiffness_matrix(dl), damping_matrix(dl, vehicle.damping)
    res = driveline_modes(dl, vehicle.damping)
    wr = 2 * np.pi * res.frequencies_hz
    r = rigid_body_mode(dl)
    omega = 2 * np.pi * np.array([3.0, 60.0, 150.0, 700.0])
    h = receptance(m, c, k, omega, drive=0)
    for i, w in enumerate(omega):
        ref = -np.outer(r, r)[:, 0] / (w**2 * (r @ m @ r))
        for j in range(5):
            phi = res.shapes[:, j]
            ref = ref + phi * phi[0] / (wr[j] ** 2 - w**2 + 2j * 0.05 * wr[j] * w)
        np.testing.assert_allclose(h[:, i], ref, rtol=1e-8, atol=1e-12 * np.abs(ref).max())


def test_mobility_peaks_at_the_natural_frequencies(vehicle):
    f = np.geomspace(1, 1000, 4000)
    y = driveline_mobility(vehicle.driveline, vehicle.damping, f)
    mag = np.abs(y["input_shaft"])
    peaks = f[1:-1][(mag[1:-1] > mag[:-2]) & (mag[1:-1] > mag[2:])]
    for fn in (7.6, 60.6, 273.0):
        assert np.min(np.abs(peaks - fn)) / fn < 0.03


def test_modal_analysis_of_a_two_dof_system():
    m = np.diag([1.0, 2.0])
    k = np.array([[3.0, -1.0], [-1.0, 1.0]])
    c = 0.02 * k
    res = modal_analysis(m, c, k)
    lam = np.sort(np.linalg.eigvals(np.linalg.solve(m, k)).real)
    np.testing.assert_allclose((2 * np.pi * res.frequencies_hz) ** 2, lam, rtol=1e-12)
    np.testing.assert_allclose(res.damping_ratios, 0.01 * np.sqrt(lam), rtol=1e-6)


def test_frf_rejects_zero_frequency(vehicle):
    from hbtool.exceptions import ModelError

    with pytest.raises(ModelError, match="> 0 Hz"):
        driveline_mobility(vehicle.driveline, vehicle.damping, [0.0, 10.0])
