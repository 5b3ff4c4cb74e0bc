"""Grazing boundaries continued in two parameters (hbtool.solvers.hb.grazing): the extended
system's Jacobian against finite differences, and boundaries of linear oscillators with a stop
or a backlash against their closed forms (a linear orbit grazes where its amplitude reaches the
flank)."""

from __future__ import annotations

import numpy as np
import pytest

from hbtool.eom.elements import Backlash, UnilateralSpring
from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.solvers.continuation import ContinuationOptions
from hbtool.solvers.hb.grazing import (
    GrazingCondition,
    HeldFlank,
    _Extended,
    continue_grazing,
    grazing_function,
    held_problem,
)
from hbtool.solvers.hb.residual import HBProblem

H = 4
#: The corrector stops at a scaled residual of newton_tol (1e-9): the boundary is as exact as
#: that, times the conditioning of the extended system
RTOL = 10 * ContinuationOptions().newton_tol


def _stop(force: float, static: float = 0.0, stiffness: float = 100.0) -> HBProblem:
    """q'' + 0.1 q' + q + f_stop(q) = static + force cos(omega t), a stop at q = 1."""
    system = MechanicalSystem(
        mass=[[1.0]],
        damping=[[0.1]],
        stiffness=[[1.0]],
        elements=(UnilateralSpring([1.0], stiffness, 1.0),),
        excitation=HarmonicExcitation([static], [[force]], [[0.0]]),
    )
    return HBProblem(system, harmonics=H)


def _backlash(force: float) -> HBProblem:
    """Two masses: q1'' + 0.1 q1' + q1 + f(q1 - q2) = -0.5 + force cos(omega t), q2 held by a
    stiff spring, a backlash of half gap 1 between them (z = q1 - q2): the static load keeps
    the orbit off the upper flank while it reaches the lower one."""
    system = MechanicalSystem(
        mass=[[1.0, 0.0], [0.0, 1.0]],
        damping=[[0.1, 0.0], [0.0, 0.1]],
        stiffness=[[1.0, 0.0], [0.0, 1e6]],
        elements=(Backlash([1.0, -1.0], 50.0, 1.0),),
        excitation=HarmonicExcitation([-0.5, 0.0], [[force], [0.0]], [[0.0], [0.0]]),
    )
    return HBProblem(system, harmonics=H)


def test_the_extended_jacobian_is_the_finite_difference_one():
    """At an orbit in contact with the held flank (so the held law is active): dF/du exact, and
    dF/dp by the build's central difference, against a finite difference of F."""
    cond = GrazingCondition(0, +1, "contact")
    x0 = np.zeros(2 * H + 1)
    x0[0], x0[1], x0[2], x0[3] = 1.02, 0.01, 0.003, 0.002
    ext = _Extended(lambda f: _stop(f, static=3.0), cond, x0, 0.8, 0.5, 1e-6, 1e-3)
    u = ext.scaled(x0, 0.8)
    r, jac, dmu = ext(u, 1.0)
    eps = 1e-7
    fd = np.column_stack([(ext(u + eps * e, 1.0)[0] - ext(u - eps * e, 1.0)[0]) / (2 * eps) for e in np.eye(u.size)])
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-8)
    fd_mu = (ext(u, 1.0 + 1e-6)[0] - ext(u, 1.0 - 1e-6)[0]) / 2e-6
    np.testing.assert_allclose(dmu, fd_mu, rtol=1e-6, atol=1e-9)


def test_the_grazing_function_finds_the_extreme_between_samples():
    """z = 0.3 cos(t) + 0.9 sin(2t + 0.4): the extreme of the polynomial, not of its samples."""
    prob = _stop(1.0)
    c = np.zeros(2 * H + 1)
    c[1], c[3], c[4] = 0.3, 0.9 * np.sin(0.4), 0.9 * np.cos(0.4)
    from scipy.optimize import minimize_scalar

    def z(t):
        return 0.3 * np.cos(t) + 0.9 * np.sin(2 * t + 0.4)

    t = np.linspace(0.0, 2 * np.pi, 20001)
    for sign, held in ((-1.0, "free"), (1.0, "contact")):  # the maximum, then the minimum
        t0 = t[np.argmin(sign * z(t))]
        ref = minimize_scalar(lambda s, sign=sign: sign * z(s), bounds=(t0 - 1e-3, t0 + 1e-3), method="bounded",
                              options={"xatol": 1e-12})  # fmt: skip
        g, _ = grazing_function(prob, GrazingCondition(0, 1, held))(c)
        assert g == pytest.approx(z(ref.x) - 1.0, abs=1e-12)
        assert abs(g - (sign * np.min(sign * z(prob.basis.times(1.0))) - 1.0)) > 1e-4  # not the samples' extreme


