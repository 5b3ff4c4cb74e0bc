"""Branch switching at a period doubling (hbtool.solvers.hb.switching): the period-2 branch of a
Duffing oscillator with a static load, started from the located bifurcation by HB alone, against
the time domain and the monodromy matrix over two periods."""

from __future__ import annotations

import numpy as np
import pytest

from hbtool.eom.elements import CubicSpring
from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
from hbtool.solvers.hb.basis import HarmonicBasis
from hbtool.solvers.hb.continuation import FrequencyParameter, continue_periodic
from hbtool.solvers.hb.residual import HBProblem
from hbtool.solvers.hb.solve import solve_periodic
from hbtool.solvers.hb.switching import (
    continue_period_doubled,
    critical_mode,
    doubled_parameter,
    embed_doubled,
    odd_fraction,
    odd_harmonics,
    switch_period_doubling,
)
from hbtool.solvers.stability import monodromy_multipliers
from hbtool.solvers.timedomain import simulate_steady_state

H = 15

#: q'' + 0.05 q' + q + q^3 = 0.5 + 2 cos(omega t): the static load breaks the symmetry of the
#: cubic spring, and the T-periodic orbit doubles its period between omega = 1.307 and 1.416
DUFFING = MechanicalSystem(
    mass=[[1.0]],
    damping=[[0.05]],
    stiffness=[[1.0]],
    elements=(CubicSpring([1.0], 1.0),),
    excitation=HarmonicExcitation([0.5], [[2.0]], [[0.0]]),
)


@pytest.fixture(scope="module")
def t_branch():
    par = FrequencyParameter(HBProblem(DUFFING, harmonics=H))
    x0 = par.problem.reduce(solve_periodic(DUFFING, 1.2, harmonics=H).coefficients)
    br = continue_periodic(par, x0, 1.2, 1.5, stability_method="sampled-monodromy")
    pd = [p for p in br.special_points if p.kind == "period-doubling"]
    return par, br, pd


@pytest.fixture(scope="module")
def doubled(t_branch):
    par, _, pd = t_branch
    # 1024 sample intervals of the sampled monodromy over the two periods (the problem's own 2N
    # are 122 here: 1.2 % off the monodromy matrix's largest multiplier)
    return continue_period_doubled(
        par, pd[0].x, pd[0].lam, (1.2, 1.5), stability_method="sampled-monodromy", stability_samples=1024
    )


def test_the_embedded_orbit_solves_the_doubled_problem_and_the_mode_is_odd(t_branch):
    par, br, pd = t_branch
    par2 = doubled_parameter(par)
    assert par2.problem.subharmonic == 2 and par2.problem.harmonics == 2 * H
    i = 0  # 1.2: far from both doublings
    x2 = par2.problem.reduce(embed_doubled(br.coefficients[i]))
    r2, _, _ = par2.residual(x2, br.lam[i])
    r1, _, _ = par.residual(par.problem.reduce(br.coefficients[i]), br.lam[i])
    # the same orbit: the doubled residual is the original's, at the even harmonics, and zero at the odd ones
    assert np.max(np.abs(r2)) == pytest.approx(np.max(np.abs(r1)), rel=1e-6, abs=1e-12)
    odd = odd_harmonics(par2.problem)
    assert np.max(np.abs(r2[odd])) < 1e-12
    # the critical mode: odd harmonics only, and a singular value that vanishes at the doubling
    x_pd = par2.problem.reduce(embed_doubled(par.problem.expand(pd[0].x, par.omega(pd[0].lam))))
    mode, sv_pd = critical_mode(par2, x_pd, pd[0].lam)
    assert np.all(mode[~odd] == 0) and np.linalg.norm(mode) == pytest.approx(1.0)
    _, sv_far = critical_mode(par2, x2, br.lam[i])
    # 2.3e-5 at the located doubling against 1.6e-2 at 1.2 (the doubling is located to ~1e-6)
    assert br.lam[i] < 1.25 and sv_pd < 1e-2 * sv_far


def test_period_doubling_branch_switching_rejoins_at_the_second_doubling(t_branch, doubled):
    _, _, pd = t_branch
    assert [round(float(p.lam), 3) for p in pd] == [1.307, 1.416]
    assert doubled.start.success and doubled.branch.subharmonic == 2
    assert doubled.start.odd_fraction > 1e-5
    br = doubled.branch
    assert str(doubled.status) == "stopped" and doubled.rejoin is not None
    assert abs(doubled.rejoin_lam - pd[1].lam) < 1e-3
    # a real period-2 branch in between: odd harmonics of the order of the orbit itself
    fr = [
        odd_fraction(doubled.start.parameter.problem, doubled.start.parameter.problem.reduce(c))
        for c in br.coefficients
    ]
    assert max(fr) > 0.5


def test_the_period_2_orbit_is_the_time_domain_s(doubled):
    """Where the T-orbit is unstable (1.307-1.416), the time domain from rest settles on a
    period-2 orbit: the stable HB orbit of the switched branch at that speed."""
    br = doubled.branch
    omega = 1.36
    stable = [i for i in range(br.lam.size - 1) if br.stable[i] and abs(br.lam[i] - omega) < 0.02]
    assert stable, "no stable period-2 point near 1.36"
    i = min(stable, key=lambda k: abs(br.lam[k] - omega))
    omega = float(br.lam[i])
    td = simulate_steady_state(DUFFING, omega, max_period_multiple=2, max_periods=1500, samples_per_period=256)
    assert td.periodic and td.period_multiple == 2
    hb = HarmonicBasis(2 * H, 512).synthesize(br.coefficients[i])[0]
    q = td.q[0, -512:]
    assert np.ptp(q) == pytest.approx(np.ptp(hb), rel=1e-3)
    assert np.max(q) == pytest.approx(np.max(hb), rel=1e-3)


