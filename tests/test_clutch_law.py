"""Clutch damper law (spec section 3): sharp limits stage by stage, continuity, derivatives."""

from dataclasses import replace

import numpy as np
import pytest

from hbtool.model.clutch import ClutchDamper, ScalarClutchLaw, clutch_torque, elastic_torque


def sharp(c):
    return replace(c, sharpness=np.inf)


def reference_elastic(c, d):
    """Independent reference: integrate the stage stiffness from 0 (spec section 3 wording)."""
    pa = list(c.positive_angles)
    na = [-x for x in c.negative_angles]

    def stiffness_at(x):
        k = list(c.stiffness)
        if x >= 0:
            j = sum(1 for a in pa[:-1] if x > a)
            if x > pa[-1] and c.stopper_positive:
                return c.stopper_stiffness
            return k[j]
        j = sum(1 for a in na[:-1] if -x > a)
        if -x > na[-1] and c.stopper_negative:
            return c.stopper_stiffness
        return k[j]

    out = []
    for x in np.atleast_1d(d):
        # the breakpoints are grid nodes, so the midpoint rule is exact for a piecewise-constant k
        breaks = [a for a in pa + [-y for y in na] if min(0.0, x) < a < max(0.0, x)]
        grid = np.unique(np.concatenate([np.linspace(0.0, x, 11), breaks]))
        grid = grid if x >= 0 else grid[::-1]
        ks = np.array([stiffness_at(g) for g in grid[1:] - 0.5 * np.diff(grid)])
        out.append(np.sum(ks * np.diff(grid)))
    return np.array(out)


def stage_midpoints(c):
    """(d, stage index) at the middle of every non-degenerate stage, both sides."""
    pa = [0.0] + list(c.positive_angles)
    na = [0.0] + [-x for x in c.negative_angles]
    pts = []
    for j in range(c.n_stages):
        if pa[j + 1] - pa[j] > 1e-9:
            pts.append((0.5 * (pa[j] + pa[j + 1]), j))
        if na[j + 1] - na[j] > 1e-9:
            pts.append((-0.5 * (na[j] + na[j + 1]), j))
    return pts


@pytest.mark.parametrize("name", ["A", "B", "C"])
def test_sharp_stiffness_in_each_stage(vehicle, name):
    c = sharp(vehicle.clutches[name])
    for d, j in stage_midpoints(c):
        _, k, _ = clutch_torque(c, d, 1.0)
        assert k == pytest.approx(c.stiffness[j], rel=1e-12), (d, j)


@pytest.mark.parametrize("name", ["A", "B", "C"])
@pytest.mark.parametrize("stoppers", [False, True])
def test_sharp_elastic_torque_matches_integrated_stiffness(vehicle, name, stoppers):
    c = sharp(replace(vehicle.clutches[name], stopper_positive=stoppers, stopper_negative=stoppers))
    d = np.linspace(c.negative_angles[-1] - 0.1, c.positive_angles[-1] + 0.1, 37)
    ts, _ = elastic_torque(c, d)
    np.testing.assert_allclose(ts, reference_elastic(c, d), atol=1e-6 * max(c.stiffness))


@pytest.mark.parametrize("name", ["A", "B", "C"])
def test_elastic_torque_continuous_across_switches(vehicle, name):
    c = sharp(replace(vehicle.clutches[name], stopper_positive=True, stopper_negative=True))
    eps = 1e-9
    for a in c.positive_angles + c.negative_angles:
        lo, _ = elastic_torque(c, a - eps)
        hi, _ = elastic_torque(c, a + eps)
        assert abs(hi - lo) < 1e-5


@pytest.mark.parametrize("name", ["A", "B", "C"])
def test_paper_hysteresis_branches(vehicle, name):
    """Positive side: loading T_S + H_j - H_1/2, unloading T_S - H_1/2; negative side mirrored."""
    c = sharp(replace(vehicle.clutches[name], preload_positive=0.0, preload_negative=0.0))
    h = c.hysteresis
    for d, j in stage_midpoints(c):
        ts, _ = elastic_torque(c, d)
        up = clutch_torque(c, d, 1.0)[0] - ts
        down = clutch_torque(c, d, -1.0)[0] - ts
        if d > 0:
            assert up == pytest.approx(h[j] - h[0] / 2, abs=1e-9)
            assert down == pytest.approx(-h[0] / 2, abs=1e-9)
        else:
            assert down == pytest.approx(-h[j] + h[0] / 2, abs=1e-9)
            assert up == pytest.approx(h[0] / 2, abs=1e-9)
        # the friction band width is H_j in stage j
        assert up - down == pytest.approx(h[j], abs=1e-9)


