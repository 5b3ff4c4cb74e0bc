"""Hill's method and the sampled monodromy against analytic exponents and against monodromy
multipliers on the same orbit."""

import math

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve

from hbtool.eom.elements import CubicSpring, TanhFriction, UnilateralSpring
from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
from hbtool.solvers.hb.basis import HarmonicBasis
from hbtool.solvers.hb.floquet import floquet_of, orbit_derivatives
from hbtool.solvers.hb.residual import HBProblem
from hbtool.solvers.hb.solve import solve_periodic
from hbtool.solvers.stability import (
    hill_floquet,
    interval_propagators,
    monodromy_multipliers,
    ordered_product,
    sampled_monodromy,
)


def duffing(force=0.18):
    return MechanicalSystem(
        [[1.0]], [[0.05]], [[1.0]], (CubicSpring([1.0], 0.1),), HarmonicExcitation([0.0], [[force]], [[0.0]])
    )


def test_linear_oscillator_exponents_are_analytic():
    zeta, wn = 0.05, 2.0
    sysm = MechanicalSystem([[1.0]], [[2 * zeta * wn]], [[wn**2]], (), HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    basis = HarmonicBasis(8, 32)
    omega = 0.7
    res = hill_floquet(sysm, basis, omega, np.zeros((0, 32)), np.zeros((0, 32)))
    wd = wn * math.sqrt(1 - zeta**2)
    expected_mu = np.exp((-zeta * wn + 1j * wd) * 2 * math.pi / omega)
    np.testing.assert_allclose(sorted(res.exponents.real), [-zeta * wn] * 2, rtol=1e-9)
    np.testing.assert_allclose(np.abs(res.multipliers), abs(expected_mu), rtol=1e-9)
    # the folded imaginary part is wd modulo omega
    folded = (wd + omega / 2) % omega - omega / 2
    np.testing.assert_allclose(sorted(np.abs(res.exponents.imag)), [abs(folded)] * 2, rtol=1e-9)
    assert res.stable and res.selection_index < 0.2


def _flow(sysm, omega, y0, periods=1):
    def rhs(t, y):
        return [y[1], float(sysm.acceleration(t, y[:1], y[1:], omega)[0])]

    return solve_ivp(
        rhs, (0, 2 * math.pi / omega * periods), y0, method="DOP853", rtol=1e-12, atol=1e-13, dense_output=True
    )


def periodic_orbit(sysm, omega, guess):
    """Shooting: y0 with flow(T, y0) = y0 (an independent route to stable and unstable orbits)."""
    y0 = fsolve(lambda y: _flow(sysm, omega, y).y[:, -1] - y, guess, xtol=1e-12)
    return y0, _flow(sysm, omega, y0)


def hill_on_orbit(sysm, omega, sol, h=12, n=64):
    basis = HarmonicBasis(h, n)
    t = basis.times(omega)
    q = sol.sol(t)[0]
    _, kz, cz = sysm.element_forces(q[None, :], np.zeros((1, n)))
    return hill_floquet(sysm, basis, omega, kz, cz)


# initial guesses at omega = 1.2 from the single-harmonic balance of the three coexisting orbits
# (q(0), q'(0)) = (a, omega b): upper, middle (unstable) and lower branch
BRANCHES_1_2 = ([1.363, 2.552], [-1.483, 2.072], [-0.413, 0.070])


@pytest.mark.parametrize(
    "omega, guess",
    [(0.8, [0.5, 0.0]), (1.4, [-0.3, 0.0]), (1.2, BRANCHES_1_2[0]), (1.2, BRANCHES_1_2[1]), (1.2, BRANCHES_1_2[2])],
)
def test_hill_agrees_with_monodromy_on_duffing_orbits(omega, guess):
    sysm = duffing()
    y0, sol = periodic_orbit(sysm, omega, guess)
    assert np.max(np.abs(sol.y[:, -1] - y0)) < 1e-9
    hill = hill_on_orbit(sysm, omega, sol)
    mono = monodromy_multipliers(sysm, omega, y0[:1], y0[1:], rtol=1e-11)
    assert mono.success
    # leading multipliers agree to 1e-3 (moduli, and the pair itself)
    assert hill.max_multiplier == pytest.approx(mono.max_multiplier, abs=1e-3)
    # each multiplier of one method has a partner within 1e-3 in the other
    dist = np.abs(hill.multipliers[:, None] - mono.multipliers[None, :])
    assert dist.min(axis=1).max() < 1e-3 and dist.min(axis=0).max() < 1e-3
    assert hill.stable == mono.stable


def test_the_middle_duffing_branch_at_1_2_is_unstable():
    sysm = duffing()
    amplitudes = []
    verdicts = []
    for guess in BRANCHES_1_2:
        y0, sol = periodic_orbit(sysm, 1.2, guess)
        t = np.linspace(0, 2 * math.pi / 1.2, 400)
        amplitudes.append(np.ptp(sol.sol(t)[0]) / 2)
        verdicts.append(hill_on_orbit(sysm, 1.2, sol).stable)
    order = np.argsort(amplitudes)
    assert len(set(np.round(amplitudes, 4))) == 3, amplitudes  # three distinct coexisting orbits
    assert [verdicts[i] for i in order] == [True, False, True]


def test_monodromy_failure_is_reported_not_raised():
    sysm = duffing()
    res = monodromy_multipliers(sysm, 1.0, [1e200], [0.0])
    assert not res.success and "failed" in res.message and not res.stable


def _hb_orbit(sysm, omega, harmonics=128, samples=4096):
    """HB orbit, its problem, and the state at t = 0 (for the monodromy integration)."""
    sol = solve_periodic(sysm, omega, harmonics=harmonics, samples=samples)
    assert sol.success, sol.message
    basis = HarmonicBasis(harmonics, 2 * harmonics + 1)
    q0 = basis.synthesize(sol.coefficients)[:, 0]
    v0 = basis.synthesize(basis.derivative(sol.coefficients, omega))[:, 0]
    return HBProblem(sysm, harmonics=harmonics, samples=samples), sol.coefficients, q0, v0


def _partners(a, b):
    """Largest distance from a multiplier of one set to its nearest one in the other."""
    dist = np.abs(np.asarray(a)[:, None] - np.asarray(b)[None, :])
    return max(dist.min(axis=1).max(), dist.min(axis=0).max())


def test_sampled_monodromy_matches_the_monodromy_matrix_on_a_smooth_orbit():
    sysm, omega = duffing(), 1.4
    problem, coef, q0, v0 = _hb_orbit(sysm, omega, harmonics=16, samples=256)
    sampled = floquet_of(problem, coef, omega, method="sampled-monodromy")
    mono = monodromy_multipliers(sysm, omega, q0, v0, rtol=1e-11, method="DOP853")
    assert sampled.method == "sampled-monodromy" and sampled.success
    assert _partners(sampled.multipliers, mono.multipliers) < 1e-5


def test_sampled_monodromy_matches_the_monodromy_matrix_on_an_impacting_orbit():
    # a stop of 20x the spring's stiffness at 0.3, touched for 14 % of the period: the contact
    # instants fall between samples, and the secant slopes place them within the interval
    sysm = MechanicalSystem(
        [[1.0]], [[0.05]], [[1.0]], (UnilateralSpring([1.0], 20.0, 0.3),), HarmonicExcitation([0.0], [[0.5]], [[0.0]])
    )
    problem, coef, q0, v0 = _hb_orbit(sysm, 1.3)
    sampled = floquet_of(problem, coef, 1.3, method="sampled-monodromy")
    mono = monodromy_multipliers(sysm, 1.3, q0, v0, rtol=1e-11, method="DOP853")
    assert np.max(problem.basis.synthesize(coef)[0]) > 0.3  # it impacts
    assert _partners(sampled.multipliers, mono.multipliers) < 1e-4
    assert sampled.stable == mono.stable
    # the full Hill method on all 128 harmonics of the orbit: the same verdict, but its
    # multipliers 2.7e-3 from the monodromy matrix's (the slopes at the samples miss where the
    # contact closes between them): the sampled monodromy is the closer of the two here
    hill = floquet_of(problem, coef, 1.3, method="hill")
    assert hill.stable == mono.stable
    assert _partners(sampled.multipliers, mono.multipliers) < 0.1 * _partners(hill.multipliers, mono.multipliers) < 3e-4


def test_sampled_monodromy_sees_a_friction_switch_narrower_than_a_sample():
    # f = 0.05 tanh(v / 1e-4): the switch takes ~2e-4 s of the 7.9 s period, a sample interval
    # 1.9e-3 s; the slopes at the samples miss it (and so does Hill's method on them)
    sysm = MechanicalSystem(
        [[1.0]], [[0.05]], [[1.0]], (TanhFriction([1.0], 0.05, 1e-4),), HarmonicExcitation([0.0], [[0.5]], [[0.0]])
    )
    problem, coef, q0, v0 = _hb_orbit(sysm, 0.8)
    sampled = floquet_of(problem, coef, 0.8, method="sampled-monodromy")
    mono = monodromy_multipliers(sysm, 0.8, q0, v0, rtol=1e-10, method="Radau")
    assert mono.success
    assert _partners(sampled.multipliers, mono.multipliers) < 1e-3
    kz, cz = orbit_derivatives(problem, coef, 0.8, problem.basis)
    at_samples = sampled_monodromy(sysm, 0.8, 0.5 * (kz + np.roll(kz, -1, 1)), 0.5 * (cz + np.roll(cz, -1, 1)))
    assert _partners(at_samples.multipliers, mono.multipliers) > 0.05


def test_the_propagator_product_is_the_matrix_exponential_of_a_constant_system():
    a = np.array([[0.0, 1.0], [-400.0, -2.0]])
    prop = ordered_product(interval_propagators(np.repeat(a[None], 64, axis=0), 1.0 / 64))
    np.testing.assert_allclose(prop, scipy.linalg.expm(a), rtol=1e-10, atol=1e-12)


def _stop_oscillator():
    return MechanicalSystem(
        [[1.0]], [[0.05]], [[1.0]], (UnilateralSpring([1.0], 20.0, 0.3),), HarmonicExcitation([0.0], [[0.5]], [[0.0]])
    )


@pytest.mark.parametrize("case", ["duffing", "impacting"])
def test_flow_floquet_matches_the_variational_monodromy(case):
    """The finite differences of the time-domain flow against the monodromy matrix of the
    variational equations on the same HB orbit: the smooth Duffing orbit and the orbit that
    touches a stop 20x stiffer than its spring (no saltation terms: the force is continuous)."""
    from hbtool.solvers.flow_floquet import flow_floquet

    sysm, omega, h = (duffing(), 1.4, 16) if case == "duffing" else (_stop_oscillator(), 1.3, 128)
    _, _, q0, v0 = _hb_orbit(sysm, omega, harmonics=h, samples=max(256, 32 * h))
    mono = monodromy_multipliers(sysm, omega, q0, v0, rtol=1e-11, method="DOP853")
    fd = flow_floquet(sysm, omega, q0, v0)
    assert fd.status == "converged" and fd.integrations == 5 and fd.closure < 1e-3
    assert _partners(fd.multipliers, mono.multipliers) < 1e-5
    assert fd.stable == mono.stable and fd.max_multiplier == pytest.approx(np.max(np.abs(mono.multipliers)), abs=1e-5)


def test_flow_floquet_refines_a_start_off_the_orbit_by_shooting():
    """Started 1 % off the Duffing orbit, the unrefined multipliers are those of the wrong state;
    a few chord-Newton steps bring the start onto the flow's orbit (closure at the integration
    error) and the multipliers back to the orbit's."""
    from hbtool.solvers.flow_floquet import flow_floquet

    sysm, omega = duffing(), 1.4
    _, _, q0, v0 = _hb_orbit(sysm, omega, harmonics=16, samples=256)
    exact = flow_floquet(sysm, omega, q0, v0)
    off = (1.01 * q0, 1.01 * v0)
    rough = flow_floquet(sysm, omega, *off)
    refined = flow_floquet(sysm, omega, *off, refine=5)
    assert rough.closure > 1e-3 and refined.closure < 1e-8 and "refined by shooting" in refined.message
    assert _partners(refined.multipliers, exact.multipliers) < 1e-6 < _partners(rough.multipliers, exact.multipliers)
    # from far off the orbit the chord steps do not converge: said so, the start's quotients kept
    far = flow_floquet(sysm, omega, [8.0], [-8.0], refine=2)
    assert far.status == "converged" and "shooting did not reduce the closure" in far.message
    assert far.closure > 1.0 and "refined by shooting" not in far.message
    start = flow_floquet(sysm, omega, [8.0], [-8.0])
    assert far.closure == start.closure and np.array_equal(far.multipliers, start.multipliers)


def test_flow_floquet_reports_failure_and_rejects_bad_input():
    from hbtool.exceptions import ModelError
    from hbtool.solvers.flow_floquet import flow_floquet

    sysm = duffing()
    res = flow_floquet(sysm, 1.0, [1e200], [0.0])
    assert res.status == "failed" and not res.stable and math.isnan(res.max_multiplier)
    for kw in ({"omega": 0.0}, {"omega": math.nan}, {"omega": "1"}, {"eps": 0.5}, {"rtol": 5.0},
               {"method": "euler"}, {"refine": -1}):  # fmt: skip
        args = {"omega": 1.0, **kw}
        with pytest.raises(ModelError):
            flow_floquet(sysm, args.pop("omega"), [0.0], [0.0], **args)
    assert flow_floquet(sysm, np.float32(1.0), [0.0], [0.5]).status == "converged"
    with pytest.raises(ModelError, match="finite"):
        flow_floquet(sysm, 1.0, [0.0, 1.0], [0.0])
