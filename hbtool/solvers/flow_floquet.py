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
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hbtool.eom.system import MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.solvers.timedomain.integrate import BUDGET_MESSAGE, FirstOrderSystem, integrate, state_scale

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
        Integrator tolerance; the quotients' error is about rtol / eps.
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
    >>> res.status, round(res.max_multiplier, 6), round(math.exp(-0.2 * math.pi), 6)
    ('converged', 0.533488, 0.533488)
    """
    start = time.perf_counter()
    if not (isinstance(omega, (int, float)) and omega > 0 and math.isfinite(omega)):
        raise ModelError(f"omega must be a finite number > 0 rad/s, got {omega!r}")
    if not 0 < eps < 0.1:
        raise ModelError(f"eps must be in (0, 0.1), got {eps!r}")
    n = system.n_dof
    y0 = np.concatenate([np.asarray(q0, float).ravel(), np.asarray(qdot0, float).ravel()])
    if y0.shape != (2 * n,) or not np.all(np.isfinite(y0)):
        raise ModelError(f"q0 and qdot0 must be {n} finite numbers each")
    period_map = one_period_map(system, float(omega), rtol=rtol, method=method, deadline=start + max_wall_time)
    scale = state_scale(system, float(omega))
    count = 0

    def failed(status: str, msg: str) -> FlowFloquetResult:
        empty = np.zeros(0, complex)
        return FlowFloquetResult(empty, math.nan, False, math.nan, status, msg, count, time.perf_counter() - start)

    def status_of(msg: str) -> str:
        return "timeout" if msg == BUDGET_MESSAGE else "failed"

    def jacobian(y0: NDArray) -> tuple[NDArray | None, str]:
        nonlocal count
        phi = np.empty((2 * n, 2 * n))
        for j in range(2 * n):
            h = eps * scale[j]
            ends = []
            for sign in (1.0, -1.0):
                y = y0.copy()
                y[j] += sign * h
                e, ok, msg = period_map(y)
                count += 1
                if not ok:
                    return None, f"perturbed state {j}: {msg}"
                ends.append(e)
            phi[:, j] = (ends[0] - ends[1]) / (2 * h)
        return phi, ""

    end, ok, msg = period_map(y0)
    count += 1
    if not ok:
        return failed(status_of(msg), f"the orbit's period: {msg}")
    closure = float(np.max(np.abs(end - y0) / scale))
    phi, msg = jacobian(y0)
    if phi is None:
        return failed(status_of(msg), msg)
    note = ""
    if refine and closure > 1e3 * rtol:
        # chord Newton on P(y) = y with the start's quotients (shooting), then the quotients
        # again at the flow's own orbit
        first = closure
        for _ in range(refine):
            y1 = y0 - np.linalg.solve(phi - np.eye(2 * n), end - y0)
            e1, ok, msg = period_map(y1)
            count += 1
            c1 = float(np.max(np.abs(e1 - y1) / scale)) if ok else math.inf
            if not c1 < closure:
                break
            y0, end, closure = y1, e1, c1
        if closure < first:
            phi, msg = jacobian(y0)
            if phi is None:
                return failed(status_of(msg), msg)
        note = f" (refined by shooting from {first:.1e})"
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
