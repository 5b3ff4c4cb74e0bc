"""Engine torque series, the coast effective torque (spec section 6) and drag torques (section 7)."""

import numpy as np
import pytest

from hbtool.model.engine import EngineTorque, coast_effective_torque

# spec section 6, Table 2 "effective" column: magnitude [N m], phase [rad]
EFFECTIVE = [(548.9, 1.45), (129.7, 0.81), (50.7, 0.06), (24.2, -0.85), (14.6, -1.62), (8.6, -2.32)]


def test_coast_effective_torque_reproduces_the_table(vehicle):
    cfg = vehicle.config["condition"]["coast"]
    idle = EngineTorque(cfg["idle"]["mean"], cfg["idle"]["amplitudes"], cfg["idle"]["phases"])
    drive = EngineTorque(cfg["drive"]["mean"], cfg["drive"]["amplitudes"], cfg["drive"]["phases"])
    eff = coast_effective_torque(idle, drive)
    assert eff.mean == pytest.approx(-170.3)
    for i, (mag, ph) in enumerate(EFFECTIVE):
        # the table's inputs and outputs are rounded to 0.05 N m and 0.005 rad: propagate that
        bound_mag = 0.05 + 0.05 + 0.05 + 0.005 * (idle.amplitudes[i] + drive.amplitudes[i])
        assert eff.amplitudes[i] == pytest.approx(mag, abs=bound_mag)
        bound_ph = 0.005 + (0.05 + 0.005 * (idle.amplitudes[i] + drive.amplitudes[i]) + 0.05) / mag
        assert eff.phases[i] == pytest.approx(ph, abs=bound_ph)
    assert vehicle.conditions["coast"].torque == eff


def test_torque_series_evaluation():
    tq = EngineTorque(10.0, (2.0, 1.0), (0.3, -1.0))
    t = np.linspace(0, 0.1, 7)
    w = 2 * np.pi * 60
    expected = 10 + 2 * np.cos(w * t + 0.3) + np.cos(2 * w * t - 1.0)
    np.testing.assert_allclose(tq(t, w), expected)
    a, b = tq.cos_sin()
    np.testing.assert_allclose(
        10 + a[0] * np.cos(w * t) + b[0] * np.sin(w * t) + a[1] * np.cos(2 * w * t) + b[1] * np.sin(2 * w * t), expected
    )


def test_wot_drag_torques_match_the_spec(vehicle):
    d = vehicle.conditions["wot"].drags
    assert d.input_shaft == pytest.approx(26.12, abs=0.005)
    assert d.output_shaft == pytest.approx(20.16, abs=0.005)
    assert d.unloaded_gear == pytest.approx(1.352, abs=0.0005)
    assert d.vehicle == pytest.approx(162.60, abs=0.005)
    dl = vehicle.driveline
    input_referred = (
        d.input_shaft + dl.engaged_ratio * (d.output_shaft + d.vehicle) + dl.unloaded_ratio * d.unloaded_gear
    )
    assert input_referred == pytest.approx(168.9, rel=1e-12)
    assert dl.engaged_ratio * d.vehicle == pytest.approx(125.48, abs=0.005)


def test_viscous_drag_coefficient(vehicle):
    from hbtool.model.drag import wot_drag_torques

    _, c = wot_drag_torques(168.9, 2 * np.pi * 30, vehicle.driveline, vehicle.load)
    assert c == pytest.approx(0.13856, abs=5e-6)


def test_coast_drags_default_and_literal(vehicle):
    from hbtool.config import load_vehicle

    d = vehicle.conditions["coast"].drags
    assert d.unloaded_gear == pytest.approx(2.080, abs=0.0005)
    assert d.input_shaft == d.output_shaft == d.vehicle == 0.0
    lit = load_vehicle(overrides=["condition.coast.drag=literal"]).conditions["coast"].drags
    assert lit.unloaded_gear == pytest.approx(2.080, abs=0.0005)
    assert lit.input_shaft > 0 and lit.vehicle > 0


MAP = [
    "condition.wot.torque=map",
    "condition.wot.map.rpm=[1000, 3000]",
    "condition.wot.map.mean=[150, 190]",
    "condition.wot.map.amplitudes=[[200, 100], [300, 120]]",
    "condition.wot.map.phases=[[3.1, -2.5], [-3.1, -2.4]]",
]


