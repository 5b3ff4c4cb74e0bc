"""Time-domain solver: analytic linear steady state, nonsmooth free vibration, validator,
failure reporting, NetCDF output and the ``simulate`` CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import xarray as xr

from hbtool.cli import main
from hbtool.eom.elements import Backlash, CubicSpring
from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.results.timeseries import to_dataset, write_netcdf
from hbtool.solvers import timedomain as td

ISSUE_KEYS = {
    "clutch",
    "condition",
    "rpm",
    "periodic",
    "period_multiple",
    "engaged",
    "unloaded",
    "periods_simulated",
    "wall_time_s",
}
MESH_KEYS = {"pp_accel", "pp_disp", "min_disp", "max_disp", "impact", "impacts_per_period"}

# a damped 2-DOF linear system forced at two harmonics of omega
M2 = np.diag([1.0, 2.0])
K2 = np.array([[300.0, -100.0], [-100.0, 100.0]])
C2 = 0.5 * M2 + 0.01 * K2
F0 = np.array([2.0, -1.0])
FC = np.array([[1.0, 0.0], [0.0, 0.3]])  # harmonic 1 on q1, harmonic 2 on q2
FS = np.array([[0.0, 0.5], [0.2, 0.0]])
OMEGA = 10.0


def _linear_system() -> MechanicalSystem:
    return MechanicalSystem(M2, C2, K2, (), HarmonicExcitation(F0, FC, FS))


def _analytic(t: np.ndarray):
    """Steady state q(t), q''(t) from the complex amplitudes X_k = (K - (k w)^2 M + i k w C)^-1 (Fc - i Fs)."""
    q = np.linalg.solve(K2, F0)[:, None] + 0 * t
    qdd = 0 * q
    for k in (1, 2):
        wk = k * OMEGA
        x = np.linalg.solve(K2 - wk**2 * M2 + 1j * wk * C2, FC[k - 1] - 1j * FS[k - 1])
        e = np.exp(1j * wk * t)
        q = q + np.real(np.outer(x, e))
        qdd = qdd + np.real(np.outer(-(wk**2) * x, e))
    return q, qdd


def test_linear_steady_state_matches_analytic_response():
    sys_ = _linear_system()
    res = td.simulate_steady_state(
        sys_, OMEGA, rtol=1e-10, periodicity_tol=1e-8, samples_per_period=128, max_periods=400
    )
    assert res.success and res.status == "periodic" and res.period_multiple == 1
    q_ref, qdd_ref = _analytic(res.t)
    amp = np.max(np.abs(q_ref - q_ref.mean(axis=1, keepdims=True)))
    assert np.max(np.abs(res.q - q_ref)) < 1e-6 * amp
    assert np.max(np.abs(res.qddot - qdd_ref)) < 1e-5 * np.max(np.abs(qdd_ref))
    assert res.t.size == 128 and res.periods_simulated >= res.settings["periods_to_periodic"]


def test_static_solution_leaves_the_backlash_and_balances_the_mean_force():
    # mass 1 joined to mass 2 through a backlash; mass 2 grounded by a linear spring
    el = Backlash(np.array([1.0, -1.0]), stiffness=1e4, gap=1e-3)
    sys_ = MechanicalSystem(
        np.eye(2),
        np.zeros((2, 2)),
        np.diag([0.0, 100.0]),
        (el,),
        HarmonicExcitation([5.0, 0.0], [], []),
        dof_scale=[1e-3, 1e-2],
    )
    q = td.static_solution(sys_)  # starts inside the free play, where Newton alone is singular
    assert q[1] == pytest.approx(5.0 / 100.0, rel=1e-10)
    assert q[0] - q[1] == pytest.approx(1e-3 + 5.0 / 1e4, rel=1e-10)


# a mass bouncing between two springs across a clearance: exactly periodic, energy conserved
GAP, KC, V0 = 1e-3, 1e4, 0.1
PERIOD_BOUNCE = 4 * GAP / V0 + 2 * math.pi * math.sqrt(1.0 / KC)  # two flights + two half-oscillations


def _bouncer() -> MechanicalSystem:
    el = Backlash(np.array([1.0]), stiffness=KC, gap=GAP)
    return MechanicalSystem(
        np.eye(1), np.zeros((1, 1)), np.zeros((1, 1)), (el,), HarmonicExcitation([0.0], [], []), dof_scale=[GAP]
    )


def test_free_vibration_across_backlash_conserves_energy_and_closes_the_orbit():
    sys_ = _bouncer()
    omega = 2 * math.pi / PERIOD_BOUNCE
    val = td.validate_orbit(sys_, omega, [0.0], [V0], periods=3, rtol=1e-10, samples_per_period=512)
    assert val.success
    assert val.max_drift < 1e-5  # returns to the initial state after the analytic period
    w = val.window
    z = w.q[0]
    energy = 0.5 * w.qdot[0] ** 2 + 0.5 * KC * np.clip(np.abs(z) - GAP, 0.0, None) ** 2
    assert np.max(np.abs(energy / (0.5 * V0**2) - 1.0)) < 1e-6
    assert val.contact_metrics["backlash"]["impact"] == "double-sided"
    assert val.contact_metrics["backlash"]["impacts_per_period"] == 2.0
    # peak deflection: the whole kinetic energy stored in the contact spring
    assert w.q[0].max() == pytest.approx(GAP + V0 / math.sqrt(KC), rel=1e-4)


def test_validator_reports_drift_of_a_wrong_orbit():
    sys_ = _bouncer()
    wrong = td.validate_orbit(
        sys_, 1.05 * 2 * math.pi / PERIOD_BOUNCE, [0.0], [V0], periods=2, rtol=1e-10, samples_per_period=256
    )
    assert wrong.success and wrong.max_drift > 0.1


def test_validator_against_reference_time_histories():
    sys_ = _linear_system()
    n_s = 128
    t = 2 * math.pi / OMEGA * np.arange(n_s) / n_s
    q_ref, _ = _analytic(t)
    h = 1e-7 * 2 * math.pi / OMEGA
    qd_ref = (_analytic(t + h)[0] - _analytic(t - h)[0]) / (2 * h)
    val = td.validate_orbit(
        sys_, OMEGA, q_ref[:, 0], qd_ref[:, 0], periods=2, reference=(q_ref, qd_ref), rtol=1e-10, samples_per_period=n_s
    )
    assert val.reference_drift.shape == (2,)
    assert val.max_drift < 1e-5
    off = td.validate_orbit(
        sys_,
        OMEGA,
        q_ref[:, 0] + 0.01,
        qd_ref[:, 0],
        periods=2,
        reference=(q_ref, qd_ref),
        rtol=1e-10,
        samples_per_period=n_s,
    )
    assert off.reference_drift[0] >= 0.01 - 1e-9


def test_finite_time_blow_up_is_a_failed_result_not_an_exception():
    # q'' = +q^3 escapes to infinity at t ~ 1.85 s from q = 1 at rest
    el = CubicSpring(np.array([1.0]), coefficient=-1.0)
    sys_ = MechanicalSystem(np.eye(1), np.zeros((1, 1)), np.zeros((1, 1)), (el,), HarmonicExcitation([0.0], [], []))
    res = td.simulate_steady_state(sys_, 2 * math.pi, q0=[1.0], max_periods=10, samples_per_period=32)
    assert not res.success and res.status == "failed"
    assert "failed" in res.message and res.t.size == 0


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"rtol": 0.0}, "rtol"),
        ({"rtol": 0.5}, "rtol"),
        ({"atol": -1e-6}, "atol"),
        ({"periodicity_tol": 0.0}, "periodicity_tol"),
        ({"periodicity_tol": float("nan")}, "periodicity_tol"),
        ({"samples_per_period": 4}, "samples_per_period"),
        ({"max_periods": 1}, "max_periods"),
        ({"method": "euler"}, "method"),
    ],
)
def test_bad_options_raise_model_error(kw, match):
    with pytest.raises(ModelError, match=match):
        td.simulate_steady_state(_linear_system(), OMEGA, **kw)


def test_dataset_is_netcdf_safe(tmp_path):
    res = td.simulate_steady_state(_linear_system(), OMEGA, rtol=1e-8, periodicity_tol=1e-5, samples_per_period=64)
    ds = to_dataset(res, system=_linear_system(), label="linear", metrics={"m": {"pp_disp": 1.0, "impact": "none"}})
    assert ds["q"].dims == ("dof", "time") and ds["time"].attrs["units"] == "s"
    path = write_netcdf(ds, tmp_path / "sub" / "r.nc")
    back = xr.open_dataset(path, engine="scipy")
    assert back.attrs["status"] == "periodic" and back.attrs["case"] == "linear"
    assert str(back["m_impact"].values) == "none"
    np.testing.assert_allclose(back["q"].values, res.q)
    back.close()


def _cli(capsys, *argv):
    code = main(["simulate", *argv])
    return code, capsys.readouterr()


def test_cli_simulate_json_keys(capsys, tmp_path):
    # a short, loose run of clutch B at WOT (no impacts in the steady state): checks the
    # interface, not the physics. Too few periods to be periodic: exit 1, and the metrics
    # are labelled as those of the transient, not presented as the steady state
    code, out = _cli(
        capsys,
        "--clutch",
        "B",
        "--condition",
        "wot",
        "--rpm",
        "1800",
        "--json",
        "--max-periods",
        "2",
        "--samples-per-period",
        "64",
        "--rtol",
        "1e-4",
        "--out",
        str(tmp_path / "b.nc"),
    )
    assert code == 1
    data = json.loads(out.out)
    assert data["status"] == "not_periodic" and data["window"] == "transient"
    assert ISSUE_KEYS <= set(data)
    assert set(data["engaged"]) == MESH_KEYS and set(data["unloaded"]) == MESH_KEYS
    assert data["clutch"] == "B" and data["condition"] == "wot" and data["rpm"] == 1800
    assert data["periodic"] is False and data["period_multiple"] is None and data["periods_simulated"] == 2
    assert data["engaged"]["impact"] in ("none", "single-sided", "double-sided")
    assert (tmp_path / "b.nc").exists()


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--clutch", "Z"], "unknown clutch"),
        (["--rpm", "-1800"], "rpm"),
        (["--rtol", "5"], "rtol"),
        (["--periodicity-tol", "-1"], "periodicity_tol"),
        (["--samples-per-period", "2"], "samples_per_period"),
    ],
)
def test_cli_bad_input_exit_3(capsys, argv, match):
    code, out = _cli(capsys, *argv)
    assert code == 3
    assert match in out.err and out.err.count("\n") == 1


@pytest.mark.slow
def test_clutch_b_wot_reaches_a_periodic_state_without_impacts():
    from hbtool.config import load_vehicle
    from hbtool.driveline.metrics import window_metrics
    from hbtool.eom.driveline import driveline_model

    model = driveline_model(load_vehicle().case("B", "wot"))
    res = td.simulate_steady_state(model.system, model.firing_omega)
    assert res.status == "periodic" and res.period_multiple == 1
    m = window_metrics(model.system, res)
    assert m["engaged"]["impact"] == "none" and m["unloaded"]["impact"] == "none"  # paper, Table 4
    assert m["engaged"]["min_disp"] > 5e-5  # WOT: the engaged pair rests on its drive flank


def test_driveline_static_solution_transmits_the_mean_torque():
    # force balance at rest, body by body (spec sections 5 and 7): the clutch and the shaft
    # carry the whole mean engine torque; the unloaded gear's drag loads its mesh; the
    # input shaft's balance gives the engaged mesh force
    from hbtool.config import load_vehicle
    from hbtool.eom.driveline import driveline_model
    from hbtool.model.clutch import clutch_torque

    case = load_vehicle().case("B", "wot")
    d = td.static_solution(driveline_model(case).system)
    dl, dr, tm = case.driveline, case.drags, case.torque.mean
    kg, h = dl.mesh.stiffness, 0.5 * dl.mesh.backlash
    r = dl.radius
    assert float(clutch_torque(case.clutch, d[0], 0.0)[0]) == pytest.approx(tm, rel=1e-9)
    assert d[1] == pytest.approx(tm / dl.input_shaft_stiffness, rel=1e-9)
    f_u = dr.unloaded_gear / r.unloaded_gear
    assert d[3] == pytest.approx(h + f_u / kg, rel=1e-9)
    f_e = (tm - dr.input_shaft - r.unloaded_input * f_u) / r.engaged_input
    assert d[2] == pytest.approx(h + f_e / kg, rel=1e-9)
    assert d[2] > h  # WOT: drive-flank contact


def test_validate_orbit_on_the_driveline_reports_mesh_metrics():
    from hbtool.config import load_vehicle
    from hbtool.eom.driveline import driveline_model

    model = driveline_model(load_vehicle().case("B", "wot"))
    s = model.system
    val = td.validate_orbit(
        s, model.firing_omega, td.static_solution(s), np.zeros(5), periods=1, rtol=1e-5, samples_per_period=64
    )
    assert val.success and set(val.contact_metrics) == {"engaged_mesh", "unloaded_mesh"}
    assert val.max_drift > 1e-2  # the static state is not on the periodic orbit
    assert val.window.q.shape == (5, 64)


def test_tolerance_check_flags_a_steady_state_that_moves_under_tighter_tolerances(capsys):
    """At rtol 1e-4 the tiny unloaded-pair acceleration of C-WOT (about 1 m/s^2) is mostly
    integration error: 100x tighter tolerances move it by tens of per cent, and the check
    says so; the deflections barely move."""
    code = main(
        [
            "simulate",
            "--clutch",
            "C",
            "--condition",
            "wot",
            "--rpm",
            "1800",
            "--rtol",
            "1e-4",
            "--periodicity-tol",
            "1e-2",
            "--samples-per-period",
            "512",
            "--check-tolerance",
            "--json",
        ]
    )
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    tc = out["tolerance_check"]
    assert tc["status"] == "periodic" and tc["rtol"] == pytest.approx(1e-6)
    assert tc["sensitive"] is True and tc["impact_types_same"] is True
    assert tc["relative_change"]["unloaded"]["pp_accel"] > 0.05
    assert tc["relative_change"]["engaged"]["pp_disp"] < 0.02


def test_refine_steady_state_rejects_a_factor_that_does_not_tighten():
    osc = MechanicalSystem(
        mass=[[1.0]],
        damping=[[0.5]],
        stiffness=[[4.0]],
        elements=(),
        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]),
    )
    res = td.simulate_steady_state(osc, 1.0, samples_per_period=64, chunk_periods=2)
    with pytest.raises(ModelError, match="factor"):
        td.refine_steady_state(osc, res, factor=0.5)
