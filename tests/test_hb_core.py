"""Generic harmonic-balance core: transforms, AFT Jacobians, condensation, linear FRF, input checks."""

from __future__ import annotations

import numpy as np
import pytest

from hbtool.config import load_vehicle
from hbtool.eom.elements import Backlash, ClutchElement, CubicSpring, TanhFriction, UnilateralSpring
from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.solvers.hb.basis import HarmonicBasis, default_samples, minimum_samples
from hbtool.solvers.hb.newton import newton
from hbtool.solvers.hb.residual import HBProblem

RNG = np.random.default_rng(12345)


def _system(elements, n=4):
    m = np.array([[1.0, 0.2, 0, 0], [0.2, 2.0, 0.1, 0], [0, 0.1, 1.5, 0], [0, 0, 0, 1.0]])[:n, :n]
    k = np.array([[3.0, -1, 0, 0], [-1, 2, -1, 0], [0, -1, 2, -1], [0, 0, -1, 1]])[:n, :n]
    c = 0.05 * k + 0.01 * m
    exc = HarmonicExcitation(
        np.r_[0.1, np.zeros(n - 2), 0.05],
        np.array([np.r_[1.0, np.zeros(n - 2), 0.3], np.r_[0.0, 0.2, np.zeros(n - 2)]]),
        np.array([np.r_[0.0, 0.5, np.zeros(n - 2)], np.r_[0.1, np.zeros(n - 1)]]),
    )
    return MechanicalSystem(m, c, k, tuple(elements), exc)


def _element_cases():
    e = np.eye(4)
    clutch = load_vehicle().clutches["A"]
    return {
        "cubic": CubicSpring(e[0], 0.3),
        "unilateral": UnilateralSpring(e[0] - e[2], 4.0, 0.1),
        "backlash_exact": Backlash(e[0], 5.0, 0.2),
        "backlash_tanh": Backlash(e[0], 5.0, 0.2, "tanh", 30.0),
        "friction": TanhFriction(e[0] - e[2], 0.1, 0.05),
        # a scaled-down clutch law: a few rad and rad/s excursions cross every stage
        "clutch": ClutchElement(0.1 * e[0], clutch),
    }


def _fd_check(p: HBProblem, omega: float, x: np.ndarray, eps: float) -> tuple[float, float]:
    _, jac, dom = p.residual(x, omega)
    cols = [
        (p.residual(x + eps * u, omega, False)[0] - p.residual(x - eps * u, omega, False)[0]) / (2 * eps)
        for u in np.eye(x.size)
    ]
    jfd = np.array(cols).T
    dfd = (p.residual(x, omega + eps, False)[0] - p.residual(x, omega - eps, False)[0]) / (2 * eps)
    return float(np.abs(jac - jfd).max() / np.abs(jac).max()), float(np.abs(dom - dfd).max() / np.abs(dom).max())


@pytest.mark.parametrize("name", list(_element_cases()))
@pytest.mark.parametrize("condense", [False, True])
@pytest.mark.parametrize("nu", [1, 2])
def test_jacobian_matches_finite_differences(name, condense, nu):
    el = _element_cases()[name]
    extra = CubicSpring(np.eye(4)[2], 0.2)  # a second element so that two coordinates are nonlinear
    sysm = _system([el, extra])
    p = HBProblem(sysm, 5, 96, subharmonic=nu, condense=condense)
    assert p.condensed is condense
    assert p.n_retained == (2 if condense else 4)
    x = RNG.normal(size=p.n_unknowns) * 0.6
    ej, eo = _fd_check(p, 1.3, x, 1e-6)
    # central differences of a smooth map: truncation ~eps^2, round-off ~1e-16/eps
    assert ej < 1e-6, ej
    assert eo < 1e-6, eo


def test_product_matrix_equals_explicit_sampling():
    b = HarmonicBasis(6, 40)
    g = RNG.normal(size=40)
    tau = 2 * np.pi * np.arange(40) / 40
    phi = np.ones((13, 40))
    phi[1::2] = np.cos(np.outer(np.arange(1, 7), tau))
    phi[2::2] = np.sin(np.outer(np.arange(1, 7), tau))
    psi = 2.0 * phi / 40
    psi[0] = 1.0 / 40
    explicit = psi @ (g[:, None] * phi.T)
    assert np.allclose(b.product_matrix(g), explicit, rtol=0, atol=1e-13)


def _cubic_coefficients_exact(b: HarmonicBasis, c: np.ndarray) -> np.ndarray:
    """Coefficients of x^3 up to H by convolving the two-sided spectrum (no sampling)."""
    h = b.harmonics
    xc = b.to_complex(c)
    two = np.concatenate([np.conj(xc[:0:-1]) / 2, [xc[0]], xc[1:] / 2])  # e^{ik tau}, k=-H..H
    cube = np.convolve(np.convolve(two, two), two)  # k = -3H..3H
    mid = 3 * h
    pos = cube[mid : mid + h + 1].copy()
    pos[1:] *= 2
    return b.from_complex(pos)


@pytest.mark.parametrize("h", [1, 4, 9])
def test_aft_is_exact_for_a_cubic_at_the_antialiasing_bound(h):
    n = minimum_samples(h, [3])
    assert n == 4 * h + 1
    b = HarmonicBasis(h, n)
    c = RNG.normal(size=b.n_coef)
    exact = _cubic_coefficients_exact(b, c)
    aft = b.analyze(b.synthesize(c) ** 3)
    assert np.allclose(aft, exact, rtol=0, atol=1e-12 * np.abs(exact).max())
    # one sample fewer aliases the 3H harmonics back onto the retained ones
    b_short = HarmonicBasis(h, n - 1)
    short = b_short.analyze(b_short.synthesize(c) ** 3)
    assert np.abs(short - exact).max() > 1e-3 * np.abs(exact).max()


