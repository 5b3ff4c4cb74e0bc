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
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from hbtool.exceptions import ModelError
from hbtool.solvers.continuation import (
    ContinuationOptions,
    ContinuationResult,
    SpecialPoint,
    continue_branch,
)
from hbtool.solvers.hb.floquet import FLOQUET_METHODS, classify_change, classify_crossing, floquet_of, n_unstable
from hbtool.solvers.hb.residual import HBProblem
from hbtool.solvers.stability import FloquetResult
from hbtool.status import Status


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
    >>> from hbtool.solvers.hb.continuation import FrequencyParameter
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


def model_derivative(
    residual_at: Callable[[float], NDArray], p: float, r: NDArray, h: float, central: bool = True
) -> NDArray:
    """dR/dp by a central difference of ``residual_at`` (the residual of the model built at a
    parameter value) with step ``h``; one-sided (from ``r`` = R at p) where the model cannot be
    built on one side of p (a parameter at the end of its valid range, e.g. a load fraction of
    1: ``ModelError`` there), or everywhere with ``central=False`` (forward first): one model
    build instead of two where dR/dp only steers Newton and the predictor (its O(h) error
    moves no converged point).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.exceptions import ModelError
    >>> from hbtool.solvers.hb.continuation import model_derivative
    >>> def res(q):                                  # R = q^2, valid for q <= 1 only
    ...     if q > 1.0:
    ...         raise ModelError("beyond 1")
    ...     return np.array([q * q])
    >>> [round(float(model_derivative(res, q, res(q), 1e-6)[0]), 5) for q in (0.5, 1.0)]
    [1.0, 2.0]
    >>> [round(float(model_derivative(res, q, res(q), 1e-6, central=False)[0]), 5) for q in (0.5, 1.0)]
    [1.0, 2.0]
    """
    try:
        rp = residual_at(p + h)
    except ModelError:
        rp = None
    if rp is not None and not central:
        return (rp - r) / h
    try:
        rm = residual_at(p - h)
    except ModelError:
        rm = None
    if rp is not None and rm is not None:
        return (rp - rm) / (2 * h)
    if rp is not None:
        return (rp - r) / h
    if rm is not None:
        return (r - rm) / h
    raise ModelError(f"the model cannot be built on either side of the parameter value {p!r}")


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
        dR/dlam by a forward difference (backward at the end of the valid range) with step
        rel_step * max(|lam|, abs_floor).
    abs_floor : float
        Floor of the step's scale (a parameter that passes through zero).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> from hbtool.solvers.hb.continuation import ModelParameter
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
        """R, dR/dx (exact), dR/dlam (forward difference, :func:`model_derivative`)."""
        try:
            prob = self.problem_at(lam)
        except ModelError:
            # a trial point outside the parameter's valid range: a failed corrector step, not an error
            n = np.asarray(x).size
            return np.full(n, np.inf), np.eye(n), np.zeros(n)
        h = self.rel_step * max(abs(lam), self.abs_floor)

        def at(q: float) -> NDArray:
            return self.problem_at(q).residual(x, self.omega(q), jacobian=False)[0]

        try:
            r, jx, _ = prob.residual(x, self.omega(lam))
            return r, jx, model_derivative(at, float(lam), r, h, central=False)
        except ModelError:  # the forcing has no valid operating point there
            n = np.asarray(x).size
            return np.full(n, np.inf), np.eye(n), np.zeros(n)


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
    >>> from hbtool.solvers.hb.continuation import FrequencyParameter, continue_periodic
    >>> from hbtool.solvers.hb.guess import linear_guess
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 0.5),),
    ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
    >>> problem = HBProblem(duffing, harmonics=3)
    >>> branch = continue_periodic(FrequencyParameter(problem), linear_guess(problem, 0.8), 0.8, 1.4, stability=False)
    >>> branch.success, branch.status, branch.message
    (True, 'complete', 'reached the end of the parameter range')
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
    def status(self) -> Status:
        """Driver status (see :data:`hbtool.solvers.continuation.STATUS_MESSAGES`)."""
        return self.result.status

    @property
    def message(self) -> str:
        """Why the run ended."""
        return self.result.message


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
    stability_method: str = "hill",
    events: dict[str, Callable[[NDArray, float], float]] | None = None,
    stability_samples: int | None = None,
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
        Floquet multipliers at every point, and period-doubling / Neimark-Sacker monitors.
    stability_harmonics : int, optional
        Harmonics of the Hill perturbation basis (default: those of the problem).
    stability_method : str
        ``"hill"`` or ``"sampled-monodromy"`` (:func:`hbtool.solvers.hb.floquet.floquet_of`).
    events : dict, optional
        ``name -> g(x, lam)`` on the retained unknowns in physical units: test functions
        whose sign changes are located, their bracket ends becoming points of the branch
        (e.g. :func:`hbtool.solvers.hb.events.contact_events`, where impact types change).
    stability_samples : int, optional
        Sample intervals of the sampled monodromy (default: the problem's N).
    callback : callable, optional
        ``callback(index, lam)`` after each accepted point; True stops the run.
    state_callback : callable, optional
        ``state_callback(index, lam, x)`` with the point's retained unknowns (physical
        units); True stops the run (status ``stopped``), e.g. when the solution leaves a regime.

    Returns
    -------
    HBBranch
        Never raises on numerical failure (the driver's status says what ended the run).

    Examples
    --------
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> from hbtool.solvers.hb.continuation import FrequencyParameter, continue_periodic
    >>> from hbtool.solvers.hb.guess import linear_guess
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
    scaling = _Scaling(parameter, p0.scale, p0.force_scale(np.asarray(x0, float), parameter.omega(lam_start)), lam_ref)
    if stability_method not in FLOQUET_METHODS:
        raise ModelError(f"unknown stability_method {stability_method!r}; one of {', '.join(FLOQUET_METHODS)}")
    floquet_at = _FloquetCache(scaling, stability_harmonics, stability_method, stability_samples)
    xs = scaling.xs
    monitors = {"stability": lambda u, mu: n_unstable(floquet_at(u, mu))} if stability else {}
    cb = None
    if callback is not None or state_callback is not None:

        def cb(i, u, mu):
            stop = bool(callback(i, mu * lam_ref)) if callback is not None else False
            if state_callback is not None:
                stop = bool(state_callback(i, mu * lam_ref, u * xs)) or stop
            return stop

    opt = options or ContinuationOptions()
    if opt.lam_bounds is not None:
        opt = replace(opt, lam_bounds=(opt.lam_bounds[0] / lam_ref, opt.lam_bounds[1] / lam_ref))
    scaled_events = {k: (lambda u, mu, g=g: g(u * xs, mu * lam_ref)) for k, g in (events or {}).items()}
    res = continue_branch(
        scaling,
        np.asarray(x0, float) / xs,
        lam_start / lam_ref,
        lam_end / lam_ref,
        opt,
        monitors=monitors,
        callback=cb,
        events=scaled_events,
    )
    lam = res.lam * lam_ref
    om = np.array([parameter.omega(v) for v in lam])
    coefs = (
        np.array([parameter.problem_at(v).expand(u * xs, w) for v, u, w in zip(lam, res.x, om)])
        if lam.size
        else np.zeros((0, p0.system.n_dof, p0.basis.n_coef))
    )
    fl = tuple(floquet_at(u, mu) if stability else None for u, mu in zip(res.x, res.lam))
    stable = np.array([f.stable if f is not None else False for f in fl], dtype=bool)
    specials = _classified(res.special_points, floquet_at, lam_ref, xs)
    return HBBranch(res, lam, om, coefs, fl, stable, specials, p0.harmonics, p0.basis.samples, p0.subharmonic)


class _Scaling:
    """The residual in the continuation's scaled variables: u = x / s, R / f, lam / |lam_start|
    (f fixed along the run, so that the corrector solves one function)."""

    def __init__(self, parameter, xs: NDArray, fs: NDArray, lam_ref: float) -> None:
        self.parameter, self.xs, self.fs, self.lam_ref = parameter, xs, fs, lam_ref

    def __call__(self, u: NDArray, mu: float):
        lam = mu * self.lam_ref
        r, jx, jl = self.parameter.residual(u * self.xs, lam)
        if not isinstance(jx, np.ndarray):
            raise ModelError(
                "continuation factorises the bordered Jacobian densely: the problem at "
                f"lam={lam:g} was built with a matrix-free linear_solver"
            )
        # in place: the Jacobian is a fresh array of every call, and two temporaries of its
        # size per call were a tenth of a sweep's time
        jx *= self.xs[None, :]
        jx /= self.fs[:, None]
        return r / self.fs, jx, jl * self.lam_ref / self.fs


class _FloquetCache:
    """Floquet multipliers at scaled points, every result of the run kept (accepted points and
    the ends of located brackets are not recomputed)."""

    def __init__(self, scaling: _Scaling, harmonics: int | None, method: str, samples: int | None) -> None:
        self.scaling, self.harmonics, self.method, self.samples, self.computed = scaling, harmonics, method, samples, {}

    def __call__(self, u: NDArray, mu: float) -> FloquetResult:
        key = (float(mu), u.tobytes())
        if key not in self.computed:
            sc = self.scaling
            lam = mu * sc.lam_ref
            prob = sc.parameter.problem_at(lam)
            om = sc.parameter.omega(lam)
            self.computed[key] = floquet_of(
                prob, prob.expand(u * sc.xs, om), om, self.harmonics, self.method, self.samples
            )
        return self.computed[key]


def _classified(points, floquet_at: _FloquetCache, lam_ref: float, xs: NDArray) -> tuple[SpecialPoint, ...]:
    """The driver's special points in physical units, stability changes classified by the
    multiplier that crossed (a real positive one next to a located fold is that fold)."""
    out = []
    for p in sorted(points, key=lambda p: p.index):
        kind = p.kind
        if kind == "stability":
            if not p.located:
                kind = "stability-change"
            elif p.ends is not None:
                kind = classify_change(floquet_at(*p.ends[0]), floquet_at(*p.ends[1]))
            else:
                kind = classify_crossing(floquet_at(p.x, p.lam))
            near_fold = any(q.kind in ("fold", "branch-point") and abs(q.index - p.index) <= 1 for q in points)
            if kind == "fold" and near_fold:
                continue
        bracket = (p.bracket[0] * lam_ref, p.bracket[1] * lam_ref)
        out.append(SpecialPoint(kind, p.lam * lam_ref, bracket, p.index, p.x * xs, p.located))
    return tuple(out)
