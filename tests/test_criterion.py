"""Tests of the 5DOF linear rattle criterion (hbtool.solvers.criterion, spec section 9).

Reference values come from outside the code under test: the spec's printed formulas (typed in
here), an independent numerical reduction of the 6DOF matrices of hbtool.eom, statics by
hand, and numpy linear solves.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import sympy as sp

from hbtool.cli import main
from hbtool.config import load_vehicle
from hbtool.driveline import criterion as dcrit
from hbtool.driveline.linear import driveline_modes
from hbtool.eom.damping import modal_damping_matrix
from hbtool.eom.driveline import body_torques, mass_matrix, stiffness_matrix
from hbtool.exceptions import ModelError
from hbtool.solvers import criterion as crit


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="module")
def fn():
    return crit.criterion_functions()


def numeric_reduction(case, k_c):
    """Fold the 6DOF matrices of hbtool.eom numerically (engaged pair rigid, vehicle referred).

    Returns K5*, T_M5, the unit forcing vector, M5, K5, P5 and the 5DOF mean load.
    """
    dl = replace(case.driveline, clutch_stiffness=k_c)
    m6 = mass_matrix(dl)
    k6 = stiffness_matrix(dl, k_c)
    re = dl.engaged_ratio
    t = np.zeros((6, 5))
    t[[0, 1, 2, 3], [0, 1, 2, 3]] = 1.0
    t[4, 2] = -re  # th_o = -(R_ie/R_oe) th_i
    t[5, 4] = -re  # th_VE2 = -(R_ie/R_oe) th_VE3
    m5 = t.T @ m6 @ t
    k5 = t.T @ k6 @ t
    mean6, _, _ = body_torques(case)
    f5 = t.T @ mean6
    r = dl.radius
    p5 = np.array(
        [[1.0, -1, 0, 0, 0], [0, 1, -1, 0, 0], [0, 0, r.unloaded_input, r.unloaded_gear, 0], [0, 0, 1, 0, -1]]
    )
    m5i = np.linalg.inv(m5)
    kstar = p5 @ m5i @ k5 @ np.linalg.pinv(p5)
    return kstar, p5 @ m5i @ f5, p5 @ m5i @ np.eye(5)[0], m5, k5, p5


def cases(vehicle):
    """A few parameter sets: the paper's cases and a perturbed vehicle."""
    other = load_vehicle(
        overrides=[
            "driveline.inertia.flywheel=0.21",
            "driveline.inertia.unloaded_gear=8e-4",
            "driveline.radius.engaged_output=0.052",
            "driveline.stiffness.axle=900",
        ]
    )
    return [vehicle.case("A", "wot"), vehicle.case("B", "coast"), other.case("C", "wot", 2500)]


# --- derivation -----------------------------------------------------------------------------


def test_fold_matches_spec_formulas():
    """Reduced inertias, stiffness and drags equal the spec's section-9 formulas."""
    m = crit.reduced_model()
    s = m.symbols
    n = s["R_ie"] / s["R_oe"]
    expected = {
        "I_ie2": s["I_ie"] + n**2 * s["I_OG"],
        "I_VE3": n**2 * s["I_VE2"],
        "k_VE3": n**2 * s["k_VE2"],
        "T_D1": s["T_Di"] + n * s["T_Do"],
        "T_D2": s["T_Du"],
        "T_D3": n * s["T_DVE2"],
    }
    for name, e in expected.items():
        assert sp.simplify(m.fold[name] - e) == 0, name


def test_equations_of_motion_match_spec_eqs_38_42():
    m = crit.reduced_model()
    s = m.symbols
    f, h, i, u, v = sp.symbols("th_f th_h th_i th_u th_VE3")
    fdd, hdd, idd, udd, vdd = sp.symbols("th_f_dd th_h_dd th_i_dd th_u_dd th_VE3_dd")
    te = sp.Symbol("T_E")
    kc, ki, kg, kv = s["k_C"], s["k_i"], s["k_g"], s["k_VE3"]
    riu, rou = s["R_iu"], s["R_ou"]
    spec = sp.Matrix(
        [
            s["I_f"] * fdd + kc * (f - h) - te,
            s["I_h"] * hdd - kc * f + (kc + ki) * h - ki * i,
            s["I_ie2"] * idd - ki * h + (ki + kv + kg * riu**2) * i + kg * riu * rou * u - kv * v + s["T_D1"],
            s["I_ou"] * udd + kg * riu * rou * i + kg * rou**2 * u - s["T_D2"],
            s["I_VE3"] * vdd - kv * i + kv * v + s["T_D3"],
        ]
    )
    assert (m.equations_of_motion() - spec).applyfunc(sp.expand).is_zero_matrix


