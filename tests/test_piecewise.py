"""The exact solver for piecewise-linear laws (hbtool.solvers.piecewise) and its sweep.

Cross-checks: the laws against the elements' own laws, the closed-form period map against the
time-domain integrator on the same laws, the monodromy matrix against finite differences (with
and without a force jump), shooting against harmonic balance on the same laws (converging in H),
the continuation through both folds of a hardening oscillator, and the sweep's located band
edges against a fine-step reference.
"""

import math

import numpy as np
import pytest

from hbtool.config import load_vehicle
from hbtool.driveline.piecewise import SWITCH_OFFSETS, clutch_law, clutch_switches, driveline_laws
from hbtool.eom.elements import Backlash, ClutchElement, CubicSpring, UnilateralSpring
from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.model.clutch import clutch_torque
from hbtool.solvers.flow_floquet import one_period_map
from hbtool.solvers.hb.basis import HarmonicBasis
from hbtool.solvers.hb.laws import RateScaled
from hbtool.solvers.hb.solve import solve_periodic
from hbtool.solvers.piecewise import (
    PiecewiseLinearElement,
    PiecewiseLinearFlow,
    PiecewiseLinearLaw,
    PropagationError,
    as_piecewise_linear,
    continue_exact,
    doubled_orbit,
    piecewise_linear_law,
    shoot,
)

RNG = np.random.default_rng(7)


def _two_mass(elements, force=2.0):
    """Two masses in a chain, forced at the second; elements act on the first and the pair."""
    return MechanicalSystem(
        mass=[[1.0, 0.0], [0.0, 0.5]],
        damping=[[0.08, -0.02], [-0.02, 0.05]],
        stiffness=[[2.0, -1.0], [-1.0, 1.5]],
        elements=elements,
        excitation=HarmonicExcitation([0.1, 0.0], [[0.0, force], [0.0, 0.3 * force]], [[0.0, 0.0], [0.0, 0.2]]),
    )


def _ramp_friction(level=0.3, slope=20.0):
    """A friction law level * clip(slope zdot, -1, 1) as a piecewise-linear element."""
    coef = np.array([[(0.0, 0.0, -level), (0.0, level * slope, 0.0), (0.0, 0.0, level)]])
    return PiecewiseLinearLaw((), (-1.0 / slope, 1.0 / slope), coef)


def _mixed_system():
    """Backlash between the masses, a one-sided stop on the first, a friction ramp on it."""
    return _two_mass(
        (
            Backlash([1.0, -1.0], stiffness=30.0, gap=0.2, name="mesh"),
            UnilateralSpring([1.0, 0.0], stiffness=50.0, gap=0.5, name="stop"),
            PiecewiseLinearElement(np.array([1.0, 0.0]), _ramp_friction(), name="friction"),
        )
    )


def test_contact_laws_are_the_elements_exact_laws():
    z = RNG.uniform(-2.0, 2.0, 400)
    for el in (Backlash([1.0], stiffness=7.0, gap=0.4), UnilateralSpring([1.0], stiffness=3.0, gap=0.3)):
        law = piecewise_linear_law(el)
        f, k, c = law.law(z, np.zeros_like(z))
        f_ref, k_ref, _ = el.law(z, np.zeros_like(z))
        np.testing.assert_allclose(f, f_ref, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(k, k_ref)
        assert not np.any(c)


@pytest.mark.parametrize("name", ["A", "B", "C"])
@pytest.mark.parametrize("alpha", [1.0, 0.1])
def test_clutch_law_with_sharp_switches_is_the_sharp_law_with_a_friction_ramp(name, alpha):
    damper = load_vehicle().clutches[name]
    system = MechanicalSystem(mass=[[1.0]], damping=[[0.0]], stiffness=[[1.0]],
                              elements=(RateScaled(ClutchElement(np.array([1.0]), damper), alpha),),
                              excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))  # fmt: skip
    (law,) = driveline_laws(system, switch_offsets=())
    slope = alpha * damper.sharpness
    sharp = type(damper)(**{**damper.__dict__, "sharpness": math.inf})
    d = RNG.uniform(-0.5, 0.6, 500)
    far = np.min(np.abs(d[:, None] - np.asarray(law.z_breaks)[None, :]), axis=1) > 1e-6
    d = d[far]
    fast = np.where(RNG.random(d.size) < 0.5, -1.0, 1.0) * RNG.uniform(2.0 / slope, 5.0, d.size)
    np.testing.assert_allclose(law.force(d, fast), clutch_torque(sharp, d, fast)[0], rtol=1e-12, atol=1e-9)
    # inside the band the friction part is the ramp between its two sliding values
    u = RNG.uniform(-1.0, 1.0, d.size)
    up, down = clutch_torque(sharp, d, np.ones_like(d))[0], clutch_torque(sharp, d, -np.ones_like(d))[0]
    expected = 0.5 * (up + down) + 0.5 * (up - down) * u
    np.testing.assert_allclose(law.force(d, u / slope), expected, rtol=1e-12, atol=1e-9)


