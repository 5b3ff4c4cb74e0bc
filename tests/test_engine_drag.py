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