def test_transforms_roundtrip_and_derivative():
    b = HarmonicBasis(7, 64)
    c = RNG.normal(size=b.n_coef)
    assert np.allclose(b.analyze(b.synthesize(c)), c, atol=1e-14)
    om = 2.5
    t = b.times(om)
    k = np.arange(1, 8)
    x = c[0] + np.cos(np.outer(t, k * om)) @ c[1::2] + np.sin(np.outer(t, k * om)) @ c[2::2]
    xd = (-np.sin(np.outer(t, k * om)) * k * om) @ c[1::2] + (np.cos(np.outer(t, k * om)) * k * om) @ c[2::2]
    assert np.allclose(b.synthesize(c), x, atol=1e-13)
    assert np.allclose(b.synthesize(b.derivative(c, om)), xd, atol=1e-12)
    assert np.allclose(b.derivative_matrix(om) @ c, b.derivative(c, om))


def test_sampling_rule():
    assert default_samples(10, [3]) >= 41
    assert default_samples(10, [None]) >= 160
    assert default_samples(10, [3, None]) == default_samples(10, [None])
    assert minimum_samples(10, []) == 21


@pytest.mark.parametrize("condense", [False, True])
def test_linear_system_reproduces_analytic_frf(condense):
    # a linear system with a zero-coefficient element on coordinate 0 so condensation applies
    sysm = _system([CubicSpring(np.eye(4)[0], 0.0)])
    om = 1.3
    p = HBProblem(sysm, 4, None, condense=condense)
    x0 = np.zeros(p.n_unknowns)
    r = newton(lambda x, j: p.residual(x, om, j)[:2], x0, p.scale, p.force_scale(x0, om), tol=1e-14)
    assert r.success
    q = p.expand(r.x, om)
    exc = sysm.excitation
    assert np.allclose(q[:, 0], np.linalg.solve(sysm.stiffness, exc.mean), rtol=1e-10, atol=0)
    for k in (1, 2):
        z = sysm.stiffness - (k * om) ** 2 * sysm.mass + 1j * k * om * sysm.damping
        ref = np.linalg.solve(z, exc.cos[k - 1] - 1j * exc.sin[k - 1])
        got = q[:, 2 * k - 1] - 1j * q[:, 2 * k]
        assert np.abs(got - ref).max() <= 1e-10 * np.abs(ref).max()
    assert np.abs(q[:, 5:]).max() <= 1e-12 * np.abs(q).max()  # unforced harmonics stay zero


def test_condensed_and_full_solutions_agree():
    sysm = _system([CubicSpring(np.eye(4)[0], 0.3), TanhFriction(np.eye(4)[0] - np.eye(4)[2], 0.1, 0.05)])
    sols = []
    for condense in (True, False):
        p = HBProblem(sysm, 9, 128, condense=condense)
        x0 = np.zeros(p.n_unknowns)
        r = newton(lambda x, j, p=p: p.residual(x, 1.3, j)[:2], x0, p.scale, p.force_scale(x0, 1.3), tol=1e-12)
        assert r.success, r.message
        sols.append(p.expand(r.x, 1.3))
    assert np.abs(sols[0] - sols[1]).max() < 1e-10 * np.abs(sols[1]).max()


def test_bad_input_is_rejected_with_a_clear_message():
    sysm = _system([CubicSpring(np.eye(4)[0], 0.3)])
    with pytest.raises(ModelError, match="harmonics H must be an integer >= 1"):
        HBProblem(sysm, 0)
    with pytest.raises(ModelError, match=r"below the minimum 41 for H = 10 with polynomial degree 3"):
        HBProblem(sysm, 10, 40)
    with pytest.raises(ModelError, match="nonsmooth"):
        HBProblem(_system([Backlash(np.eye(4)[0], 1.0, 0.1)]), 10, 30)
    with pytest.raises(ModelError, match="acts on 3 coordinates but the system has 4"):
        HBProblem(sysm, 5, elements=[CubicSpring(np.ones(3), 1.0)])
    with pytest.raises(ModelError, match="acts on 3 coordinates but the system has 4"):
        _system([CubicSpring(np.ones(3), 1.0)])
    with pytest.raises(ModelError, match="cannot represent the excitation"):
        HBProblem(sysm, 1)
    with pytest.raises(ModelError, match="subharmonic"):
        HBProblem(sysm, 5, subharmonic=0)
    with pytest.raises(ModelError, match="condensation needs"):
        HBProblem(_system([CubicSpring(np.ones(4), 1.0)]), 5, condense=True)


def test_newton_reports_failure_without_raising():
    sysm = _system([CubicSpring(np.eye(4)[0], 5.0)])
    p = HBProblem(sysm, 5)
    x0 = np.zeros(p.n_unknowns)
    r = newton(lambda x, j: p.residual(x, 1.3, j)[:2], x0, p.scale, p.force_scale(x0, 1.3), tol=1e-14, max_iter=1)
    assert not r.success and r.status == "max_iterations" and "1 iterations" in r.message
    r = newton(lambda x, j: (np.full(x.size, np.nan), np.eye(x.size)), x0, p.scale, p.force_scale(x0, 1.3))
    assert not r.success and r.status == "non_finite"
