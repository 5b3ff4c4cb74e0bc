"""The first-order form of a mechanical system, its static state and the integration of a stretch of periods."""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
import warnings
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import odeint, solve_ivp

from hbtool.eom.elements import scalar_law
from hbtool.eom.system import MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.solvers.timedomain.results import TimeDomainResult

#: The message of :func:`integrate` when the right-hand side's deadline passed.
BUDGET_MESSAGE = "the wall-time budget ran out"


class _BudgetExceeded(Exception):
    pass


# --------------------------------------------------------------------------- right-hand side
class FirstOrderSystem:
    """y' = g(t, y) of the system, y = [q, q'], with the exact Jacobian.

    Precomputes M^-1 applied to every constant operator, evaluates the element laws one by
    one on floats (:func:`~hbtool.eom.elements.scalar_law`: the array laws and the generic
    ``element_forces`` pay array overhead on every call, which dominates an ODE right-hand
    side), and keeps the last laws' partials so that
    a Jacobian request at the state just evaluated costs nothing. Past ``deadline`` (a
    ``time.perf_counter()`` value) an evaluation aborts the integration: one integrator call
    can otherwise take minutes on a very stiff system.
    """

    def __init__(self, system: MechanicalSystem, omega: float, deadline: float = math.inf) -> None:
        self.system, self.omega = system, float(omega)
        self.deadline = deadline
        self.n = system.n_dof
        minv = np.linalg.inv(system.mass)
        self.minv = minv
        self.a_k = -minv @ system.stiffness
        self.a_c = -minv @ system.damping
        self.w = np.asarray(system.directions, dtype=float)
        self.b = -minv @ self.w.T  # (n, n_el)
        exc = system.excitation_at(omega)
        self.f0 = minv @ exc.mean
        self.fc = exc.cos @ minv.T  # (H, n)
        self.fs = exc.sin @ minv.T
        self.harm = omega * np.arange(1, exc.n_harmonics + 1)
        self.laws = tuple(scalar_law(e) for e in system.elements)
        self.n_rhs = 0
        self.n_jac = 0
        self._key: bytes | None = None
        self._kz = np.zeros(len(self.laws))
        self._kzd = np.zeros(len(self.laws))

    def _forces(self, q: NDArray, qd: NDArray) -> NDArray:
        z = self.w @ q
        zd = self.w @ qd
        f = np.empty(len(self.laws))
        for i, law in enumerate(self.laws):
            fi, ki, kdi = law(z[i], zd[i])
            f[i] = fi
            self._kz[i] = ki
            self._kzd[i] = kdi
        return f

    def forcing(self, t: float) -> NDArray:
        ph = self.harm * t
        return self.f0 + np.cos(ph) @ self.fc + np.sin(ph) @ self.fs

    def __call__(self, t: float, y: NDArray) -> NDArray:
        self.n_rhs += 1
        if self.n_rhs % 64 == 0 and time.perf_counter() > self.deadline:
            raise _BudgetExceeded
        n = self.n
        q, qd = y[:n], y[n:]
        f = self._forces(q, qd)
        self._key = y.tobytes()
        out = np.empty(2 * n)
        out[:n] = qd
        out[n:] = self.a_k @ q + self.a_c @ qd + self.b @ f + self.forcing(t)
        return out

    def jac(self, t: float, y: NDArray) -> NDArray:
        self.n_jac += 1
        n = self.n
        if self._key != y.tobytes():
            self._forces(y[:n], y[n:])
        j = np.zeros((2 * n, 2 * n))
        j[:n, n:] = np.eye(n)
        j[n:, :n] = self.a_k + (self.b * self._kz) @ self.w
        j[n:, n:] = self.a_c + (self.b * self._kzd) @ self.w
        return j