def _switch_error(damper, offsets):
    law = clutch_law(damper, 1.0, offsets)
    d = np.linspace(-0.6, 0.6, 120001)
    err = [
        np.abs(law.force(d, v) - clutch_torque(damper, d, v)[0])
        for v in (np.full_like(d, 10.0), np.full_like(d, -10.0))
    ]
    return np.maximum(*err), d, law


@pytest.mark.parametrize("name", ["A", "B", "C"])
def test_clutch_law_interpolates_the_papers_smoothed_switches(name):
    """Outside the friction band the knots follow the paper's tanh-smoothed law (eqs. 17-22):
    away from every switch to the tanh tail, near one to the interpolation and the friction
    amplitude held per cell; denser knots come closer."""
    damper = load_vehicle().clutches[name]
    err, d, law = _switch_error(damper, SWITCH_OFFSETS)
    knots = np.asarray(law.z_breaks)
    gap = np.min(np.abs(d[:, None] - knots[None, :]), axis=1)
    steps = np.abs(np.diff(np.asarray(damper.hysteresis)))
    jumps = [abs(damper.preload_positive - damper.preload_negative)] + list(steps)
    assert err[gap > 1.0 / damper.sharpness].max() < 2e-3 * max(jumps)  # tanh(4) is 1 within 7e-4
    assert err.max() < 0.1 * max(jumps)
    # the friction ramp meets the sliding values at its ends, in every knot cell
    slope = damper.sharpness
    for v in (1.0, -1.0):
        np.testing.assert_allclose(law.force(d, np.full_like(d, v / slope)), law.force(d, np.full_like(d, 10.0 * v)),
                                   rtol=1e-12, atol=1e-9)  # fmt: skip
    # the friction amplitude held per cell makes the error first order in the spacing near the
    # switch: 0.25 / s_C instead of 0.4 / s_C
    dense, _, _ = _switch_error(damper, tuple(0.25 * np.arange(-16, 17)))
    assert dense.max() < 0.7 * err.max()


@pytest.mark.parametrize("name", ["A", "B", "C"])
def test_clutch_switches_are_the_laws_own(name):
    """The switch positions the knots sit on are those of the law's own switch table."""
    damper = load_vehicle().clutches[name]
    phi_p, phi_n, dk_p, dk_n = damper._switches()
    own = {float(p) for p, k in zip(phi_p, dk_p) if k} | {float(-p) for p, k in zip(phi_n, dk_n) if k}
    dh = np.diff(np.asarray(damper.hysteresis, float))
    own |= {float(p) for p, d in zip(damper.positive_angles[:-1], dh) if d}
    own |= {float(p) for p, d in zip(damper.negative_angles[:-1], dh) if d}
    if damper.preload_positive or damper.preload_negative:
        own.add(0.0)
    assert clutch_switches(damper) == own


def test_laws_without_a_piecewise_linear_form_are_refused():
    with pytest.raises(ModelError, match="no piecewise-linear law"):
        piecewise_linear_law(CubicSpring([1.0], 2.0))
    with pytest.raises(ModelError, match="exact contact law"):
        piecewise_linear_law(Backlash([1.0], stiffness=1.0, gap=0.1, law_type="tanh", sharpness=1e3))
    damper = load_vehicle().clutches["B"]
    with pytest.raises(ModelError, match="finite friction sharpness"):
        clutch_law(type(damper)(**{**damper.__dict__, "sharpness": math.inf}))
    with pytest.raises(ModelError, match="no piecewise-linear law"):
        piecewise_linear_law(ClutchElement(np.array([1.0]), damper))  # the generic solver does not know it
    with pytest.raises(ModelError, match="strictly increasing"):
        PiecewiseLinearLaw((0.5, 0.1), (), np.zeros((3, 1, 3)))


def _impacting_state(system, omega, periods=60):
    flow = PiecewiseLinearFlow(system, omega, steps=512)
    y = np.zeros(2 * system.n_dof)
    for _ in range(periods):
        y = flow.period(y).state
    return flow, y


def test_period_map_matches_the_time_domain_on_the_same_laws():
    system = _mixed_system()
    omega = 1.3
    flow, y = _impacting_state(system, omega)
    res = flow.period(y, record=True)
    assert res.crossings >= 4  # both contacts and the friction ramp are crossed
    td = one_period_map(as_piecewise_linear(system), omega, rtol=1e-12)
    y_td, ok, msg = td(y)
    assert ok, msg
    scale = np.abs(res.samples).max(axis=0)
    np.testing.assert_allclose(res.state / scale, y_td / scale, atol=2e-8)


