"""High-level HB solve, convergence control, post-processing and the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hbtool.cli import main
from hbtool.eom.elements import Backlash, CubicSpring, TanhFriction
from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.solvers.hb.basis import HarmonicBasis
from hbtool.solvers.hb.convergence import converge_harmonics
from hbtool.solvers.hb.homotopy import homotopy_path
from hbtool.solvers.hb.laws import RateScaled, rate_scaled
from hbtool.solvers.hb.solve import solve_periodic


def _sdof(c, k, element, f):
    exc = HarmonicExcitation(np.zeros(1), np.array([[f]]), np.zeros((1, 1)))
    return MechanicalSystem(np.eye(1), np.array([[c]]), np.array([[k]]), (element,), exc)


def _td_last_period(sysm, om, periods, grid=2048, y0=(0.0, 0.0), **kw):
    el = sysm.elements[0]
    c, k, f = sysm.damping[0, 0], sysm.stiffness[0, 0], sysm.excitation.cos[0, 0]

    def rhs(t, y):
        return [y[1], f * np.cos(om * t) - c * y[1] - k * y[0] - el.law(np.array([y[0]]), np.array([y[1]]))[0][0]]

    T = 2 * np.pi / om
    t = (periods - 1) * T + np.arange(grid) * T / grid
    sol = solve_ivp(rhs, (0, periods * T), list(y0), t_eval=t, **kw)
    return sol.y[0]


def _half_range(x):
    return 0.5 * (np.max(x) - np.min(x))


def _hb_samples(sol, grid=2048):
    return HarmonicBasis(sol.harmonics, grid).synthesize(sol.coefficients[0])


def test_duffing_matches_time_domain():
    sysm = _sdof(0.05, 1.0, CubicSpring(np.ones(1), 0.1), 0.18)
    sol = solve_periodic(sysm, 1.4, harmonics=15, initial=np.zeros((1, 3)), tol=1e-12)
    assert sol.success, sol.message
    # 5 % damping: 400 periods leave a transient of exp(-0.025 * 400 * 2 pi / 1.4) ~ 1e-20
    q = _td_last_period(sysm, 1.4, 400, method="DOP853", rtol=1e-12, atol=1e-12)
    a_td, a_hb = _half_range(q), _half_range(_hb_samples(sol))
    assert abs(a_hb - a_td) / a_td < 1e-6


def test_clearance_with_exact_law_matches_time_domain():
    sysm = _sdof(0.1, 0.0, Backlash(np.ones(1), 1.0, 0.5), 0.5)
    sol = solve_periodic(sysm, 0.8, harmonics=32, initial=np.array([[0.0, 1.0, 0.0]]))
    assert sol.success, sol.message
    q = _td_last_period(sysm, 0.8, 150, method="DOP853", rtol=1e-10, atol=1e-10)
    a_td, a_hb = _half_range(q), _half_range(_hb_samples(sol))
    assert abs(a_hb - a_td) / a_td < 1e-3


def test_failure_is_reported_not_raised():
    sysm = _sdof(0.05, 1.0, CubicSpring(np.ones(1), 0.1), 0.18)
    sol = solve_periodic(sysm, 1.2, harmonics=9, initial=np.array([[0.0, 3.0, 0.0]]), max_iter=1)
    assert not sol.success
    assert sol.status == "max_iterations" and sol.message
    assert sol.stages and sol.stages[-1].iterations == 1


def test_bad_arguments_raise_model_error():
    sysm = _sdof(0.05, 1.0, CubicSpring(np.ones(1), 0.1), 0.18)
    with pytest.raises(ModelError, match="omega"):
        solve_periodic(sysm, -1.0)
    with pytest.raises(ModelError, match="start"):
        solve_periodic(sysm, 1.0, start="guess")
    with pytest.raises(ModelError, match="initial must have shape"):
        solve_periodic(sysm, 1.0, initial=np.zeros((2, 3)))
    with pytest.raises(ModelError, match="harmonics"):
        converge_harmonics(sysm, 1.0, lambda s: 0.0, harmonics=(8, 4))


def test_warm_start_accepts_any_number_of_harmonics():
    sysm = _sdof(0.05, 1.0, CubicSpring(np.ones(1), 0.1), 0.18)
    ref = solve_periodic(sysm, 1.0, harmonics=21, initial=np.zeros((1, 3)), tol=1e-12)
    low = solve_periodic(sysm, 1.0, harmonics=5, initial=ref.coefficients, tol=1e-12)
    high = solve_periodic(sysm, 1.0, harmonics=25, initial=low.coefficients, tol=1e-12)
    assert ref.success and low.success and high.success
    assert ref.start == "given" and high.coefficients.shape == (1, 51)
    assert np.allclose(high.coefficients[:, :43], ref.coefficients, atol=1e-9)


def test_convergence_control_reports_the_harmonics_it_needed():
    sysm = _sdof(0.02, 1.0, TanhFriction(np.ones(1), 0.05, 0.01), 0.1)
    res = converge_harmonics(
        sysm,
        1.0,
        lambda s: _half_range(_hb_samples(s)),
        rtol=1e-3,
        harmonics=(4, 8, 16, 32),
        initial=np.array([[0.0, 0.5, 0.0]]),
    )
    assert res.success and res.status == "settled", res.message
    assert res.solution.harmonics == res.harmonics_tried[-1]
    assert res.changes[-1] < 1e-3 and (len(res.changes) < 2 or not res.changes[-2] < 1e-3)


def test_rate_scaling_is_the_identity_at_one_and_scales_the_switch():
    el = TanhFriction(np.ones(1), 0.05, 0.01)
    assert rate_scaled((el,), 1.0)[0] is el
    rs = RateScaled(el, 0.1)
    v = np.linspace(-0.05, 0.05, 11)
    f, _, gv = rs.law(np.zeros_like(v), v)
    f_ref, _, gv_ref = TanhFriction(np.ones(1), 0.05, 0.1).law(np.zeros_like(v), v)
    assert np.allclose(f, f_ref) and np.allclose(gv, gv_ref)
    with pytest.raises(ModelError):
        RateScaled(el, 0.0)


def test_homotopy_path_ends_at_the_laws_as_given():
    sysm = _sdof(0.1, 0.0, Backlash(np.ones(1), 1.0, 0.5), 0.5)
    path = homotopy_path(sysm, 128, cold=True)
    assert path[-1] == (128, 1.0, 0.0)
    assert path[0][0] == 32 and path[0][2] > 0
    assert homotopy_path(_sdof(0.05, 1.0, CubicSpring(np.ones(1), 0.1), 0.18), 16, cold=True) == [(16, 1.0, 0.0)]


def test_orbit_acceleration_satisfies_the_equation_of_motion():
    sysm = _sdof(0.05, 1.0, CubicSpring(np.ones(1), 0.1), 0.18)
    sol = solve_periodic(sysm, 0.8, harmonics=15, initial=np.zeros((1, 3)), tol=1e-12)
    o = sol.orbit(512)
    res = o.qddot + 0.05 * o.qdot + o.q + 0.1 * o.q**3 - 0.18 * np.cos(0.8 * o.t)
    assert np.abs(res).max() < 1e-12
    # converged smooth case: the series acceleration agrees with the EOM one
    assert np.abs(o.qddot - o.qddot_series).max() < 1e-8


def test_cli_hb_json(capsys):
    code = main(["hb", "--clutch", "C", "--condition", "wot", "--harmonics", "32", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["converged"] is True
    for key in ("engaged", "unloaded", "residual", "harmonics", "time_samples", "iterations", "wall_time_s"):
        assert key in out
    assert out["harmonics"] == 32 and out["time_samples"] == 512
    assert out["engaged"]["impact"] == "none" and out["unloaded"]["impact"] == "none"


def test_cli_hb_follows_the_period_doubling_of_b_coast(capsys):
    # B-coast at the paper's 3000 r/min: the T-periodic HB orbit (no impacts) exists but is
    # unstable (validation/results/hb_stability.md: monodromy multiplier -1.16); the time
    # domain from rest settles after ~1000 periods on a period-2 orbit with single-sided
    # impacts every second period. hb must report that orbit, confirmed by its guard.
    code = main(["hb", "--clutch", "B", "--condition", "coast", "--harmonics", "128", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["converged"] is True
    assert out["period_multiple"] == 2 and out["stability"]["stable"] is True
    assert out["unloaded"]["impact"] == "single-sided" and out["unloaded"]["impacts_per_period"] == 0.5
    t_orbit = out["unstable_t_orbit"]
    assert t_orbit["unloaded"]["impact"] == "none"
    assert t_orbit["stability"]["stable"] is False and t_orbit["stability"]["instability"] == "period-doubling"
    assert 1.1 < t_orbit["stability"]["max_multiplier"] < 1.25
    # without the follow-up the unstable T-orbit is reported, flagged
    main(["hb", "--clutch", "B", "--condition", "coast", "--harmonics", "64", "--no-period-doubling", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert out["period_multiple"] == 1 and out["stability"]["stable"] is False
    main(["hb", "--clutch", "C", "--condition", "wot", "--harmonics", "32", "--json"])
    assert json.loads(capsys.readouterr().out)["stability"]["stable"] is True


def test_cli_hb_rejects_bad_harmonics(capsys):
    assert main(["hb", "--harmonics", "0"]) == 3
    assert "harmonics" in capsys.readouterr().err


def test_subharmonic_basis_reproduces_the_harmonic_solution():
    # a T-periodic orbit is also 2T-periodic: with nu = 2 the odd basis harmonics vanish and the
    # even ones equal the nu = 1 harmonics
    sysm = _sdof(0.05, 1.0, CubicSpring(np.ones(1), 0.1), 0.18)
    one = solve_periodic(sysm, 1.4, harmonics=9, initial=np.zeros((1, 3)), tol=1e-12)
    two = solve_periodic(sysm, 1.4, harmonics=18, subharmonic=2, initial=np.zeros((1, 3)), tol=1e-12)
    assert one.success and two.success
    c2 = two.coefficients[0]
    odd = np.concatenate([c2[2 * k - 1 : 2 * k + 1] for k in range(1, 19, 2)])
    even = np.concatenate([[c2[0]]] + [c2[2 * k - 1 : 2 * k + 1] for k in range(2, 19, 2)])
    assert np.abs(odd).max() < 1e-10
    assert np.allclose(even, one.coefficients[0], atol=1e-10)


def test_resolved_jacobian_changes_the_path_not_the_solution():
    sysm = _sdof(0.02, 1.0, TanhFriction(np.ones(1), 0.05, 0.01), 0.1)
    g = np.array([[0.0, 0.5, 0.0]])
    a = solve_periodic(sysm, 1.0, harmonics=16, initial=g, jacobian="exact", tol=1e-11)
    b = solve_periodic(sysm, 1.0, harmonics=16, initial=g, jacobian="resolved", tol=1e-11, max_iter=200)
    assert a.success and b.success, (a.message, b.message)
    assert np.abs(a.coefficients - b.coefficients).max() < 1e-9
