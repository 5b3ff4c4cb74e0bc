"""The continuation run along a branch: steps, step control, landing on the end, stuck detection and
the location of special points by bisection along the arc."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hbtool.solvers.continuation.arclength import corrector, newton_fixed, tangent, tangent_from_lu
from hbtool.solvers.continuation.options import ContinuationOptions
from hbtool.solvers.continuation.results import STATUS_MESSAGES, ContinuationResult, Residual, SpecialPoint
from hbtool.status import Status

#: A run ends with status ``stuck`` when this many special points in a row are folds located within
#: :data:`STUCK_LAM` (relative) of each other: at a corner of a nearly nonsmooth branch the
#: corrector can accept a kink at ds_min, the tangent flips, and the branch is traced back and
#: forth over the same point (C-coast, exact contact law, from 1600 r/min down: 404 folds
#: within 2e-3 r/min of 1536.6 r/min until the wall-time budget ran out).
STUCK_FOLDS = 8


STUCK_LAM = 1e-5


def continue_branch(
    fun: Residual,
    x0: NDArray,
    lam_start: float,
    lam_end: float,
    options: ContinuationOptions | None = None,
    monitors: dict[str, Callable[[NDArray, float], float]] | None = None,
    callback: Callable[[int, NDArray, float], bool | None] | None = None,
    events: dict[str, Callable[[NDArray, float], float]] | None = None,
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
    events : dict, optional
        ``name -> g(x, lam)``: real test functions whose sign changes are located (parameter
        bracket below ``locate_tol``) and whose two bracket ends become points of the branch,
        so that what changes there (e.g. a contact pattern) changes at a located parameter
        value whatever the step; reported as special points of kind ``name``.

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
    clash = set(monitors or {}) & set(events or {})
    if clash:
        raise ValueError(f"names used both as monitor and as event: {sorted(clash)}")
    run = _Run(opt, {**(monitors or {}), **(events or {})}, callback, np.size(x0), set(events or {}))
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
        p = _Point(x, lam_start, *tangent(jx, jl, prev, opt.param_weight))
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
                    last, _ = _detect(fun, opt, run, p, pe, _distance(p, pe, opt.param_weight))
                    run.accept(pe, ite, nre, _distance(last, pe, opt.param_weight))
                    return run.finish(Status.COMPLETE)
            # the other end of the range (a branch that turned in lam): land exactly on it too
            bound = lo if pn.lam < lo else hi if pn.lam > hi else None
            if bound is not None and lo <= p.lam <= hi and bound != lam_end:
                landed = _land(fun, opt, p, pn, bound)
                if landed is not None:
                    pe, ite, nre = landed
                    last, _ = _detect(fun, opt, run, p, pe, _distance(p, pe, opt.param_weight))
                    run.accept(pe, ite, nre, _distance(last, pe, opt.param_weight))
                    return run.finish(Status.OUT_OF_BOUNDS, f"came back to the end of the range at lam={bound:g}")
            last, stop_at_event = _detect(fun, opt, run, p, pn, _distance(p, pn, opt.param_weight))
            stop = run.accept(pn, itn, nrn, _distance(last, pn, opt.param_weight)) or stop_at_event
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

    def __init__(self, opt: ContinuationOptions, monitors: dict, callback, n: int, events: set[str]) -> None:
        self.opt, self.monitors, self.callback, self.n, self.events = opt, monitors, callback, n, events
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
        xn, ln, itn, nrn, ok, lu = corrector(fun, xp, lp, p.t, w, opt.newton_tol, opt.newton_max_iter)
        turn = corr = math.inf
        if ok:
            if lu is not None:
                tn, det_n = tangent_from_lu(lu, w)
            else:
                _, jx, jl = fun(xn, ln)
                tn, det_n = tangent(jx, jl, p.t, w)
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
    return _Point(xe, lam_end, *tangent(jx, jl, p.t, opt.param_weight)), ite, nre


def _stuck(specials: list[SpecialPoint], lam: float) -> str:
    """Why the run is stuck (STUCK_FOLDS folds in a row within STUCK_LAM), or ""."""
    last = specials[-STUCK_FOLDS:]
    if len(last) == STUCK_FOLDS and all(q.kind == "fold" for q in last):
        span = max(q.lam for q in last) - min(q.lam for q in last)
        if span <= STUCK_LAM * max(1.0, abs(lam)):
            return f"{STUCK_FOLDS} folds in a row within {span:.1e} of lam={lam:g}"
    return ""


def _detect(fun: Residual, opt: ContinuationOptions, run: _Run, p0: _Point, p1: _Point, seg: float):
    """Check the test functions between two accepted points and locate each sign change; the
    bracket ends of located events are accepted as points (in arc order). Returns the last
    point accepted (``p0`` when none) and whether a callback asked to stop."""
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
    inserted: list[tuple[float, _Point, int, float]] = []  # (arc from p0, point, iterations, residual)
    for name, g, g0, g1 in tests:
        special, ends = _bisect(fun, opt, name, g, (p0, g0), (p1, g1), run.n_points - 1, seg, name in run.events)
        run.specials.append(special)
        if name in run.events:  # also a bracket not narrowed to locate_tol: its ends are on the branch
            inserted += ends
    last, stop = p0, False
    for _, q, it, nr in sorted(inserted, key=lambda e: e[0]):
        if q is p0 or q is p1 or _distance(last, q, opt.param_weight) == 0.0:
            continue
        stop = run.accept(q, it, nr, _distance(last, q, opt.param_weight)) or stop
        last = q
    return last, stop


def _changed(a: float, b: float) -> bool:
    """A test-function event: a sign change of a real test function, or any change of an
    integer-valued (discrete state) one."""
    if isinstance(a, (int, np.integer)) and isinstance(b, (int, np.integer)):
        return a != b
    return float(a) * float(b) < 0


def _bisect(fun, opt: ContinuationOptions, name: str, g, start, end, index: int, seg: float, event: bool = False):
    """Bisection in the step length from ``start`` along its tangent until the parameter bracket
    is small; ``start`` and ``end`` are (point, test value). Returns the special point and the
    bracket ends as (arc parameter, point, corrector iterations, residual)."""
    (p0, g0), (p1, _) = start, end
    a, b = 0.0, seg
    pa, pb = (p0, 0, 0.0), (p1, 0, 0.0)
    la, lb, xa, xb = p0.lam, p1.lam, p0.x, p1.x
    n = p0.x.size

    def done() -> bool:
        # both brackets must be small: near a fold lam(s) is flat, so only the arc length
        # bracket says how far the located point is from it; an event only needs its parameter
        return abs(lb - la) < opt.locate_tol and (event or b - a < opt.locate_tol)

    def special(located: bool):
        return SpecialPoint(
            name, 0.5 * (la + lb), (min(la, lb), max(la, lb)), index, 0.5 * (xa + xb), located, ((xa, la), (xb, lb))
        ), ((a, *pa), (b, *pb))

    for _ in range(60):
        if done():
            break
        # a continuation step from the bracket end a along its own tangent (half the bracket,
        # else a quarter): after a long step, p0's tangent extrapolated to the middle of a
        # narrowed bracket, or the chord, can be too far off the branch for the corrector
        for frac in (0.5, 0.25):
            m = a + frac * (b - a)
            ta = pa[0].t
            xm, lm, itm, nrm, ok, _ = corrector(
                fun,
                xa + (m - a) * ta[:n],
                la + (m - a) * ta[n],
                ta,
                opt.param_weight,
                opt.newton_tol,
                opt.newton_max_iter,
            )
            if ok:
                break
        if not ok:
            return special(False)
        _, jx, jl = fun(xm, lm)
        tm, dm = tangent(jx, jl, p0.t, opt.param_weight)
        gm = g(xm, lm, tm, dm)
        if not _changed(g0, gm):
            a, la, xa, g0, pa = m, lm, xm, gm, (_Point(xm, lm, tm, dm), itm, nrm)
        else:
            b, lb, xb, pb = m, lm, xm, (_Point(xm, lm, tm, dm), itm, nrm)
    return special(done())