def _fd_monodromy(flow, y, eps=1e-6):
    scale = np.maximum(np.abs(y), 1e-3)
    cols = []
    for j in range(y.size):
        e = np.zeros_like(y)
        e[j] = eps * scale[j]
        cols.append((flow.period(y + e).state - flow.period(y - e).state) / (2 * e[j]))
    return np.array(cols).T


def test_monodromy_matches_finite_differences_of_the_period_map():
    system = _mixed_system()
    flow, y = _impacting_state(system, 1.3)
    phi = flow.period(y).monodromy
    fd = _fd_monodromy(flow, y)
    assert np.max(np.abs(phi - fd)) < 1e-6 * np.max(np.abs(fd))


def test_monodromy_has_the_saltation_term_where_the_force_jumps():
    # a law whose constant steps by 0.4 at z = 0.1: without the saltation matrix the
    # propagators' product misses the jump's effect on the crossing instant
    coef = np.array([[(1.0, 0.0, 0.0)], [(1.0, 0.0, 0.4)]])
    jump = PiecewiseLinearElement(np.array([1.0]), PiecewiseLinearLaw((0.1,), (), coef), name="step")
    system = MechanicalSystem(
        mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]], elements=(jump,),
        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]),
    )  # fmt: skip
    flow, y = _impacting_state(system, 0.9)
    res = flow.period(y)
    fd = _fd_monodromy(flow, y)
    assert np.max(np.abs(res.monodromy - fd)) < 1e-6 * np.max(np.abs(fd))
    assert res.crossings >= 2  # the orbit crosses the step (removing the saltation fails this test)


def test_shooting_is_the_limit_of_harmonic_balance_on_the_same_laws():
    system = _two_mass((Backlash([1.0, -1.0], stiffness=30.0, gap=0.2, name="mesh"),), force=0.8)
    omega = 1.3  # a stable double-sided impacting orbit
    flow, y = _impacting_state(system, omega, periods=100)
    flow = PiecewiseLinearFlow(system, omega, steps=4096)
    point, msg = shoot(flow, y)
    assert msg == "converged" and point.closure < 1e-10
    res = flow.period(point.state, record=True)
    z = res.samples[:, 0] - res.samples[:, 1]
    exact_pp = np.ptp(z)
    assert z.max() > 0.2 and z.min() < -0.2 and point.stable  # both flanks
    errors, start = [], None
    for h in (16, 32, 64):
        sol = solve_periodic(as_piecewise_linear(system), omega, initial=start, harmonics=h, samples=64 * h)
        assert sol.status == "converged"
        basis = HarmonicBasis(h, 2 * h + 1)
        q = basis.synthesize(sol.coefficients)
        errors.append(abs(np.ptp(q[0] - q[1]) - exact_pp) / exact_pp)
        start = sol.coefficients
    assert errors[2] < errors[0] and errors[2] < 5e-3, errors
    # and the multipliers are those of the time-domain flow's finite differences
    from hbtool.solvers.flow_floquet import flow_floquet

    ff = flow_floquet(as_piecewise_linear(system), omega, point.state[:2], point.state[2:], rtol=1e-11)
    assert ff.status == "converged"
    assert abs(ff.max_multiplier - point.max_multiplier) < 1e-4


