"""Generic pseudo-arc-length continuation on algebraic branches with known folds and branch points."""

import math

import numpy as np
import pytest

from hbtool.exceptions import ModelError
from hbtool.solvers.continuation import ContinuationOptions, continue_branch


def s_curve(x, lam):
    """x^3 - x + lam = 0: folds at lam = +-2/(3 sqrt 3)."""
    return np.array([x[0] ** 3 - x[0] + lam]), np.array([[3 * x[0] ** 2 - 1]]), np.array([1.0])


def pitchfork(x, lam):
    """x (lam - x^2) = 0 with a passive second unknown: branch point at lam = 0 on x = 0."""
    return (
        np.array([x[0] * (lam - x[0] ** 2), x[1] - lam]),
        np.array([[lam - 3 * x[0] ** 2, 0.0], [0.0, 1.0]]),
        np.array([x[0], -1.0]),
    )


def circle(x, lam):
    return np.array([x[0] ** 2 + lam**2 - 1.0]), np.array([[2 * x[0]]]), np.array([2 * lam])


def test_passes_both_folds_of_an_s_curve_and_locates_them():
    res = continue_branch(s_curve, np.array([-1.3]), -1.0, 1.0, ContinuationOptions(locate_tol=1e-7))
    assert res.success and res.status == "complete"
    assert res.lam[-1] == pytest.approx(1.0, abs=1e-12)
    folds = [p for p in res.special_points if p.kind == "fold"]
    assert len(folds) == 2
    exact = 2 / (3 * math.sqrt(3))
    assert sorted(p.lam for p in folds) == pytest.approx([-exact, exact], abs=1e-9)
    assert all(p.located for p in folds)
    # every point is on the curve
    np.testing.assert_allclose(res.x[:, 0] ** 3 - res.x[:, 0] + res.lam, 0.0, atol=1e-9)
    # the tangent's parameter component changes sign twice
    assert np.sum(np.diff(np.sign(res.tangent_lam)) != 0) == 2


def test_detects_a_branch_point_on_the_trivial_branch():
    res = continue_branch(pitchfork, np.array([0.0, -1.0]), -1.0, 1.0)
    assert res.success
    bps = [p for p in res.special_points if p.kind == "branch-point"]
    assert len(bps) == 1 and abs(bps[0].lam) < 1e-5
    assert not any(p.kind == "fold" for p in res.special_points)


def test_leaving_the_bounds_stops_with_status_and_keeps_the_points():
    # the upper half circle from lam = -0.5 towards 2: the fold at lam = 1 turns it back
    res = continue_branch(
        circle, np.array([math.sqrt(0.75)]), -0.5, 2.0, ContinuationOptions(lam_bounds=(-0.6, 2.0), max_steps=2000)
    )
    assert not res.success and res.status == "out_of_bounds"
    # it lands exactly on the end of the range it came back to (on the circle)
    assert "came back to the end of the range at lam=-0.6" in res.message
    assert res.lam[-1] == pytest.approx(-0.6, abs=1e-12) and res.lam.min() >= -0.6 - 1e-12
    assert res.lam.max() == pytest.approx(1.0, abs=1e-3)
    assert res.n_points > 10
    np.testing.assert_allclose(res.x[:, 0] ** 2 + res.lam**2, 1.0, atol=1e-8)


def test_first_point_failure_is_reported_not_raised():
    res = continue_branch(circle, np.array([0.5]), 2.0, 3.0)  # no real solution
    assert not res.success and res.status == "start_failed" and res.n_points == 0
    assert "did not converge" in res.message


def test_step_below_minimum_stops_with_a_message():
    def ending(x, lam):  # the branch x = sqrt(1 - lam) ends at lam = 1 (no continuation beyond)
        return np.array([x[0] ** 2 - (1 - lam)]), np.array([[2 * x[0]]]), np.array([1.0])

    opts = ContinuationOptions(ds=0.05, ds_min=1e-4, max_steps=1000)

    # a residual that is undefined past lam = 0.5 forces corrector failures
    def broken(x, lam):
        r, jx, jl = ending(x, lam)
        return (r if lam < 0.5 else r * np.nan), jx, jl

    res = continue_branch(broken, np.array([1.0]), 0.0, 0.9, opts)
    assert res.status == "step_too_small" and "ds_min" in res.message
    assert res.lam.max() < 0.5 and res.n_points > 3


def test_max_steps_and_callback_stop():
    res = continue_branch(s_curve, np.array([-1.3]), -1.0, 1.0, ContinuationOptions(max_steps=3))
    assert res.status == "max_steps" and res.n_points == 4
    seen = []
    res = continue_branch(s_curve, np.array([-1.3]), -1.0, 1.0, callback=lambda i, x, lam: seen.append(i) or i >= 2)
    assert res.status == "stopped" and seen == [0, 1, 2]


def test_keyboard_interrupt_keeps_the_points():
    def interrupted(i, x, lam):
        if i == 3:
            raise KeyboardInterrupt

    res = continue_branch(s_curve, np.array([-1.3]), -1.0, 1.0, callback=interrupted)
    assert res.status == "interrupted" and res.n_points == 4  # point 3 had converged before the interrupt


def test_monitor_sign_change_is_located():
    res = continue_branch(s_curve, np.array([-1.3]), -1.0, 1.0, monitors={"x-crossing": lambda x, lam: x[0] - 0.5})
    crossings = [p for p in res.special_points if p.kind == "x-crossing"]
    assert len(crossings) == 1
    assert crossings[0].lam == pytest.approx(-(0.5**3 - 0.5), abs=1e-5)


def test_decreasing_parameter_direction():
    res = continue_branch(s_curve, np.array([1.3]), 1.0, -1.0)
    assert res.success and res.lam[-1] == pytest.approx(-1.0)
    assert len([p for p in res.special_points if p.kind == "fold"]) == 2


@pytest.mark.parametrize(
    "kw",
    [
        dict(ds=1.0, ds_max=0.5),
        dict(ds_min=0.0),
        dict(max_steps=0),
        dict(lam_bounds=(1.0, 0.0)),
        dict(param_weight=-1.0),
    ],
)
def test_invalid_options(kw):
    with pytest.raises(ModelError):
        ContinuationOptions(**kw)


def test_a_branch_that_keeps_turning_back_at_one_parameter_value_ends_with_status():
    """lam = 1e-7 sin(50 x): the branch folds back and forth within 1e-7 of lam = 0 and never
    reaches lam_end; the run stops after STUCK_FOLDS folds in a row (status stuck), keeping its
    points, instead of using up max_steps."""
    from hbtool.solvers.continuation import STUCK_FOLDS

    def fun(x, lam):
        return (
            np.array([lam - 1e-7 * np.sin(50.0 * x[0])]),
            np.array([[-5e-6 * np.cos(50.0 * x[0])]]),
            np.array([1.0]),
        )

    res = continue_branch(
        fun,
        np.array([0.0]),
        0.0,
        1.0,
        ContinuationOptions(ds=0.01, ds_max=0.02, max_steps=5000, lam_bounds=(-1.0, 1.0)),
    )
    assert res.status == "stuck" and not res.success
    assert "turning back" in res.message
    assert [p.kind for p in res.special_points][-STUCK_FOLDS:] == ["fold"] * STUCK_FOLDS
    assert res.lam.size > STUCK_FOLDS and np.abs(res.lam).max() <= 1.1e-7