@pytest.mark.parametrize("name", ["A", "C"])
def test_symmetric_hysteresis_variant(vehicle, name):
    c = sharp(replace(vehicle.clutches[name], hysteresis_law="symmetric"))
    for d, j in stage_midpoints(c):
        ts, _ = elastic_torque(c, d)
        assert clutch_torque(c, d, 2.0)[0] - ts == pytest.approx(c.hysteresis[j] / 2, abs=1e-9)
        assert clutch_torque(c, d, -2.0)[0] - ts == pytest.approx(-c.hysteresis[j] / 2, abs=1e-9)


def test_preload_step_of_clutch_b(vehicle):
    c = sharp(vehicle.clutches["B"])
    eps = 1e-10
    # at the same rate the elastic and friction parts are continuous at 0; the jump is the pre-load
    for rate in (1.0, -1.0):
        jump = clutch_torque(c, eps, rate)[0] - clutch_torque(c, -eps, rate)[0]
        h = c.hysteresis
        friction_jump = (h[1] - h[0]) if rate > 0 else 0.0  # B's first positive transition is at 0
        assert jump == pytest.approx(7.65 - (-21.67) + friction_jump, abs=1e-6)


def test_preload_angle_shifts_the_law(vehicle):
    c = vehicle.clutches["B"]
    shifted = replace(c, preload_angle=0.02)
    d = np.linspace(-0.2, 0.2, 11)
    np.testing.assert_allclose(clutch_torque(shifted, d + 0.02, 1.0)[0], clutch_torque(c, d, 1.0)[0])


@pytest.mark.parametrize("name", ["A", "B"])
def test_stopper_stage_beyond_negative_end(vehicle, name):
    base = sharp(replace(vehicle.clutches[name], preload_positive=0.0, preload_negative=0.0))
    d = base.negative_angles[-1] - 0.02
    on = replace(base, stopper_negative=True)
    off = replace(base, stopper_negative=False)
    assert clutch_torque(on, d, 1.0)[1] == pytest.approx(4 * 1838.0)
    assert clutch_torque(off, d, 1.0)[1] == pytest.approx(base.stiffness[-1])
    # no further hysteresis increment in the stopper stage
    ts_on, _ = elastic_torque(on, d)
    assert clutch_torque(on, d, -1.0)[0] - ts_on == pytest.approx(-base.hysteresis[-1] + base.hysteresis[0] / 2)


@pytest.mark.parametrize("name", ["A", "B", "C"])
def test_smoothed_law_equals_sharp_law_away_from_switches(vehicle, name):
    c = replace(vehicle.clutches[name], stopper_negative=True)
    s = sharp(c)
    switches = np.array(c.positive_angles + c.negative_angles + (0.0,))
    d = np.linspace(-0.6, 0.7, 301)
    d = d[np.min(np.abs(d[:, None] - switches[None, :]), axis=1) > 0.02]
    for rate in (0.5, -0.5):
        np.testing.assert_allclose(clutch_torque(c, d, rate)[0], clutch_torque(s, d, rate)[0], atol=1e-5)


@pytest.mark.parametrize("name", ["A", "B", "C"])
@pytest.mark.parametrize("law", ["paper", "symmetric"])
def test_derivatives_against_finite_differences(vehicle, name, law):
    c = replace(vehicle.clutches[name], hysteresis_law=law, stopper_negative=True)
    rng = np.random.default_rng(1)
    switches = np.array(c.positive_angles + c.negative_angles + (0.0,))
    # points near every switch (within a few tanh widths) and random ones
    d = np.concatenate([switches + rng.uniform(-3e-3, 3e-3, switches.size), rng.uniform(-0.6, 0.7, 40)])
    v = np.concatenate([rng.uniform(-3e-3, 3e-3, switches.size), rng.uniform(-5, 5, 40)])
    _, dd, dv = clutch_torque(c, d, v)
    h = 1e-7
    fd_d = (clutch_torque(c, d + h, v)[0] - clutch_torque(c, d - h, v)[0]) / (2 * h)
    fd_v = (clutch_torque(c, d, v + h)[0] - clutch_torque(c, d, v - h)[0]) / (2 * h)
    scale_d = max(c.stiffness) + max(c.hysteresis) * c.sharpness
    scale_v = max(c.hysteresis) * c.sharpness
    np.testing.assert_allclose(dd, fd_d, atol=1e-5 * scale_d)
    np.testing.assert_allclose(dv, fd_v, atol=1e-5 * scale_v)


