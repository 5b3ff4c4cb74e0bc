"""Metrics on constructed signals: periodicity detection, impact type, impact counts."""

from __future__ import annotations

import numpy as np
import pytest

from hbtool.exceptions import ModelError
from hbtool.solvers import metrics as mt

H = 5e-5  # half backlash b/2 [m]
N = 256  # samples per period


def _t(periods: int) -> np.ndarray:
    return np.arange(periods * N) / N  # time in units of the period


def test_periodic_signal_detected_with_multiple_one():
    t = _t(8)
    x = np.vstack([np.sin(2 * np.pi * t) + 0.3 * np.cos(6 * np.pi * t), np.cos(2 * np.pi * t)])
    m, errs = mt.detect_period(x, N, 1e-9, 4)
    assert m == 1
    assert errs[0] < 1e-12


def test_period_two_signal_detected_as_two():
    t = _t(8)
    x = np.sin(2 * np.pi * t) + 0.5 * np.sin(np.pi * t)  # subharmonic of order 1/2
    m, errs = mt.detect_period(x, N, 1e-9, 4)
    assert m == 2
    assert errs[0] > 0.5  # one period apart the subharmonic differs by 2 x 0.5


def test_quasi_periodic_and_decaying_signals_are_not_periodic():
    t = _t(12)
    quasi = np.sin(2 * np.pi * t) + 0.2 * np.sin(2 * np.pi * np.sqrt(2) * t)
    assert mt.detect_period(quasi, N, 1e-3, 4)[0] is None
    decaying = np.exp(-0.05 * t) * np.sin(2 * np.pi * t)  # a transient: ~5 % change per period
    assert mt.detect_period(decaying, N, 1e-3, 4)[0] is None
    assert mt.detect_period(decaying, N, 0.2, 4)[0] == 1  # a loose tolerance accepts it


def test_period_errors_need_two_windows_and_respect_scale():
    x = np.sin(2 * np.pi * _t(3)) * 1e-4
    errs = mt.period_errors(x, N, [1, 2], scale=1e-4)
    assert errs[0] < 1e-12 and np.isinf(errs[1])  # 3 periods cannot test a multiple of 2
    drift = x + 1e-6 * _t(3)  # a drift of 1e-6 per period, i.e. 1e-2 of the scale
    assert mt.period_errors(drift, N, [1], scale=1e-4)[0] == pytest.approx(1e-2, rel=1e-9)


def test_impact_types_on_constructed_deflections():
    t = _t(1)
    resting_drive = H + 2e-5 + 1e-5 * np.sin(2 * np.pi * t)  # 1e-5..3e-5 beyond the flank
    resting_coast = -resting_drive
    lift_off = H + 5e-6 - 1e-5 * np.sin(2 * np.pi * t)  # dips 5e-6 into the free play
    rattle = 1.5 * H * np.sin(2 * np.pi * t)  # swings from flank to flank
    assert mt.impact_type(resting_drive, H) == "none"
    assert mt.impact_type(resting_coast, H) == "none"
    assert mt.impact_type(lift_off, H) == "single-sided"
    assert mt.impact_type(-lift_off, H) == "single-sided"
    assert mt.impact_type(rattle, H) == "double-sided"
    assert mt.impact_type(np.zeros(N), H) == "single-sided"  # documented: free-floating, no flank reached
    # touching the flank exactly is contact (the force law is continuous there)
    assert mt.impact_type(np.r_[H, 2 * H, H], H) == "none"


def test_impacts_per_period_counts_contact_reestablishments():
    t = _t(3)
    three_lifts = H + 5e-6 - 1e-5 * np.sin(2 * np.pi * 3 * t)  # loses contact 3 times per period
    assert mt.impacts_per_period(three_lifts, H, periods=3) == pytest.approx(3.0)
    rattle = 1.5 * H * np.sin(2 * np.pi * t)
    assert mt.impacts_per_period(rattle, H, periods=3) == pytest.approx(2.0)  # one per flank
    assert mt.impacts_per_period(H + 1e-5 + 0 * t, H, periods=3) == 0.0
    # a window that is not a cycle: the first sample cannot be an impact
    assert mt.impacts_per_period([H, 0.0, H], H, periods=1, periodic=False) == 1.0