def initial_state(system: MechanicalSystem, name: str, x: ArrayLike | None) -> NDArray[np.float64]:
    """The start coordinates (or velocities) ``x`` as a finite float vector of length n_dof
    (zeros when None); a clear error naming ``name`` otherwise."""
    n = system.n_dof
    if x is None:
        return np.zeros(n)
    try:
        a = np.asarray(x, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        a = np.full(0, np.nan)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ModelError(f"{name} must be {n} finite numbers, got {x!r}")
    return a


def state_scale(system: MechanicalSystem, omega: float) -> NDArray[np.float64]:
    """Scale of the first-order state [q, q']: [dof_scale, omega dof_scale].

    Examples
    --------
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.timedomain import state_scale
    >>> two = MechanicalSystem(mass=[[1.0, 0.0], [0.0, 1.0]], damping=[[0.0, 0.0], [0.0, 0.0]],
    ...                        stiffness=[[1.0, 0.0], [0.0, 1.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0, 0.0], [], []), dof_scale=[1.0, 0.01])
    >>> state_scale(two, 10.0).tolist()
    [1.0, 0.01, 10.0, 0.1]
    """
    s = np.asarray(system.dof_scale, dtype=float)
    return np.concatenate([s, omega * s])


# --------------------------------------------------------------------------- static solution
def static_solution(
    system: MechanicalSystem,
    q0: ArrayLike | None = None,
    *,
    tol: float = 1e-12,
    max_iter: int = 200,
    omega: float | None = None,
) -> NDArray[np.float64]:
    """Equilibrium under the mean excitation: K q + sum_e w_e f_e(w_e^T q, 0) = F_0 (the forcing
    at excitation frequency ``omega`` when the system's forcing is scheduled over frequency; its
    reference forcing otherwise).

    Solved in coordinates scaled by ``dof_scale`` and equations scaled by their typical
    force (|mean| plus the excitation amplitudes of that equation) with pseudo-transient
    continuation: (I/dt + J) dx = -r with dt grown as the residual falls, which tends to
    Newton's method near the solution but still moves coordinates whose law has zero
    stiffness at the start (a mesh inside its backlash), where plain Newton is singular.

    Parameters
    ----------
    system : MechanicalSystem
    q0 : array_like, shape (n,), optional
        Start (default zero).
    tol : float
        Convergence threshold on the max scaled residual.
    max_iter : int

    Returns
    -------
    ndarray, shape (n,)
        The static coordinates (units of ``system.dof_units``). If the iteration does not
        reach ``tol`` the best iterate is returned with a ``RuntimeWarning`` (it is only a
        starting point for the dynamics).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import Backlash
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.timedomain import static_solution
    >>> # a free mass pushed by 5 onto a backlash spring (k = 10, gap 0.5): 10 (q - 0.5) = 5. The
    >>> # start q = 0 lies inside the gap, where the stiffness is zero and plain Newton is singular.
    >>> free = MechanicalSystem(mass=[[1.0]], damping=[[0.5]], stiffness=[[0.0]],
    ...                         elements=(Backlash([1.0], stiffness=10.0, gap=0.5),),
    ...                         excitation=HarmonicExcitation([5.0], [[1.0]], [[0.0]]))
    >>> np.round(static_solution(free), 9).tolist()
    [1.0]
    """
    s = np.asarray(system.dof_scale, dtype=float)
    exc = system.excitation if omega is None else system.excitation_at(omega)
    rs = np.abs(exc.mean) + np.sum(np.hypot(exc.cos, exc.sin), axis=0)
    rs = np.where(rs > 0, rs, 1.0)
    w = system.directions
    zero = np.zeros(system.n_dof)

    def residual(x):
        q = x * s
        f, kz, _ = system.element_forces(q, zero)
        r = (system.stiffness @ q + w.T @ f - exc.mean) / rs
        jac = (system.stiffness + (w.T * kz) @ w) * s[None, :] / rs[:, None]
        return r, jac

    x = initial_state(system, "q0", q0) / s
    r, jac = residual(x)
    norm = np.max(np.abs(r))
    dt = 1.0
    best = (norm, x.copy())
    for _ in range(max_iter):
        if norm < tol:
            break
        try:
            dx = np.linalg.solve(np.eye(x.size) / dt + jac, -r)
        except np.linalg.LinAlgError:
            dt *= 0.1
            continue
        x_new = x + dx
        r_new, jac_new = residual(x_new)
        n_new = np.max(np.abs(r_new))
        if not np.isfinite(n_new) or n_new > 10 * norm:
            dt *= 0.25  # reject: too aggressive a pseudo-time step
            continue
        # switched evolution relaxation: grow the pseudo-time step as the residual falls
        dt = min(dt * max(norm / max(n_new, 1e-300), 0.5) * 2.0, 1e12)
        x, r, jac, norm = x_new, r_new, jac_new, n_new
        if norm < best[0]:
            best = (norm, x.copy())
    if best[0] >= tol:
        warnings.warn(f"static_solution: scaled residual {best[0]:.2e} >= {tol:.0e}", RuntimeWarning, stacklevel=2)
    return best[1] * s


# --------------------------------------------------------------------------- integration core
@contextlib.contextmanager
def _quiet_fortran():
    """Silence ODEPACK's Fortran messages (they go to file descriptor 1 and would corrupt
    ``--json`` output); the failure is reported through the result instead."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def integrate(
    rhs: FirstOrderSystem, t_grid: NDArray, y0: NDArray, method: str, rtol: float, atol_vec: NDArray, max_step: float
) -> tuple[NDArray, bool, str]:
    """States at ``t_grid`` (shape (len, 2n)); ``(y, ok, message)``; never raises on failure
    (the message is :data:`BUDGET_MESSAGE` when ``rhs``'s deadline passed)."""
    try:
        return _integrate(rhs, t_grid, y0, method, rtol, atol_vec, max_step)
    except _BudgetExceeded:
        return np.full((t_grid.size, y0.size), np.nan), False, BUDGET_MESSAGE


def _integrate(rhs, t_grid, y0, method, rtol, atol_vec, max_step) -> tuple[NDArray, bool, str]:
    if method == "odeint":
        with _quiet_fortran(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            y, info = odeint(
                rhs,
                y0,
                t_grid,
                Dfun=rhs.jac,
                tfirst=True,
                rtol=rtol,
                atol=atol_vec,
                full_output=True,
                mxstep=200000,
                hmax=max_step,
            )
        ok = info["message"] == "Integration successful." and np.all(np.isfinite(y))
        return y, bool(ok), str(info["message"])
    kw: dict[str, Any] = {"t_eval": t_grid, "rtol": rtol, "atol": atol_vec, "max_step": max_step}
    if method in ("LSODA", "Radau", "BDF"):
        kw["jac"] = rhs.jac
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sol = solve_ivp(rhs, (t_grid[0], t_grid[-1]), y0, method=method, **kw)
    ok = sol.success and sol.y.shape[1] == t_grid.size and np.all(np.isfinite(sol.y))
    y = sol.y.T if sol.y.shape[1] == t_grid.size else np.full((t_grid.size, y0.size), np.nan)
    return y, bool(ok), str(sol.message)


def sample_window(
    system: MechanicalSystem, rhs: FirstOrderSystem, t: NDArray, y: NDArray, omega: float
) -> tuple[NDArray, NDArray, NDArray]:
    """q, q', q'' (each (n, m)) of sampled states y (m, 2n), q'' from the equation of motion."""
    n = system.n_dof
    q = np.ascontiguousarray(y[:, :n].T)
    qd = np.ascontiguousarray(y[:, n:].T)
    qdd = system.acceleration(t, q, qd, omega) if t.size else np.zeros_like(q)
    return q, qd, qdd


def steady_result(rhs: FirstOrderSystem, window, detected, outcome, wall: float, settings: dict) -> TimeDomainResult:
    """The result of a run: ``window`` (t, y), ``detected`` (period multiple, periods
    integrated, periodicity errors) and ``outcome`` (status, message)."""
    system, omega = rhs.system, rhs.omega
    (t, y), (multiple, periods, errors), (status, message) = window, detected, outcome
    q, qd, qdd = sample_window(system, rhs, t, y, omega)
    return TimeDomainResult(
        t=t,
        q=q,
        qdot=qd,
        qddot=qdd,
        omega=float(omega),
        period_multiple=multiple,
        periods_simulated=int(periods),
        periodicity_errors=np.asarray(errors, dtype=float),
        status=status,
        message=message,
        wall_time_s=float(wall),
        n_rhs=rhs.n_rhs,
        n_jac=rhs.n_jac,
        settings=dict(settings),
        dof_names=tuple(system.dof_names),
        dof_units=tuple(system.dof_units),
    )


def with_detected(res: TimeDomainResult, periods_to_periodic: int | None, hist: list) -> TimeDomainResult:
    """``res`` with the period at which periodicity was first detected and the history of the
    periodicity errors recorded in its settings."""
    s = dict(res.settings)
    s["periods_to_periodic"] = periods_to_periodic
    h = np.array(hist, dtype=float).reshape(len(hist), -1) if hist else np.zeros((0, res.periodicity_errors.size))
    return replace(res, settings=s, error_history=h)