def test_the_earliest_of_two_crossings_in_one_step_is_taken():
    """Two force steps 5e-4 apart (within one grid step): the period map must not depend on
    the order of the elements, and must equal that of one element with both steps."""

    def step_at(z0, size):
        coef = np.array([[(0.0, 0.0, 0.0)], [(0.0, 0.0, size)]])
        return PiecewiseLinearLaw((z0,), (), coef)

    both = PiecewiseLinearLaw((0.3, 0.3005), (), np.array([[(0.0, 0.0, 0.0)], [(0.0, 0.0, 0.2)], [(0.0, 0.0, 0.5)]]))

    def run(laws):
        els = tuple(PiecewiseLinearElement(np.array([1.0]), law, name=f"e{i}") for i, law in enumerate(laws))
        system = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]], elements=els,
                                  excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))  # fmt: skip
        return PiecewiseLinearFlow(system, 1.0, steps=64).period(np.array([0.0, 1.0]))

    a, b = step_at(0.3, 0.2), step_at(0.3005, 0.3)
    ref = run((both,))
    for laws in ((a, b), (b, a)):
        res = run(laws)
        np.testing.assert_allclose(res.state, ref.state, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(res.monodromy, ref.monodromy, rtol=1e-8, atol=1e-10)


def test_recorded_accelerations_are_the_equation_of_motion():
    system = _mixed_system()
    flow, y = _impacting_state(system, 1.3)
    res = flow.period(y, record=True)
    t = np.arange(res.samples.shape[0]) * flow.h
    qdd = as_piecewise_linear(system).acceleration(t, res.samples[:, :2].T, res.samples[:, 2:].T, 1.3)
    np.testing.assert_allclose(res.accelerations, qdd.T, rtol=1e-9, atol=1e-9 * np.abs(qdd).max())


def _hardening():
    return MechanicalSystem(
        mass=[[1.0]], damping=[[0.05]], stiffness=[[1.0]], elements=(Backlash([1.0], 4.0, 0.5),),
        excitation=HarmonicExcitation([0.0], [[0.6]], [[0.0]]),
    )  # fmt: skip


def test_continuation_traces_both_folds_of_a_hardening_resonance():
    system = _hardening()
    flow, y = _impacting_state(system, 0.8, periods=200)
    br = continue_exact(lambda w: PiecewiseLinearFlow(system, w, steps=256), y, 0.8, 2.6,
                        step=0.02, max_step=0.05, parameter_scale=1.0, min_step=1e-5)  # fmt: skip
    assert br.status == "complete", br.message
    assert len(br.folds) == 2
    upper, lower = max(br.folds), min(br.folds)
    assert upper > lower + 0.3
    params = np.array([p.parameter for p in br.points])
    stable = np.array([p.stable for p in br.points])
    # between the folds the branch runs back, unstable; outside them it is stable
    back = np.nonzero(np.diff(params) < 0)[0] + 1
    assert back.size > 4 and not stable[back[1:-1]].any()
    # every point is an orbit: three responses coexist between the folds
    mid = 0.5 * (upper + lower)
    amps = []
    for i in np.nonzero(np.diff(np.sign(params - mid)))[0]:
        res = PiecewiseLinearFlow(system, br.points[i].parameter, steps=256).period(br.points[i].state, record=True)
        amps.append(np.ptp(res.samples[:, 0]))
    assert len(amps) == 3 and max(amps) > 2 * min(amps)


def test_an_orbit_far_from_the_predictor_with_a_state_held_is_refused(monkeypatch):
    """With a state held the parameter is free, and Newton can land on a far part of the same
    branch (as on A-coast, from 1869 to 2380 r/min in one step): such a correction is refused
    and the step halved, so the stretch between is traced. Here the first held-state correction
    is replaced by the orbit at the range's end."""
    from hbtool.solvers.piecewise import shooting

    system = _hardening()
    _, y = _impacting_state(system, 0.8, periods=200)
    flow_at = lambda w: PiecewiseLinearFlow(system, w, steps=256)  # noqa: E731
    far, _ = shoot(flow_at(2.6), y, 2.6)
    real = shooting._Corrector.correct
    calls = []

    def correct(self, pred, held):
        if held != self.m and not calls:
            calls.append(pred[-1])
            return far, "converged"
        return real(self, pred, held)

    monkeypatch.setattr(shooting._Corrector, "correct", correct)
    br = continue_exact(flow_at, y, 0.8, 2.6, step=0.02, max_step=0.05, parameter_scale=1.0, min_step=1e-5)
    assert calls and br.status == "complete" and len(br.folds) == 2, br.message
    params = np.array([p.parameter for p in br.points])
    assert np.max(np.abs(np.diff(params))) <= 0.05 + 1e-12  # no jump of 1.8 to the end


def test_bad_input_gives_clear_errors():
    system = _hardening()
    with pytest.raises(ModelError, match="omega"):
        PiecewiseLinearFlow(system, 0.0)
    with pytest.raises(ModelError, match="steps"):
        PiecewiseLinearFlow(system, 1.0, steps=4)
    flow = PiecewiseLinearFlow(system, 1.0, steps=64)
    with pytest.raises(PropagationError, match="finite"):
        flow.period(np.array([np.nan, 0.0]))
    with pytest.raises(PropagationError, match="2 finite numbers"):
        flow.period(np.zeros(3))
    # a contact far stiffer than the grid resolves: said when the orbit first reaches it
    stiff = MechanicalSystem(mass=[[1.0]], damping=[[0.0]], stiffness=[[1.0]],
                             elements=(Backlash([1.0], stiffness=1e12, gap=0.1),),
                             excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))  # fmt: skip
    with pytest.raises(ModelError, match="too few for the stiffest mode"):
        PiecewiseLinearFlow(stiff, 1.0, steps=64).period(np.zeros(2))
    # so stiff that the sub-step count overflows an integer: still said, not a non-finite state
    stiffer = MechanicalSystem(mass=[[1.0]], damping=[[0.0]], stiffness=[[1.0]],
                               elements=(Backlash([1.0], stiffness=1e300, gap=0.1),),
                               excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))  # fmt: skip
    with pytest.raises(ModelError, match="too few for the stiffest mode"):
        PiecewiseLinearFlow(stiffer, 1.0, steps=64).period(np.zeros(2))
    # more cell combinations than the compiled loop's 64-bit mode codes hold
    fine = PiecewiseLinearLaw(tuple(np.linspace(-1.0, 1.0, 2**16)), (), np.zeros((2**16 + 1, 1, 3)))
    many = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
                            elements=tuple(PiecewiseLinearElement(np.array([1.0]), fine) for _ in range(4)),
                            excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))  # fmt: skip
    with pytest.raises(ModelError, match="too many for the exact solver's mode codes"):
        PiecewiseLinearFlow(many, 1.0)
    with pytest.raises(ModelError, match="two different"):
        continue_exact(lambda w: PiecewiseLinearFlow(system, w), np.zeros(2), 1.0, 1.0)
    # a start far from any orbit: a status, not an exception
    point, msg = shoot(PiecewiseLinearFlow(system, 1.0, steps=64), np.array([1e3, 0.0]), max_iterations=2)
    assert point is None and "no convergence" in msg


