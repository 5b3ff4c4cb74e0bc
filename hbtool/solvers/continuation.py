"""Pseudo-arc-length continuation of the solutions of R(x, lam) = 0 in a scalar parameter.

Generic: ``fun(x, lam) -> (R, dR/dx, dR/dlam)`` with R of length n and x of length n,
in well-scaled (order-one) variables; the harmonic-balance residual is one such function.

Method
------
Tangent predictor: t solves [dR/dx, dR/dlam; t_prev^T] t = [0; 1], normalised in the
weighted norm ||(dx, w dlam)||, so the orientation never flips at a fold. Corrector: Newton
on the bordered system [R = 0; t^T W ((x, lam) - (x_p, lam_p)) = 0] (the pseudo-arc-length
hyperplane orthogonal to the tangent). Step control: the step grows or shrinks with the
ratio of a target to the actual Newton iteration count and shrinks when the tangent turns
by more than ``max_turn`` between points (a turn that does not shrink with the step, or
persists at ``ds_min``, is accepted as a kink of a piecewise-smooth branch); a failed
corrector halves the step, and the run stops with an explicit message when the step falls
below ``ds_min``. Every accepted point
is kept, whatever ends the run.

Test functions along the branch: the parameter component of the tangent (a sign change is
a fold) and the sign of det of the bordered Jacobian (a sign change without a fold is a
branch point); further user test functions (e.g. Floquet-based) come in through
``monitors``. Each detected change is located by bisection along the arc to ``locate_tol``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from hbtool.exceptions import ModelError
from hbtool.status import Status

Residual = Callable[[NDArray, float], tuple[NDArray, NDArray, NDArray]]

#: The sentence that starts the message of each way a run can end.
STATUS_MESSAGES = {
    Status.COMPLETE: "reached the end of the parameter range",
    Status.MAX_STEPS: "reached the maximum number of steps",
    Status.OUT_OF_BOUNDS: "left the parameter bounds",
    Status.START_FAILED: "the first point did not converge",
    Status.STEP_TOO_SMALL: "the step size fell below ds_min",
    Status.INTERRUPTED: "interrupted",
    Status.STOPPED: "stopped by the callback",
    Status.TIMEOUT: "the wall-time budget was used up",
    Status.STUCK: "the branch keeps turning back at one parameter value",
}

#: A run ends with status ``stuck`` when this many special points in a row are folds located within
#: :data:`STUCK_LAM` (relative) of each other: at a corner of a nearly nonsmooth branch the
#: corrector can accept a kink at ds_min, the tangent flips, and the branch is traced back and
#: forth over the same point (C-coast, exact contact law, from 1600 r/min down: 404 folds
#: within 2e-3 r/min of 1536.6 r/min until the wall-time budget ran out).
STUCK_FOLDS = 8
STUCK_LAM = 1e-5


@dataclass(frozen=True)
class ContinuationOptions:
    """Options of :func:`continue_branch` (validated at construction).

    Parameters
    ----------
    ds : float
        Initial step in the weighted arc length (scaled variables).
    ds_min, ds_max : float
        Step bounds, 0 < ds_min <= ds <= ds_max.
    max_steps : int
        Maximum number of accepted steps.
    param_weight : float
        Weight w of the parameter in the arc-length norm ||(dx, w dlam)||.
    newton_tol : float
        Corrector convergence: max-norm of R (scaled) below this.
    newton_max_iter : int
        Corrector iteration limit.
    target_iterations : int
        Newton iterations aimed at per step (step control).
    max_turn : float
        Largest accepted angle [rad] between successive tangents.
    max_correction : float
        Largest accepted corrector distance relative to the step (weighted norm of the
        correction / ds); larger corrections mean the corrector jumped to another sheet of
        the solution set (near folds of nonsmooth branches), so the step is rejected.
    growth : float
        Largest step growth factor per step (> 1).
    lam_bounds : (float, float) or None
        Parameter bounds; default: the continuation span.
    detect_folds, detect_branch_points : bool
        Monitor the tangent's parameter component and the bordered determinant.
    locate_tol : float
        Bisection stops when the bracket is shorter than this both in the parameter and in
        the arc length (at a fold the parameter error is then O(locate_tol^2)).
    max_wall_time : float
        Wall-time budget [s] (inf for none).

    Examples
    --------
    >>> from hbtool.exceptions import ModelError
    >>> from hbtool.solvers.continuation import ContinuationOptions
    >>> opt = ContinuationOptions(ds=0.01, ds_max=0.1, lam_bounds=(0.0, 2.0))
    >>> opt.ds, opt.ds_min, opt.ds_max, opt.max_steps
    (0.01, 1e-06, 0.1, 500)
    >>> try:
    ...     ContinuationOptions(ds=1.0)             # ds above the default ds_max = 0.5
    ... except ModelError as exc:
    ...     print(exc)
    need 0 < ds_min <= ds <= ds_max < inf; got ds_min=1e-06, ds=1.0, ds_max=0.5
    """

    ds: float = 0.05
    ds_min: float = 1e-6
    ds_max: float = 0.5
    max_steps: int = 500
    param_weight: float = 1.0
    newton_tol: float = 1e-9
    newton_max_iter: int = 12
    target_iterations: int = 4
    max_turn: float = 0.5
    max_correction: float = 0.5
    growth: float = 2.0
    lam_bounds: tuple[float, float] | None = None
    detect_folds: bool = True
    detect_branch_points: bool = True
    locate_tol: float = 1e-6
    max_wall_time: float = math.inf

    def __post_init__(self) -> None:
        if not (0 < self.ds_min <= self.ds <= self.ds_max) or not math.isfinite(self.ds_max):
            raise ModelError(
                f"need 0 < ds_min <= ds <= ds_max < inf; got ds_min={self.ds_min}, ds={self.ds}, ds_max={self.ds_max}"
            )
        for name in ("max_steps", "newton_max_iter", "target_iterations"):
            if int(getattr(self, name)) < 1:
                raise ModelError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        if not self.param_weight > 0:
            raise ModelError(f"param_weight must be > 0, got {self.param_weight!r}")
        if not self.newton_tol > 0:
            raise ModelError(f"newton_tol must be > 0, got {self.newton_tol!r}")
        if not 0 < self.max_turn <= math.pi:
            raise ModelError(f"max_turn must be in (0, pi], got {self.max_turn!r}")
        if not self.max_correction > 0:
            raise ModelError(f"max_correction must be > 0, got {self.max_correction!r}")
        if not self.growth > 1:
            raise ModelError(f"growth must be > 1, got {self.growth!r}")
        if self.lam_bounds is not None and not self.lam_bounds[0] < self.lam_bounds[1]:
            raise ModelError(f"lam_bounds must be (lo, hi) with lo < hi, got {self.lam_bounds!r}")
        if not self.locate_tol > 0:
            raise ModelError(f"locate_tol must be > 0, got {self.locate_tol!r}")


@dataclass(frozen=True)
class SpecialPoint:
    """A bifurcation located on the branch.

    Attributes
    ----------
    kind : str
        ``"fold"``, ``"branch-point"`` or a monitor's name (e.g. ``"period-doubling"``).
    lam : float
        Located parameter value.
    bracket : (float, float)
        Parameter values of the final bisection bracket.
    index : int
        Index of the accepted point just before it.
    x : ndarray
        The state at ``lam``.
    located : bool
        False when the bisection did not converge (``lam`` is then the bracket midpoint).
    ends : tuple of (ndarray, float), or None
        The states and parameter values at the two ends of the final bracket (the test
        function differs between them): what a classification of the event compares.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.continuation import continue_branch
    >>> # x^3 - x + lam = 0 folds at x = +-1 / sqrt 3, lam = x - x^3 = +-2 / (3 sqrt 3) = +-0.3849
    >>> fun = lambda x, l: (np.array([x[0]**3 - x[0] + l]), np.array([[3*x[0]**2 - 1]]), np.array([1.0]))
    >>> fold = continue_branch(fun, np.array([-1.3247]), -1.0, 1.0).special_points[0]
    >>> fold.kind, round(float(fold.lam), 4), round(float(fold.x[0]), 4), fold.located
    ('fold', 0.3849, 0.5774, True)
    """

    kind: str
    lam: float
    bracket: tuple[float, float]
    index: int
    x: NDArray[np.float64] = field(repr=False)
    located: bool = True
    ends: tuple[tuple[NDArray[np.float64], float], tuple[NDArray[np.float64], float]] | None = field(
        default=None, repr=False
    )


@dataclass(frozen=True)
class ContinuationResult:
    """A traced branch: every accepted point, whatever ended the run.

    Attributes
    ----------
    status : Status
        How the run ended (:data:`STATUS_MESSAGES`); ``success`` is True when it reached the
        end of the range (``complete``).
    message : str
    x : ndarray, shape (n_points, n)
    lam : ndarray, shape (n_points,)
    arclength : ndarray, shape (n_points,)
        Cumulative weighted arc length.
    tangent_lam : ndarray, shape (n_points,)
        Parameter component of the unit tangent (its sign changes at folds).
    newton_iterations : ndarray of int, shape (n_points,)
    residual_norm : ndarray, shape (n_points,)
        Scaled max-norm of R at each point.
    special_points : tuple of SpecialPoint
    monitors : dict of str to ndarray
        Values of the monitor functions at each point.
    n_rejected : int
        Rejected steps (corrector failure or too large a turn).
    n_kinks : int
        Steps accepted at a kink of the branch: the tangent turned by more than
        ``max_turn`` and the turn did not shrink when the step was halved (a
        piecewise-smooth branch, e.g. at contact onset), or still exceeded it at
        ``ds_min`` (a corner sharper than the smallest step).
    wall_time_s : float

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.continuation import continue_branch
    >>> # R = x - lam: the straight branch x = lam
    >>> res = continue_branch(lambda x, l: (x - l, np.eye(1), -np.ones(1)), np.zeros(1), 0.0, 1.0)
    >>> res.success, res.status, res.message
    (True, 'complete', 'reached the end of the parameter range')
    >>> res.n_points == res.lam.size, float(res.lam[-1]), bool(np.allclose(res.x[:, 0], res.lam))
    (True, 1.0, True)
    """

    status: Status
    message: str
    x: NDArray[np.float64]
    lam: NDArray[np.float64]
    arclength: NDArray[np.float64]
    tangent_lam: NDArray[np.float64]
    newton_iterations: NDArray[np.int64]
    residual_norm: NDArray[np.float64]
    special_points: tuple[SpecialPoint, ...]
    monitors: dict[str, NDArray[np.float64]]
    n_rejected: int
    n_kinks: int
    wall_time_s: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", Status(self.status))

    @property
    def success(self) -> bool:
        """True if the run reached the end of the range."""
        return self.status.success

    @property
    def n_points(self) -> int:
        """Number of accepted points."""
        return self.lam.size


def newton_fixed(fun: Residual, x0: NDArray, lam: float, tol: float, max_iter: int) -> tuple[NDArray, int, float, bool]:
    """Newton on R(x, lam) = 0 at fixed lam with a backtracking line search on ||R||.

    Returns (x, iterations, residual max-norm, converged); never raises on numerical failure.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.continuation import newton_fixed
    >>> fun = lambda x, l: (x**2 - l, np.diag(2 * x), -np.ones_like(x))     # x^2 = lam
    >>> x, iterations, residual, converged = newton_fixed(fun, np.array([1.0]), 2.0, 1e-12, 20)
    >>> round(float(x[0]), 12), iterations, converged
    (1.414213562373, 5, True)
    """
    x = np.array(x0, dtype=float)
    r, jx, _ = fun(x, lam)
    nr = float(np.max(np.abs(r))) if r.size else 0.0
    for it in range(1, max_iter + 1):
        if nr < tol:
            return x, it - 1, nr, True
        try:
            dx = scipy.linalg.solve(jx, -r, check_finite=False)
        except (scipy.linalg.LinAlgError, ValueError):
            return x, it, nr, False
        step = 1.0
        while step > 1e-4:
            xt = x + step * dx
            rt, jt, _ = fun(xt, lam)
            nt = float(np.max(np.abs(rt)))
            if np.isfinite(nt) and nt < (1 - 1e-4 * step) * nr or nt < tol:
                break
            step *= 0.5
        else:
            return x, it, nr, False
        x, r, jx, nr = xt, rt, jt, nt
    return x, max_iter, nr, nr < tol


def _tangent(jx: NDArray, jl: NDArray, prev: NDArray, weight: float) -> tuple[NDArray, float]:
    """Unit tangent (weighted) oriented along ``prev``, and sign(det) of the bordered matrix.

    The sign is that of the bordered matrix with the tangent itself as the last row, read
    off the one factorisation with ``prev`` as the last row: the two matrices differ by
    e_n (q - p)^T, so det([J; q]) = det([J; p]) q^T t0 with t0 = [J; p]^-1 e_n, and
    q^T t0 > 0 for q = W t (t a positive multiple of t0).
    """
    n = jx.shape[0]
    a = np.empty((n + 1, n + 1))
    a[:n, :n] = jx
    a[:n, n] = jl
    a[n, :] = prev
    return _tangent_from_lu(scipy.linalg.lu_factor(a, check_finite=False), weight)


def _tangent_from_lu(lu_piv: tuple[NDArray, NDArray], weight: float) -> tuple[NDArray, float]:
    """Tangent and det sign from the LU factors of a bordered matrix [J, dR/dlam; p^T]
    (any last row p with p^T t > 0: the previous tangent, or its weighted form)."""
    lu, piv = lu_piv
    n = lu.shape[0] - 1
    rhs = np.zeros(n + 1)
    rhs[n] = 1.0
    t = scipy.linalg.lu_solve((lu, piv), rhs, check_finite=False)
    t /= math.sqrt(float(t[:n] @ t[:n]) + (weight * t[n]) ** 2)
    sign = np.prod(np.sign(np.diag(lu))) * (-1) ** int(np.sum(piv != np.arange(n + 1)))
    return t, float(sign)


#: Corrector iterations without a new smallest residual after which it gives up: on the
#: exact contact laws a corrector that has lost the contact pattern cycles with a growing
#: residual (measured on B-WOT single-sided rattle: every corrector that failed at 15
#: iterations had stopped improving by its 4th-6th, every converging one improved within 2).
CORRECTOR_STALL = 3


def _corrector(
    fun: Residual, xp: NDArray, lp: float, t: NDArray, weight: float, tol: float, max_iter: int
) -> tuple[NDArray, float, int, float, bool, tuple | None]:
    """Newton on [R; t^T W (y - y_p)] = 0 from the predicted point (xp, lp).

    (A Krylov solve of the later iterations preconditioned by the first factorisation was
    tried: on B-WOT rattle GMRES needed more than 20 iterations for two steps in three,
    because the contact pattern, and with it the Jacobian, changes between iterates.)

    Returns (x, lam, iterations, residual, converged, lu): ``lu`` are the LU factors of the
    last bordered matrix factorised (at the iterate before the converged one; None if the
    predicted point needed no iteration), from which the caller reads the new tangent and
    the det sign without another factorisation: the Jacobian there differs from the one at
    the converged point by the last (quadratically small) correction only.
    """
    n = xp.size
    x, lam = xp.copy(), lp
    tw = t.copy()
    tw[n] *= weight**2
    nr = math.inf
    best, it_best = math.inf, 0
    lu = None
    for it in range(1, max_iter + 1):
        r, jx, jl = fun(x, lam)
        nr = float(np.max(np.abs(r)))
        if not np.isfinite(nr):
            return x, lam, it, nr, False, None
        g = float(tw[:n] @ (x - xp) + tw[n] * (lam - lp))
        if nr < tol and abs(g) < tol:
            return x, lam, it - 1, nr, True, lu
        if nr < best:
            best, it_best = nr, it
        elif it - it_best >= CORRECTOR_STALL:
            return x, lam, it, nr, False, None
        a = np.empty((n + 1, n + 1))
        a[:n, :n] = jx
        a[:n, n] = jl
        a[n, :] = tw
        try:
            lu = scipy.linalg.lu_factor(a, check_finite=False)
            dy = scipy.linalg.lu_solve(lu, -np.append(r, g), check_finite=False)
        except (scipy.linalg.LinAlgError, ValueError):
            return x, lam, it, nr, False, None
        if not np.all(np.isfinite(dy)):
            return x, lam, it, nr, False, None
        x = x + dy[:n]
        lam = lam + dy[n]
    r, _, _ = fun(x, lam)
    nr = float(np.max(np.abs(r)))
    return x, lam, max_iter, nr, nr < tol, lu


def continue_branch(
    fun: Residual,
    x0: NDArray,
    lam_start: float,
    lam_end: float,
    options: ContinuationOptions | None = None,
    monitors: dict[str, Callable[[NDArray, float], float]] | None = None,
    callback: Callable[[int, NDArray, float], bool | None] | None = None,
) -> ContinuationResult:
    """Trace the branch of R(x, lam) = 0 from ``lam_start`` towards ``lam_end``.

    Parameters
    ----------
    fun : callable
        ``fun(x, lam) -> (R, dR/dx, dR/dlam)``, shapes (n,), (n, n), (n,), in scaled variables.
    x0 : array_like, shape (n,)
        Initial guess at ``lam_start`` (corrected by Newton at fixed lam first).
    lam_start, lam_end : float
        Parameter span; the run ends when the branch reaches ``lam_end`` (the last point is
        corrected onto it exactly).
    options : ContinuationOptions, optional
    monitors : dict, optional
        ``name -> f(x, lam)``: scalar test functions; a sign change between two points (or,
        for an integer-valued function such as an unstable-multiplier count, any change)
        is located by bisection and reported as a special point of kind ``name``.
    callback : callable, optional
        ``callback(index, x, lam)`` after every accepted point; returning True stops the run
        (status ``stopped``).

    Returns
    -------
    ContinuationResult
        Never raises on numerical failure; KeyboardInterrupt ends the run with status ``interrupted``
        and the points traced so far.

    Examples
    --------
    >>> import numpy as np
    >>> fun = lambda x, l: (np.array([x[0]**3 - x[0] + l]), np.array([[3*x[0]**2 - 1]]), np.array([1.0]))
    >>> res = continue_branch(fun, np.array([-1.3247]), -1.0, 1.0)
    >>> res.success, [p.kind for p in res.special_points]
    (True, ['fold', 'fold'])
    """
    opt = options or ContinuationOptions()
    run = _Run(opt, dict(monitors or {}), callback, np.size(x0))
    direction = 1.0 if lam_end >= lam_start else -1.0
    lo, hi = opt.lam_bounds if opt.lam_bounds is not None else (min(lam_start, lam_end), max(lam_start, lam_end))
    try:
        x, it, nr, ok = newton_fixed(fun, np.asarray(x0, float), lam_start, opt.newton_tol, 4 * opt.newton_max_iter)
        if not ok:
            return run.finish(
                Status.START_FAILED, f"residual {nr:.3e} after {it} Newton iterations at lam={lam_start:g}"
            )
        _, jx, jl = fun(x, lam_start)
        prev = np.zeros(x.size + 1)
        prev[-1] = direction
        p = _Point(x, lam_start, *_tangent(jx, jl, prev, opt.param_weight))
        if run.accept(p, it, nr, 0.0):
            return run.finish(Status.STOPPED)
        ds = opt.ds
        for _ in range(opt.max_steps):
            if run.elapsed() > opt.max_wall_time:
                return run.finish(Status.TIMEOUT, f"after {run.n_points} points at lam={p.lam:g}")
            step = _step(fun, opt, p, ds, run)
            if isinstance(step, str):
                return run.finish(Status.STEP_TOO_SMALL, step)
            pn, itn, nrn, turn, ds = step
            # the end of the range: land exactly on lam_end
            if (pn.lam - lam_end) * direction >= 0 and (p.lam - lam_end) * direction < 0:
                landed = _land(fun, opt, p, pn, lam_end)
                if landed is not None:
                    pe, ite, nre = landed
                    seg = _distance(p, pe, opt.param_weight)
                    _detect(fun, opt, run, p, pe, seg)
                    run.accept(pe, ite, nre, seg)
                    return run.finish(Status.COMPLETE)
            seg = _distance(p, pn, opt.param_weight)
            _detect(fun, opt, run, p, pn, seg)
            stop = run.accept(pn, itn, nrn, seg)
            p = pn
            if stop:
                return run.finish(Status.STOPPED)
            stuck = _stuck(run.specials, p.lam)
            if stuck:
                return run.finish(Status.STUCK, stuck)
            if not lo - 1e-12 * max(1.0, abs(lo)) <= p.lam <= hi + 1e-12 * max(1.0, abs(hi)):
                return run.finish(Status.OUT_OF_BOUNDS, f"lam={p.lam:g} outside [{lo:g}, {hi:g}]")
            factor = opt.target_iterations / max(itn, 1)
            if turn > 0:
                factor = min(factor, 0.5 * opt.max_turn / turn)
            ds = min(opt.ds_max, ds * min(opt.growth, max(0.5, factor)))
        return run.finish(Status.MAX_STEPS, f"{opt.max_steps} steps, last lam={p.lam:g}")
    except KeyboardInterrupt:
        return run.finish(Status.INTERRUPTED, f"after {run.n_points} points")


@dataclass(frozen=True, eq=False)
class _Point:
    """A point on the branch: state, parameter, unit tangent, and sign(det) of the bordered matrix."""

    x: NDArray[np.float64]
    lam: float
    t: NDArray[np.float64]
    det: float


def _distance(a: _Point, b: _Point, weight: float) -> float:
    return math.sqrt(float((b.x - a.x) @ (b.x - a.x)) + (weight * (b.lam - a.lam)) ** 2)


class _Run:
    """The record of a continuation run: every accepted point, the monitors, the special points."""

    def __init__(self, opt: ContinuationOptions, monitors: dict, callback, n: int) -> None:
        self.opt, self.monitors, self.callback, self.n = opt, monitors, callback, n
        self.t_start = time.perf_counter()
        self.xs, self.lams, self.arcs, self.tls, self.its, self.res = [], [], [], [], [], []
        self.mon_vals: dict[str, list] = {k: [] for k in monitors}
        self.specials: list[SpecialPoint] = []
        self.n_rejected = self.n_kinks = 0

    @property
    def n_points(self) -> int:
        return len(self.lams)

    def elapsed(self) -> float:
        return time.perf_counter() - self.t_start

    def accept(self, p: _Point, it: int, nr: float, ds: float) -> bool:
        """Record an accepted point; True when the callback asks to stop."""
        self.xs.append(p.x)
        self.lams.append(p.lam)
        self.arcs.append(self.arcs[-1] + ds if self.arcs else 0.0)
        self.tls.append(float(p.t[-1]))
        self.its.append(it)
        self.res.append(nr)
        for k, f in self.monitors.items():
            self.mon_vals[k].append(f(p.x, p.lam))
        return bool(self.callback is not None and self.callback(self.n_points - 1, p.x, p.lam))

    def finish(self, status: Status, detail: str = "") -> ContinuationResult:
        n = self.n_points
        return ContinuationResult(
            status=status,
            message=STATUS_MESSAGES[status] + (f": {detail}" if detail else ""),
            x=np.array(self.xs).reshape(n, -1) if n else np.zeros((0, self.n)),
            lam=np.array(self.lams),
            arclength=np.array(self.arcs),
            tangent_lam=np.array(self.tls),
            newton_iterations=np.array(self.its, dtype=np.int64),
            residual_norm=np.array(self.res),
            special_points=tuple(self.specials),
            monitors={k: np.array(v, dtype=float) for k, v in self.mon_vals.items()},
            n_rejected=self.n_rejected,
            n_kinks=self.n_kinks,
            wall_time_s=self.elapsed(),
        )


def _step(fun: Residual, opt: ContinuationOptions, p: _Point, ds: float, run: _Run):
    """One predictor-corrector step from ``p`` with step-size control.

    The step is halved while the corrector fails, jumps (moves more than ``max_correction``
    step lengths) or the tangent turns by more than ``max_turn``; a turn that does not shrink
    with the step, or persists at ``ds_min``, is accepted as a kink of a piecewise-smooth
    branch. Returns (point, iterations, residual, turn, ds), or the reason (str) when the
    step fell below ``ds_min``."""
    n, w = p.x.size, opt.param_weight
    turn_rejected = math.inf  # turn of the last step rejected for its turn alone
    while True:
        xp, lp = p.x + ds * p.t[:n], p.lam + ds * p.t[n]
        xn, ln, itn, nrn, ok, lu = _corrector(fun, xp, lp, p.t, w, opt.newton_tol, opt.newton_max_iter)
        turn = corr = math.inf
        if ok:
            if lu is not None:
                tn, det_n = _tangent_from_lu(lu, w)
            else:
                _, jx, jl = fun(xn, ln)
                tn, det_n = _tangent(jx, jl, p.t, w)
            cosang = float(tn[:n] @ p.t[:n] + w**2 * tn[n] * p.t[n])
            turn = math.acos(max(-1.0, min(1.0, cosang)))
            corr = math.sqrt(float((xn - xp) @ (xn - xp)) + (w * (ln - lp)) ** 2) / ds
        close = ok and corr <= opt.max_correction
        if close and turn <= opt.max_turn:
            return _Point(xn, ln, tn, det_n), itn, nrn, turn, ds
        # the turn did not shrink with the step: a kink of a piecewise-smooth branch (contact
        # onset, grazing), not curvature; or still turning at the smallest step: a corner
        # sharper than ds_min (a nearly nonsmooth law) with the corrector converged close to
        # the predictor, so the point is on the branch. Either is accepted as a kink.
        if close and (turn > 0.7 * turn_rejected or 0.5 * ds < opt.ds_min):
            run.n_kinks += 1
            return _Point(xn, ln, tn, det_n), itn, nrn, turn, ds
        if close:
            turn_rejected = turn
        run.n_rejected += 1
        ds *= 0.5
        if ds < opt.ds_min:
            if not ok:
                why = "corrector failed"
            elif turn > opt.max_turn:
                why = f"tangent turned {turn:.2f} rad"
            else:
                why = f"corrector moved {corr:.2f} step lengths"
            return (
                f"{why} at lam={p.lam:g} (ds_min={opt.ds_min:g}); try a smaller ds_min, "
                "a looser newton_tol or more harmonics"
            )


def _land(fun: Residual, opt: ContinuationOptions, p: _Point, pn: _Point, lam_end: float):
    """The point at exactly ``lam_end`` between ``p`` and ``pn`` (Newton at fixed lam from the
    linear interpolation); (point, iterations, residual) or None when it does not converge."""
    frac = (lam_end - p.lam) / (pn.lam - p.lam)
    xe, ite, nre, oke = newton_fixed(fun, p.x + frac * (pn.x - p.x), lam_end, opt.newton_tol, 2 * opt.newton_max_iter)
    if not oke:
        return None
    _, jx, jl = fun(xe, lam_end)
    return _Point(xe, lam_end, *_tangent(jx, jl, p.t, opt.param_weight)), ite, nre


def _stuck(specials: list[SpecialPoint], lam: float) -> str:
    """Why the run is stuck (STUCK_FOLDS folds in a row within STUCK_LAM), or ""."""
    last = specials[-STUCK_FOLDS:]
    if len(last) == STUCK_FOLDS and all(q.kind == "fold" for q in last):
        span = max(q.lam for q in last) - min(q.lam for q in last)
        if span <= STUCK_LAM * max(1.0, abs(lam)):
            return f"{STUCK_FOLDS} folds in a row within {span:.1e} of lam={lam:g}"
    return ""


def _detect(fun: Residual, opt: ContinuationOptions, run: _Run, p0: _Point, p1: _Point, seg: float) -> None:
    """Check the test functions between two accepted points and locate each sign change."""
    tests: list[tuple[str, Callable[[NDArray, float, NDArray, float], float], float, float]] = []
    fold = opt.detect_folds and p0.t[-1] * p1.t[-1] < 0
    if fold:
        tests.append(("fold", lambda x, lam, t, d: t[-1], p0.t[-1], p1.t[-1]))
    if opt.detect_branch_points and p0.det * p1.det < 0 and not fold:
        tests.append(("branch-point", lambda x, lam, t, d: d, p0.det, p1.det))
    for name, f in run.monitors.items():
        v0 = run.mon_vals[name][-1] if run.mon_vals[name] else None
        v1 = f(p1.x, p1.lam)
        if v0 is not None and _changed(v0, v1):
            tests.append((name, lambda x, lam, t, d, f=f: f(x, lam), v0, v1))
    for name, g, g0, g1 in tests:
        run.specials.append(_bisect(fun, opt, name, g, (p0, g0), (p1, g1), run.n_points - 1, seg))


def _changed(a: float, b: float) -> bool:
    """A test-function event: a sign change of a real test function, or any change of an
    integer-valued (discrete state) one."""
    if isinstance(a, (int, np.integer)) and isinstance(b, (int, np.integer)):
        return a != b
    return float(a) * float(b) < 0


def _bisect(fun, opt: ContinuationOptions, name: str, g, start, end, index: int, seg: float) -> SpecialPoint:
    """Bisection in the step length from ``start`` along its tangent until the parameter bracket
    is small; ``start`` and ``end`` are (point, test value)."""
    (p0, g0), (p1, _) = start, end
    a, b = 0.0, seg
    la, lb, xa, xb = p0.lam, p1.lam, p0.x, p1.x
    n = p0.x.size

    def special(located: bool) -> SpecialPoint:
        return SpecialPoint(
            name, 0.5 * (la + lb), (min(la, lb), max(la, lb)), index, 0.5 * (xa + xb), located, ((xa, la), (xb, lb))
        )

    for _ in range(60):
        # both brackets must be small: near a fold lam(s) is flat, so only the arc length
        # bracket says how far the located point is from it
        if abs(lb - la) < opt.locate_tol and b - a < opt.locate_tol:
            break
        m = 0.5 * (a + b)
        xm, lm, _, _, ok, _ = _corrector(
            fun, p0.x + m * p0.t[:n], p0.lam + m * p0.t[n], p0.t, opt.param_weight, opt.newton_tol, opt.newton_max_iter
        )
        if not ok:
            return special(False)
        _, jx, jl = fun(xm, lm)
        tm, dm = _tangent(jx, jl, p0.t, opt.param_weight)
        gm = g(xm, lm, tm, dm)
        if not _changed(g0, gm):
            a, la, xa, g0 = m, lm, xm, gm
        else:
            b, lb, xb = m, lm, xm
    return special(abs(lb - la) < opt.locate_tol and b - a < opt.locate_tol)
