"""Damped Newton with a residual-based line search and LU reuse, for scaled HB systems.

Works in scaled variables: unknowns u = x / s (s: coordinate scales) and residual
rho = R / f (f: typical force of each equation), so that the convergence test
max|rho| <= tol is dimensionless. Never raises on numerical failure: the result says
what happened.

Factorisation reuse: the LU factors of the Jacobian are kept while
the residual contracts by at least ``reuse_ratio`` per iteration (chord iterations cost
one AFT and one triangular solve); otherwise the Jacobian is rebuilt and refactorised.

A residual function may return a matrix-free
:class:`~hbtool.solvers.hb.krylov.JacobianOperator` instead of the dense Jacobian; the
steps are then preconditioned GMRES solves (inexact Newton), with the same line search and
reuse rule.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from hbtool.solvers.hb.krylov import JacobianOperator
from hbtool.solvers.hb.linalg import lu_factor_shifted
from hbtool.status import Status

Residual = Callable[[NDArray[np.float64], bool], tuple[NDArray[np.float64], NDArray[np.float64] | None]]

#: The ways a Newton solve can end.
STATUSES = (
    Status.CONVERGED,
    Status.MAX_ITERATIONS,
    Status.LINE_SEARCH_FAILED,
    Status.STALLED,
    Status.NON_FINITE,
    Status.SINGULAR,
)


@dataclass(frozen=True, eq=False)
class NewtonResult:
    """Outcome of :func:`newton`.

    Attributes
    ----------
    status : Status
        One of :data:`STATUSES`; ``success`` is True iff ``converged``.
    message : str
    iterations : int
        Newton iterations taken.
    jacobians : int
        Jacobian evaluations (LU factorisations).
    residual : float
        max|rho| at ``x`` (scaled, dimensionless).
    x : ndarray, shape (n,)
        Final unknowns in physical units.
    history : tuple of float
        max|rho| after every iteration (starting value first).
    wall_time_s : float
    linear_iterations : int
        GMRES iterations of all steps (0 with dense LU steps).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.hb.newton import NewtonResult
    >>> res = NewtonResult(status="converged", message="", iterations=3, jacobians=1,
    ...                    residual=1e-12, x=np.array([1.0]), history=(1.0, 1e-12), wall_time_s=0.0)
    >>> res.success, res.status, res.history[-1]
    (True, 'converged', 1e-12)
    """

    status: Status
    message: str
    iterations: int
    jacobians: int
    residual: float
    x: NDArray[np.float64]
    history: tuple[float, ...]
    wall_time_s: float
    linear_iterations: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", Status(self.status))

    @property
    def success(self) -> bool:
        """True iff the residual met the tolerance."""
        return self.status.success


class _Scaled:
    """fun in the scaled variables u = x / s, rho = R / f."""

    def __init__(self, fun: Residual, xs: NDArray, fs: NDArray) -> None:
        self.fun, self.xs, self.fs = fun, xs, fs

    def __call__(self, u: NDArray, jac: bool):
        r, j = self.fun(u * self.xs, jac)
        rho = r / self.fs
        if isinstance(j, JacobianOperator):
            j = j.scaled(self.xs, self.fs)
        elif j is not None:
            j = j * self.xs[None, :] / self.fs[:, None]
        return rho, j


def _factorise(jac) -> tuple[object | None, str]:
    """LU factors of a dense Jacobian (a matrix-free operator is its own "factorisation": its
    preconditioner is built with it); (None, why) when that fails."""
    if isinstance(jac, JacobianOperator):
        if not (np.all(np.isfinite(jac.dfdz)) and np.all(np.isfinite(jac.dfdzdot))):
            return None, "non-finite Jacobian"
        return jac, ""
    if not np.all(np.isfinite(jac)):
        return None, "non-finite Jacobian"
    lu = lu_factor_shifted(jac)
    return lu, "" if lu is not None else "Jacobian factorisation failed"


def _direction(lu, rho: NDArray) -> tuple[NDArray, int, int]:
    """Newton direction d = -J^-1 rho; (d, GMRES info, GMRES iterations)."""
    if isinstance(lu, JacobianOperator):
        before = lu.iterations[0]
        d, info = lu.solve(-rho)
        return d, info, lu.iterations[0] - before
    return scipy.linalg.lu_solve(lu, -rho, check_finite=False), 0, 0


def _line_search(evaluate: _Scaled, u: NDArray, d: NDArray, norm2: float, min_step: float):
    """Backtracking on ||rho||^2 (sufficient decrease, safeguarded quadratic model); returns
    (u_new, rho_new, ||rho_new||^2) or None when no step of at least ``min_step`` descends."""
    t = 1.0
    while t >= min_step:
        un = u + t * d
        rn, _ = evaluate(un, False)
        if np.all(np.isfinite(rn)):
            n2 = float(np.dot(rn, rn))
            if n2 <= (1.0 - 1e-4 * t) * norm2:
                return un, rn, n2
            # quadratic model of ||rho||^2 along the step, safeguarded to [0.1 t, 0.5 t]
            den = n2 + norm2 * (2.0 * t - 1.0)
            tq = t * t * norm2 / den if den > 0 else 0.5 * t
            t = min(max(tq, 0.1 * t), 0.5 * t)
        else:
            t *= 0.25
    return None


def newton(
    fun: Residual,
    x0: NDArray[np.float64],
    xscale: NDArray[np.float64],
    fscale: NDArray[np.float64],
    *,
    tol: float = 1e-9,
    max_iter: int = 50,
    reuse_ratio: float = 0.8,
    min_step: float = 1.0 / 256,
    stall_window: int = 8,
    deadline: float = math.inf,
) -> NewtonResult:
    """Solve fun(x) = 0 by damped Newton.

    Parameters
    ----------
    fun : callable
        ``fun(x, jacobian) -> (R, dR/dx or None)`` in physical units, x of shape (n,).
    x0 : ndarray, shape (n,)
        Initial guess (physical units).
    xscale, fscale : ndarray, shape (n,)
        Unknown and residual scales (> 0).
    tol : float
        Convergence when max|R / fscale| <= tol.
    max_iter : int
        Iteration limit.
    reuse_ratio : float
        Keep the LU factors while the scaled residual norm shrinks by this factor per step.
    min_step : float
        Smallest line-search step before declaring failure.
    stall_window : int
        Stop as ``stalled`` when the best residual has not improved by 10 % over this many
        iterations (nonsmooth laws can leave a floor that Newton cannot cross).
    deadline : float
        ``time.perf_counter()`` value after which the iteration stops as ``timeout`` (keeping
        the last iterate).

    Returns
    -------
    NewtonResult

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.hb.newton import newton
    >>> def fun(x, jacobian):                     # x^2 - 2 = 0
    ...     r = np.array([x[0] ** 2 - 2.0])
    ...     return r, (np.array([[2.0 * x[0]]]) if jacobian else None)
    >>> one = np.ones(1)
    >>> res = newton(fun, one, one, one, tol=1e-12, reuse_ratio=0.0)   # a fresh Jacobian every step
    >>> res.status, res.iterations, round(float(res.x[0]), 10)
    ('converged', 5, 1.4142135624)
    >>> chord = newton(fun, one, one, one, tol=1e-12)   # keeps the first LU while it contracts
    >>> chord.success, chord.jacobians
    (True, 1)
    """
    t0 = time.perf_counter()
    xs = np.asarray(xscale, float)
    evaluate = _Scaled(fun, xs, np.asarray(fscale, float))
    u = np.asarray(x0, float) / xs
    counts = {"jacobians": 0, "gmres": 0}
    hist: list[float] = []

    def done(status: Status, message: str, u, rho, it) -> NewtonResult:
        res = float(np.max(np.abs(rho))) if np.all(np.isfinite(rho)) else float("inf")
        wall = time.perf_counter() - t0
        return NewtonResult(status, message, it, counts["jacobians"], res, u * xs, tuple(hist), wall, counts["gmres"])

    try:
        rho, jac = evaluate(u, True)
    except (FloatingPointError, OverflowError, ValueError) as exc:  # numerical only
        return done(Status.NON_FINITE, f"residual evaluation failed at the initial guess: {exc}", u, [np.inf], 0)
    hist.append(float(np.max(np.abs(rho))) if np.all(np.isfinite(rho)) else float("inf"))
    if not np.all(np.isfinite(rho)):
        return done(Status.NON_FINITE, "non-finite residual at the initial guess", u, rho, 0)
    lu, fresh, norm2 = None, True, float(np.dot(rho, rho))
    best, best_it, it = hist[0], 0, 0
    while True:
        res = hist[-1]
        if res <= tol:
            return done(Status.CONVERGED, f"max scaled residual {res:.3e} <= {tol:.1e}", u, rho, it)
        if it >= max_iter:
            return done(
                Status.MAX_ITERATIONS, f"no convergence in {max_iter} iterations (residual {res:.3e})", u, rho, it
            )
        if it - best_it >= stall_window:
            return done(Status.STALLED, f"residual stalled at {best:.3e} for {stall_window} iterations", u, rho, it)
        if time.perf_counter() >= deadline:
            msg = f"the wall-time budget ran out (residual {res:.3e}; {it} iterations in the last Newton stage)"
            return done(Status.TIMEOUT, msg, u, rho, it)
        if lu is None:
            if jac is None:
                rho, jac = evaluate(u, True)
            lu, why = _factorise(jac)
            if lu is None:
                return done(Status.NON_FINITE if "non-finite" in why else Status.SINGULAR, why, u, rho, it)
            counts["jacobians"] += 1
            fresh, jac = True, None
        d, gmres_info, n_gmres = _direction(lu, rho)
        counts["gmres"] += n_gmres
        if not np.all(np.isfinite(d)):
            return done(Status.SINGULAR, "Newton step is not finite (singular Jacobian)", u, rho, it)
        step = _line_search(evaluate, u, d, norm2, min_step)
        if step is None:
            if not fresh:
                lu = None  # a stale Jacobian may be to blame: rebuild once before giving up
                continue
            why = f"; GMRES had not reached its tolerance (info {gmres_info})" if gmres_info else ""
            msg = f"no descent along the Newton direction (residual {res:.3e}){why}"
            return done(Status.LINE_SEARCH_FAILED, msg, u, rho, it)
        it += 1
        un, rn, n2 = step
        contraction = np.sqrt(n2 / norm2) if norm2 > 0 else 0.0
        u, rho, norm2 = un, rn, n2
        hist.append(float(np.max(np.abs(rho))))
        if hist[-1] < 0.9 * best:
            best, best_it = hist[-1], it
        fresh = False
        if contraction > reuse_ratio:
            lu = None