def test_a_sliding_mode_is_reported_as_chattering_and_the_time_budget_is_kept():
    """A relay force pushing the mass onto its border from both sides: near the border the
    crossings come faster than the grid (more than MAX_CROSSINGS_PER_STEP in one step), which
    the compiled loop reports instead of looping; away from it the same flow propagates. A
    deadline already passed stops a period, and shooting says so."""
    import time

    coef = np.array([[(0.0, 0.0, -1.0)], [(0.0, 0.0, 1.0)]])
    relay = PiecewiseLinearElement(np.array([1.0]), PiecewiseLinearLaw((0.0,), (), coef), name="relay")
    system = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[0.0]], elements=(relay,),
                              excitation=HarmonicExcitation([0.0], [[0.1]], [[0.0]]))  # fmt: skip
    flow = PiecewiseLinearFlow(system, 1.0, steps=64)
    assert flow.period(np.array([1e-3, 0.0])).crossings > 20
    with pytest.raises(PropagationError, match="chattering"):
        flow.period(np.array([1e-7, 0.0]))
    with pytest.raises(PropagationError, match="time budget"):
        flow.period(np.array([1e-3, 0.0]), deadline=time.perf_counter() - 1.0)
    point, msg = shoot(flow, np.array([1e-3, 0.0]), deadline=time.perf_counter() - 1.0)
    assert point is None and "time budget" in msg


