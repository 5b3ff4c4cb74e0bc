"""Floquet multipliers of a periodic orbit from finite differences of the time-domain flow.

A stability check independent of the harmonic balance: neither Hill's method nor the sampled
monodromy (:mod:`hbtool.solvers.stability`) is used, only the nonlinear equations of motion
integrated over one period (:func:`hbtool.solvers.timedomain.integrate`, exact element laws).
The monodromy matrix is the central difference quotient of the one-period map P at the orbit's
state y0: column j is (P(y0 + h_j e_j) - P(y0 - h_j e_j)) / (2 h_j), h_j = ``eps`` times the
state's scale. For a continuous, piecewise-smooth force (the exact backlash and clutch laws) the
flow is Lipschitz and differentiable wherever the orbit crosses a transition transversally, so
the quotient converges to the monodromy matrix without saltation terms; a grazing orbit is where
it does not.

y0 need not lie exactly on a periodic orbit of the flow (an HB orbit of finite H, or on slightly
different laws, does not): ``closure`` reports how far P(y0) is from y0, and the multipliers are
then those of the nearby orbit to first order in that distance.
"""

from __future__ import annotations

import math
import numbers
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hbtool.eom.system import MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.solvers.timedomain.integrate import BUDGET_MESSAGE, FirstOrderSystem, integrate, state_scale
from hbtool.solvers.timedomain.options import TimeDomainOptions

#: Relative perturbation of each state (its scale's fraction) of the difference quotients.
DEFAULT_EPS = 1e-5
#: Relative tolerance of the one-period integrations: the quotients' error is ~ rtol / eps.
DEFAULT_RTOL = 1e-11


@dataclass(frozen=True)
class FlowFloquetResult:
    """Multipliers of the one-period map's finite-difference Jacobian.

    Attributes
    ----------
    multipliers : ndarray of complex, shape (2 n,)
        Sorted by decreasing modulus (empty when the integrations failed).
    max_multiplier : float
        Largest modulus (nan when failed).
    stable : bool
        ``max_multiplier < 1`` (False when failed).
    closure : float
        max_j |P(y0) - y0|_j / scale_j: the (refined) start's distance from periodicity, scaled
        (dimensionless; 0 on a periodic orbit of the flow).
    status : str
        ``"converged"``, ``"failed"`` (an integration failed) or ``"timeout"``.
    message : str
    integrations : int
        One-period integrations made.
    wall_time_s : float
    """

    multipliers: NDArray[np.complex128]
    max_multiplier: float
    stable: bool
    closure: float
    status: str
    message: str
    integrations: int
    wall_time_s: float


def one_period_map(
    system: MechanicalSystem,
    omega: float,
    *,
    rtol: float = DEFAULT_RTOL,
    method: str = "odeint",
    deadline: float = math.inf,
) -> Callable[[NDArray], tuple[NDArray, bool, str]]:
    """P: y -> the state one excitation period (2 pi / omega [s]) after y at t = 0, with
    ``(state, ok, message)``; absolute tolerance ``1e-2 rtol`` of each state's scale."""
    rhs = FirstOrderSystem(system, omega, deadline)
    atol = 1e-2 * rtol * state_scale(system, omega)
    grid = np.array([0.0, 2.0 * math.pi / omega])

    def period_map(y: NDArray) -> tuple[NDArray, bool, str]:
        ys, ok, msg = integrate(rhs, grid, np.asarray(y, float), method, rtol, atol, grid[-1] / 64)
        return ys[-1], ok, msg

    return period_map