def test_default_torque_is_held_constant_over_speed(vehicle):
    assert vehicle.case("A", "wot", 1000).torque == vehicle.case("A", "wot", 4000).torque
    assert vehicle.case("A", "wot", 1000).drags == vehicle.case("A", "wot", 4000).drags


def test_torque_map_interpolates_complex_amplitudes_and_rebalances_drags():
    from hbtool.config import load_vehicle

    v = load_vehicle(overrides=MAP)
    mid = v.case("A", "wot", 2000).torque
    assert mid.mean == pytest.approx(170.0)
    # phases 3.1 and -3.1 straddle the wrap: the interpolated phase stays near pi, not near 0
    assert abs(abs(mid.phases[0]) - np.pi) < 0.05
    c1 = 200 * np.exp(3.1j)
    c2 = 300 * np.exp(-3.1j)
    assert mid.amplitudes[0] == pytest.approx(abs(0.5 * (c1 + c2)))
    assert v.case("A", "wot", 500).torque.mean == pytest.approx(150.0)  # held beyond the table
    case = v.case("A", "wot", 1000)
    d = case.drags
    dl = v.driveline
    assert d.input_shaft + dl.engaged_ratio * (
        d.output_shaft + d.vehicle
    ) + dl.unloaded_ratio * d.unloaded_gear == pytest.approx(150.0)
    assert case.at_rpm(3000).torque.mean == pytest.approx(190.0)


def test_bad_torque_map_is_rejected():
    from hbtool.config import load_vehicle
    from hbtool.exceptions import ModelError

    bad = MAP[:1] + ["condition.wot.map.rpm=[3000, 1000]"] + MAP[2:]
    with pytest.raises(ModelError, match="strictly increasing"):
        load_vehicle(overrides=bad)
    with pytest.raises(ModelError, match="condition.wot.torque must be"):
        load_vehicle(overrides=["condition.wot.torque=table"])


MAP3 = [
    "condition.wot.torque=map",
    "condition.wot.map.rpm=[1000, 2000, 4000]",
    "condition.wot.map.mean=[130, 170, 160]",
    "condition.wot.map.amplitudes=[[200, 100], [260, 110], [300, 120]]",
    "condition.wot.map.phases=[[-1.9, -2.5], [-1.9, -2.6], [-1.8, -2.4]]",
]


def test_torque_map_is_c1_through_its_table_and_holds_its_nodes():
    """PCHIP: through the table values, the slope continuous at an inner table speed (one-sided
    differences from both sides agree), no overshoot of monotone data."""
    from hbtool.config import load_vehicle

    tmap = load_vehicle(overrides=MAP3).conditions["wot"].torque_map
    assert tmap(2000.0).mean == pytest.approx(170.0) and tmap(1000.0).amplitudes[0] == pytest.approx(200.0)
    h = 1e-3
    left = (tmap(2000.0).mean - tmap(2000.0 - h).mean) / h
    right = (tmap(2000.0 + h).mean - tmap(2000.0).mean) / h
    assert left == pytest.approx(right, abs=1e-4)
    # the linear interpolation's slopes there would be 0.04 and -0.005 N m per r/min
    assert abs(left - 0.04) > 0.01
    means = np.array([tmap(r).mean for r in np.linspace(1000, 4000, 301)])
    assert means.max() <= 170.0 + 1e-9 and means.min() >= 130.0 - 1e-9  # no overshoot of the table


