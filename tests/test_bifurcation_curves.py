"""Fold and period-doubling boundaries in two parameters (hbtool.solvers.hb.bifurcation_curves):
the Duffing oscillator's fold curve against the single-harmonic amplitude equation through its
cusp, the period-doubling curve of a statically loaded Duffing oscillator joining its two
doublings, its orbits' Floquet multiplier at -1 by the monodromy matrix, and the extended
system's Jacobian against finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from hbtool.eom.elements import CubicSpring
from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
from hbtool.solvers.continuation import ContinuationOptions
from hbtool.solvers.hb.basis import HarmonicBasis
from hbtool.solvers.hb.bifurcation_curves import _Extended, continue_bifurcation_curve, solve_bifurcation
from hbtool.solvers.hb.continuation import FrequencyParameter, continue_periodic
from hbtool.solvers.hb.residual import HBProblem
from hbtool.solvers.hb.solve import solve_periodic
from hbtool.solvers.stability import monodromy_multipliers

ZETA = 0.1


def duffing(force: float, static: float = 0.0, damping: float = ZETA) -> MechanicalSystem:
    """q'' + c q' + q + q^3 = static + force cos(omega t)."""
    return MechanicalSystem(mass=[[1.0]], damping=[[damping]], stiffness=[[1.0]], elements=(CubicSpring([1.0], 1.0),),
                            excitation=HarmonicExcitation([static], [[force]], [[0.0]]))  # fmt: skip


def single_harmonic_force(omega, amplitude):
    """F of the single-harmonic balance A^2 [(1 - omega^2 + 3/4 A^2)^2 + (zeta omega)^2] = F^2."""
    s = amplitude**2
    return np.sqrt(s * ((1 - omega**2 + 0.75 * s) ** 2 + (ZETA * omega) ** 2))


def test_the_fold_curve_is_the_amplitude_equations_through_its_cusp():
    """At H = 1 (AFT exact for the cubic with 8 samples) HB is the amplitude equation, whose folds
    in omega at fixed F meet at a cusp: omega^2 - 1 = sqrt(3) zeta omega, F = 0.0516. The fold
    curve continued from F = 1 downwards turns there (a fold of the curve in F) and comes back up
    on the other fold, every point on the amplitude equation to 1e-9."""

    def build(force):
        return HBProblem(duffing(force), harmonics=1, samples=8)

    # Newton from there lands on the jump-down fold at F = 1 (amplitude 3.3)
    curve = continue_bifurcation_curve(build, "fold", np.array([0.0, 0.0, 1.9]), 1.95, 1.0, 0.01,
                                       ContinuationOptions(ds=0.02, ds_max=0.1, max_steps=400))  # fmt: skip
    amp = np.hypot(curve.coefficients[:, 1], curve.coefficients[:, 2])
    assert np.allclose(single_harmonic_force(curve.omega, amp), curve.parameter, rtol=1e-9)
    assert np.max(curve.test) < 1e-6  # dR/dx singular all along
    # the cusp: where the two fold branches of the amplitude equation meet
    om_c = (np.sqrt(3) * ZETA + np.sqrt(3 * ZETA**2 + 4)) / 2
    s_c = 2 * (om_c**2 - 1) / 2.25
    f_c = float(single_harmonic_force(om_c, np.sqrt(s_c)))
    turns = [p for p in curve.result.special_points if p.kind == "fold"]
    assert len(turns) == 1
    assert turns[0].located and turns[0].lam * 1.0 == pytest.approx(f_c, rel=1e-4)  # p_ref = |F start| = 1
    assert turns[0].x[-1] * 1.95 == pytest.approx(om_c, rel=1e-3)  # omega_ref = the start's
    assert curve.parameter.min() > f_c * (1 - 1e-9)  # no fold below the cusp
    # and back up to F = 1 on the other fold (the jump-up one), at a far smaller amplitude
    # (it leaves the F range on the side it started from: "out_of_bounds", not at F = 0.01)
    assert str(curve.status) == "out_of_bounds" and curve.parameter[-1] == pytest.approx(1.0)
    assert amp[0] > 3 * amp[-1]


