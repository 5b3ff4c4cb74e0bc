"""Floquet stability of harmonic-balance orbits and the kinds of bifurcation.

:func:`floquet_of` evaluates the element stiffness and damping along an HB orbit and hands them
to Hill's method (:func:`hbtool.solvers.stability.hill_floquet`), optionally on a shorter
perturbation basis, or to the monodromy matrix of the sampled linearisation
(:func:`hbtool.solvers.stability.sampled_monodromy`, ``method="sampled-monodromy"``, on the
secant slopes of :func:`interval_slopes`). The classification of a stability change
(:func:`classify_change`) reads the multiplier that crossed the unit circle: real negative ->
period doubling, complex -> Neimark-Sacker, real positive -> fold or branch point.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from hbtool.exceptions import ModelError
from hbtool.solvers.hb.basis import HarmonicBasis
from hbtool.solvers.hb.residual import HBProblem
from hbtool.solvers.stability import FloquetResult, hill_floquet, sampled_monodromy

#: The methods of :func:`floquet_of`.
FLOQUET_METHODS = ("hill", "sampled-monodromy")

#: |arg mu| (or pi - |arg mu|) below this [rad]: a real multiplier (fold / period doubling).
#: Hill's method returns a real negative multiplier as the exponent s + i Omega/2 together with
#: its folded copy, i.e. as a pair at +-(pi - eps) with eps from the truncation: 2.6e-3 rad on
#: B-coast at 2947 r/min (H = 128, 16 harmonics), where the monodromy matrix has one real
#: multiplier below -1. A torus whose rotation number is within 0.3 % of 1/2 would be called
#: a period doubling by this tolerance.
REAL_ARG_TOL = 0.02


def orbit_derivatives(
    problem: HBProblem, coefficients: NDArray, omega: float, basis: HarmonicBasis
) -> tuple[NDArray, NDArray]:
    """Element stiffness and damping df/dz, df/dzdot at the N samples of ``basis``.

    ``coefficients`` (n, P') of any H' are truncated or padded to the basis.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.basis import HarmonicBasis
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> from hbtool.solvers.hb.floquet import orbit_derivatives
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 0.5),),
    ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
    >>> # q = cos(t) sampled at t = 0, pi/2, pi, 3 pi/2: df/dz = 1.5 q^2
    >>> kz, cz = orbit_derivatives(HBProblem(duffing, harmonics=1), np.array([[0.0, 1.0, 0.0]]), 1.0,
    ...                            HarmonicBasis(1, 4))
    >>> np.round(kz, 12).tolist(), cz.tolist()
    ([[1.5, 0.0, 1.5, 0.0]], [[0.0, 0.0, 0.0, 0.0]])
    """
    laws, zt, zdt = _element_arguments(problem, coefficients, omega, basis)
    out = [e.law(zt[i], zdt[i]) for i, e in enumerate(laws)]
    if not out:
        empty = np.zeros((0, basis.samples))
        return empty, empty
    return np.array([o[1] for o in out]), np.array([o[2] for o in out])


def _element_arguments(problem: HBProblem, coefficients: NDArray, omega: float, basis: HarmonicBasis, samples=None):
    """The element laws and their arguments z, z' sampled along the orbit; ``coefficients``
    (n, P') of any H' truncated or padded to ``basis``."""
    sysm = problem.system
    c = np.zeros((sysm.n_dof, basis.n_coef))
    k = min(basis.n_coef, coefficients.shape[1])
    c[:, :k] = coefficients[:, :k]
    z = sysm.directions @ c
    zt = basis.synthesize(z, samples)
    zdt = basis.synthesize(basis.derivative(z, omega / problem.subharmonic), samples)
    laws = tuple(problem.elements) if problem.elements is not None else sysm.elements
    return laws, zt, zdt


#: A secant over an interval whose argument moves by less than this fraction of the argument's
#: range along the orbit loses digits to cancellation: the mean of the end slopes is used there.
SECANT_MIN_STEP = 1e-8


def interval_slopes(
    problem: HBProblem, coefficients: NDArray, omega: float, samples: int | None = None
) -> tuple[NDArray, NDArray]:
    """Mean element stiffness and damping over the N intervals between the AFT samples (or
    between ``samples`` equally spaced instants of the orbit).

    Per interval, the secant of the law in each argument between the interval's ends (the
    other argument at its midpoint): for a law that is smooth over the interval this is the
    slope at the midpoint to second order; for a contact that closes, or a friction switch far
    narrower than one sample that flips, inside the interval, it is the mean slope over the
    interval for an argument that moves linearly across it, which the derivative at the
    samples misses. Where the argument hardly moves, the mean of the end slopes.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import UnilateralSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> from hbtool.solvers.hb.floquet import interval_slopes
    >>> stop = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                         elements=(UnilateralSpring([1.0], 10.0, 0.5),),
    ...                         excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> # q = cos(t) sampled at t = k pi/4: in contact (q >= 0.5) for |t| < pi/3, so over a third
    >>> # of [pi/4, pi/2], where the samples' slopes are 10 and 0 (mean slope there: 10/3)
    >>> kz, cz = interval_slopes(HBProblem(stop, harmonics=1, samples=8), np.array([[0.0, 1.0, 0.0]]), 1.0)
    >>> np.round(kz, 2).tolist()
    [[10.0, 2.93, 0.0, 0.0, 0.0, 0.0, 2.93, 10.0]]
    """
    laws, zt, vt = _element_arguments(problem, coefficients, omega, problem.basis, samples)
    kz = np.zeros((len(laws), zt.shape[1]))
    cz = np.zeros_like(kz)
    for i, e in enumerate(laws):
        z0, v0 = zt[i], vt[i]
        z1, v1 = np.roll(z0, -1), np.roll(v0, -1)
        _, gz0, gv0 = e.law(z0, v0)
        _, gz1, gv1 = e.law(z1, v1)
        kz[i] = _secant(e, z0, z1, 0.5 * (v0 + v1), 0.5 * (gz0 + gz1), "z")
        cz[i] = _secant(e, v0, v1, 0.5 * (z0 + z1), 0.5 * (gv0 + gv1), "v") if e.uses_velocity else 0.5 * (gv0 + gv1)
    return kz, cz


def _secant(element, x0: NDArray, x1: NDArray, other: NDArray, fallback: NDArray, arg: str) -> NDArray:
    dx = x1 - x0
    span = float(np.max(x0) - np.min(x0))
    ok = np.abs(dx) > SECANT_MIN_STEP * max(span, 1e-300)
    out = fallback.copy()
    if ok.any():
        if arg == "z":
            f1, f0 = element.law(x1[ok], other[ok])[0], element.law(x0[ok], other[ok])[0]
        else:
            f1, f0 = element.law(other[ok], x1[ok])[0], element.law(other[ok], x0[ok])[0]
        out[ok] = (f1 - f0) / dx[ok] + 0.0  # + 0.0: no signed zeros
    return out


def floquet_of(
    problem: HBProblem,
    coefficients: NDArray,
    omega: float,
    harmonics: int | None = None,
    method: str = "hill",
    samples: int | None = None,
) -> FloquetResult:
    """Floquet multipliers of a solution: Hill's method, optionally on a shorter basis of
    ``harmonics``, or the sampled monodromy matrix (``method="sampled-monodromy"``).

    Hill's truncated basis keeps the orbit's derivatives sampled from the full solution at the
    problem's N samples; only the perturbation is expanded in fewer harmonics (cheaper, and
    stated with the result by the caller). The sampled monodromy uses all of the solution's
    harmonics (``harmonics`` does not apply) and the problem's N sample intervals, or
    ``samples`` intervals (fewer is cheaper: the error in the multipliers grows as 1/N^2 where
    the laws are smooth and as 1/N at transitions).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> from hbtool.solvers.hb.floquet import floquet_of
    >>> from hbtool.solvers.hb.guess import linear_guess
    >>> # q'' + 0.2 q' + 4 q = cos(t): |mu| = exp(-0.1 T) = exp(-0.2 pi) for every orbit
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[4.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> problem = HBProblem(osc, harmonics=3)
    >>> fl = floquet_of(problem, problem.expand(linear_guess(problem, 1.0), 1.0), 1.0, harmonics=2)
    >>> round(fl.max_multiplier, 4), round(float(np.exp(-0.2 * np.pi)), 4), fl.stable
    (0.5335, 0.5335, True)
    >>> round(floquet_of(problem, problem.expand(linear_guess(problem, 1.0), 1.0), 1.0,
    ...                  method="sampled-monodromy").max_multiplier, 4)
    0.5335
    """
    if method not in FLOQUET_METHODS:
        raise ModelError(f"unknown Floquet method {method!r}; one of {', '.join(FLOQUET_METHODS)}")
    if method == "sampled-monodromy":
        kz, cz = interval_slopes(problem, coefficients, omega, samples)
        return sampled_monodromy(problem.system, omega / problem.subharmonic, kz, cz)
    h = problem.harmonics if harmonics is None else min(int(harmonics), problem.harmonics)
    basis = HarmonicBasis(h, problem.basis.samples)
    kz, cz = orbit_derivatives(problem, coefficients, omega, basis)
    return hill_floquet(problem.system, basis, omega / problem.subharmonic, kz, cz)


def n_unstable(fl: FloquetResult, tol: float = 1e-6) -> int:
    """Number of Floquet multipliers with |mu| > 1 + tol.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.hb.floquet import n_unstable
    >>> from hbtool.solvers.stability import FloquetResult
    >>> fl = FloquetResult(exponents=np.zeros(2, complex), multipliers=np.array([1.5 + 0j, 0.5 + 0j]),
    ...                    max_multiplier=1.5, stable=False, method="hill")
    >>> n_unstable(fl)
    1
    """
    return int(np.sum(np.abs(fl.multipliers) > 1.0 + tol))


def classify_crossing(fl: FloquetResult, which: str = "nearest") -> str:
    """Kind of bifurcation of the multiplier nearest the unit circle (``which="nearest"``, at
    a located crossing) or of the largest one (``"largest"``: how an unstable orbit loses
    stability; other multipliers may lie closer to the circle).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.hb.floquet import classify_crossing
    >>> from hbtool.solvers.stability import FloquetResult
    >>> def result(mu):
    ...     mu = np.asarray(mu, complex)
    ...     return FloquetResult(np.zeros(mu.size, complex), mu, float(np.max(np.abs(mu))), False, "hill")
    >>> classify_crossing(result([-1.0, 0.3])), classify_crossing(result([1.0, 0.3]))
    ('period-doubling', 'fold')
    >>> classify_crossing(result([np.exp(1j), np.exp(-1j), 0.1]))
    'neimark-sacker'
    >>> unstable = result([-1.17, 0.86 + 0.47j, 0.86 - 0.47j])     # B-coast at 3000 r/min
    >>> classify_crossing(unstable), classify_crossing(unstable, which="largest")
    ('neimark-sacker', 'period-doubling')
    """
    if which not in ("nearest", "largest"):
        raise ModelError(f"which must be 'nearest' or 'largest', got {which!r}")
    mods = np.abs(fl.multipliers)
    return _multiplier_kind(fl.multipliers[np.argmax(mods) if which == "largest" else np.argmin(np.abs(mods - 1.0))])


def _multiplier_kind(mu: complex) -> str:
    arg = abs(np.angle(mu))
    if arg < REAL_ARG_TOL:
        return "fold"
    if np.pi - arg < REAL_ARG_TOL:
        return "period-doubling"
    return "neimark-sacker"


def classify_change(fl_a: FloquetResult, fl_b: FloquetResult, tol: float = 1e-6) -> str:
    """Kind of the stability change between two nearby orbits (the ends of a located bracket).

    The multiplier that crossed is, on the side with more unstable multipliers, the one
    outside the unit circle nearest to it. Taking the multiplier nearest the circle at the
    located point instead fails on piecewise-smooth branches, where a multiplier can jump
    across the circle at a contact-pattern change while another one (inside) lies closer.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.hb.floquet import classify_change
    >>> from hbtool.solvers.stability import FloquetResult
    >>> def result(mu):
    ...     mu = np.asarray(mu, complex)
    ...     return FloquetResult(np.zeros(mu.size, complex), mu, float(np.max(np.abs(mu))), False, "hill")
    >>> before = result([-0.96, 0.86 + 0.47j, 0.86 - 0.47j])      # stable, complex pair at |mu| = 0.98
    >>> after = result([-1.07, 0.86 + 0.47j, 0.86 - 0.47j])       # the real multiplier jumped out
    >>> classify_change(before, after), classify_change(after, before)
    ('period-doubling', 'period-doubling')
    >>> classify_change(after, after)                              # no change: nearest to the circle
    'neimark-sacker'
    >>> hill = result(np.r_[1.0025 * np.exp([3.139j, -3.139j]), 0.86 + 0.47j, 0.86 - 0.47j])
    >>> classify_change(before, hill)        # Hill's pair at +-(pi - 2.6e-3): one real multiplier
    'period-doubling'
    """
    na, nb = n_unstable(fl_a, tol), n_unstable(fl_b, tol)
    if na == nb:
        return classify_crossing(fl_b)
    mu = (fl_a if na > nb else fl_b).multipliers
    outside = mu[np.abs(mu) > 1.0 + tol]
    return _multiplier_kind(outside[np.argmin(np.abs(outside))])
