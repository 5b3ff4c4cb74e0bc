"""Matrix-free Jacobian and Newton-Krylov: the same derivative and the same solutions as the
dense path, a preconditioner that is exact on its coarse level, bad input rejected."""

from __future__ import annotations

import numpy as np
import pytest

from hbtool.eom.elements import CubicSpring
from hbtool.exceptions import ModelError
from hbtool.solvers.hb import krylov
from hbtool.solvers.hb.krylov import JacobianOperator, jacobian_operator
from hbtool.solvers.hb.residual import HBProblem
from hbtool.solvers.hb.solve import solve_periodic
from tests.test_hb_core import _element_cases, _system

RNG = np.random.default_rng(2024)


@pytest.mark.parametrize("name", list(_element_cases()))
@pytest.mark.parametrize("condense", [False, True])
@pytest.mark.parametrize("nu", [1, 2])
@pytest.mark.parametrize("mode", ["exact", "resolved"])
def test_operator_product_equals_the_dense_jacobian(name, condense, nu, mode):
    sysm = _system([_element_cases()[name], CubicSpring(np.eye(4)[2], 0.2)])
    dense = HBProblem(sysm, 7, 128, subharmonic=nu, condense=condense, jacobian=mode)
    free = HBProblem(sysm, 7, 128, subharmonic=nu, condense=condense, jacobian=mode, linear_solver="krylov")
    x = RNG.normal(size=dense.n_unknowns) * 0.6
    r, jac, dom = dense.residual(x, 1.3)
    r2, op, dom2 = free.residual(x, 1.3)
    assert isinstance(op, JacobianOperator)
    np.testing.assert_allclose(r2, r, rtol=0, atol=1e-13 * np.abs(r).max())
    np.testing.assert_allclose(dom2, dom, rtol=0, atol=1e-12 * np.abs(dom).max())
    v = RNG.normal(size=x.size)
    jv = jac @ v
    np.testing.assert_allclose(op.matvec(v), jv, rtol=0, atol=1e-12 * np.abs(jv).max())
    # scaled operator = scaled dense matrix
    xs, fs = RNG.uniform(0.5, 2.0, x.size), RNG.uniform(0.5, 2.0, x.size)
    js = jac * xs[None, :] / fs[:, None]
    np.testing.assert_allclose(op.scaled(xs, fs).matvec(v), js @ v, rtol=0, atol=1e-12 * np.abs(js @ v).max())


def test_preconditioner_is_the_exact_inverse_on_its_coarse_level():
    sysm = _system([_element_cases()["clutch"], CubicSpring(np.eye(4)[2], 0.2)])
    p = HBProblem(sysm, 6, 96)
    x = RNG.normal(size=p.n_unknowns) * 0.6
    _, jac, _ = p.residual(x, 1.1)
    v = RNG.normal(size=x.size)
    exact = jacobian_operator(p, x, 1.1, coarse_harmonics=6)  # H_c = H: the dense LU itself
    np.testing.assert_allclose(exact.precondition(jac @ v), v, rtol=1e-9, atol=1e-9)
    d, info = exact.solve(jac @ v)
    assert info == 0 and np.allclose(d, v, atol=1e-6)
    # a coarse level below H: GMRES has work to do and still reaches its tolerance
    part = jacobian_operator(p, x, 1.1, coarse_harmonics=2)
    assert not np.allclose(part.precondition(jac @ v), v, atol=1e-3)
    d, info = part.solve(jac @ v, rtol=1e-10)
    assert info == 0 and np.allclose(d, v, atol=1e-6)


def test_newton_krylov_finds_the_dense_newton_solution(monkeypatch):
    """The same orbit from the same start, with GMRES on a two-harmonic coarse level."""
    monkeypatch.setattr(krylov, "COARSE_HARMONICS", 2)
    sysm = _system([_element_cases()["backlash_tanh"], CubicSpring(np.eye(4)[2], 0.2)])
    kw = dict(harmonics=9, samples=256, tol=1e-10)
    direct = solve_periodic(sysm, 1.1, linear_solver="direct", **kw)
    free = solve_periodic(sysm, 1.1, linear_solver="krylov", **kw)
    assert direct.success and free.success, (direct.message, free.message)
    assert all("krylov" in st.label for st in free.stages)
    np.testing.assert_allclose(
        free.coefficients, direct.coefficients, rtol=0, atol=1e-8 * np.abs(direct.coefficients).max()
    )