@pytest.mark.parametrize("k_c", [10.1, 1838.0, 7352.0])
def test_kstar_equals_numerical_reduction_of_6dof(vehicle, fn, k_c):
    for case in cases(vehicle):
        p = dcrit.case_parameters(case)
        p["k_C"] = k_c
        args = [p[n] for n in crit.SIX_DOF_PARAMETERS]
        kstar, tm5, b, *_ = numeric_reduction(case, k_c)
        sym = np.array(fn.k_star(*args), float).reshape(4, 4)
        # zero entries are exact zeros symbolically and round-off numerically
        np.testing.assert_allclose(sym, kstar, rtol=1e-12, atol=1e-13 * np.abs(kstar).max())
        np.testing.assert_allclose(np.array(fn.t_mean(*args), float), tm5, rtol=1e-12, atol=1e-13 * np.abs(tm5).max())
        np.testing.assert_allclose(np.array(fn.t_force(*args), float), b, rtol=1e-12, atol=1e-13 * np.abs(b).max())


def mp_responses(case, k_c, omega, dps=40):
    """d_M5 and the unit-torque d~_P5 of the folded 6DOF model in 40-digit arithmetic.

    The double-precision solve loses ~1e-10 on (d_M5)_3 (the drag and inertia terms nearly
    cancel), so the reference is computed from the same float inputs with mpmath.
    """
    import mpmath as mp

    mp.mp.dps = dps
    p = dcrit.case_parameters(case)
    p["k_C"] = k_c
    q = {k: mp.mpf(v) for k, v in p.items()}
    re = q["R_ie"] / q["R_oe"]
    m6 = mp.diag([q["I_f"], q["I_h"], q["I_ie"], q["I_ou"], q["I_OG"], q["I_VE2"]])
    p6 = mp.matrix(
        [
            [1, -1, 0, 0, 0, 0],
            [0, 1, -1, 0, 0, 0],
            [0, 0, q["R_ie"], 0, q["R_oe"], 0],
            [0, 0, q["R_iu"], q["R_ou"], 0, 0],
            [0, 0, 0, 0, 1, -1],
        ]
    )
    k6 = p6.T * mp.diag([q["k_C"], q["k_i"], q["k_g"], q["k_g"], q["k_VE2"]]) * p6
    f6 = mp.matrix([q["T_M"], 0, -q["T_Di"], q["T_Du"], q["T_Do"], q["T_DVE2"]])
    t = mp.zeros(6, 5)
    for i in range(4):
        t[i, i] = 1
    t[4, 2] = -re
    t[5, 4] = -re
    m5, k5, f5 = t.T * m6 * t, t.T * k6 * t, t.T * f6
    p5 = mp.matrix([[1, -1, 0, 0, 0], [0, 1, -1, 0, 0], [0, 0, q["R_iu"], q["R_ou"], 0], [0, 0, 1, 0, -1]])
    m5i = m5**-1
    kstar = p5 * m5i * k5 * p5.T * (p5 * p5.T) ** -1
    d_mean = mp.lu_solve(kstar, p5 * m5i * f5)
    w = mp.mpf(omega)
    e = mp.matrix([1, 0, 0, 0, 0])
    d_alt = p5 * mp.lu_solve(k5 - w**2 * m5, e)
    return np.array([float(x) for x in d_mean]), np.array([float(x) for x in d_alt])


def test_responses_match_independent_solves(vehicle, fn):
    for case in cases(vehicle):
        inp = dcrit.criterion_inputs(case)
        k_c = float(inp.values["k_C"])
        w = case.operating.firing_omega
        d_mean, unit = mp_responses(case, k_c, w)
        res = crit.evaluate_criterion(inp)
        np.testing.assert_allclose(res.d_mean, d_mean, rtol=1e-13)
        tq = case.torque.complex_amplitudes()[0]
        np.testing.assert_allclose(res.d_alt[0], unit * tq, rtol=1e-12)
        assert res.d53_max - res.d53_mean == pytest.approx(abs(unit[2] * tq), rel=1e-12)
        # the absolute-coordinate double-precision route agrees to its own round-off
        kstar, tm5, b, m5, k5, p5 = numeric_reduction(case, k_c)
        theta = np.linalg.solve(k5 - w**2 * m5, np.eye(5)[0] * tq)
        np.testing.assert_allclose(res.d_alt[0], p5 @ theta, rtol=1e-9)


