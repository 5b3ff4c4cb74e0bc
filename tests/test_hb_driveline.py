"""HB on the driveline: a no-impact case from a cold start, checked against the time domain."""

from __future__ import annotations

import numpy as np
import pytest

from hbtool.config import load_vehicle
from hbtool.driveline.hb import hb_metrics, solve_case
from hbtool.driveline.metrics import window_metrics
from hbtool.eom.driveline import driveline_model
from hbtool.solvers.hb.residual import HBProblem


def test_driveline_condenses_onto_the_three_nonlinear_coordinates():
    model = driveline_model(load_vehicle().case("A", "wot"))
    p = HBProblem(model.system, 16)
    assert p.condensed and p.retained.tolist() == [0, 2, 3]
    assert p.n_unknowns == 3 * 33


def test_driveline_jacobian_matches_finite_differences_at_a_physical_state():
    model = driveline_model(load_vehicle().case("C", "wot"))
    s = model.system
    p = HBProblem(s, 6, 256)
    rng = np.random.default_rng(3)
    c = np.zeros((5, p.basis.n_coef))
    c[:, 0] = [0.2, 0.017, 6.5e-5, 5.2e-5, -0.25]  # meshes in contact, clutch in stage 3-4
    c[:, 1:] = rng.normal(size=(5, p.basis.n_coef - 1)) * (s.dof_scale[:, None] * 0.05)
    x = p.reduce(c)
    om = model.firing_omega
    _, jac, dom = p.residual(x, om)
    h = 1e-6 * np.repeat(s.dof_scale[p.retained], p.basis.n_coef)
    cols = [
        (p.residual(x + h[i] * e, om, False)[0] - p.residual(x - h[i] * e, om, False)[0]) / (2 * h[i])
        for i, e in enumerate(np.eye(x.size))
    ]
    jfd = np.array(cols).T
    scale = np.abs(jac).max(axis=1, keepdims=True)
    assert np.max(np.abs(jac - jfd) / scale) < 1e-5


def test_no_impact_case_from_a_cold_start_is_validated_by_the_time_domain():
    case = load_vehicle().case("C", "wot")
    res = solve_case(case, harmonics=32, validate=True)
    sol = res.solution
    assert sol.success, sol.message
    assert sol.validation is not None and sol.validation.max_drift < 1e-2
    assert res.metrics["engaged"]["impact"] == "none" and res.metrics["unloaded"]["impact"] == "none"
    # HB and the 3-period time-domain window started on the HB orbit agree on the mesh deflection
    # range (measured: 0.07 % and 0.04 % at H = 32); the independent check from rest is in
    # tests/test_hb_references.py
    td = sol.validation.contact_metrics
    for name, key in (("engaged_mesh", "engaged"), ("unloaded_mesh", "unloaded")):
        assert abs(td[name]["pp_disp"] - res.metrics[key]["pp_disp"]) < 3e-3 * td[name]["pp_disp"]


@pytest.mark.slow
def test_no_impact_cases_match_the_time_domain_steady_state():
    from hbtool.solvers.timedomain import simulate_steady_state

    for clutch, cond in (("B", "wot"), ("C", "coast")):
        case = load_vehicle().case(clutch, cond)
        model = driveline_model(case)
        td = simulate_steady_state(model.system, model.firing_omega)
        tm = window_metrics(model.system, td)
        res = solve_case(case, harmonics=128)
        assert res.solution.success
        hm = hb_metrics(res.solution)
        for k in ("engaged", "unloaded"):
            assert hm[k]["impact"] == tm[k]["impact"]
            assert abs(hm[k]["pp_disp"] - tm[k]["pp_disp"]) < 0.02 * tm[k]["pp_disp"]
            assert abs(hm[k]["pp_accel"] - tm[k]["pp_accel"]) < 0.10 * tm[k]["pp_accel"]


def test_a_followed_orbit_is_checked_at_twice_its_harmonics():
    """The convergence check the period-2 follow-up gets: a solve at 2H, recorded as a check."""
    from hbtool.driveline.hb import check_at_double_h, hb_metrics
    from hbtool.solvers.hb.solve import solve_periodic

    case = load_vehicle().case("B", "wot", 1800.0)
    model = driveline_model(case)
    sol = solve_periodic(model.system, model.firing_omega, harmonics=12, start="static")
    assert sol.success
    # 12 -> 24 changes the P-P accelerations by more than 3 % (solve_case's docstring example)
    chk = check_at_double_h(sol, {"pp_disp": 5e-3, "pp_accel": 3e-2})
    assert not chk.success and chk.status == "not_settled"
    top = chk.levels[-1]
    assert top.harmonics == 24 and top.role == "check" and top.success and chk.solution is sol
    m, m2 = hb_metrics(sol), top.outputs
    worst = max(abs(m2[k]["pp_accel"] / m[k]["pp_accel"] - 1) for k in m)
    assert worst > 3e-2 and top.change == pytest.approx(worst, rel=1e-12)
    assert check_at_double_h(sol, {"pp_disp": 1.0, "pp_accel": 2 * worst}).success