@pytest.mark.parametrize("name", ["A", "B", "C"])
@pytest.mark.parametrize("variant", ["paper", "symmetric", "sharp", "stoppers", "preload angle"])
def test_scalar_law_equals_the_array_law(vehicle, name, variant):
    """The float law of the ODE right-hand side against the array law, near every switch
    (within a few tanh widths, where the switches overlap), at random points and at the
    switches themselves."""
    c = vehicle.clutches[name]
    c = {
        "paper": c,
        "symmetric": replace(c, hysteresis_law="symmetric"),
        "sharp": sharp(c),
        "stoppers": replace(c, stopper_negative=True, stopper_positive=True),
        "preload angle": replace(c, preload_angle=0.013, preload_positive=3.0, preload_negative=-2.0),
    }[variant]
    rng = np.random.default_rng(3)
    switches = np.array(c.positive_angles + c.negative_angles + (0.0,)) + c.preload_angle
    d = np.concatenate([switches, switches + rng.uniform(-3e-3, 3e-3, switches.size), rng.uniform(-0.7, 0.7, 200)])
    v = np.concatenate([np.zeros(switches.size), rng.uniform(-3e-3, 3e-3, switches.size), rng.uniform(-5, 5, 200)])
    law = ScalarClutchLaw(c)
    got = np.array([law(a, b) for a, b in zip(d, v)])
    assert all(isinstance(x, float) for x in law(0.1, 0.2))
    want = np.array(clutch_torque(c, d, v)).T
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-9)


def test_rate_scaled_scalar_law_equals_its_array_law(vehicle):
    """The sweep's rate-scaled clutch (its time-domain start guards run on it) on floats."""
    from hbtool.eom.elements import ClutchElement, scalar_law
    from hbtool.solvers.hb.laws import RateScaled, _ScalarRateScaled

    element = RateScaled(ClutchElement([1.0], vehicle.clutches["B"]), alpha=0.1)
    law = scalar_law(element)
    assert isinstance(law, _ScalarRateScaled)
    d, v = np.linspace(-0.3, 0.3, 41), np.linspace(-0.05, 0.05, 41)
    got = np.array([law(a, b) for a, b in zip(d, v)])
    np.testing.assert_allclose(got, np.array(element.law(d, v)).T, rtol=1e-13, atol=1e-9)


def test_mean_stage_stiffness_of_clutch_a_at_wot_mean_torque(vehicle):
    assert vehicle.clutches["A"].mean_stage_stiffness(168.9) == pytest.approx(1838.0)


def test_vectorised_over_samples(vehicle):
    c = vehicle.clutches["A"]
    d = np.linspace(-0.1, 0.35, 64).reshape(8, 8)
    t, k, kv = clutch_torque(c, d, np.ones_like(d))
    assert t.shape == k.shape == kv.shape == (8, 8)
    assert t[3, 4] == pytest.approx(clutch_torque(c, d[3, 4], 1.0)[0])


@pytest.mark.parametrize(
    "change, field",
    [
        (
            dict(
                stiffness=(10.0, -1.0), hysteresis=(1.0, 1.0), positive_angles=(0.1, 0.2), negative_angles=(-0.1, -0.2)
            ),
            "stiffness[1]",
        ),
        (
            dict(
                stiffness=(10.0, 20.0), hysteresis=(1.0, 1.0), positive_angles=(0.2, 0.1), negative_angles=(-0.1, -0.2)
            ),
            "positive_angles",
        ),
        (
            dict(
                stiffness=(10.0, 20.0), hysteresis=(1.0, 1.0), positive_angles=(0.1, 0.2), negative_angles=(-0.2, -0.1)
            ),
            "negative_angles",
        ),
        (
            dict(stiffness=(10.0, 20.0), hysteresis=(1.0,), positive_angles=(0.1, 0.2), negative_angles=(-0.1, -0.2)),
            "hysteresis",
        ),
        (dict(stiffness=(10.0,), hysteresis=(-1.0,), positive_angles=(0.1,), negative_angles=(-0.1,)), "hysteresis[0]"),
    ],
)
def test_invalid_clutch_rejected_naming_the_field(change, field):
    from hbtool.exceptions import ModelError

    with pytest.raises(ModelError, match=field.replace("[", r"\[").replace("]", r"\]")):
        ClutchDamper(name="X", **change)


def test_smooth_sign_is_tanh_and_its_derivative_over_the_whole_range():
    from hbtool.model.smooth import smooth_sign

    x = np.concatenate([-np.logspace(-14, 3, 400), [0.0], np.logspace(-14, 3, 400)])
    for s in (1.0, 1e3, 1e10):
        value, slope = smooth_sign(x, s)
        np.testing.assert_allclose(value, np.tanh(s * x), rtol=0, atol=3e-16)  # |tanh| <= 1
        assert np.all(np.sign(value) == np.sign(x))
        near = np.abs(s * x) < 300.0  # beyond, sech^2 < 1e-260: compared as "tiny"
        np.testing.assert_allclose(slope[near], s / np.cosh(s * x[near]) ** 2, rtol=1e-13, atol=0)
        assert np.all((slope[~near] >= 0) & (slope[~near] < 1e-250 * s))