def test_5dof_frequencies_approximate_6dof(vehicle, fn):
    """Surge, clutch and clutch/input-shaft modes of the 5DOF model vs the 6DOF model.

    The fold removes the engaged-mesh mode (1847 Hz); the remaining mesh mode differs more
    (documented in docs/criterion.md) and is not asserted here.
    """
    found: dict[float, np.ndarray] = {}
    for k_c in (100.0, 1838.0, 7352.0):
        dl = replace(vehicle.driveline, clutch_stiffness=k_c)
        f6 = driveline_modes(dl, vehicle.damping).frequencies_hz[:3]
        p = dcrit.case_parameters(vehicle.case("A", "wot"))
        p["k_C"] = k_c
        ks = np.array(fn.k_star(*(p[n] for n in crit.SIX_DOF_PARAMETERS)), float).reshape(4, 4)
        f5 = np.sort(np.sqrt(np.linalg.eigvals(ks).real)) / (2 * np.pi)
        # the fold stiffens the model only through the rigid engaged mesh (1847 Hz): < 0.5 %
        np.testing.assert_allclose(f5[:3], f6, rtol=5e-3)
        found[k_c] = f5
    # the reduction error grows with the mode's share of input-shaft motion, so the
    # clutch/input-shaft mode is the one that moves most
    err = np.abs(found[1838.0][:3] / driveline_modes(vehicle.driveline, vehicle.damping).frequencies_hz[:3] - 1)
    assert np.argmax(err) == 2


def test_rederived_model_matches_cached_functions(fn):
    """A fresh derivation gives the same expressions and numbers as the cached functions."""
    fresh = crit.derive_reduced_model()
    cached = crit.reduced_model()
    assert fresh is not cached
    assert (fresh.k_star - cached.k_star).applyfunc(sp.cancel).is_zero_matrix
    assert (fresh.t_mean - cached.t_mean).applyfunc(sp.cancel).is_zero_matrix
    new = crit.lambdify_model(fresh)
    rng = np.random.default_rng(7)
    base = dcrit.case_parameters(load_vehicle().case("A", "wot"))
    args = [base[n] * rng.uniform(0.5, 2.0, 50) for n in crit.SIX_DOF_PARAMETERS]
    w = rng.uniform(50.0, 800.0, 50)

    def stacked(values):
        return np.stack(np.broadcast_arrays(*(np.asarray(v, float) for v in values)))

    for name in ("k_star", "t_mean", "t_force", "d_mean", "element_stiffness"):
        a = stacked(getattr(new, name)(*args))
        b = stacked(getattr(fn, name)(*args))
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=0)
    np.testing.assert_allclose(
        stacked(new.d_alt_numerator(*args, w)), stacked(fn.d_alt_numerator(*args, w)), rtol=1e-13
    )
    np.testing.assert_allclose(new.d_alt_denominator(*args, w), fn.d_alt_denominator(*args, w), rtol=1e-13)


# --- sign conventions and defaults ----------------------------------------------------------


def test_sign_conventions_wot_statics(vehicle):
    """Balanced WOT: each element carries its static torque; the unloaded mesh rests on the
    drive flank under its drag: (d_M5)_3 = T_Du / (k_g R_ou) > 0."""
    case = vehicle.case("A", "wot")
    dl, dr = case.driveline, case.drags
    re, ru = dl.engaged_ratio, dl.unloaded_ratio
    # the drags balance the engine (spec eq. 27a), so the statics below are exact
    assert (
        case.torque.mean - dr.input_shaft - re * dr.output_shaft - ru * dr.unloaded_gear - re * dr.vehicle
        == pytest.approx(0.0, abs=1e-9)
    )
    res = crit.evaluate_criterion(dcrit.criterion_inputs(case))
    k_c = 1838.0
    expected = [
        case.torque.mean / k_c,
        case.torque.mean / dl.input_shaft_stiffness,
        dr.unloaded_gear / (dl.mesh.stiffness * dl.radius.unloaded_gear),
        re * dr.vehicle / (re**2 * dl.axle_stiffness),
    ]
    np.testing.assert_allclose(res.d_mean, expected, rtol=1e-10)
    assert res.d_mean[2] > 0
    assert float(res.d53_mean) > 0.5 * dl.mesh.backlash
    assert float(res.clutch_torque_mean) == pytest.approx(case.torque.mean, rel=1e-12)