def test_the_free_side_boundary_through_resonance_is_the_closed_form():
    """The stop at q = 1 is first touched where F = |1 - omega^2 + 0.1 i omega|: traced from
    omega = 0.5 down through the fold of F at resonance (F = 0.0999) and up to omega = 1.5."""
    x0 = np.zeros(2 * H + 1)
    x0[1] = 1.0
    curve = continue_grazing(
        _stop,
        GrazingCondition(0, 1, "free"),
        x0,
        0.5,
        0.75,
        0.01,
        ContinuationOptions(ds=0.02, ds_max=0.1),
        omega_bounds=(0.2, 1.5),
        p_bounds=(0.01, 2.0),
    )
    assert str(curve.status) == "stopped" and "left the frequency range" in curve.message
    exact = np.abs(1.0 - curve.omega**2 + 0.1j * curve.omega)
    np.testing.assert_allclose(curve.parameter, exact, rtol=RTOL)
    assert curve.parameter.min() < 0.1001 and curve.omega.max() > 1.4  # through the fold at resonance
    assert any(p.kind == "fold" for p in curve.result.special_points)


def test_the_contact_side_boundary_with_a_preload_is_the_closed_form():
    """A static load 3 holds the mass on the stop (static q = 103/101); the orbit first leaves
    the stop where its amplitude on the stiffened system, F / |101 - omega^2 + 0.1 i omega|,
    equals the static overlap 2/101: a boundary continued in the stop's stiffness at fixed F."""
    force = 1.0

    def build(k):
        return _stop(force, static=3.0, stiffness=k)

    def exact_force(k, om):  # F on the boundary for stop stiffness k at omega
        overlap = (3.0 + k) / (1.0 + k) - 1.0
        return overlap * np.abs(1.0 + k - om**2 + 0.1j * om)

    # start: at omega = 2, the k with exact_force(k, 2) = 1, by a coarse guess corrected by Newton
    x0 = np.zeros(2 * H + 1)
    x0[0], x0[1] = 1.02, 0.02
    curve = continue_grazing(build, GrazingCondition(0, 1, "contact"), x0, 2.0, 100.0, 200.0, omega_bounds=(0.0, 20.0))
    assert curve.parameter.size > 3
    np.testing.assert_allclose(exact_force(curve.parameter, curve.omega), force, rtol=RTOL)


def test_a_backlash_flank_boundary_is_the_closed_form():
    """The lower flank of a backlash (half gap 1) on a linear oscillator with mean deflection
    -0.5 is reached where the amplitude F / |1 - omega^2 + 0.1 i omega| is 0.5 (the held side
    moves not at all: no force reaches it before contact)."""
    x0 = np.zeros(2 * (2 * H + 1))
    x0[0], x0[1] = -0.5, 0.5
    curve = continue_grazing(_backlash, GrazingCondition(0, -1, "free"), x0, 0.6, 0.33, 0.45, omega_bounds=(0.1, 0.95))
    assert curve.parameter.size > 3
    exact = 0.5 * np.abs(1.0 - curve.omega**2 + 0.1j * curve.omega)
    np.testing.assert_allclose(curve.parameter, exact, rtol=RTOL)


def test_held_flanks_reject_what_they_cannot_hold():
    stop = UnilateralSpring([1.0], 10.0, 1.0)
    with pytest.raises(ModelError, match="flank"):
        HeldFlank(stop, -1, "free")
    with pytest.raises(ModelError, match="exact"):
        HeldFlank(UnilateralSpring([1.0], 10.0, 1.0, "softplus", 100.0), 1, "free")
    with pytest.raises(ModelError, match="held"):
        HeldFlank(stop, 1, "stuck")
    with pytest.raises(ModelError, match="no element 3"):
        held_problem(_stop(1.0), GrazingCondition(3, 1, "free"))
