"""Periodic orbits of piecewise-linear systems by shooting on the exact one-period map, and
their branches by continuation in the parameter, through folds.

Shooting solves P(y) - y = 0 by Newton's method with the exact monodromy matrix of
:class:`~hbtool.solvers.piecewise.flow.PiecewiseLinearFlow` (its propagators and saltation
matrices), so the Jacobian is exact and the Floquet multipliers of the converged orbit are the
monodromy's eigenvalues at no extra cost.

The continuation is in the natural parameter with a secant predictor through the last two
orbits (shooting at a fixed parameter), the step grown or shrunk with the Newton iterations and
halved where shooting fails. Where the step falls below ``FOLD_STEP`` (a fold: the orbit no
longer moves with the parameter) the branch is parametrised locally instead: in the scaled
unknowns u = (y / scale, lambda / parameter_scale) the corrector holds the state component the
tangent moves most (the null vector of [dR/dy, dR/dlambda] at the last orbit, oriented by the
secant), with lambda an unknown (dP/dlambda from a forward difference, one extra period per
iteration), until lambda's share of the step is back above ``PARAMETER_SHARE``.
Folds are where the parameter's direction reverses.

A pseudo-arc-length corrector was tried first and measured: on B-WOT the branch's tangent jumps
at every contact onset (the laws' kinks), so a turn limit stalled it at 1311 r/min after 376
points, where this continuation needs 85 points for 1000-4000 r/min.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hbtool.exceptions import ModelError
from hbtool.solvers.piecewise.flow import PeriodResult, PiecewiseLinearFlow, PropagationError

#: Scaled closure max |P(y) - y| / scale below which an orbit is converged.
DEFAULT_TOL = 1e-10
#: At a fold, the parameter is held again once its share of the secant is at least this.
PARAMETER_SHARE = 0.2
#: A natural step below this [parameter units] makes the corrector hold a state instead.
FOLD_STEP = 0.05
#: An orbit farther from the predictor than this many predictor steps is another branch's.
JUMP = 2.0


@dataclass(frozen=True, eq=False)
class ShootingPoint:
    """A periodic orbit found by shooting.

    Attributes
    ----------
    parameter : float
        The continuation parameter (e.g. engine speed [r/min]).
    state : ndarray, shape (2 n,)
        [q, qdot] at t = 0 (excitation phase 0).
    monodromy : ndarray, shape (2 n, 2 n)
    closure : float
        max |P(y) - y| / scale at the last iterate (dimensionless).
    iterations : int
        Newton iterations.
    orbit : PeriodResult or None
        The last iterate's recorded period(s) (its samples and accelerations: the orbit's outputs
        without propagating it again).
    period_multiple : int
        The orbit's period in excitation periods (the map shot: P^period_multiple).
    multipliers : ndarray of complex
        Floquet multipliers, by decreasing modulus.
    """

    parameter: float
    state: NDArray[np.float64]
    monodromy: NDArray[np.float64]
    closure: float
    iterations: int
    orbit: PeriodResult | None = None
    period_multiple: int = 1
    multipliers: NDArray[np.complex128] = field(init=False)

    def __post_init__(self) -> None:
        mu = np.linalg.eigvals(self.monodromy)
        object.__setattr__(self, "multipliers", mu[np.argsort(-np.abs(mu))])

    @property
    def max_multiplier(self) -> float:
        """Largest Floquet multiplier modulus."""
        return float(np.abs(self.multipliers[0]))

    @property
    def stable(self) -> bool:
        """All multipliers inside the unit circle."""
        return self.max_multiplier < 1.0


def shoot(
    flow: PiecewiseLinearFlow,
    start: ArrayLike,
    parameter: float = math.nan,
    *,
    tol: float = DEFAULT_TOL,
    max_iterations: int = 12,
    deadline: float = math.inf,
    period_multiple: int = 1,
) -> tuple[ShootingPoint | None, str]:
    """Newton's method on P(y) = y from ``start`` (module docstring); on P^m(y) = y with
    ``period_multiple`` m > 1 (an orbit of m excitation periods: found only when the start is
    nearer to it than to the T-orbit, which is a root too; :func:`doubled_orbit`).

    Returns
    -------
    (ShootingPoint or None, message)
        None when it did not converge; the message says why.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import Backlash
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.piecewise import PiecewiseLinearFlow, shoot
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                        elements=(Backlash([1.0], 4.0, 0.5),),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> point, message = shoot(PiecewiseLinearFlow(osc, 1.2, steps=256), np.zeros(2))
    >>> message, point.stable, point.iterations < 12
    ('converged', True, True)
    """
    _period_multiple(period_multiple)
    y = np.asarray(start, float).copy()
    scale = flow.state_scale
    closure = math.inf
    for it in range(max_iterations + 1):
        try:
            res = flow.periods(y, period_multiple, record=True, deadline=deadline)
        except (PropagationError, ModelError) as exc:  # incl. a mode too stiff for the grid
            return None, f"propagation failed at iteration {it}: {exc}"
        r = res.state - y
        closure = float(np.max(np.abs(r) / scale))
        if closure < tol:
            return ShootingPoint(float(parameter), y, res.monodromy, closure, it, res, period_multiple), "converged"
        if it == max_iterations:
            break
        try:
            dy = np.linalg.solve(res.monodromy - np.eye(y.size), -r)
        except np.linalg.LinAlgError:
            return None, "singular P - I (a multiplier at +1: a fold)"
        y = y + dy
    return None, f"no convergence in {max_iterations} iterations (closure {closure:.1e})"


@dataclass(frozen=True, eq=False)
class ExactBranch:
    """A branch traced by :func:`continue_exact`.

    Attributes
    ----------
    points : list of ShootingPoint
        In the order traced.
    status : str
        ``"complete"`` (reached the range's end), ``"stalled"`` (the step fell below its
        minimum, or the branch turned back out of the range), ``"failed"`` (no orbit at the
        start), ``"timeout"`` or ``"interrupted"``.
    message : str
    folds : list of float
        Parameters where the branch turned (lambda's secant component changed sign).
    periods : int
        One-period propagations made.
    """

    points: list[ShootingPoint]
    status: str
    message: str
    folds: list[float]
    periods: int


def _check_arguments(start: float, stop: float, step: float, min_step: float, max_step: float, scale: float,
                     multiple) -> int:  # fmt: skip
    """Raise on bad continuation arguments; returns the period multiple as an int."""
    if not (math.isfinite(start) and math.isfinite(stop)) or start == stop:
        raise ModelError("the continuation needs two different finite parameter values")
    if not 0 < min_step <= step <= max_step:
        raise ModelError(f"need 0 < min_step <= step <= max_step, got {min_step}, {step}, {max_step}")
    if not (math.isfinite(scale) and scale > 0):
        raise ModelError(f"parameter_scale must be a finite number > 0, got {scale!r}")
    return _period_multiple(multiple)


def _period_multiple(value) -> int:
    """``value`` as a period multiple (an integer >= 1; ModelError otherwise)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ModelError(f"period_multiple must be an integer >= 1, got {value!r}")
    return int(value)


def _natural_predictor(last: list[NDArray], d: NDArray, target: float) -> NDArray:
    """The orbit predicted at the scaled parameter ``target`` from the last (up to three) scaled
    points: along the secant ``d``, or by the parabola through three points where their
    parameters are monotone (one Newton iteration fewer on a smooth stretch)."""
    u = last[-1]
    pred = u + d * ((target - u[-1]) / d[-1])
    pred[-1] = target
    if len(last) == 3:
        p0, p1, p2 = (v[-1] for v in last)
        ratio = (p2 - p1) / (p1 - p0) if p1 != p0 else 0.0
        # monotone speeds, steps of comparable size (not the sqrt-shaped stretch just past a fold)
        if 0.25 <= ratio <= 4.0 and (target - p2) * (p2 - p1) > 0:
            w0 = (target - p1) * (target - p2) / ((p0 - p1) * (p0 - p2))
            w1 = (target - p0) * (target - p2) / ((p1 - p0) * (p1 - p2))
            w2 = (target - p0) * (target - p1) / ((p2 - p0) * (p2 - p1))
            pred[:-1] = w0 * last[0][:-1] + w1 * last[1][:-1] + w2 * last[2][:-1]
    return pred


def _secant(u: NDArray, previous: NDArray | None, direction: float) -> NDArray | None:
    """The unit secant from the previous point (the parameter's direction at the first; None
    when the two points coincide)."""
    if previous is None:
        d = np.zeros(u.size)
        d[-1] = direction
        return d
    d = u - previous
    norm = float(np.linalg.norm(d))
    return d / norm if math.isfinite(norm) and norm > 0.0 else None


class _Corrector:
    """The continuation's corrector in the scaled unknowns u = (y / scale, lambda / ps): one-period
    propagations (the flows of the last few parameters cached), Newton with a held component,
    and the branch's tangent."""

    def __init__(self, flow_at, scale: NDArray, ps: float, tol: float, max_iterations: int, deadline: float,
                 multiple: int = 1):  # fmt: skip
        self.flow_at, self.scale, self.ps, self.tol, self.multiple = flow_at, scale, ps, tol, multiple
        self.max_iterations, self.deadline = max_iterations, deadline
        self.m = scale.size
        self.count = 0
        self._flows: dict[float, PiecewiseLinearFlow] = {}

    def period(self, p: float, y: NDArray, record: bool = False):
        self.count += 1
        if p not in self._flows:
            if len(self._flows) > 3:  # the corrector's last parameters (each flow holds its mode tables)
                self._flows.clear()
            self._flows[p] = self.flow_at(p)
        return self._flows[p].periods(y, self.multiple, record=record, deadline=self.deadline)

    def scaled(self, pt: ShootingPoint) -> NDArray:
        return np.concatenate([pt.state / self.scale, [pt.parameter / self.ps]])

    def _jacobians(self, p: float, y: NDArray, res) -> tuple[NDArray, NDArray]:
        """Scaled dR/dy (from the monodromy) and dR/dlambda (a forward difference)."""
        sc, ps = self.scale, self.ps
        jy = (res.monodromy - np.eye(self.m)) * sc[None, :] / sc[:, None]
        dp = 1e-7 * ps
        moved = self.period(p + dp, y)
        return jy, (moved.state - res.state) / dp / sc * ps

    def correct(self, pred: NDArray, held: int) -> tuple[ShootingPoint | None, str]:
        """Newton on P(y) = y with component ``held`` of u fixed at the predictor's."""
        u, m, sc, ps = pred.copy(), self.m, self.scale, self.ps
        for it in range(self.max_iterations + 1):
            p, y = u[-1] * ps, u[:-1] * sc
            try:
                res = self.period(p, y, record=True)
                r = (res.state - y) / sc
                if np.max(np.abs(r)) < self.tol:
                    closure = float(np.max(np.abs(r)))
                    return ShootingPoint(p, y, res.monodromy, closure, it, res, self.multiple), "converged"
                if it == self.max_iterations:
                    break
                if held == m:  # lambda held: shooting at a fixed parameter
                    jy = (res.monodromy - np.eye(m)) * sc[None, :] / sc[:, None]
                    u[:-1] += np.linalg.solve(jy, -r)
                    continue
                jy, jp = self._jacobians(p, y, res)
                u[np.arange(m + 1) != held] += np.linalg.solve(
                    np.delete(np.hstack([jy, jp[:, None]]), held, axis=1), -r
                )
            except (PropagationError, ModelError) as exc:  # a trial parameter outside the model's range too
                return None, str(exc)
            except np.linalg.LinAlgError:
                return None, "singular corrector"
        return None, f"no convergence in {self.max_iterations} iterations"

    def predict(self, points: list[ShootingPoint], d: NDArray, held: int, h: float, stop: float, direction: float):
        """(direction, held component, predicted u) of the next point: along the tangent of the
        last orbit where a state is held (at a fold the secant lags the turning branch), else
        by :func:`_natural_predictor` to the scaled parameter h beyond, clipped to ``stop``."""
        u = self.scaled(points[-1])
        if held != self.m:
            d = self.tangent(points[-1], d)
            held = int(np.argmax(np.abs(d[:-1])))
        if held != self.m:
            return d, held, u + d * (h / abs(d[held]))
        target = u[-1] + math.copysign(h, d[-1])
        target = min(target, stop) if direction > 0 else max(target, stop)
        return d, held, _natural_predictor([self.scaled(q) for q in points[-3:]], d, target)

    def tangent(self, pt: ShootingPoint, orient: NDArray) -> NDArray:
        """Unit null vector of [dR/dy, dR/dlambda] at an orbit, oriented along ``orient``
        (``orient`` itself when it cannot be computed)."""
        try:
            jy, jp = self._jacobians(pt.parameter, pt.state, PeriodResult(pt.state, pt.monodromy, 0, 0))
            a = np.vstack([np.hstack([jy, jp[:, None]]), orient[None, :]])
            b = np.zeros(self.m + 1)
            b[-1] = 1.0
            t = np.linalg.solve(a, b)
        except (PropagationError, ModelError, np.linalg.LinAlgError):
            return orient
        norm = float(np.linalg.norm(t))
        return t / norm if math.isfinite(norm) and norm > 0 else orient


def continue_exact(
    flow_at: Callable[[float], PiecewiseLinearFlow],
    start: ArrayLike,
    parameter_start: float,
    parameter_stop: float,
    *,
    step: float = 5.0,
    min_step: float = 1e-3,
    max_step: float = 50.0,
    parameter_scale: float = 100.0,
    tol: float = DEFAULT_TOL,
    max_iterations: int = 8,
    max_points: int = 20000,
    max_wall_time: float = math.inf,
    progress: Callable[[float], None] | None = None,
    period_multiple: int = 1,
    stop_when: Callable[[list[ShootingPoint]], bool] | None = None,
    accept: Callable[[ShootingPoint], bool] | None = None,
) -> ExactBranch:
    """Trace the periodic orbit from ``start`` at ``parameter_start`` to ``parameter_stop``
    (module docstring), through folds.

    Parameters
    ----------
    flow_at : callable
        parameter -> the exact flow of the system there.
    start : array_like, shape (2 n,)
        A state near the orbit at ``parameter_start`` (e.g. an HB orbit at t = 0).
    step, min_step, max_step : float
        First, smallest and largest step of the held component, in parameter units (a state
        component's step is measured on the same scale: parameter_scale per scaled unit).
    parameter_scale : float
        Parameter units per scaled unit.
    tol, max_iterations
        The corrector's closure tolerance and iterations per point.
    max_points : int
        Points past which the branch ends (status ``stalled``).
    max_wall_time : float
        Budget [s] (status ``timeout`` past it, with the points traced so far).
    progress : callable, optional
        Called with each new point's parameter.
    period_multiple : int
        The branch's period in excitation periods (2: a period-doubled branch, started on one
        of its orbits, e.g. from :func:`doubled_orbit`).
    stop_when : callable, optional
        Called with the points after each new one; True ends the branch there (status
        ``"stopped"``), e.g. where a period-doubled branch has merged back into the T-branch.
    accept : callable, optional
        A corrected orbit it returns False for is another branch's: the step is halved as for a
        failed correction (e.g. a period-2 branch's corrector landing on the T-orbit).

    Returns
    -------
    ExactBranch
    """
    mult = _check_arguments(parameter_start, parameter_stop, step, min_step, max_step, parameter_scale, period_multiple)
    deadline = time.perf_counter() + max_wall_time
    direction = 1.0 if parameter_stop > parameter_start else -1.0
    ps = float(parameter_scale)
    p0 = parameter_start
    first, msg = shoot(flow_at(p0), start, p0, tol=tol, deadline=deadline, period_multiple=mult)
    if first is None:
        return ExactBranch([], "failed", f"no orbit at the start: {msg}", [], mult * (1 + max_iterations))
    cor = _Corrector(flow_at, flow_at(parameter_start).state_scale, ps, tol, max_iterations, deadline, mult)
    cor.count += 1 + first.iterations
    m, scaled, correct = cor.m, cor.scaled, cor.correct
    points, folds = [first], []
    h = float(step) / ps  # natural: the parameter's step; at a fold: the held state's step
    held = m
    status, message = "stalled", ""
    try:
        while True:
            if len(points) >= max_points:
                message = f"{max_points} points"
                break
            if time.perf_counter() > deadline:
                status, message = "timeout", f"time budget of {max_wall_time:.0f} s exceeded"
                break
            u = scaled(points[-1])
            d = _secant(u, scaled(points[-2]) if len(points) > 1 else None, direction)
            if d is None:
                message = f"the branch stopped moving at {points[-1].parameter:.6g}"
                break
            d, held, pred = cor.predict(points, d, held, h, parameter_stop / ps, direction)
            new, msg = correct(pred, held)
            if new is not None and held != m and np.max(np.abs(scaled(new) - pred)) > JUMP * np.max(np.abs(pred - u)):
                # with a state held the parameter is free: Newton can land on a far part of the
                # branch (measured on A-coast: from 1869 to 2380 r/min in one step, the stretch
                # between skipped)
                new, msg = None, "the corrected orbit is far from the predictor (another part of the branch)"
            if new is None and held == m and len(points) > 1:
                # near a fold the secant is steeper than the branch ahead: the last orbit itself,
                # unless that lands on another branch (far off the secant's prediction)
                flat = u.copy()
                flat[-1] = pred[-1]
                new, msg = correct(flat, held)
                if new is not None and np.max(np.abs(scaled(new) - pred)) > JUMP * np.max(np.abs(pred - u)):
                    new, msg = None, "the last orbit converged to another branch"
            if new is not None and accept is not None and not accept(new):
                new, msg = None, f"the orbit at {new.parameter:.6g} is another branch's"
            if new is None:
                h *= 0.5
                if held == m and h * ps < FOLD_STEP and len(points) > 1:
                    # the parameter no longer moves the orbit: hold the state the secant moves most
                    held = int(np.argmax(np.abs(d[:-1])))
                    h = abs(u[held] - scaled(points[-2])[held])
                    continue
                if h * ps < min_step:
                    message = f"step below {min_step} at {points[-1].parameter:.6g} (last attempt: {msg})"
                    break
                continue
            if (
                len(points) > 1
                and (new.parameter - points[-1].parameter) * (points[-1].parameter - points[-2].parameter) < 0
            ):
                folds.append(points[-1].parameter)
            if (new.parameter - parameter_stop) * direction > 0:
                # passed the end with a state held: the end itself at the fixed parameter
                w = (parameter_stop - points[-1].parameter) / (new.parameter - points[-1].parameter)
                guess = (1 - w) * points[-1].state + w * new.state
                fl = flow_at(parameter_stop)
                new, msg = shoot(fl, guess, parameter_stop, tol=tol, deadline=deadline, period_multiple=mult)
                if new is None:
                    message = f"the range's end: {msg}"
                    break
            du = scaled(new) - u
            points.append(new)
            if progress is not None:
                progress(new.parameter)
            if stop_when is not None and stop_when(points):
                status, message = "stopped", f"the stop condition held at {new.parameter:.6g}"
                break
            if new.parameter == parameter_stop:
                status, message = "complete", "reached the end of the range"
                break
            if (new.parameter - parameter_start) * direction < 0:
                message = "the branch turned back out of the range"
                break
            grow = 1.5 if new.iterations <= 2 else (1.0 if new.iterations <= 4 else 0.5)
            if held != m and abs(du[-1]) >= PARAMETER_SHARE * np.max(np.abs(du)):
                held, h = m, abs(du[-1])  # past the fold: back to the parameter
            h = min(max_step / ps, h * grow)
    except KeyboardInterrupt:
        status, message = "interrupted", "interrupted (Ctrl-C)"
    return ExactBranch(points, status, message, folds, cor.count * mult)


#: Sizes of the kick off a T-orbit along its multiplier's eigenvector, relative to the orbit's
#: own peak-to-peak state (tried in turn, both signs, by :func:`doubled_orbit`).
KICKS = (0.02, 0.05, 0.1, 0.2)
#: Periods of the flow from the kicked state before shooting again, where shooting from it fails.
SETTLE_PERIODS = 40
#: Scaled one-period closure max |P(y) - y| / scale above which a two-period orbit is not the
#: T-orbit (below it, a doubled branch has merged back into the T-branch).
SEPARATION = 1e-6
#: Largest distance of a doubled orbit from the T-orbit it is born from, in units of the
#: T-orbit's own size (per component): farther, it is another attractor, not this doubling's.
NEAR = 0.5
#: A multiplier is real when its imaginary part is below this fraction of its modulus.
REAL = 1e-6


def doubled_orbit(
    flow: PiecewiseLinearFlow, point: ShootingPoint, *, tol: float = DEFAULT_TOL, deadline: float = math.inf
) -> tuple[ShootingPoint | None, str]:
    """The period-2 orbit next to a T-orbit past a period doubling (a real multiplier below -1).

    Shooting on P^2 starts from the T-orbit kicked along the multiplier's eigenvector by
    ``KICKS`` of the orbit's size; where that converges back to the T-orbit (a root of P^2 too)
    or fails, the flow runs ``SETTLE_PERIODS`` periods from the kicked state first (the unstable
    T-orbit repels it towards the doubled orbit when that one is stable). An orbit is accepted
    only when one period does not close it (max |P(y) - y| / scale above ``SEPARATION``) and it
    lies within ``NEAR`` of the T-orbit's size from it.

    Returns
    -------
    (ShootingPoint or None, message)
        The point has ``period_multiple`` 2; None (and why) when no doubled orbit was found.
    """
    if point.period_multiple != 1:
        return None, f"the orbit has period multiple {point.period_multiple}: only T-orbits are doubled here"
    mu, vecs = np.linalg.eig(point.monodromy)
    real = np.nonzero((np.abs(mu.imag) <= REAL * np.abs(mu)) & (mu.real < -1.0))[0]
    if real.size == 0:
        return None, "no real multiplier below -1 at this orbit: not past a period doubling"
    v = np.real(vecs[:, real[np.argmin(mu.real[real])]])
    scale = flow.state_scale
    ptp = np.ptp(point.orbit.samples, axis=0) if point.orbit is not None else np.abs(point.state)
    # per component, but not below 1e-3 of the largest (in scaled units): a component the orbit
    # barely moves must not shrink the kick to nothing
    size = np.maximum(ptp, 1e-3 * np.max(ptp / scale) * scale)
    v = v / np.max(np.abs(v) / size)  # the kick's largest component: the orbit's size in it
    tried = []
    for settle in (0, SETTLE_PERIODS):
        for kick in KICKS:
            for sign in (1.0, -1.0):
                y = point.state + sign * kick * v
                try:
                    for _ in range(settle):
                        y = flow.period(y, deadline=deadline).state
                except (PropagationError, ModelError) as exc:
                    tried.append(f"kick {sign * kick:+g}: {exc}")
                    continue
                pt, msg = shoot(flow, y, point.parameter, tol=tol, deadline=deadline, period_multiple=2)
                if pt is None:
                    tried.append(f"kick {sign * kick:+g}: {msg}")
                    continue
                half = pt.orbit.samples[flow.steps]  # one period on
                if np.max(np.abs(half - pt.state) / scale) <= SEPARATION:
                    tried.append(f"kick {sign * kick:+g}: converged to the T-orbit")
                    continue
                if np.max(np.abs(pt.state - point.state) / size) > NEAR:
                    tried.append(f"kick {sign * kick:+g}: converged to another attractor, far from the T-orbit")
                    continue
                how = f"after {settle} periods of the flow" if settle else "directly"
                return pt, f"converged from a kick of {sign * kick:+g} along the eigenvector ({how})"
    return None, "no period-2 orbit found: " + "; ".join(tried[-4:])
