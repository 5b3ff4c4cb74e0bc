"""Continuation of harmonic-balance solutions, with Hill stability and bifurcations.

Glue between the generic pseudo-arc-length driver (:mod:`hbtool.solvers.continuation`),
the HB residual (:class:`hbtool.solvers.hb.residual.HBProblem`) and Hill's method
(:mod:`hbtool.solvers.stability`). Two parameter kinds share one code path:

- :class:`FrequencyParameter`: lam maps to the excitation frequency omega(lam) (omega itself
  for a frequency-response curve, or the firing frequency of an engine speed); dR/dlam is
  exact (chain rule through dR/domega).
- :class:`ModelParameter`: lam is any numeric model parameter; the system is rebuilt for
  each value and dR/dlam is a central finite difference of the residual (step documented
  on the class).

Scaling: Newton and the arc length work on u = x / s (s: the coordinate scales of the
problem), the residual on R / f (f: the equation force scales at the first point, fixed
along the run so that the corrector solves one function), and lam / |lam_start|.

Bifurcations: folds and branch points come from the driver (tangent and bordered
determinant). Every other loss or gain of stability is a change of the number of Floquet
multipliers outside the unit circle (an integer monitor), located by the same bisection;
it is classified by the multiplier that crossed (on the unstable end of the located
bracket, the one outside the unit circle nearest to it): real negative -> period doubling,
complex -> Neimark-Sacker, real positive -> fold or branch point (then already reported by
the driver, and not repeated).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from hbtool.exceptions import ModelError
from hbtool.solvers.continuation import (
    ContinuationOptions,
    ContinuationResult,
    SpecialPoint,
    continue_branch,
)
from hbtool.solvers.hb.basis import HarmonicBasis
from hbtool.solvers.hb.residual import HBProblem
from hbtool.solvers.stability import FloquetResult, hill_floquet

#: |arg mu| (or pi - |arg mu|) below this [rad]: a real multiplier (fold / period doubling).
#: Hill's method returns a real negative multiplier as the exponent s + i Omega/2 together with
#: its folded copy, i.e. as a pair at +-(pi - eps) with eps from the truncation: 2.6e-3 rad on
#: B-coast at 2947 r/min (H = 128, 16 harmonics), where the monodromy matrix has one real
#: multiplier below -1. A torus whose rotation number is within 0.3 % of 1/2 would be called
#: a period doubling by this tolerance.
REAL_ARG_TOL = 0.02


@dataclass(frozen=True, eq=False)
class FrequencyParameter:
    """lam -> excitation frequency omega(lam) = factor * lam [rad/s] on a fixed problem.

    Parameters
    ----------
    problem : HBProblem
    factor : float
        d omega / d lam (1 for omega itself; 2 pi order / 60 for an engine speed in r/min).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> from hbtool.solvers.hb_continuation import FrequencyParameter
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 0.5),),
    ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
    >>> par = FrequencyParameter(HBProblem(duffing, harmonics=3), factor=2.0)
    >>> par.omega(0.75), par.problem_at(0.75) is par.problem
    (1.5, True)
    >>> r, drdx, drdlam = par.residual(np.zeros(7), 0.75)     # at rest: R = -load
    >>> np.round(r, 12).tolist(), drdx.shape, drdlam.shape
    ([0.0, -0.2, 0.0, 0.0, 0.0, 0.0, 0.0], (7, 7), (7,))
    """

    problem: HBProblem
    factor: float = 1.0

    def omega(self, lam: float) -> float:
        """Excitation angular frequency [rad/s] at lam."""
        return self.factor * lam

    def problem_at(self, lam: float) -> HBProblem:
        """The HB problem at lam (the same for every lam)."""
        return self.problem

    def residual(self, x: NDArray, lam: float) -> tuple[NDArray, NDArray, NDArray]:
        """R, dR/dx, dR/dlam in physical units."""
        r, jx, jw = self.problem.residual(x, self.omega(lam))
        return r, jx, jw * self.factor


@dataclass(frozen=True, eq=False)
class ModelParameter:
    """lam -> a model parameter: ``build(lam)`` returns the problem at that value.

    Parameters
    ----------
    build : callable
        ``build(lam) -> HBProblem`` (same harmonics, samples and retained coordinates).
    omega : callable
        ``omega(lam) -> float``, the excitation frequency [rad/s] (constant for a design
        parameter at fixed engine speed).
    rel_step : float
        dR/dlam by central differences with step rel_step * max(|lam|, abs_floor).
    abs_floor : float
        Floor of the step's scale (a parameter that passes through zero).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> from hbtool.solvers.hb_continuation import ModelParameter
    >>> def build(k):                                  # lam: the stiffness of q'' + 0.1 q' + k q = cos(t)
    ...     return HBProblem(MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[k]], elements=(),
    ...                                       excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]])), harmonics=1)
    >>> par = ModelParameter(build, omega=lambda k: 1.0)
    >>> r, drdx, drdk = par.residual(np.array([0.0, 1.0, 0.0]), 4.0)    # q = cos(t)
    >>> np.round(drdk, 6).tolist()                     # dR/dk = q
    [0.0, 1.0, 0.0]
    >>> par.problem_at(4.0) is par.problem_at(4.0)     # cached
    True
    """

    build: Callable[[float], HBProblem]
    omega: Callable[[float], float]
    rel_step: float = 1e-6
    abs_floor: float = 1e-3
    _cache: dict = field(default_factory=dict, repr=False)

    def problem_at(self, lam: float) -> HBProblem:
        """The HB problem at lam (a few recent values cached)."""
        key = float(lam)
        if key not in self._cache:
            if len(self._cache) > 6:
                self._cache.pop(next(iter(self._cache)))
            self._cache[key] = self.build(key)
        return self._cache[key]

    def residual(self, x: NDArray, lam: float) -> tuple[NDArray, NDArray, NDArray]:
        """R, dR/dx (exact), dR/dlam (central difference)."""
        r, jx, _ = self.problem_at(lam).residual(x, self.omega(lam))
        h = self.rel_step * max(abs(lam), self.abs_floor)
        rp, _, _ = self.problem_at(lam + h).residual(x, self.omega(lam + h), jacobian=False)
        rm, _, _ = self.problem_at(lam - h).residual(x, self.omega(lam - h), jacobian=False)
        return r, jx, (rp - rm) / (2 * h)


@dataclass(frozen=True, eq=False)
class HBBranch:
    """A continued branch of periodic solutions.

    Attributes
    ----------
    result : ContinuationResult
        The driver's record (status, message, lam, scaled unknowns, special points).
    lam : ndarray, shape (n_points,)
    omega : ndarray, shape (n_points,)
        Excitation frequency [rad/s] at each point.
    coefficients : ndarray, shape (n_points, n, 2H+1)
        Fourier coefficients of every coordinate.
    floquet : tuple of FloquetResult or None
    stable : ndarray of bool, shape (n_points,)
        False where unstable or not computed.
    special_points : tuple of SpecialPoint
        Folds, branch points, period doublings, Neimark-Sacker points, by lam.
    harmonics, samples, subharmonic : int

    Examples
    --------
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> from hbtool.solvers.hb_continuation import FrequencyParameter, continue_periodic, linear_guess
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 0.5),),
    ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
    >>> problem = HBProblem(duffing, harmonics=3)
    >>> branch = continue_periodic(FrequencyParameter(problem), linear_guess(problem, 0.8), 0.8, 1.4, stability=False)
    >>> branch.success, branch.status, branch.message
    (True, 0, 'reached the end of the parameter range')
    >>> branch.coefficients.shape[1:], branch.harmonics, branch.samples, branch.floquet[0] is None
    ((1, 7), 3, 15, True)
    """

    result: ContinuationResult
    lam: NDArray[np.float64]
    omega: NDArray[np.float64]
    coefficients: NDArray[np.float64]
    floquet: tuple[FloquetResult | None, ...]
    stable: NDArray[np.bool_]
    special_points: tuple[SpecialPoint, ...]
    harmonics: int
    samples: int
    subharmonic: int

    @property
    def success(self) -> bool:
        """True when the branch reached the end of the range."""
        return self.result.success

    @property
    def status(self) -> int:
        """Driver status (see :data:`hbtool.solvers.continuation.STATUS_MESSAGES`)."""
        return self.result.status

    @property
    def message(self) -> str:
        """Why the run ended."""
        return self.result.message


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
    >>> from hbtool.solvers.hb_continuation import orbit_derivatives
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 0.5),),
    ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
    >>> # q = cos(t) sampled at t = 0, pi/2, pi, 3 pi/2: df/dz = 1.5 q^2
    >>> kz, cz = orbit_derivatives(HBProblem(duffing, harmonics=1), np.array([[0.0, 1.0, 0.0]]), 1.0,
    ...                            HarmonicBasis(1, 4))
    >>> np.round(kz, 12).tolist(), cz.tolist()
    ([[1.5, 0.0, 1.5, 0.0]], [[0.0, 0.0, 0.0, 0.0]])
    """
    sysm = problem.system
    c = np.zeros((sysm.n_dof, basis.n_coef))
    k = min(basis.n_coef, coefficients.shape[1])
    c[:, :k] = coefficients[:, :k]
    fundamental = omega / problem.subharmonic
    z = sysm.directions @ c
    zt = basis.synthesize(z)
    zdt = basis.synthesize(basis.derivative(z, fundamental))
    laws = tuple(problem.elements) if problem.elements is not None else sysm.elements
    out = [e.law(zt[i], zdt[i]) for i, e in enumerate(laws)]
    if not out:
        empty = np.zeros((0, basis.samples))
        return empty, empty
    return np.array([o[1] for o in out]), np.array([o[2] for o in out])