def test_sign_conventions_coast(vehicle):
    """Coast: the clutch winds up negatively; the unloaded gear stays on its drive flank."""
    case = vehicle.case("A", "coast")
    res = crit.evaluate_criterion(dcrit.criterion_inputs(case))
    assert res.d_mean[0] < 0
    assert res.d_mean[2] > 0
    assert float(res.clutch_torque_mean) < 0


def test_drag_moves_unloaded_mesh_to_drive_side(vehicle):
    """(d_M5)_3 grows with the unloaded-gear drag and is zero without it (balanced case)."""
    case = vehicle.case("B", "wot")
    inp = dcrit.criterion_inputs(case)
    base = dict(inp.values)
    t_du = base["T_Du"]
    ru = case.driveline.unloaded_ratio
    # keep the balance while removing T_Du: hand its input-referred share to T_Di
    zero = inp.updated(T_Du=0.0, T_Di=base["T_Di"] + ru * t_du)
    assert crit.evaluate_criterion(zero).d_mean[2] == pytest.approx(0.0, abs=1e-20)
    d = crit.evaluate_criterion(inp.updated(T_Du=np.array([0.5, 1.0, 2.0]) * t_du)).d_mean[..., 2]
    assert np.all(np.diff(d) > 0)


def test_effective_clutch_stiffness_defaults(vehicle):
    """Stage of the mean clutch torque (hand-computed stage end torques in the comments)."""
    # A: stage 3 ends at 0.30 rad with 0.505 + 6.80 + 83.4 = 90.7 N m < 168.9 -> k_4
    assert dcrit.effective_clutch_stiffness(vehicle.case("A", "wot"))[0] == 1838.0
    # B: pre-load 7.65 + 500.2 * 0.236 = 125.7 N m < 168.9 -> k_2
    assert dcrit.effective_clutch_stiffness(vehicle.case("B", "wot"))[0] == 854.3
    # C: 28.1-stage ends at 0.26 rad with 5.2 N m -> k_4
    assert dcrit.effective_clutch_stiffness(vehicle.case("C", "wot"))[0] == 567.7
    # A coast: -134.9 N m at -0.15 rad, the mean clutch torque is beyond -> the stopper
    k, source = dcrit.effective_clutch_stiffness(vehicle.case("A", "coast"))
    assert k == 7352.0 and "clutch A" in source


def test_wot_impact_types_agree_with_paper_table_4(vehicle):
    """At WOT 1800 r/min the paper finds double-sided impacts for A, none for B and C."""
    got = {c: bool(crit.evaluate_criterion(dcrit.criterion_inputs(vehicle.case(c, "wot"))).rattle) for c in "ABC"}
    assert got == {"A": True, "B": False, "C": False}


# --- options ----------------------------------------------------------------------------------


def test_modal_damping_matches_direct_solve(vehicle):
    """Damped response vs the relative system G^-1 d'' + C d' + D d = ... with hbtool.eom's
    modal damping matrix (an independent implementation)."""
    case = vehicle.case("A", "wot")
    inp = dcrit.criterion_inputs(case)
    kstar, tm5, b, m5, k5, p5 = numeric_reduction(case, 1838.0)
    g = p5 @ np.linalg.inv(m5) @ p5.T
    mr = np.linalg.inv(g)
    d = np.diag(np.diag(np.linalg.pinv(p5).T @ k5 @ np.linalg.pinv(p5)))
    zeta = 0.05
    c = modal_damping_matrix(mr, d, zeta)
    tq = case.torque.complex_amplitudes()[0]
    for rpm in (900.0, 1800.0, 4000.0):
        w = 2 * np.pi * 2 * rpm / 60
        x = np.linalg.solve(d - w**2 * mr + 1j * w * c, mr @ b * tq)
        res = crit.evaluate_criterion(replace(inp, firing_omega=w), crit.CriterionOptions(damping_ratio=zeta))
        np.testing.assert_allclose(res.d_alt[0], x, rtol=1e-9)