def test_flows_sharing_a_mode_table_propagate_as_fresh_flows():
    system = _mixed_system()
    base, y = _impacting_state(system, 1.3)
    for omega in (1.25, 1.4):
        shared = base.at(omega).period(y, record=True)
        fresh = PiecewiseLinearFlow(system, omega, steps=512).period(y, record=True)
        np.testing.assert_allclose(shared.state, fresh.state, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(shared.monodromy, fresh.monodromy, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(shared.accelerations, fresh.accelerations, rtol=1e-12, atol=1e-14)
        assert shared.crossings == fresh.crossings >= 4


def test_a_flow_growing_its_tables_mid_period_or_reusing_a_released_flows_is_a_fresh_flow(monkeypatch):
    """The kernel's bookkeeping (hbtool.solvers.piecewise.kernel): tables too small for the
    modes a period meets are grown where the kernel says they are full, and a flow gone leaves
    its tables to the next flow of the same system, emptied; either way the period is the one
    of a flow that had ample room from the start, to the bit."""
    import gc

    import hbtool.solvers.piecewise.flow as flow_module

    system = _mixed_system()
    _, y = _impacting_state(system, 1.3)
    ample = PiecewiseLinearFlow(system, 1.3, steps=512).period(y, record=True)
    monkeypatch.setattr(flow_module, "INITIAL_SLOTS", 1)
    monkeypatch.setattr(flow_module, "INITIAL_POOL", 1)
    small = PiecewiseLinearFlow(system, 1.3, steps=512)
    grown = small.period(y, record=True)
    assert small._holder[0][1].shape[0] > 1 and grown.modes == ample.modes > 4
    monkeypatch.undo()
    later = small.at(1.4)  # shares the table
    del small
    gc.collect()
    assert later._table._spare  # the released tables
    reused = later.period(y, record=True)
    assert not later._table._spare
    fresh = PiecewiseLinearFlow(system, 1.4, steps=512).period(y, record=True)
    for a, b in ((grown, ample), (reused, fresh)):
        np.testing.assert_allclose(a.state, b.state, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(a.monodromy, b.monodromy, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(a.samples, b.samples, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(a.accelerations, b.accelerations, rtol=1e-12, atol=1e-14)
        assert a.crossings == b.crossings


def test_each_modes_propagator_is_the_matrix_exponential_and_a_flow_pickles():
    """The kernel's per-mode build (Taylor terms to the mode's own order, sub-step powers)
    against scipy's expm of the generator times the step, for every mode a period meets; the
    mode codes round-trip; a flow pickles as its description and propagates the same."""
    import pickle

    from scipy.linalg import expm

    system = _mixed_system()
    _, y = _impacting_state(system, 1.3)
    flow = PiecewiseLinearFlow(system, 1.3, steps=512)
    res = flow.period(y, record=True)
    tables, table = flow._holder[0], flow._table
    used = int(tables[13][0])
    assert used == res.modes > 4
    orders = set()
    for mode in range(len(table.modes)):
        i = tables[0][mode]
        if i < 0:
            continue
        a, step = tables[1][i], tables[9][i, 0]
        np.testing.assert_allclose(step, expm(a * flow.h), rtol=0, atol=1e-14 * np.abs(step).max())
        orders.add(int(tables[12][i]))
        assert table.decode(table.code(table.modes[mode])) == table.modes[mode]
    assert max(orders) <= 20 and len(orders) > 1  # the order follows each mode's |lambda| h
    again = pickle.loads(pickle.dumps(flow)).period(y, record=True)
    np.testing.assert_allclose(again.state, res.state, rtol=1e-13, atol=1e-15)
    assert again.crossings == res.crossings


def test_several_periods_are_the_period_map_composed():
    system = _mixed_system()
    flow, y = _impacting_state(system, 1.3)
    first = flow.period(y, record=True)
    second = flow.period(first.state, record=True)
    both = flow.periods(y, 2, record=True)
    np.testing.assert_array_equal(both.state, second.state)
    np.testing.assert_allclose(both.monodromy, second.monodromy @ first.monodromy, rtol=1e-13)
    assert both.samples.shape == (2 * flow.steps + 1, 4) and both.crossings == first.crossings + second.crossings
    np.testing.assert_array_equal(both.samples[flow.steps], first.state)
    np.testing.assert_array_equal(both.accelerations[flow.steps :], second.accelerations)


def test_the_natural_predictor_extrapolates_a_parabola_and_falls_back_to_the_secant():
    from hbtool.solvers.piecewise.shooting import _natural_predictor

    def u(p):
        return np.array([1.0 + 2.0 * p - 0.5 * p**2, -(p**2), p])

    pts = [u(0.0), u(0.1), u(0.3)]
    d = (pts[2] - pts[1]) / np.linalg.norm(pts[2] - pts[1])
    np.testing.assert_allclose(_natural_predictor(pts, d, 0.6), u(0.6), rtol=1e-12)
    # a fold between the points (parameters not monotone): the secant through the last two
    folded = [u(0.2), u(0.1), u(0.3)]
    lin = pts[2] + d * ((0.6 - 0.3) / d[-1])
    np.testing.assert_allclose(_natural_predictor(folded, d, 0.6), lin, rtol=1e-12)


@pytest.fixture(scope="module")
def bcoast_doubled():
    """B-coast at 3000 r/min: the T-orbit (from rest) and the period-2 orbit next to it."""
    from hbtool.analysis.sweep.exact import from_rest
    from hbtool.analysis.sweep.laws import sweep_system
    from hbtool.analysis.sweep.options import SweepOptions
    from hbtool.driveline.piecewise import FINE_SWITCH_OFFSETS
    from hbtool.eom.driveline import driveline_model

    model = driveline_model(load_vehicle().case("B", "coast").at_rpm(3000.0))
    system = sweep_system(model, SweepOptions())
    flow = PiecewiseLinearFlow(system, model.firing_omega, laws=driveline_laws(system, FINE_SWITCH_OFFSETS))
    t_orbit = from_rest(flow)
    p2, msg = doubled_orbit(flow, t_orbit)
    return system, flow, t_orbit, p2, msg


def test_doubled_orbit_is_the_tight_time_domains_period_2_orbit(bcoast_doubled):
    """Against the tight time domain on the paper's laws (validation/exact_period2.py's cached run)."""
    import json
    from pathlib import Path

    from hbtool.driveline.metrics import mesh_metrics

    system, flow, t_orbit, p2, msg = bcoast_doubled
    assert t_orbit.multipliers[0].real < -1.0  # past the period doubling: the T-orbit is unstable
    assert p2 is not None, msg
    assert p2.period_multiple == 2 and p2.stable and p2.closure < 1e-10
    one = flow.period(p2.state).state
    assert np.max(np.abs(one - p2.state) / flow.state_scale) > 1e-3  # not the T-orbit
    cached = sorted(
        (Path(__file__).resolve().parents[1] / "validation/results/cache").glob("td_tight_B-coast_3000.00_*.json")
    )
    assert cached, "no cached tight time-domain run"
    td = json.loads(cached[-1].read_text())
    assert td["period_multiple"] == 2 and td["provenance"]["options"]["rtol"] == 1e-10
    n = system.n_dof
    met = mesh_metrics(system, p2.orbit.samples[:-1, :n].T, p2.orbit.accelerations[:-1].T)
    for mesh in ("engaged", "unloaded"):
        ref = td["metrics"][mesh]
        assert met[mesh]["impact"] == ref["impact"]
        assert abs(met[mesh]["pp_disp"] / ref["pp_disp"] - 1) < 5e-3
        assert abs(met[mesh]["pp_accel"] / ref["pp_accel"] - 1) < 0.05  # the nm-sensitive impact
    # the unloaded pair's drive flank separates by nanometres: the orbit has them right
    assert abs(met["unloaded"]["min_disp"] - ref["min_disp"]) < 1e-9


def test_doubled_orbit_and_period_multiple_bad_input(bcoast_doubled):
    system, flow, t_orbit, p2, _ = bcoast_doubled
    point, msg = doubled_orbit(flow, p2)  # only T-orbits are doubled
    assert point is None and "period multiple 2" in msg
    from hbtool.solvers.piecewise import ShootingPoint

    stable = ShootingPoint(3000.0, t_orbit.state, 0.5 * np.eye(t_orbit.state.size), 0.0, 0, t_orbit.orbit)
    point, msg = doubled_orbit(flow, stable)  # no multiplier below -1
    assert point is None and "not past a period doubling" in msg
    for bad in (0, 1.5, True):
        with pytest.raises(ModelError, match="period_multiple"):
            shoot(flow, t_orbit.state, period_multiple=bad)
        with pytest.raises(ModelError, match="period_multiple"):
            continue_exact(flow.at, t_orbit.state, 1.0, 2.0, period_multiple=bad)


# -- the driveline sweep ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def bwot_edge():
    """B-WOT 1150-1250 r/min: the unloaded pair starts to rattle near 1196 r/min."""
    from hbtool.analysis.sweep.exact import exact_sweep

    case = load_vehicle().case("B", "wot")
    return {step: exact_sweep(case, 1150.0, 1250.0, max_step=step) for step in (50.0, 2.0)}


def test_sweep_band_edge_does_not_depend_on_the_step(bwot_edge):
    edges = {}
    for step, ds in bwot_edge.items():
        assert ds.attrs["status"] == "complete"
        kinds = list(ds["special_kind"].values)
        assert kinds.count("graze:unloaded_mesh:leaves-upper") == 1, kinds
        i = kinds.index("graze:unloaded_mesh:leaves-upper")
        edges[step] = float(ds["special_value"].values[i])
        assert ds["special_hi"].values[i] - ds["special_lo"].values[i] <= 1e-2
        # the located edge separates the points' impact types
        rpm, imp = ds["rpm"].values, ds["impact"].sel(mesh="unloaded").values
        assert np.all(imp[rpm < edges[step] - 1e-3] == 0) and np.all(imp[rpm > edges[step] + 1e-3] == 1)
    assert bwot_edge[2.0].sizes["point"] > 3 * bwot_edge[50.0].sizes["point"]
    assert abs(edges[50.0] - edges[2.0]) < 0.05


def test_sweep_dataset_has_units_status_and_provenance(bwot_edge, tmp_path):
    import xarray as xr

    ds = bwot_edge[50.0]
    for name, var in ds.data_vars.items():
        assert "units" in var.attrs and "long_name" in var.attrs, name
    assert ds.attrs["solver"] == "exact piecewise-linear shooting"
    assert "provenance_commit" in ds.attrs and ds.attrs["friction_rate"] == 1.0
    assert np.all(ds["closure"].values < 1e-10)
    path = tmp_path / "exact.nc"
    ds.to_netcdf(path)
    back = xr.open_dataset(path)
    np.testing.assert_array_equal(back["impact"].values, ds["impact"].values)


def test_sweep_orbit_agrees_with_the_time_domain_from_rest():
    """B-WOT 1300 r/min (single-sided rattle) against the validator's run from rest on the
    paper's laws, cached by validation/attractor_checks.py (metrics of its steady window)."""
    import json
    from pathlib import Path

    from hbtool.analysis.sweep.exact import exact_sweep

    cached = sorted(
        (Path(__file__).resolve().parents[1] / "validation/results/cache").glob("td_attractor_B-wot_1300.00_*.json")
    )
    td = [json.loads(p.read_text()) for p in cached]
    td = [d for d in td if d["provenance"]["options"].get("max_periods") == 2400 and d["periodic"]]
    assert td, "no cached time-domain run from rest"
    ds = exact_sweep(load_vehicle().case("B", "wot"), 1300.0, 1301.0)
    for j, mesh in enumerate(("engaged", "unloaded")):
        met = td[-1]["metrics"][mesh]
        assert int(ds["impact"].values[0, j]) == {"none": 0, "single-sided": 1, "double-sided": 2}[met["impact"]]
        assert abs(ds["pp_disp"].values[0, j] / met["pp_disp"] - 1) < 5e-3
        assert abs(ds["pp_accel"].values[0, j] / met["pp_accel"] - 1) < 1e-2


def test_cli_exact_sweep(run_cli, tmp_path):
    import json

    import xarray as xr

    nc = tmp_path / "exact.nc"
    code, out, err = run_cli("sweep", "--solver", "exact", "--clutch", "B", "--condition", "wot", "--rpm", "1150:1250",
                             "--json", "--out", str(nc), "--no-progress")  # fmt: skip
    assert code == 0, err
    summary = json.loads(out)
    assert summary["solver"] == "exact piecewise-linear shooting" and summary["status"] == "complete"
    band = summary["rattle"]["unloaded"][0]
    assert band["impact"] == "single-sided" and band["rpm_from_located"] and 1190 < band["rpm_from"] < 1200
    assert xr.open_dataset(nc).attrs["clutch"] == "B"
    code, _, err = run_cli("sweep", "--solver", "exact", "--rpm", "1150:1250", "--stretches", "2")
    assert code == 3 and "not of --solver exact" in err
    code, _, err = run_cli("sweep", "--rpm", "1150:1250", "--steps", "512")
    assert code == 3 and "--steps" in err
    code, _, err = run_cli("sweep", "--rpm", "1150:1250", "--knots", "fine")
    assert code == 3 and "--knots" in err
    fine = tmp_path / "fine.nc"
    code, out, err = run_cli("sweep", "--solver", "exact", "--clutch", "B", "--condition", "wot", "--rpm", "1190:1200",
                             "--knots", "fine", "--no-events", "--out", str(fine), "--no-progress")  # fmt: skip
    assert code == 0, err
    ds = xr.open_dataset(fine)
    assert "89 knots within 5.5/s_C" in ds.attrs["laws"]
    assert len(json.loads(ds.attrs["provenance_options"])["switch_offsets"]) == 89


def test_cli_exact_sweep_traces_the_period_doubled_branch(run_cli, tmp_path):
    """B-coast 2900-3900 r/min: the T-branch doubles near 2932.6 and 3815 r/min; the period-2
    branch from the first rejoins it at the second (traced once), and it is the attractor at
    3000 r/min, as the time domain from rest says (cached run)."""
    import json
    from pathlib import Path

    import xarray as xr

    from hbtool.analysis.sweep.attractors import attractors_at

    nc, png = tmp_path / "pd.nc", tmp_path / "pd.png"
    args = ["--clutch", "B", "--condition", "coast", "--rpm", "2900:3900", "--period-doubling", "--json"]
    code, out, err = run_cli("sweep", "--solver", "exact", *args, "--out", str(nc), "--plot", str(png), "--no-progress")
    assert code == 0, err
    summary = json.loads(out)
    pd, far = [b for b in summary["bifurcations"] if b["type"] == "period-doubling"]
    branch, second = summary["period_doubled"]
    assert branch["points"] > 10 and abs(branch["from_rpm"] - pd["rpm"]) < 1e-9
    assert branch["stable"] and branch["stable"][0]["rpm_to"] > 3050
    # it merges back into the T-branch at the second doubling, which is not traced again
    assert branch["rejoin_rpm"] == far["rpm"]
    assert second["status"] == "not traced" and "covered by doubled branch 1" in second["message"]
    ds = xr.open_dataset(nc)
    assert ds.sizes["pd_point"] == branch["points"] and set(ds["pd_period_multiple"].values) == {2}
    assert abs(float(ds["pd_rpm"].min()) - pd["rpm"]) < 1.0  # traced inward to the doubling
    assert np.all(np.diff(ds["pd_rpm"].values) > 0)  # one half of the doubling's parabola only
    assert attractors_at(ds, 3400.0)[1] == "none stable"  # the time domain is not periodic there
    assert png.stat().st_size > 0
    responses, verdict = attractors_at(ds, 3000.0)
    assert verdict == "stable" and [r["period_multiple"] for r in responses] == [2]
    cached = sorted(
        (Path(__file__).resolve().parents[1] / "validation/results/cache").glob("td_attractor_B-coast_3000.00_*.json")
    )
    td = [json.loads(p.read_text()) for p in cached]
    td = [d for d in td if d["provenance"]["options"].get("max_periods") == 2400]
    assert td and td[-1]["period_multiple"] == 2
    assert responses[0]["impact"] == td[-1]["impact"]
    i = int(np.argmin(np.abs(ds["pd_rpm"].values - 3000.0)))
    assert abs(ds["pd_rpm"].values[i] - 3000.0) < 10.0
    ref = td[-1]["metrics"]["engaged"]["pp_disp"]
    assert abs(ds["pd_pp_disp"].values[i, 0] / ref - 1) < 0.01


def test_sweep_bad_input():
    from hbtool.analysis.sweep.exact import exact_sweep

    case = load_vehicle().case("B", "wot")
    with pytest.raises(ModelError, match="engine speed"):
        exact_sweep(case, 0.0, 2000.0)
    with pytest.raises(ModelError, match="empty"):
        exact_sweep(case, 2000.0, 2000.0)
    with pytest.raises(ModelError, match="friction_rate"):
        exact_sweep(case, 1000.0, 2000.0, friction_rate=-1.0)