def floquet_of(problem: HBProblem, coefficients: NDArray, omega: float, harmonics: int | None = None) -> FloquetResult:
    """Hill's method on a solution, optionally on a shorter basis of ``harmonics``.

    The truncated basis keeps the orbit's derivatives sampled from the full solution at the
    problem's N samples; only the perturbation is expanded in fewer harmonics (cheaper, and
    stated with the result by the caller).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> from hbtool.solvers.hb_continuation import floquet_of, linear_guess
    >>> # q'' + 0.2 q' + 4 q = cos(t): |mu| = exp(-0.1 T) = exp(-0.2 pi) for every orbit
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[4.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> problem = HBProblem(osc, harmonics=3)
    >>> fl = floquet_of(problem, problem.expand(linear_guess(problem, 1.0), 1.0), 1.0, harmonics=2)
    >>> round(fl.max_multiplier, 4), round(float(np.exp(-0.2 * np.pi)), 4), fl.stable
    (0.5335, 0.5335, True)
    """
    h = problem.harmonics if harmonics is None else min(int(harmonics), problem.harmonics)
    basis = HarmonicBasis(h, problem.basis.samples)
    kz, cz = orbit_derivatives(problem, coefficients, omega, basis)
    return hill_floquet(problem.system, basis, omega / problem.subharmonic, kz, cz)