def test_multi_harmonic_extremes_against_dense_sampling(vehicle):
    case = vehicle.case("A", "wot", 2600)
    opt = crit.CriterionOptions(harmonics=3, samples=512)
    res = crit.evaluate_criterion(dcrit.criterion_inputs(case), opt)
    c = res.d_alt[:, 2]
    theta = np.linspace(0, 2 * np.pi, 200001)
    x = sum((c[k] * np.exp(1j * (k + 1) * theta)).real for k in range(3))
    # sampling error bound of the 512-sample extremes: max|x''| (dtheta)^2 / 8
    tol = sum(abs(c[k]) * (k + 1) ** 2 for k in range(3)) * (2 * np.pi / 512) ** 2 / 8
    assert float(res.d53_max - res.d53_mean) == pytest.approx(x.max(), abs=tol)
    assert float(res.d53_min - res.d53_mean) == pytest.approx(x.min(), abs=tol)


# --- boundaries ---------------------------------------------------------------------------------


def test_find_roots_known_function():
    roots = crit.find_roots(np.sin, np.linspace(0.5, 10.0, 7))
    np.testing.assert_allclose(roots, [np.pi, 2 * np.pi, 3 * np.pi], rtol=1e-12)


def test_drag_ratio_boundary_known_case(vehicle):
    """The margin is affine in the drag multiple n (the mean grows with T_Du, the alternating
    part does not depend on it), so the boundary follows from two independent solves."""
    case = vehicle.case("A", "wot", 1800)
    kstar, tm5, b, m5, k5, p5 = numeric_reduction(case, 1838.0)
    f5_of = []
    for n in (0.0, 1.0):
        c = replace(case, drags=replace(case.drags, unloaded_gear=n * case.drags.unloaded_gear))
        f5_of.append(numeric_reduction(c, 1838.0)[1])
    d0, d1 = (np.linalg.solve(kstar, t)[2] for t in f5_of)
    w = case.operating.firing_omega
    amp = abs(np.linalg.solve(k5 - w**2 * m5, np.eye(5)[0] * case.torque.complex_amplitudes()[0]) @ p5[2])
    expected = (amp - d0) / (d1 - d0)
    ds = dcrit.criterion_study(case, "drag_ratio", 0.0, 60.0, points=101)
    assert dcrit.study_summary(ds)["boundaries"] == pytest.approx([expected], rel=1e-9)
    s = dcrit.study_summary(ds)
    assert s["rattle"] == [{"from": 0.0, "to": pytest.approx(expected, rel=1e-9)}]


def test_boundaries_found_on_a_coarse_grid(vehicle):
    """A resonance between grid points (all three grid margins positive) is still resolved."""
    case = vehicle.case("A", "wot")
    fine = dcrit.study_summary(dcrit.criterion_study(case, "rpm", 600.0, 6000.0, points=4001))["boundaries"]
    ds = dcrit.criterion_study(case, "rpm", 600.0, 6000.0, points=3)
    assert np.all(ds["margin"].values > 0)
    coarse = dcrit.study_summary(ds)["boundaries"]
    assert len(fine) == 2
    np.testing.assert_allclose(coarse, fine, rtol=1e-10)


@pytest.mark.parametrize("parameter", list(dcrit.STUDY_RANGES))
def test_margin_changes_sign_at_each_boundary(vehicle, parameter):
    case = vehicle.case("A", "wot", 1800)
    lo, hi = dcrit.STUDY_RANGES[parameter]
    ds = dcrit.criterion_study(case, parameter, lo, hi, points=401)
    bounds = dcrit.study_summary(ds)["boundaries"]
    assert bounds, "the study ranges are chosen to contain a boundary"
    for bnd in bounds:
        near = np.array([bnd * (1 - 1e-6), bnd, bnd * (1 + 1e-6)])
        res = crit.evaluate_criterion(crit.with_parameter(dcrit.criterion_inputs(case), parameter, near))
        amp = float(res.d53_max[1] - res.d53_mean[1])
        assert abs(res.margin[1]) <= 1e-8 * amp
        assert res.rattle[0] != res.rattle[2]


# --- outputs ------------------------------------------------------------------------------------