def flow_floquet(
    system: MechanicalSystem,
    omega: float,
    q0: ArrayLike,
    qdot0: ArrayLike,
    *,
    eps: float = DEFAULT_EPS,
    rtol: float = DEFAULT_RTOL,
    method: str = "odeint",
    refine: int = 0,
    max_wall_time: float = math.inf,
) -> FlowFloquetResult:
    """Floquet multipliers of the periodic orbit through (q0, qdot0) at t = 0 by central
    differences of the time-domain one-period map (module docstring).

    Parameters
    ----------
    system : MechanicalSystem
    omega : float
        Excitation angular frequency [rad/s].
    q0, qdot0 : array_like, shape (n,)
        The orbit's state at t = 0 [rad, rad/s] (e.g. an HB orbit synthesised at t = 0).
    eps : float
        Perturbation as a fraction of each state's scale (dof_scale; omega dof_scale for rates).
    rtol : float
        Integrator tolerance; the quotients' error is about rtol |y| / (eps scale).
    method : str
        Integrator (as :class:`~hbtool.solvers.timedomain.TimeDomainOptions`).
    refine : int
        Up to this many chord-Newton (shooting) steps on P(y) = y from the start before the
        quotients are taken again at the refined state: the multipliers of the flow's own
        periodic orbit rather than of the start (0: none; a fold's multiplier +1 makes
        the steps ill-conditioned, a doubling's -1 does not).
    max_wall_time : float
        Budget [s]; past it the result has status ``timeout`` (never an exception).

    Returns
    -------
    FlowFloquetResult

    Examples
    --------
    >>> import math
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.flow_floquet import flow_floquet
    >>> # q'' + 0.2 q' + q = cos t: both multipliers have modulus exp(-0.1 T), T = 2 pi
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[1.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> res = flow_floquet(osc, 1.0, [0.0], [5.0])
    >>> res.status, round(res.max_multiplier, 4), round(math.exp(-0.2 * math.pi), 4)
    ('converged', 0.5335, 0.5335)
    """
    start = time.perf_counter()
    if isinstance(omega, bool) or not isinstance(omega, numbers.Real) or not (0 < omega < math.inf):
        raise ModelError(f"omega must be a finite number > 0 rad/s, got {omega!r}")
    if isinstance(eps, bool) or not isinstance(eps, numbers.Real) or not 0 < eps < 0.1:
        raise ModelError(f"eps must be in (0, 0.1), got {eps!r}")
    if isinstance(refine, bool) or not isinstance(refine, numbers.Integral) or refine < 0:
        raise ModelError(f"refine must be a whole number >= 0, got {refine!r}")
    TimeDomainOptions(rtol=rtol, method=method)  # the same checks of rtol and method as the time domain
    n = system.n_dof
    y0 = np.concatenate([np.asarray(q0, float).ravel(), np.asarray(qdot0, float).ravel()])
    if y0.shape != (2 * n,) or not np.all(np.isfinite(y0)):
        raise ModelError(f"q0 and qdot0 must be {n} finite numbers each")
    omega = float(omega)
    period_map = one_period_map(system, omega, rtol=rtol, method=method, deadline=start + max_wall_time)
    scale = state_scale(system, omega)
    count = 0

    def failed(raw: str, msg: str) -> FlowFloquetResult:
        status = "timeout" if raw == BUDGET_MESSAGE else "failed"
        empty = np.zeros(0, complex)
        return FlowFloquetResult(empty, math.nan, False, math.nan, status, msg, count, time.perf_counter() - start)

    def step(y: NDArray) -> tuple[NDArray, bool, str]:
        nonlocal count
        count += 1
        return period_map(y)

    def jacobian(y0: NDArray) -> tuple[NDArray | None, str, str]:
        """The central quotients at y0, or None with the integrator's message and a description."""
        phi = np.empty((2 * n, 2 * n))
        for j in range(2 * n):
            h = eps * scale[j]
            ends = []
            for sign in (1.0, -1.0):
                y = y0.copy()
                y[j] += sign * h
                e, ok, msg = step(y)
                if not ok:
                    return None, msg, f"perturbed state {j}: {msg}"
                ends.append(e)
            phi[:, j] = (ends[0] - ends[1]) / (2 * h)
        return phi, "", ""

    def distance(e: NDArray, y: NDArray) -> float:
        return float(np.max(np.abs(e - y) / scale))

    end, ok, msg = step(y0)
    if not ok:
        return failed(msg, f"the orbit's period: {msg}")
    closure = distance(end, y0)
    phi, raw, msg = jacobian(y0)
    if phi is None:
        return failed(raw, msg)
    note = ""
    if refine and closure > 1e3 * rtol:
        # chord Newton on P(y) = y with the start's quotients (shooting), then the quotients
        # again at the flow's own orbit; a step is kept only where it brings P(y) closer to y
        first, why = closure, f"{refine} steps"
        for _ in range(refine):
            try:
                y1 = y0 - np.linalg.solve(phi - np.eye(2 * n), end - y0)
            except np.linalg.LinAlgError:
                why = "a multiplier at +1 (P - I singular)"
                break
            e1, ok, msg = step(y1)
            if not ok:
                if msg == BUDGET_MESSAGE:
                    return failed(msg, f"shooting step: {msg}")
                why = f"a step's integration failed ({msg})"
                break
            c1 = distance(e1, y1)
            if not c1 < closure:
                why = "a step did not reduce the closure"
                break
            y0, end, closure = y1, e1, c1
        if closure < first:
            phi, raw, msg = jacobian(y0)
            if phi is None:
                return failed(raw, f"at the refined state, {msg}")
            note = f" (refined by shooting from {first:.1e})"
        else:
            note = f" (shooting did not reduce the closure: {why}; the start's quotients)"
    mu = np.linalg.eigvals(phi)
    mu = mu[np.argsort(-np.abs(mu), kind="stable")]
    top = float(np.abs(mu[0]))
    return FlowFloquetResult(
        mu,
        top,
        bool(top < 1.0),
        closure,
        "converged",
        f"{count} one-period integrations ({method}, rtol {rtol:g}, eps {eps:g}); closure {closure:.1e}{note}",
        count,
        time.perf_counter() - start,
    )