def test_newton_krylov_records_gmres_work_and_auto_switches_by_size(monkeypatch):
    monkeypatch.setattr(krylov, "COARSE_HARMONICS", 2)
    sysm = _system([_element_cases()["backlash_tanh"], CubicSpring(np.eye(4)[2], 0.2)])
    kw = dict(harmonics=9, samples=256, tol=1e-10)
    free = solve_periodic(sysm, 1.1, linear_solver="krylov", **kw)
    assert free.success and all(st.gmres_iterations > 0 for st in free.stages)
    from hbtool.solvers.hb import homotopy as solve_module

    n = HBProblem(sysm, 9, 256).n_unknowns
    monkeypatch.setattr(solve_module, "KRYLOV_MIN_UNKNOWNS", n)  # this problem is "large"
    auto = solve_periodic(sysm, 1.1, linear_solver="auto", **kw)
    assert auto.success and all("krylov" in st.label for st in auto.stages)
    monkeypatch.setattr(solve_module, "KRYLOV_MIN_UNKNOWNS", n + 1)  # now it is not
    auto = solve_periodic(sysm, 1.1, linear_solver="auto", **kw)
    assert auto.success and not any("krylov" in st.label for st in auto.stages)


def test_newton_krylov_takes_the_least_norm_step_on_a_free_mean_position():
    """A mass inside a clearance it never closes: no force fixes its mean, the Jacobian is
    singular at the static harmonic. The dense path shifts its LU; so does the coarse level."""
    from hbtool.eom.elements import Backlash
    from hbtool.eom.system import HarmonicExcitation, MechanicalSystem

    free_mass = MechanicalSystem(
        mass=[[1.0]],
        damping=[[0.1]],
        stiffness=[[0.0]],
        elements=(Backlash([1.0], 10.0, 5.0, "tanh", 100.0),),
        excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]),
    )
    kw = dict(harmonics=5, samples=64, tol=1e-9)
    direct = solve_periodic(free_mass, 1.0, linear_solver="direct", **kw)
    free = solve_periodic(free_mass, 1.0, linear_solver="krylov", **kw)
    assert direct.success and free.success, (direct.message, free.message)
    np.testing.assert_allclose(free.coefficients[:, 1:], direct.coefficients[:, 1:], atol=1e-8)


def test_linear_solver_is_validated():
    sysm = _system([CubicSpring(np.eye(4)[0], 0.3)])
    with pytest.raises(ModelError, match="linear_solver"):
        HBProblem(sysm, 3, linear_solver="lu")
    with pytest.raises(ModelError, match="linear_solver"):
        solve_periodic(sysm, 1.0, harmonics=3, linear_solver="gmres")


def test_continuation_asks_for_the_dense_solver():
    from hbtool.solvers.hb.continuation import FrequencyParameter, continue_periodic

    sysm = _system([CubicSpring(np.eye(4)[0], 0.3)])
    p = HBProblem(sysm, 3, linear_solver="krylov")
    with pytest.raises(ModelError, match="linear_solver='direct'"):
        continue_periodic(FrequencyParameter(p), np.zeros(p.n_unknowns), 1.0, 1.1)


def test_newton_krylov_at_production_size_on_the_driveline():
    """H = 1200 on the driveline (7203 unknowns: ``linear_solver="auto"`` switches to GMRES there,
    its dense Jacobian would be 415 MB): the matrix-free Newton converges warm from H = 128 and
    lands on the same orbit (P-P deflections within 0.1 % of the dense H = 128 solution's,
    measured 1e-4)."""
    import hbtool
    from hbtool.driveline.hb import hb_metrics

    model = hbtool.driveline_model(hbtool.load_vehicle().case("C", "wot", 1800.0))
    base = solve_periodic(model.system, model.firing_omega, harmonics=128, jacobian="auto")
    assert base.success and not any("krylov" in s.label for s in base.stages)
    assert HBProblem(model.system, harmonics=1200).n_unknowns >= 7000
    big = solve_periodic(model.system, model.firing_omega, harmonics=1200, initial=base.coefficients, jacobian="auto")
    assert big.success, big.message
    assert big.residual < 1e-9 and all("krylov" in s.label for s in big.stages)
    m0, m1 = hb_metrics(base), hb_metrics(big)
    for k in ("engaged", "unloaded"):
        assert m1[k]["impact"] == m0[k]["impact"] == "none"
        assert m1[k]["pp_disp"] == pytest.approx(m0[k]["pp_disp"], rel=1e-3)
