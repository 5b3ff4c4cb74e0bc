"""Fold and period-doubling boundaries continued in two parameters (the excitation frequency and a
model parameter p).

At a fold of the response curve in frequency the HB Jacobian A = dR/dx is singular; at a period
doubling the odd-harmonic block A of the Jacobian of the doubled problem (the basis of twice the
period, :mod:`hbtool.solvers.hb.switching`) at the embedded orbit is. Either condition is
appended to the HB equations as the scalar test function of a minimally augmented system: the
bordered matrix [[A, b], [c^T, 0]] is regular near a singular A (b, c: its left and right
singular vectors of the smallest singular value at the start), and the last component g of its
solution for the right-hand side (0, 1) vanishes exactly where A is singular, with gradient
-w^T dA v (v, w: the first components of the solutions of the system and its transpose). dA is
never written: along the unknowns, w^T (dA/du_j) v = d/dv (w^T A)_j (second derivatives are
symmetric), the exact Jacobian at the orbit displaced along v; along the frequency and p, the
exact Jacobian at a forward step. The extended system [R; g] = 0 in (x, omega) is continued in p
by the generic pseudo-arc-length driver, through folds of the curve itself (a cusp of two fold
curves is one).

With the exact piecewise-linear clearance laws the sampled Jacobian jumps where a sample crosses
a flank edge, so g is only piecewise smooth there: a curve on an impacting branch is traced on the
law its branch was traced with (the sweep's smoothed impact law where it used one).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lu_factor, lu_solve

from hbtool.exceptions import ModelError
from hbtool.solvers.continuation import ContinuationOptions, ContinuationResult
from hbtool.solvers.hb.continuation import model_derivative
from hbtool.solvers.hb.extended import ScaledExtension, continue_in_parameter, solve_at_parameter
from hbtool.solvers.hb.residual import HBProblem
from hbtool.solvers.hb.switching import doubled_problem, odd_harmonics
from hbtool.status import Status

#: the conditions a curve can continue
KINDS = ("fold", "period-doubling")


def _embedding(problem: HBProblem) -> NDArray[np.int64]:
    """Index of every retained unknown of ``problem`` among those of its doubled problem:
    harmonic k goes to harmonic 2k (a0 -> a0, a_k -> a_2k, b_k -> b_2k)."""
    p = problem.basis.n_coef
    h = (p - 1) // 2
    one = np.zeros(p, np.int64)
    k = np.arange(1, h + 1)
    one[2 * k - 1], one[2 * k] = 4 * k - 1, 4 * k
    return (np.arange(problem.n_retained)[:, None] * (4 * h + 1) + one[None, :]).ravel()


class _Bordered:
    """g(A) of the bordered system [[A, b], [c^T, 0]] [v; g] = [0; 1], with v and the transposed
    system's w."""

    def __init__(self, a: NDArray) -> None:
        u, _, vt = np.linalg.svd(a)
        self.b, self.c = u[:, -1].copy(), vt[-1].copy()

    def __call__(self, a: NDArray) -> tuple[float, NDArray, NDArray]:
        n = a.shape[0]
        m = np.zeros((n + 1, n + 1))
        m[:n, :n], m[:n, n], m[n, :n] = a, self.b, self.c
        lu = lu_factor(m, check_finite=False)
        e = np.zeros(n + 1)
        e[n] = 1.0
        sol, solt = lu_solve(lu, e, check_finite=False), lu_solve(lu, e, trans=1, check_finite=False)
        return float(sol[n]), sol[:n], solt[:n]


@dataclass(frozen=True, eq=False)
class BifurcationCurve:
    """A traced fold or period-doubling boundary.

    Attributes
    ----------
    kind : str
        ``fold`` or ``period-doubling``.
    parameter : ndarray, shape (n,)
        The model parameter along the curve.
    omega : ndarray, shape (n,)
        The excitation frequency [rad/s] along it.
    coefficients : ndarray, shape (n, n_retained * P)
        HB unknowns of the critical orbits (physical units, the T-periodic basis).
    test : ndarray, shape (n,)
        Smallest singular value of the critical block at every point (scaled; ~0 on the curve).
    result : ContinuationResult or None
        The driver's record (its lam is the scaled parameter); None when the curve could not start.
    status : Status
    message : str
    """

    kind: str
    parameter: NDArray[np.float64]
    omega: NDArray[np.float64]
    coefficients: NDArray[np.float64]
    test: NDArray[np.float64]
    result: ContinuationResult | None
    status: Status
    message: str