def _doublings():
    """The statically loaded Duffing oscillator (c = 0.05, static 0.5, F = 2) doubles its period
    between omega = 1.307 and 1.416 (tests/test_switching.py)."""
    prob = HBProblem(duffing(2.0, 0.5, 0.05), harmonics=15)
    par = FrequencyParameter(prob)
    x0 = prob.reduce(solve_periodic(prob.system, 1.2, harmonics=15).coefficients)
    br = continue_periodic(par, x0, 1.2, 1.5, stability_method="sampled-monodromy")
    return [p for p in br.special_points if p.kind == "period-doubling"]


def test_the_period_doubling_curve_joins_the_two_doublings_and_has_a_multiplier_at_minus_one():
    """The period-doubling curve in (omega, F) from the doubling at omega = 1.307, F = 2 towards
    smaller F turns where the period-2 window closes and ends at F = 2 at the other doubling the
    frequency sweep located; along it the T-orbit's monodromy matrix has a multiplier at -1."""
    pd = _doublings()
    assert len(pd) == 2

    def build(force):
        return HBProblem(duffing(force, 0.5, 0.05), harmonics=15)

    curve = continue_bifurcation_curve(build, "period-doubling", pd[0].x, pd[0].lam, 2.0, 0.5,
                                       ContinuationOptions(ds=0.02, ds_max=0.1, max_steps=400))  # fmt: skip
    assert str(curve.status) == "out_of_bounds"  # back at F = 2, the side it started from
    # the sweep locates its doublings on the sampled monodromy's multiplier (N = 61 samples):
    # within 5e-4 of where the doubled problem's odd block is singular
    assert curve.omega[0] == pytest.approx(pd[0].lam, abs=5e-4)
    assert curve.parameter[-1] == pytest.approx(2.0) and curve.omega[-1] == pytest.approx(pd[1].lam, abs=5e-4)
    _, om, ok = solve_bifurcation(build, "period-doubling", pd[1].x, pd[1].lam, 2.0)
    assert ok and curve.omega[-1] == pytest.approx(om, abs=1e-7)
    assert curve.parameter.min() < 1.9  # it did go round
    b = HarmonicBasis(15, 31)
    for i in (curve.parameter.size // 3, curve.parameter.size // 2, 2 * curve.parameter.size // 3):
        c = HBProblem(duffing(curve.parameter[i], 0.5, 0.05), harmonics=15).expand(
            curve.coefficients[i], curve.omega[i]
        )
        q0, v0 = b.synthesize(c)[:, 0], b.synthesize(b.derivative(c, curve.omega[i]))[:, 0]
        mono = monodromy_multipliers(duffing(curve.parameter[i], 0.5, 0.05), curve.omega[i], q0, v0, periods=1)
        assert np.min(np.abs(np.asarray(mono.multipliers) + 1.0)) < 2e-3


@pytest.mark.parametrize("kind", ["fold", "period-doubling"])
def test_the_extended_jacobian_against_finite_differences(kind):
    """dF/du and dF/dmu of the extended system against central differences of F itself (the
    test function's gradient comes from Jacobians at displaced points, not from second
    derivatives of the law)."""

    def build(force):
        return HBProblem(duffing(force, 0.5, 0.05), harmonics=5, samples=32)

    prob = build(2.0)
    x0 = prob.reduce(solve_periodic(prob.system, 1.3, harmonics=5, samples=32).coefficients)
    ext = _Extended(build, kind, x0, 1.3, 2.0, 1e-6, 1e-3)
    u, mu = ext.scaled(x0, 1.3), 1.0
    f0, jac, dmu = ext(u, mu)
    h = 1e-6
    fd = np.column_stack([(ext(u + h * e, mu)[0] - ext(u - h * e, mu)[0]) / (2 * h) for e in np.eye(u.size)])
    scale = np.max(np.abs(fd), axis=1, keepdims=True) + 1e-12
    assert np.max(np.abs(jac - fd) / scale) < 1e-4
    fd_mu = (ext(u, mu + h)[0] - ext(u, mu - h)[0]) / (2 * h)
    assert np.max(np.abs(dmu - fd_mu) / (np.abs(fd_mu) + np.max(np.abs(fd_mu)) * 1e-3)) < 1e-3