def test_a_sweep_with_a_torque_map_solves_the_forcing_at_each_speed():
    """The forcing follows the map along the sweep (the drags rebalanced at every speed): every
    point is the periodic orbit of the model built at its own speed, and the continuation's
    dR/d(rpm) holds the forcing's derivative (against a difference of the residual)."""
    from hbtool.analysis.sweep import SweepOptions, sweep_case
    from hbtool.analysis.sweep.laws import SweepLaws, sweep_system
    from hbtool.config import load_vehicle
    from hbtool.eom.driveline import driveline_model
    from hbtool.solvers.hb.solve import solve_periodic

    case = load_vehicle(overrides=MAP3).case("B", "wot", 3000.0)
    opt = SweepOptions(harmonics=16, stability=False, check_points=0)
    res = sweep_case(case, 3000.0, 3400.0, opt)
    assert res.status == "complete", res.message
    pts = res.trace.concatenated()
    for i in (0, len(pts["rpm"]) // 2, len(pts["rpm"]) - 1):
        rpm = float(pts["rpm"][i])
        model = driveline_model(case.at_rpm(rpm))
        assert model.system.excitation_schedule is not None
        # the sweep's laws (its rate-scaled friction) with the forcing frozen at this speed
        fixed = replace_schedule(sweep_system(model, opt))
        sol = solve_periodic(fixed, model.firing_omega, harmonics=16, samples=opt.time_samples * 16 // opt.harmonics,
                             initial=pts["coefficients"][i][:, :33])  # fmt: skip
        assert sol.success
        scale = fixed.dof_scale[:, None]
        assert np.max(np.abs(sol.coefficients - pts["coefficients"][i][:, :33]) / scale) < 1e-6
    # the forcing held at the first speed instead gives another orbit at the last one
    start = replace_schedule(sweep_system(driveline_model(case.at_rpm(float(pts["rpm"][0]))), opt))
    held = solve_periodic(start, model.firing_omega, harmonics=16, samples=opt.time_samples * 16 // opt.harmonics,
                          initial=pts["coefficients"][i][:, :33])  # fmt: skip
    assert held.success and np.max(np.abs(held.coefficients - pts["coefficients"][i][:, :33]) / scale) > 1e-3
    # dR/dlam of the sweep's law against a central difference in the engine speed
    model = driveline_model(case.at_rpm(3000.0))
    law = SweepLaws(model, opt, model.firing_omega / 3000.0).at(16)[0]
    x = law.problem.reduce(pts["coefficients"][len(pts["rpm"]) // 2][:, :33])
    lam = float(pts["rpm"][len(pts["rpm"]) // 2])
    _, _, dlam = law.param.residual(x, lam)
    fd = (law.param.residual(x, lam + 1e-3)[0] - law.param.residual(x, lam - 1e-3)[0]) / 2e-3
    assert np.max(np.abs(dlam - fd)) < 1e-5 * np.max(np.abs(fd))
    # the map's part of it is not negligible: without it the derivative is off
    from dataclasses import replace

    frozen_model = replace(model, system=replace_schedule(model.system))
    frozen = SweepLaws(frozen_model, opt, model.firing_omega / 3000.0).at(16)[0]
    r0 = frozen.problem.residual(x, law.param.omega(lam))[2] * law.param.factor
    assert np.max(np.abs(r0 - fd)) > 1e-3 * np.max(np.abs(fd))


def replace_schedule(system):
    """The system with its forcing fixed at the reference speed."""
    from dataclasses import replace

    return replace(system, excitation_schedule=None)


def test_a_sweep_beyond_the_torque_map_is_refused():
    from hbtool.analysis.sweep import sweep_case
    from hbtool.config import load_vehicle
    from hbtool.exceptions import ModelError

    case = load_vehicle(overrides=MAP3).case("B", "wot", 3000.0)
    with pytest.raises(ModelError, match="leaves the engine torque map"):
        sweep_case(case, 3000.0, 4500.0)


def test_a_map_system_pickles_and_starts_from_the_equilibrium_at_its_own_speed():
    """Process pools send the model: the map's forcing pickles with it. The static start at
    another speed is the equilibrium under that speed's mean torque and drags."""
    import pickle

    from hbtool.config import load_vehicle
    from hbtool.eom.driveline import driveline_model
    from hbtool.solvers.timedomain import static_solution

    case = load_vehicle(overrides=MAP3).case("B", "wot", 3000.0)
    model = driveline_model(case)
    again = pickle.loads(pickle.dumps(model))
    om = 1.2 * model.firing_omega
    assert np.array_equal(again.system.excitation_at(om).mean, model.system.excitation_at(om).mean)
    there = driveline_model(case.at_rpm(3600.0))
    assert np.allclose(static_solution(model.system, omega=there.firing_omega), static_solution(there.system))
    assert not np.allclose(static_solution(model.system), static_solution(there.system))


def test_the_map_forcing_slope_at_the_end_of_the_table_is_one_sided():
    """At a table end the forcing's derivative is the one-sided slope inside the map (a central
    difference across the end would see the held end value and halve it)."""
    from hbtool.config import load_vehicle
    from hbtool.eom.driveline import driveline_model

    case = load_vehicle(overrides=MAP3).case("B", "wot", 4000.0)
    model = driveline_model(case)
    om = model.firing_omega
    rate = model.system.excitation_rate(om)[1]
    h = 1e-5 * om
    inside = (model.system.excitation_at(om).cos - model.system.excitation_at(om - h).cos) / h
    assert np.allclose(rate, inside, rtol=1e-3, atol=1e-9 * np.max(np.abs(inside)))
    assert np.max(np.abs(rate)) > 0