class _Extended(ScaledExtension):
    """F(u, mu) = [R / f; g] in scaled unknowns u = (x / s, omega / omega_ref), mu = p / p_ref,
    with its Jacobian (exact in R, the test function's from Jacobians at displaced points) and
    dF/dmu (forward differences of the build)."""

    def __init__(self, build, kind, x0, omega0, p0, rel_step, abs_floor) -> None:
        if kind not in KINDS:
            raise ModelError(f"unknown bifurcation curve kind {kind!r}; one of {', '.join(KINDS)}")
        self.build, self.kind = build, kind
        self.rel_step, self.abs_floor = rel_step, abs_floor

        def make(p: float) -> tuple[HBProblem, HBProblem | None]:
            prob = build(p)
            return prob, (doubled_problem(prob) if kind == "period-doubling" else None)

        prob, prob2 = make(float(p0))
        super().__init__(make, prob.scale, omega0, p0, abs_floor)
        self._cache[float(p0)] = (prob, prob2)
        self.f = prob.force_scale(x0, omega0)
        if prob2 is not None:
            self.emb = _embedding(prob)
            self.odd = odd_harmonics(prob2)
            self.xs2 = prob2.scale
            self.n2 = prob2.n_retained * prob2.basis.n_coef
            self.f2 = prob2.force_scale(self.embed(x0), omega0)
        self.border = _Bordered(self.block(p0, np.asarray(x0, float), float(omega0))[0])

    def embed(self, x: NDArray) -> NDArray:
        y = np.zeros(self.n2)
        y[self.emb] = x
        return y

    def block(self, p: float, x: NDArray, om: float, shift: NDArray | None = None, jx: NDArray | None = None):
        """(A, rows) at (x, omega, p): A the critical block (scaled), rows = the scaled Jacobian's
        rows that the gradient in x is read from (all columns of the T problem for a fold; the
        even columns of the doubled one for a period doubling). ``shift``: the displacement of
        the block's own unknowns (scaled) at which the Jacobian is taken; ``jx``: the T
        problem's Jacobian at (x, omega, p) when already known (fold only)."""
        prob, prob2 = self.at(p)
        if prob2 is None:
            xx = x if shift is None else x + shift * self.xs
            if jx is None:
                jx = prob.residual(xx, om)[1]
            js = jx * self.xs[None, :] / self.f[:, None]
            return js, js
        y = self.embed(x)
        if shift is not None:
            y[self.odd] += shift * self.xs2[self.odd]
        j2 = prob2.residual(y, om)[1] * self.xs2[None, :] / self.f2[:, None]
        return j2[np.ix_(self.odd, self.odd)], j2[self.odd][:, self.emb]

    def _dx_scale(self) -> NDArray:
        """d(block unknowns, scaled) / d(u): 1 for a fold; s_x / s_y at the embedded even
        unknowns for a period doubling."""
        return np.ones(self.xs.size) if self.kind == "fold" else self.xs / self.xs2[self.emb]

    def test(self, p: float, x: NDArray, om: float, jx: NDArray | None = None):
        """g and its gradient (in u, in omega/omega_ref, in mu) at (x, omega, p)."""
        a, rows = self.block(p, x, om, jx=jx)
        g, v, w = self.border(a)
        eps = 1e-7 / max(float(np.linalg.norm(v)), 1e-300)
        # w^T dA/du_j v = d/dv (w^T A)_j: the rows at the orbit displaced along v
        _, rows_v = self.block(p, x, om, shift=eps * v)
        g_u = -(w @ rows_v - w @ rows) / eps * self._dx_scale()
        d_om = 1e-7 * abs(om)
        g_om = -(w @ (self.block(p, x, om + d_om)[0] - a) @ v) / d_om * self.om_ref
        h = self.rel_step * max(abs(p), self.abs_floor)
        try:
            g_p = -(w @ (self.block(p + h, x, om)[0] - a) @ v) / h * self.p_ref
        except ModelError:
            g_p = (w @ (self.block(p - h, x, om)[0] - a) @ v) / h * self.p_ref
        return g, g_u, g_om, g_p

    def __call__(self, u: NDArray, mu: float):
        x, om, p = self.physical(u, mu)
        try:
            prob, _ = self.at(p)
        except ModelError:
            return self.failed_step(u.size)  # a trial point outside the parameter's valid range
        try:
            r, jx, jw = prob.residual(x, om)
            g, g_u, g_om, g_p = self.test(p, x, om, jx=jx)
            h = self.rel_step * max(abs(p), self.abs_floor)
            drdp = model_derivative(lambda q: self.at(q)[0].residual(x, om, jacobian=False)[0], p, r, h, central=False)
        except ModelError:
            return self.failed_step(u.size)  # the forcing has no operating point at the trial speed
        n = x.size
        jac = np.zeros((n + 1, n + 1))
        jac[:n, :n] = jx * self.xs[None, :] / self.f[:, None]
        jac[:n, n] = jw * self.om_ref / self.f
        jac[n, :n], jac[n, n] = g_u, g_om
        dmu = np.concatenate([drdp * self.p_ref / self.f, [g_p]])
        return np.concatenate([r / self.f, [g]]), jac, dmu

    def smallest_singular_value(self, x: NDArray, om: float, p: float) -> float:
        return float(np.linalg.svd(self.block(p, x, om)[0], compute_uv=False)[-1])


