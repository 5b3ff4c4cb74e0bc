"""Equations of motion: deformation matrix, rigid-body mode, relative system, sign conventions."""

import numpy as np
import pytest
from scipy.optimize import brentq

from hbtool.eom.driveline import deformation_matrix, driveline_model, rigid_body_mode


@pytest.fixture(scope="module")
def model(vehicle):
    return driveline_model(vehicle.case("A", "wot"))


def test_rigid_body_mode_is_exactly_null(model):
    p = model.deformation
    r = rigid_body_mode(model.case.driveline)
    assert np.max(np.abs(p @ r)) < 1e-16
    assert np.max(np.abs(model.damping_abs @ r)) < 1e-12 * np.max(np.abs(model.damping_abs))
    assert np.max(np.abs(model.stiffness_abs @ r)) < 1e-9 * np.max(np.abs(model.stiffness_abs))


def test_stiffness_matrix_matches_eq4(vehicle):
    from hbtool.eom.driveline import stiffness_matrix

    dl = vehicle.driveline
    r = dl.radius
    kc, ki, kg, kv = 1838.0, 1.0e4, 2.7e8, 663.0
    expected = np.array(
        [
            [kc, -kc, 0, 0, 0, 0],
            [-kc, kc + ki, -ki, 0, 0, 0],
            [
                0,
                -ki,
                ki + kg * (r.unloaded_input**2 + r.engaged_input**2),
                kg * r.unloaded_input * r.unloaded_gear,
                kg * r.engaged_input * r.engaged_output,
                0,
            ],
            [0, 0, kg * r.unloaded_input * r.unloaded_gear, kg * r.unloaded_gear**2, 0, 0],
            [0, 0, kg * r.engaged_input * r.engaged_output, 0, kg * r.engaged_output**2 + kv, -kv],
            [0, 0, 0, 0, -kv, kv],
        ]
    )
    np.testing.assert_allclose(stiffness_matrix(dl), expected, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("clutch, condition", [("A", "wot"), ("B", "coast")])
def test_relative_system_reproduces_the_absolute_equations(vehicle, clutch, condition):
    """P theta'' from the absolute equations equals d'' of the closed relative system."""
    m = driveline_model(vehicle.case(clutch, condition))
    sys = m.system
    rng = np.random.default_rng(3)
    p = m.deformation
    w = m.firing_omega
    for _ in range(5):
        theta = rng.normal(size=6) * np.array([0.3, 0.05, 0.01, 0.01, 0.01, 0.1])
        thetadot = rng.normal(size=6) * 5.0
        t = rng.uniform(0, 0.05)
        d, ddot = p @ theta, p @ thetadot
        f = sys.nonlinear_force(d, ddot) + sys.stiffness @ d  # element forces incl. linear springs
        torque = np.zeros(6)
        torque[0] = m.case.torque(t, w)
        torque += m.case.drags.body_torques()
        thetadd = np.linalg.solve(m.mass_abs, -p.T @ f - m.damping_abs @ thetadot + torque)
        np.testing.assert_allclose(
            sys.acceleration(t, d, ddot, w), p @ thetadd, rtol=1e-9, atol=1e-9 * np.abs(p @ thetadd).max()
        )
        # adding a rigid rotation changes nothing in d
        r = rigid_body_mode(m.case.driveline)
        np.testing.assert_allclose(p @ (theta + 7.0 * r), d, atol=1e-15)


def _static_mesh_deflection(model, index):
    force = model.system.excitation.mean[index]
    law = model.system.elements[
        [e.name for e in model.system.elements].index("engaged_mesh" if index == 2 else "unloaded_mesh")
    ].law
    return brentq(lambda r: law(np.array([r]), np.array([0.0]))[0][0] - force, -1e-2, 1e-2, xtol=1e-16)


def test_mean_engaged_mesh_deflection_under_wot_is_on_the_drive_side(vehicle):
    half = 0.5 * vehicle.driveline.mesh.backlash
    for clutch in "ABC":
        m = driveline_model(vehicle.case(clutch, "wot"))
        assert _static_mesh_deflection(m, 2) > half
        assert _static_mesh_deflection(m, 3) > half  # drag keeps the unloaded gear on its drive flank


def test_mean_engaged_mesh_deflection_under_coast_is_on_the_coast_side(vehicle):
    half = 0.5 * vehicle.driveline.mesh.backlash
    m = driveline_model(vehicle.case("A", "coast"))
    assert _static_mesh_deflection(m, 2) < -half


def test_element_damping_option(vehicle):
    from hbtool.config import load_vehicle

    v = load_vehicle(overrides=["damping.model=element", "damping.element=[1.0, 2.0, 30.0, 40.0, 5.0]"])
    m = driveline_model(v.case("A", "wot"))
    np.testing.assert_allclose(m.system.damping, np.diag([1.0, 2.0, 30.0, 40.0, 5.0]))
    p = deformation_matrix(v.driveline)
    np.testing.assert_allclose(m.damping_abs, p.T @ np.diag([1.0, 2.0, 30.0, 40.0, 5.0]) @ p)
