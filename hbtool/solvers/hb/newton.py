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

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from hbtool.solvers.hb.krylov import JacobianOperator
from hbtool.solvers.hb.linalg import lu_factor_shifted

Residual = Callable[[NDArray[np.float64], bool], tuple[NDArray[np.float64], NDArray[np.float64] | None]]

STATUSES = ("converged", "max_iterations", "line_search_failed", "stalled", "non_finite", "singular")


@dataclass(frozen=True, eq=False)
class NewtonResult:
    """Outcome of :func:`newton`.

    Attributes
    ----------
    success : bool
        True iff ``status == "converged"``.
    status : str
        One of :data:`STATUSES`.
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
    >>> res = NewtonResult(success=True, status="converged", message="", iterations=3, jacobians=1,
    ...                    residual=1e-12, x=np.array([1.0]), history=(1.0, 1e-12), wall_time_s=0.0)
    >>> res.success, res.history[-1]
    (True, 1e-12)
    """

    success: bool
    status: str
    message: str
    iterations: int
    jacobians: int
    residual: float
    x: NDArray[np.float64]
    history: tuple[float, ...]
    wall_time_s: float
    linear_iterations: int = 0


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
    fs = np.asarray(fscale, float)
    u = np.asarray(x0, float) / xs

    def evaluate(u: NDArray, jac: bool):
        r, j = fun(u * xs, jac)
        rho = r / fs
        if isinstance(j, JacobianOperator):
            j = j.scaled(xs, fs)
        elif j is not None:
            j = j * xs[None, :] / fs[:, None]
        return rho, j

    gmres = [0]

    def done(status: str, message: str, u, rho, it, nj, hist) -> NewtonResult:
        res = float(np.max(np.abs(rho))) if np.all(np.isfinite(rho)) else float("inf")
        return NewtonResult(
            status == "converged", status, message, it, nj, res, u * xs, tuple(hist), time.perf_counter() - t0, gmres[0]
        )

    try:
        rho, jac = evaluate(u, True)
    except (FloatingPointError, OverflowError, ValueError) as exc:  # numerical only
        return done(
            "non_finite", f"residual evaluation failed at the initial guess: {exc}", u, np.array([np.inf]), 0, 0, []
        )
    if not np.all(np.isfinite(rho)):
        return done("non_finite", "non-finite residual at the initial guess", u, rho, 0, 0, [float("inf")])
    nj = 0
    lu = None
    fresh = True
    norm2 = float(np.dot(rho, rho))
    hist = [float(np.max(np.abs(rho)))]
    best = hist[0]
    best_it = 0
    it = 0
    while True:
        res = hist[-1]
        if res <= tol:
            return done("converged", f"max scaled residual {res:.3e} <= {tol:.1e}", u, rho, it, nj, hist)
        if it >= max_iter:
            return done(
                "max_iterations", f"no convergence in {max_iter} iterations (residual {res:.3e})", u, rho, it, nj, hist
            )
        if it - best_it >= stall_window:
            return done(
                "stalled", f"residual stalled at {best:.3e} for {stall_window} iterations", u, rho, it, nj, hist
            )
        if lu is None:
            if jac is None:
                rho, jac = evaluate(u, True)
            if isinstance(jac, JacobianOperator):
                # matrix-free: the operator itself is the "factorisation" (its preconditioner
                # is built with it); each step is a GMRES solve
                if not (np.all(np.isfinite(jac.dfdz)) and np.all(np.isfinite(jac.dfdzdot))):
                    return done("non_finite", "non-finite Jacobian", u, rho, it, nj, hist)
                lu = jac
            else:
                if not np.all(np.isfinite(jac)):
                    return done("non_finite", "non-finite Jacobian", u, rho, it, nj, hist)
                lu = lu_factor_shifted(jac)
                if lu is None:
                    return done("singular", "Jacobian factorisation failed", u, rho, it, nj, hist)
            nj += 1
            fresh = True
            jac = None
        gmres_info = 0
        if isinstance(lu, JacobianOperator):
            before = lu.iterations[0]
            d, gmres_info = lu.solve(-rho)
            gmres[0] += lu.iterations[0] - before
        else:
            d = scipy.linalg.lu_solve(lu, -rho, check_finite=False)
        if not np.all(np.isfinite(d)):
            return done("singular", "Newton step is not finite (singular Jacobian)", u, rho, it, nj, hist)
        t = 1.0
        accepted = False
        while t >= min_step:
            un = u + t * d
            rn, _ = evaluate(un, False)
            if np.all(np.isfinite(rn)):
                n2 = float(np.dot(rn, rn))
                if n2 <= (1.0 - 1e-4 * t) * norm2:
                    accepted = True
                    break
                # quadratic model of ||rho||^2 along the step, safeguarded to [0.1 t, 0.5 t]
                tq = t * t * norm2 / (n2 + norm2 * (2.0 * t - 1.0)) if n2 + norm2 * (2.0 * t - 1.0) > 0 else 0.5 * t
                t = min(max(tq, 0.1 * t), 0.5 * t)
            else:
                t *= 0.25
        if not accepted:
            if not fresh:
                lu = None  # a stale Jacobian may be to blame: rebuild once before giving up
                continue
            why = f"; GMRES had not reached its tolerance (info {gmres_info})" if gmres_info else ""
            return done(
                "line_search_failed",
                f"no descent along the Newton direction (residual {res:.3e}){why}",
                u,
                rho,
                it,
                nj,
                hist,
            )
        it += 1
        contraction = np.sqrt(n2 / norm2) if norm2 > 0 else 0.0
        u, rho, norm2 = un, rn, n2
        hist.append(float(np.max(np.abs(rho))))
        if hist[-1] < 0.9 * best:
            best, best_it = hist[-1], it
        fresh = False
        if contraction > reuse_ratio:
            lu = None