def n_unstable(fl: FloquetResult, tol: float = 1e-6) -> int:
    """Number of Floquet multipliers with |mu| > 1 + tol.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.hb_continuation import n_unstable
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
    >>> from hbtool.solvers.hb_continuation import classify_crossing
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
    >>> from hbtool.solvers.hb_continuation import classify_change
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


def continue_periodic(
    parameter: FrequencyParameter | ModelParameter,
    x0: NDArray,
    lam_start: float,
    lam_end: float,
    options: ContinuationOptions | None = None,
    stability: bool = True,
    stability_harmonics: int | None = None,
    callback: Callable[[int, float], bool | None] | None = None,
    state_callback: Callable[[int, float, NDArray], bool | None] | None = None,
) -> HBBranch:
    """Trace periodic solutions over lam by pseudo-arc-length continuation.

    Parameters
    ----------
    parameter : FrequencyParameter or ModelParameter
    x0 : ndarray, shape (m P,)
        Retained unknowns (physical units) of a solution (or a good guess) at ``lam_start``.
    lam_start, lam_end : float
    options : ContinuationOptions, optional
        In the scaled variables (see the module docstring).
    stability : bool
        Hill's method at every point, and period-doubling / Neimark-Sacker monitors.
    stability_harmonics : int, optional
        Harmonics of the Hill perturbation basis (default: those of the problem).
    callback : callable, optional
        ``callback(index, lam)`` after each accepted point; True stops the run.
    state_callback : callable, optional
        ``state_callback(index, lam, x)`` with the point's retained unknowns (physical
        units); True stops the run (status -4), e.g. when the solution leaves a regime.

    Returns
    -------
    HBBranch
        Never raises on numerical failure (the driver's status says what ended the run).

    Examples
    --------
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> from hbtool.solvers.hb_continuation import FrequencyParameter, continue_periodic, linear_guess
    >>> # hardening Duffing q'' + 0.1 q' + q + 0.5 q^3 = 0.2 cos(omega t): the resonance bends over
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 0.5),),
    ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
    >>> problem = HBProblem(duffing, harmonics=3)
    >>> branch = continue_periodic(FrequencyParameter(problem), linear_guess(problem, 0.8), 0.8, 1.4)
    >>> branch.success, [(p.kind, round(float(p.lam), 3)) for p in branch.special_points]
    (True, [('fold', 1.354), ('fold', 1.201)])
    >>> bool(branch.stable[0]), bool(branch.stable[-1]), bool(branch.stable.all())   # unstable between the folds
    (True, True, False)
    """
    if not (math.isfinite(lam_start) and math.isfinite(lam_end)) or lam_start == lam_end:
        raise ModelError(f"need two distinct finite parameter values, got {lam_start!r}, {lam_end!r}")
    lam_ref = abs(lam_start) if lam_start else 1.0
    p0 = parameter.problem_at(lam_start)
    if p0.linear_solver != "direct":
        raise ModelError(
            "continuation factorises the bordered Jacobian densely: build the problem with "
            f"linear_solver='direct' (got {p0.linear_solver!r})"
        )
    xs = p0.scale
    fs = p0.force_scale(np.asarray(x0, float), parameter.omega(lam_start))

    def scaled(u, mu):
        lam = mu * lam_ref
        r, jx, jl = parameter.residual(u * xs, lam)
        if not isinstance(jx, np.ndarray):
            raise ModelError(
                "continuation factorises the bordered Jacobian densely: the problem at "
                f"lam={lam:g} was built with a matrix-free linear_solver"
            )
        # in place: the Jacobian is a fresh array of every call, and two temporaries of its
        # size per call were a tenth of a sweep's time
        jx *= xs[None, :]
        jx /= fs[:, None]
        return r / fs, jx, jl * lam_ref / fs

    computed: dict = {}  # every Floquet result of the run, so accepted points are not recomputed

    def floquet_at(u, mu) -> FloquetResult:
        key = (float(mu), u.tobytes())
        if key not in computed:
            lam = mu * lam_ref
            prob = parameter.problem_at(lam)
            om = parameter.omega(lam)
            computed[key] = floquet_of(prob, prob.expand(u * xs, om), om, stability_harmonics)
        return computed[key]

    monitors = {}
    if stability:
        monitors = {"stability": lambda u, mu: n_unstable(floquet_at(u, mu))}
    cb = None
    if callback is not None or state_callback is not None:

        def cb(i, u, mu):
            stop = bool(callback(i, mu * lam_ref)) if callback is not None else False
            if state_callback is not None:
                stop = bool(state_callback(i, mu * lam_ref, u * xs)) or stop
            return stop

    opt = options or ContinuationOptions()
    if opt.lam_bounds is not None:
        from dataclasses import replace

        opt = replace(opt, lam_bounds=(opt.lam_bounds[0] / lam_ref, opt.lam_bounds[1] / lam_ref))
    res = continue_branch(
        scaled, np.asarray(x0, float) / xs, lam_start / lam_ref, lam_end / lam_ref, opt, monitors=monitors, callback=cb
    )
    lam = res.lam * lam_ref
    om = np.array([parameter.omega(v) for v in lam])
    coefs = (
        np.array([parameter.problem_at(v).expand(u * xs, w) for v, u, w in zip(lam, res.x, om)])
        if lam.size
        else np.zeros((0, p0.system.n_dof, p0.basis.n_coef))
    )
    fl: list[FloquetResult | None] = []
    for u, mu in zip(res.x, res.lam):
        fl.append(floquet_at(u, mu) if stability else None)
    stable = np.array([f.stable if f is not None else False for f in fl], dtype=bool)
    specials = []
    for p in sorted(res.special_points, key=lambda p: p.index):
        kind = p.kind
        if kind == "stability":
            if not p.located:
                kind = "stability-change"
            elif p.ends is not None:
                kind = classify_change(floquet_at(*p.ends[0]), floquet_at(*p.ends[1]))
            else:
                kind = classify_crossing(floquet_at(p.x, p.lam))
            near_fold = any(
                q.kind in ("fold", "branch-point") and abs(q.index - p.index) <= 1 for q in res.special_points
            )
            if kind == "fold" and near_fold:
                continue
        specials.append(
            SpecialPoint(
                kind, p.lam * lam_ref, (p.bracket[0] * lam_ref, p.bracket[1] * lam_ref), p.index, p.x * xs, p.located
            )
        )
    specials = tuple(specials)
    return HBBranch(res, lam, om, coefs, tuple(fl), stable, specials, p0.harmonics, p0.basis.samples, p0.subharmonic)


def linear_guess(problem: HBProblem, omega: float) -> NDArray[np.float64]:
    """Retained unknowns of the linear response (elements left out), a cold-start guess.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> from hbtool.solvers.hb_continuation import linear_guess
    >>> # q'' + 0.2 q' + 4 q = cos(t): q = a cos(t) + b sin(t) with (3 + 0.2i)(a - ib) = 1
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[4.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> problem = HBProblem(osc, harmonics=1)
    >>> x = linear_guess(problem, 1.0)
    >>> np.round(x, 6).tolist()
    [0.0, 0.331858, 0.022124]
    >>> float(np.max(np.abs(problem.residual(x, 1.0)[0]))) < 1e-12
    True
    """
    lb = problem.linear_blocks(omega)
    q = np.linalg.solve(lb.op, lb.rhs[:, :, None])[:, :, 0]  # (H+1, m) complex
    return problem.basis.from_complex(q.T).ravel()