def test_stability_on_the_period_2_branch_against_the_monodromy_over_2t(doubled):
    br = doubled.branch
    for i in (br.lam.size // 3, 2 * br.lam.size // 3):
        c = br.coefficients[i]
        b = HarmonicBasis(2 * H, 4 * H + 1)
        q0, v0 = b.synthesize(c)[:, 0], b.synthesize(b.derivative(c, br.omega[i] / 2))[:, 0]
        mono = monodromy_multipliers(DUFFING, br.omega[i], q0, v0, periods=2)
        assert br.floquet[i].max_multiplier == pytest.approx(mono.max_multiplier, abs=2e-3)
        assert bool(br.floquet[i].stable) == bool(mono.stable)


def test_switching_where_nothing_doubles_fails_clearly(t_branch):
    par, br, _ = t_branch
    i = 0  # the stable T-orbit at 1.2: no period-2 orbit next to it
    start = switch_period_doubling(par, par.problem.reduce(br.coefficients[i]), float(br.lam[i]))
    assert not start.success and str(start.status) == "failed"
    assert start.message.startswith("no orbit of the doubled period") and "not a period doubling" in start.message
    res = continue_period_doubled(par, par.problem.reduce(br.coefficients[i]), float(br.lam[i]), (1.2, 1.5))
    assert res.branch is None and str(res.status) == "failed"


#: The twin-well Duffing oscillator q'' + 0.15 q' - q + q^3 = 0.3 cos(omega t): as omega falls,
#: its in-well orbit doubles near 1.372 and doubles again near 1.335 (a cascade: the time domain
#: from rest, scanned in omega, shows period 2 over 1.336-1.373, period 4 over 1.330-1.335,
#: period 8 at 1.329 and no period below)
TWIN_WELL = MechanicalSystem(
    mass=[[1.0]],
    damping=[[0.15]],
    stiffness=[[-1.0]],
    elements=(CubicSpring([1.0], 1.0),),
    excitation=HarmonicExcitation([0.0], [[0.3]], [[0.0]]),
)


def test_a_cascade_switches_again_at_the_period_2_branchs_doubling_and_the_period_4_orbit_is_the_time_domains():
    """From the T-branch's doubling the period-2 branch, from its doubling the period-4 one;
    at 1.3315 the stable period-4 HB orbit is what the time domain from q = 1 settles on (period
    multiple 4, the same P-P and extremes, in the mirror well), and its largest multiplier is
    the monodromy matrix's over 4T."""
    from hbtool.solvers.continuation import ContinuationOptions
    from hbtool.solvers.hb.switching import continue_cascade

    h = 20
    start = np.zeros((1, 2 * h + 1))
    start[0, 0] = 1.0  # the right-hand well
    par = FrequencyParameter(HBProblem(TWIN_WELL, harmonics=h))
    x0 = par.problem.reduce(solve_periodic(TWIN_WELL, 1.45, harmonics=h, initial=start).coefficients)
    t = continue_periodic(par, x0, 1.45, 1.32, stability_method="sampled-monodromy")
    (pd,) = [p for p in t.special_points if p.kind == "period-doubling"]
    assert pd.lam == pytest.approx(1.3735, abs=2e-3)
    cascade = continue_cascade(
        par,
        pd.x,
        pd.lam,
        (1.32, 1.45),
        ContinuationOptions(ds=0.01, ds_max=0.02),
        stability_method="sampled-monodromy",
        stability_samples=2048,
    )
    assert [(c.parent, c.period_multiple) for c in cascade] == [(-1, 2), (0, 4)]
    assert cascade[1].from_lam == pytest.approx(1.3355, abs=2e-3)  # the time domain's 1.335-1.336
    br = cascade[1].doubled.branch
    assert br.subharmonic == 4 and br.harmonics == 4 * h
    i = int(np.argmin(np.abs(br.lam - 1.332)))
    omega = float(br.lam[i])
    assert 1.330 < omega < 1.334 and br.stable[i]
    td = simulate_steady_state(TWIN_WELL, omega, q0=[1.0], max_period_multiple=8, max_periods=3000)
    assert td.periodic and td.period_multiple == 4
    n = td.q.shape[1]
    hb = HarmonicBasis(4 * h, n).synthesize(br.coefficients[i])[0]
    q = td.q[0]
    assert np.ptp(q) == pytest.approx(np.ptp(hb), rel=1e-3)
    assert sorted(np.abs([q.max(), q.min()])) == pytest.approx(sorted(np.abs([hb.max(), hb.min()])), rel=1e-3)
    b = HarmonicBasis(4 * h, 8 * h + 1)
    c = br.coefficients[i]
    q0, v0 = b.synthesize(c)[:, 0], b.synthesize(b.derivative(c, br.omega[i] / 4))[:, 0]
    mono = monodromy_multipliers(TWIN_WELL, br.omega[i], q0, v0, periods=4)
    assert br.floquet[i].max_multiplier == pytest.approx(mono.max_multiplier, abs=2e-3) and mono.stable