def test_mesh_metrics_of_a_sinusoid():
    a, w = 2e-5, 2 * np.pi * 60.0
    t = np.arange(N) / N / 60.0
    r = H + 3e-5 + a * np.cos(w * t)
    m = mt.mesh_metrics(r, -a * w**2 * np.cos(w * t), H)
    assert set(m) == set(mt.MESH_METRIC_KEYS)
    assert m["pp_disp"] == pytest.approx(2 * a, rel=1e-12)  # samples include both extremes
    assert m["pp_accel"] == pytest.approx(2 * a * w**2, rel=1e-12)
    assert m["min_disp"] == pytest.approx(H + 1e-5, rel=1e-12)
    assert m["max_disp"] == pytest.approx(H + 5e-5, rel=1e-12)
    assert m["impact"] == "none" and m["impacts_per_period"] == 0.0


def test_driveline_mesh_metrics_are_the_contact_metrics_of_the_mesh_elements(vehicle):
    from hbtool.driveline.metrics import mesh_metrics
    from hbtool.eom.driveline import driveline_model

    system = driveline_model(vehicle.case("B", "wot")).system
    q = np.zeros((5, 4))
    q[2] = [6e-5, 7e-5, 6e-5, 7e-5]
    q[3] = [6e-5, -6e-5, 6e-5, -6e-5]
    out = mesh_metrics(system, q, np.zeros_like(q))
    assert out["engaged"]["impact"] == "none"
    assert out["unloaded"]["impact"] == "double-sided"
    by_element = mt.contact_metrics(system, q, np.zeros_like(q))
    assert out["engaged"] == by_element["engaged_mesh"] and out["unloaded"] == by_element["unloaded_mesh"]
    with pytest.raises(ModelError, match="no contact element"):
        mesh_metrics(
            system.__class__(
                mass=[[1.0]],
                damping=[[0.0]],
                stiffness=[[1.0]],
                elements=(),
                excitation=system.excitation.__class__([0.0], [[1.0]], [[0.0]]),
            ),
            np.zeros((1, 4)),
            np.zeros((1, 4)),
        )


def test_bad_inputs_raise_model_error():
    with pytest.raises(ModelError, match="half_gap"):
        mt.impact_type([1.0], -1.0)
    with pytest.raises(ModelError, match="non-finite"):
        mt.impact_type([np.nan], 1.0)
    with pytest.raises(ModelError, match="tolerance"):
        mt.detect_period(np.zeros(10), 5, 0.0)
    with pytest.raises(ModelError):
        mt.mesh_metrics([1.0, 2.0], [1.0], 0.1)


def test_relative_change():
    assert mt.relative_change({"a": 1.01, "b": "x"}, {"a": 1.0, "b": "x"}) == {"a": pytest.approx(0.01)}


def test_decaying_transient_is_not_called_a_subharmonic():
    # a damped mode whose 2 T lag difference happens to be smaller than its T lag difference
    # (phase advance 0.8 pi per period): e_2 crosses the tolerance first, e_1 shortly after
    t = _t(12)
    x = np.sin(2 * np.pi * t) + 0.05 * 0.9**t * np.cos(2 * np.pi * 0.4 * t)
    errs = mt.period_errors(x, N, [1, 2])
    tol = 1.1 * errs[1]
    assert errs[1] < tol < errs[0]  # the plain rule would report m = 2
    assert mt.detect_period(x, N, tol, 4, separation=1.0)[0] == 2
    assert mt.detect_period(x, N, tol, 4)[0] is None
    assert mt.detect_period(x, N, 1.1 * errs[0], 4)[0] == 1
