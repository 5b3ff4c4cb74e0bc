"""The pieces of a pseudo-arc-length step: the tangent predictor, the bordered Newton corrector and
Newton at fixed parameter."""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from hbtool.solvers.continuation.results import Residual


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


def tangent(jx: NDArray, jl: NDArray, prev: NDArray, weight: float) -> tuple[NDArray, float]:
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
    return tangent_from_lu(scipy.linalg.lu_factor(a, check_finite=False), weight)


def tangent_from_lu(lu_piv: tuple[NDArray, NDArray], weight: float) -> tuple[NDArray, float]:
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


def corrector(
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