def continue_bifurcation_curve(
    build: Callable[[float], HBProblem],
    kind: str,
    x0: NDArray,
    omega0: float,
    p0: float,
    p_end: float,
    options: ContinuationOptions | None = None,
    omega_bounds: tuple[float, float] | None = None,
    p_bounds: tuple[float, float] | None = None,
    rel_step: float = 1e-6,
    abs_floor: float = 1e-3,
) -> BifurcationCurve:
    """Trace the fold or period-doubling boundary of ``kind`` in (omega, p) from near
    (``omega0``, ``p0``) towards ``p_end`` (through its own folds in p, within ``p_bounds``,
    default between p0 and p_end) until it leaves ``omega_bounds`` [rad/s] (status ``stopped``)
    or the p range (``complete``).

    Parameters
    ----------
    build : callable
        ``build(p) -> HBProblem`` of the system at parameter value p (the same harmonics,
        samples and retained coordinates for every p).
    kind : str
        ``fold`` (dR/dx singular: a fold of the response in frequency) or ``period-doubling``
        (a Floquet multiplier at -1).
    x0 : array_like
        HB unknowns (T-periodic basis) near the critical orbit at (omega0, p0) (corrected first,
        at fixed p0, with omega free).
    omega0, p0, p_end : float
    options : ContinuationOptions, optional
    omega_bounds, p_bounds : (float, float), optional
    rel_step, abs_floor : float
        dR/dp and dg/dp by forward differences with step rel_step * max(|p|, abs_floor).

    Returns
    -------
    BifurcationCurve
        Every point traced, whatever ended the run (``out_of_bounds`` when it turned in p and
        came back to the end of the p range it started from, landed exactly on it); never raises
        on numerical failure.

    Examples
    --------
    The Duffing oscillator q'' + 0.1 q' + q + q^3 = F cos(omega t) at H = 1 (where HB is the
    single-harmonic amplitude equation A^2 [(1 - omega^2 + 3/4 A^2)^2 + (0.1 omega)^2] = F^2): its
    upper fold from F = 1 down to F = 0.8.

    >>> import numpy as np
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.bifurcation_curves import continue_bifurcation_curve
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> def build(force):
    ...     return HBProblem(MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                      elements=(CubicSpring([1.0], 1.0),),
    ...                      excitation=HarmonicExcitation([0.0], [[force]], [[0.0]])), harmonics=1, samples=8)
    >>> x0 = np.array([0.0, 0.0, 1.9])                  # near the jump-down point at F = 1
    >>> curve = continue_bifurcation_curve(build, "fold", x0, 1.95, 1.0, 0.8)
    >>> amp = np.hypot(curve.coefficients[:, 1], curve.coefficients[:, 2])
    >>> om, s = curve.omega, amp**2
    >>> exact = s * ((1 - om**2 + 0.75 * s) ** 2 + (0.1 * om) ** 2)
    >>> str(curve.status), bool(np.allclose(curve.parameter**2, exact, rtol=1e-8))
    ('complete', True)
    """
    x0 = np.asarray(x0, float)
    try:
        ext = _Extended(build, kind, x0, float(omega0), float(p0), rel_step, abs_floor)
    except (ModelError, np.linalg.LinAlgError, ValueError) as exc:
        return BifurcationCurve(kind, np.zeros(0), np.zeros(0), np.zeros((0, x0.size)), np.zeros(0),
                                None, Status.FAILED, f"the {kind} curve cannot start: {exc}")  # fmt: skip
    res, x, om, par, message = continue_in_parameter(ext, x0, omega0, p0, p_end, options, omega_bounds, p_bounds)
    test = np.array([ext.smallest_singular_value(xi, oi, pi) for xi, oi, pi in zip(x, om, par)])
    return BifurcationCurve(kind, par, om, x, test, res, res.status, message)


def solve_bifurcation(
    build: Callable[[float], HBProblem],
    kind: str,
    x0: NDArray,
    omega0: float,
    p: float,
    tol: float = 1e-9,
    max_iter: int = 30,
) -> tuple[NDArray, float, bool]:
    """The fold or period-doubling orbit at a fixed parameter value ``p``: Newton on the extended
    system with the frequency free, from ``x0`` at ``omega0``.

    Returns
    -------
    (x, omega, converged)
    """
    x0 = np.asarray(x0, float)
    ext = _Extended(build, kind, x0, float(omega0), float(p), 1e-6, 1e-3)
    return solve_at_parameter(ext, x0, omega0, p, tol, max_iter)