def test_study_dataset_attrs_and_netcdf(vehicle, tmp_path):
    case = vehicle.case("B", "wot")
    for lo, hi in ((1000.0, 1500.0), (600.0, 6000.0)):  # without and with boundaries
        ds = dcrit.criterion_study(case, "rpm", lo, hi, points=51)
        for name in ("d53_mean", "d53_max", "d53_min", "margin", "rpm"):
            assert ds[name].attrs["units"] and ds[name].attrs["long_name"]
        assert ds.attrs["clutch_stiffness_N_m_per_rad"] == 854.3
        ds.to_netcdf(tmp_path / "s.nc")
        import xarray as xr

        back = xr.open_dataset(tmp_path / "s.nc")
        assert dcrit.study_summary(back)["boundaries"] == pytest.approx(dcrit.study_summary(ds)["boundaries"])
        back.close()


def test_time_history_matches_criterion(vehicle):
    case = vehicle.case("A", "wot")
    h = dcrit.criterion_time_history(case, "clutch_stiffness", 500.0, samples=4001, periods=1.0)
    assert h["d53"].max() == pytest.approx(h.attrs["d53_max_m"], rel=1e-9)
    assert h["d53"].min() == pytest.approx(h.attrs["d53_min_m"], rel=1e-9)
    assert h.attrs["rattle"] == 0 and h.attrs["margin_m"] > 0


def test_plots_write(vehicle, tmp_path):
    from hbtool.plots.criterion import criterion_figure
    from hbtool.plots.style import save_figure

    case = vehicle.case("A", "wot")
    ds = dcrit.criterion_study(case, "drag_ratio", 0.0, 60.0, points=51)
    hist = [dcrit.criterion_time_history(case, "drag_ratio", v) for v in dcrit.default_time_history_values(ds)]
    p = save_figure(criterion_figure(ds, hist, reference=1.0), tmp_path / "c.png")
    assert p.stat().st_size > 10_000


# --- bad input ----------------------------------------------------------------------------------


def test_bad_input_raises(vehicle):
    case = vehicle.case("A", "wot")
    with pytest.raises(ModelError, match="LO < HI"):
        dcrit.criterion_study(case, "rpm", 3000.0, 3000.0)
    with pytest.raises(ModelError, match="unknown criterion parameter 'speed'"):
        dcrit.criterion_study(case, "speed", 1.0, 2.0)
    with pytest.raises(ModelError, match="drag_ratio"):
        dcrit.criterion_study(case, "drag_ratio", -1.0, 2.0)
    with pytest.raises(ModelError, match="unloaded_inertia_ratio multiple must be > 0"):
        dcrit.criterion_study(case, "unloaded_inertia_ratio", -0.5, 2.0)
    with pytest.raises(ModelError, match="flywheel_inertia_ratio multiple must be > 0"):
        dcrit.criterion_study(case, "flywheel_inertia_ratio", 0.0, 2.0)
    with pytest.raises(ModelError, match="clutch stiffness"):
        dcrit.criterion_inputs(case, clutch_stiffness=-5.0)
    with pytest.raises(ModelError, match="harmonics"):
        crit.CriterionOptions(harmonics=0)
    with pytest.raises(ModelError, match="harmonics requested"):
        crit.evaluate_criterion(dcrit.criterion_inputs(case), crit.CriterionOptions(harmonics=9))


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--vary", "rpm", "--range", "3000:1000"], "LO < HI"),
        (["--vary", "speed", "--range", "1:2"], "unknown criterion parameter"),
        (["--vary", "drag_ratio", "--range", "-2:3"], "must be >= 0"),
        (["--vary", "unloaded_inertia_ratio", "--range=-1:2"], "multiple must be > 0"),
        (["--vary", "rpm", "--range", "600:6000", "--clutch-stiffness", "0"], "--clutch-stiffness"),
    ],
)
def test_cli_bad_input_exit_3(capsys, argv, message):
    assert main(["criterion", *argv]) == 3
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


def test_cli_json_keys(capsys):
    assert main(["criterion", "--vary", "drag_ratio", "--range", "0:60", "--points", "61", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert list(out) == ["parameter", "boundaries", "rattle", "no_rattle", "clutch_stiffness", "wall_time_s"]
    assert out["parameter"] == "drag_ratio"
    assert out["clutch_stiffness"] == 1838.0
    assert len(out["boundaries"]) == 1
    assert out["rattle"][0]["to"] == out["boundaries"][0] == out["no_rattle"][0]["from"]
