"""Time integration of a :class:`~hbtool.eom.system.MechanicalSystem` to a periodic steady state.

The second-order system M q'' + C q' + K q + sum_e w_e f_e = F(t) is integrated as the
first-order system y = [q, q'] with the exact Jacobian assembled from the element laws'
partials. Tolerances are per coordinate: the absolute tolerance of q_i is ``atol *
dof_scale[i]`` and that of q'_i is ``atol * dof_scale[i] * omega`` (omega the excitation
frequency), so that a mesh deflection of 1e-5 m and a clutch angle of 0.3 rad are resolved
to the same relative accuracy.

Method choice (measured, see ``docs/timedomain.md`` and ``benchmarks/bench_timedomain.py``):
ODEPACK LSODA through :func:`scipy.integrate.odeint` with the exact Jacobian is the
default; :func:`scipy.integrate.solve_ivp` methods are available for comparison.

Periodicity rule: the state is sampled on a uniform grid of ``samples_per_period`` points
per excitation period T = 2 pi/omega; after each period the scaled difference
e_m = max |y(t) - y(t - m T)| / y_scale over the last m periods is evaluated for m = 1 ..
``max_period_multiple``; the response is periodic with multiple m when e_m <
``periodicity_tol`` (smallest such m, and for m > 1 every divisor d of m must fail
clearly, e_d >= 10 ``periodicity_tol``, so that a decaying transient is not mistaken for a
subharmonic), with y_scale = [dof_scale, omega dof_scale].
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import odeint, solve_ivp

from hbtool.eom.system import MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.solvers.metrics import contact_metrics, detect_period
from hbtool.status import Status

METHODS = ("odeint", "LSODA", "DOP853", "RK45", "Radau", "BDF")

DEFAULT_RTOL = 1e-7
DEFAULT_PERIODICITY_TOL = 1e-3
DEFAULT_SAMPLES = 2048


# --------------------------------------------------------------------------- results
@dataclass(frozen=True, eq=False)
class TimeDomainResult:
    """A window of a simulated response and how it was obtained.

    Attributes
    ----------
    t : ndarray, shape (m,)
        Sample times [s] of the returned window (uniform, ``samples_per_period`` per
        excitation period, the window's end point excluded so that it is one cycle).
    q, qdot, qddot : ndarray, shape (n, m)
        Coordinates, velocities and accelerations (from the equation of motion) at ``t``,
        in the units of ``dof_units`` (per s, per s^2).
    omega : float
        Excitation angular frequency [rad/s].
    period_multiple : int or None
        Detected period as a multiple of T = 2 pi/omega, ``None`` if not periodic.
    periods_simulated : int
        Excitation periods integrated in total.
    periodicity_errors : ndarray, shape (max_period_multiple,)
        Scaled period-to-period differences e_m at the end of the run.
    status : Status
        ``periodic`` (``success``), ``not_periodic`` (no period within the budget: the window
        is the end of a transient, not a steady state), ``failed`` (the integration failed
        numerically: no window), or ``complete`` (a fixed-length run that was not asked to
        be periodic, e.g. the window of :func:`validate_orbit`).
    message : str
    wall_time_s : float
    n_rhs, n_jac : int
        Right-hand-side and Jacobian evaluations.
    settings : dict
        Solver settings used (method, rtol, atol, periodicity_tol, ...); treat as read-only.
    dof_names, dof_units : tuple of str
    error_history : ndarray, shape (periods checked, max_period_multiple)
        e_1 .. e_M at every period boundary of the run (``inf`` while fewer than 2 m periods
        exist): how the transient decayed, and the noise floor an impacting orbit reaches.

    Examples
    --------
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.timedomain import simulate_steady_state
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.5]], stiffness=[[4.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> res = simulate_steady_state(osc, 1.0, samples_per_period=64, chunk_periods=2)
    >>> res.success, res.periodic, res.period_multiple, round(res.period, 4)
    (True, True, 1, 6.2832)
    >>> res.t.shape, res.q.shape, res.qddot.shape, res.window_periods, res.dof_names
    ((64,), (1, 64), (1, 64), 1, ('q1',))
    """

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    qdot: NDArray[np.float64]
    qddot: NDArray[np.float64]
    omega: float
    period_multiple: int | None
    periods_simulated: int
    periodicity_errors: NDArray[np.float64]
    status: Status
    message: str
    wall_time_s: float
    n_rhs: int
    n_jac: int
    settings: Mapping[str, Any] = field(default_factory=dict)
    dof_names: tuple[str, ...] = ()
    dof_units: tuple[str, ...] = ()
    error_history: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0)))

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", Status(self.status))

    @property
    def success(self) -> bool:
        """True for a periodic steady state (or a completed fixed-length run)."""
        return self.status.success

    @property
    def integrated(self) -> bool:
        """True when the integration succeeded, whether or not the response is periodic."""
        return self.status != Status.FAILED

    @property
    def periodic(self) -> bool:
        """True when a period multiple was detected."""
        return self.period_multiple is not None

    @property
    def period(self) -> float:
        """Excitation period T = 2 pi/omega [s]."""
        return 2.0 * math.pi / self.omega

    @property
    def window_periods(self) -> int:
        """Number of excitation periods the window spans."""
        n = int(self.settings.get("samples_per_period", 1))
        return int(round(self.t.size / n)) if n else 0


@dataclass(frozen=True, eq=False)
class OrbitValidation:
    """Drift of a short integration started on a (claimed) periodic orbit.

    Attributes
    ----------
    drift : ndarray, shape (periods,)
        For lag k = 1..periods: max over t in [0, (periods - k) T] of the scaled difference
        |y(t + k T) - y(t)| / y_scale (k = periods compares the end state with the start).
    endpoint_drift : ndarray, shape (periods,)
        |y(k T) - y(0)| / y_scale (scaled, max over coordinates), k = 1..periods.
    reference_drift : ndarray or None, shape (periods,)
        Max scaled difference of each simulated period p = 0..periods-1 from ``reference``.
    max_drift : float
        max(drift, endpoint_drift, reference_drift).
    window : TimeDomainResult
        The last simulated period (with q'' from the equation of motion).
    contact_metrics : dict
        :func:`~hbtool.solvers.metrics.contact_metrics` of the last period (by element name).
    status : Status
        ``complete`` (``success``) or ``failed`` (the integration failed).
    message : str

    Examples
    --------
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.timedomain import validate_orbit
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[4.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> val = validate_orbit(osc, 1.0, [0.0], [0.0], periods=2, samples_per_period=64)   # not an orbit
    >>> val.success, val.drift.shape, round(val.max_drift, 3), val.window.q.shape, val.contact_metrics
    (True, (2,), 0.287, (1, 64), {})
    """

    drift: NDArray[np.float64]
    endpoint_drift: NDArray[np.float64]
    reference_drift: NDArray[np.float64] | None
    max_drift: float
    window: TimeDomainResult
    contact_metrics: dict[str, dict[str, Any]]
    status: Status
    message: str

    @property
    def success(self) -> bool:
        """True when the periods were integrated."""
        return self.status.success


# --------------------------------------------------------------------------- right-hand side
class _FirstOrder:
    """y' = g(t, y) of the system, y = [q, q'], with the exact Jacobian.

    Precomputes M^-1 applied to every constant operator, evaluates the element laws one by
    one on scalars (the generic ``element_forces`` pays array-stacking overhead on every
    call, which dominates an ODE right-hand side), and keeps the last laws' partials so that
    a Jacobian request at the state just evaluated costs nothing.
    """

    def __init__(self, system: MechanicalSystem, omega: float) -> None:
        self.system, self.omega = system, float(omega)
        self.n = system.n_dof
        minv = np.linalg.inv(system.mass)
        self.minv = minv
        self.a_k = -minv @ system.stiffness
        self.a_c = -minv @ system.damping
        self.w = np.asarray(system.directions, dtype=float)
        self.b = -minv @ self.w.T  # (n, n_el)
        exc = system.excitation
        self.f0 = minv @ exc.mean
        self.fc = exc.cos @ minv.T  # (H, n)
        self.fs = exc.sin @ minv.T
        self.harm = omega * np.arange(1, exc.n_harmonics + 1)
        self.laws = tuple(e.law for e in system.elements)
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


# --------------------------------------------------------------------------- checks
def _check_positive(name: str, x: Any, upper: float | None = None) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a number, got {x!r}") from None
    if not (math.isfinite(v) and v > 0) or (upper is not None and v >= upper):
        rng = f"in (0, {upper:g})" if upper is not None else "> 0"
        raise ModelError(f"{name} must be {rng}, got {x!r}")
    return v


def _check_int(name: str, x: Any, lo: int) -> int:
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or int(x) < lo:
        raise ModelError(f"{name} must be an integer >= {lo}, got {x!r}")
    return int(x)


def _check_tolerances(rtol: Any, atol: Any) -> tuple[float, float]:
    r = _check_positive("rtol", rtol, 0.1)
    if r < 1e-13:
        raise ModelError(f"rtol must be >= 1e-13 (double precision), got {rtol!r}")
    a = r if atol is None else _check_positive("atol", atol, 1.0)
    return r, a


def _check_method(method: str) -> str:
    if method not in METHODS:
        raise ModelError(f"unknown integration method {method!r}; use one of {', '.join(METHODS)}")
    return method


@dataclass(frozen=True)
class TimeDomainOptions:
    """Integration and periodicity settings of the time-domain solvers (validated at construction).

    Parameters
    ----------
    rtol : float
        Relative tolerance of the integrator, in [1e-13, 0.1).
    atol : float, optional
        Absolute tolerance relative to the coordinate scales (dimensionless): q_i gets
        ``atol * dof_scale[i]`` and q'_i ``atol * omega * dof_scale[i]``. Default ``rtol``.
    periodicity_tol : float
        Threshold on the scaled period-to-period difference e_m (module docstring), in (0, 1).
    max_periods : int
        Give up (status ``not_periodic``) after this many excitation periods.
    max_period_multiple : int
        Largest period multiple m tried.
    samples_per_period : int
        Output samples per excitation period (>= 16); also the grid of the periodicity test.
    method : {"odeint", "LSODA", "DOP853", "RK45", "Radau", "BDF"}
        ``"odeint"``: ODEPACK LSODA with the exact Jacobian (default); the others are
        :func:`scipy.integrate.solve_ivp` methods (implicit ones get the exact Jacobian).
    chunk_periods : int
        Periods integrated per integrator call between periodicity checks.

    Examples
    --------
    >>> from hbtool.solvers.timedomain import TimeDomainOptions
    >>> TimeDomainOptions(rtol=1e-9).atol_or_rtol
    1e-09
    >>> try:
    ...     TimeDomainOptions(rtol=5.0)
    ... except ValueError as exc:
    ...     print(exc)
    rtol must be in (0, 0.1), got 5.0
    """

    rtol: float = DEFAULT_RTOL
    atol: float | None = None
    periodicity_tol: float = DEFAULT_PERIODICITY_TOL
    max_periods: int = 600
    max_period_multiple: int = 4
    samples_per_period: int = DEFAULT_SAMPLES
    method: str = "odeint"
    chunk_periods: int = 8

    def __post_init__(self) -> None:
        rtol, atol = _check_tolerances(self.rtol, self.atol)
        object.__setattr__(self, "rtol", rtol)
        object.__setattr__(self, "atol", None if self.atol is None else atol)
        object.__setattr__(self, "periodicity_tol", _check_positive("periodicity_tol", self.periodicity_tol, 1.0))
        object.__setattr__(self, "max_periods", _check_int("max_periods", self.max_periods, 2))
        object.__setattr__(self, "max_period_multiple", _check_int("max_period_multiple", self.max_period_multiple, 1))
        object.__setattr__(self, "samples_per_period", _check_int("samples_per_period", self.samples_per_period, 16))
        object.__setattr__(self, "chunk_periods", _check_int("chunk_periods", self.chunk_periods, 1))
        _check_method(self.method)

    @property
    def atol_or_rtol(self) -> float:
        """The absolute tolerance used (``rtol`` when ``atol`` is not given)."""
        return self.rtol if self.atol is None else float(self.atol)

    @classmethod
    def build(cls, options: TimeDomainOptions | None = None, **overrides: Any) -> TimeDomainOptions:
        """``options`` (default: the defaults) with ``overrides`` replaced; an unknown name or an
        object that is not a :class:`TimeDomainOptions` is a clear error."""
        if options is not None and not isinstance(options, cls):
            raise TypeError(f"options must be a TimeDomainOptions, got {type(options).__name__}")
        names = [f.name for f in fields(cls)]
        unknown = [k for k in overrides if k not in names]
        if unknown:
            raise TypeError(f"unknown time-domain option(s) {', '.join(map(repr, unknown))}; valid: {', '.join(names)}")
        base = options or cls()
        return replace(base, **overrides) if overrides else base


def _state(system: MechanicalSystem, name: str, x: ArrayLike | None) -> NDArray[np.float64]:
    n = system.n_dof
    if x is None:
        return np.zeros(n)
    a = np.asarray(x, dtype=float).reshape(-1)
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
    system: MechanicalSystem, q0: ArrayLike | None = None, *, tol: float = 1e-12, max_iter: int = 200
) -> NDArray[np.float64]:
    """Equilibrium under the mean excitation: K q + sum_e w_e f_e(w_e^T q, 0) = F_0.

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
    exc = system.excitation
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

    x = _state(system, "q0", q0) / s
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


def _integrate(
    rhs: _FirstOrder, t_grid: NDArray, y0: NDArray, method: str, rtol: float, atol_vec: NDArray, max_step: float
) -> tuple[NDArray, bool, str]:
    """States at ``t_grid`` (shape (len, 2n)); ``(y, ok, message)``; never raises on failure."""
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


def _window(
    system: MechanicalSystem, rhs: _FirstOrder, t: NDArray, y: NDArray, omega: float
) -> tuple[NDArray, NDArray, NDArray]:
    """q, q', q'' (each (n, m)) of sampled states y (m, 2n), q'' from the equation of motion."""
    n = system.n_dof
    q = np.ascontiguousarray(y[:, :n].T)
    qd = np.ascontiguousarray(y[:, n:].T)
    qdd = system.acceleration(t, q, qd, omega) if t.size else np.zeros_like(q)
    return q, qd, qdd


def _result(rhs: _FirstOrder, window, detected, outcome, wall: float, settings: dict) -> TimeDomainResult:
    """The result of a run: ``window`` (t, y), ``detected`` (period multiple, periods
    integrated, periodicity errors) and ``outcome`` (status, message)."""
    system, omega = rhs.system, rhs.omega
    (t, y), (multiple, periods, errors), (status, message) = window, detected, outcome
    q, qd, qdd = _window(system, rhs, t, y, omega)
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


# --------------------------------------------------------------------------- public solvers
def simulate_steady_state(
    system: MechanicalSystem,
    omega: float,
    options: TimeDomainOptions | None = None,
    *,
    q0: ArrayLike | None = None,
    qdot0: ArrayLike | None = None,
    **overrides: Any,
) -> TimeDomainResult:
    """Integrate until the response is periodic and return its last steady window.

    Parameters
    ----------
    system : MechanicalSystem
    omega : float
        Excitation angular frequency [rad/s]; T = 2 pi/omega.
    options : TimeDomainOptions, optional
        Integration and periodicity settings (default :class:`TimeDomainOptions`).
    q0, qdot0 : array_like, shape (n,), optional
        Initial state; default :func:`static_solution` at rest.
    **overrides
        Fields of :class:`TimeDomainOptions` for this call (``rtol=1e-9``, ``max_periods=2000``, ...).

    Returns
    -------
    TimeDomainResult
        Window: the last ``period_multiple`` periods when periodic, else the last
        ``max_period_multiple`` periods. Numerical failure gives
        ``status="failed"`` (never an exception); bad arguments raise ``ModelError``.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.timedomain import simulate_steady_state
    >>> # q'' + 0.5 q' + 4 q = cos(t): steady amplitude 1 / |3 + 0.5i|
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.5]], stiffness=[[4.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> res = simulate_steady_state(osc, 1.0, samples_per_period=64, chunk_periods=2)
    >>> res.status, res.period_multiple, res.periods_simulated
    ('periodic', 1, 6)
    >>> round(float(np.ptp(res.q)) / 2, 3), round(1 / abs(3 + 0.5j), 3)
    (0.329, 0.329)
    """
    start = time.perf_counter()
    omega = _check_positive("omega", omega)
    opt = TimeDomainOptions.build(options, **overrides)
    settings = {
        "method": opt.method,
        "rtol": opt.rtol,
        "atol": opt.atol_or_rtol,
        "periodicity_tol": opt.periodicity_tol,
        "max_periods": opt.max_periods,
        "max_period_multiple": opt.max_period_multiple,
        "samples_per_period": opt.samples_per_period,
        "chunk_periods": opt.chunk_periods,
        "start": "static solution" if q0 is None else "given state",
    }
    qd_init = _state(system, "qdot0", qdot0)
    q_init = static_solution(system) if q0 is None else _state(system, "q0", q0)
    run = _SteadyRun(system, omega, settings, np.concatenate([q_init, qd_init]))
    while run.done < settings["max_periods"]:
        found = run.advance()
        if found is not None:
            return run.result(*found, time.perf_counter() - start)
    return run.result(*run.last_chance(), time.perf_counter() - start)


class _SteadyRun:
    """The state of :func:`simulate_steady_state`: chunks integrated so far, the last samples
    kept for the periodicity test, and the test history."""

    def __init__(self, system: MechanicalSystem, omega: float, settings: dict, y0: NDArray) -> None:
        self.system, self.omega, self.settings = system, omega, settings
        self.rhs = _FirstOrder(system, omega)
        self.scale = state_scale(system, omega)
        self.n_s, self.mmax = settings["samples_per_period"], settings["max_period_multiple"]
        self.period = 2.0 * math.pi / omega
        self.dt = self.period / self.n_s
        # samples needed to test every multiple at every boundary of a chunk
        self.keep = (2 * self.mmax + settings["chunk_periods"]) * self.n_s
        self.y, self.buf, self.t0, self.done = y0, y0[None, :], 0.0, 0
        self.errors = np.full(self.mmax, np.inf)
        self.hist: list[NDArray] = []
        self.beyond = 0  # periods integrated past the boundary where the period was found

    def advance(self):
        """Integrate one chunk and test periodicity at each of its period boundaries.

        Returns None to go on, or the arguments of :meth:`result` (periodic or failed)."""
        st, n_s = self.settings, self.n_s
        k = min(st["chunk_periods"], st["max_periods"] - self.done)
        grid = self.t0 + self.dt * np.arange(k * n_s + 1)
        ys, ok, msg = _integrate(
            self.rhs, grid, self.y, st["method"], st["rtol"], st["atol"] * self.scale, self.period / 4
        )
        if not ok:
            empty = (np.zeros(0), np.zeros((0, 2 * self.system.n_dof)))
            return (
                *empty,
                None,
                Status.FAILED,
                f"integration failed after {self.done} periods ({st['method']}): {msg}",
            )
        self.buf = np.vstack([self.buf, ys[1:]])[-(self.keep + 1) :]
        self.y, self.t0 = ys[-1].copy(), grid[-1]
        # test at every period boundary of the chunk so the reported count is exact
        for j in range(1, k + 1):
            end = self.buf.shape[0] - (k - j) * n_s
            m, errs = detect_period(self.buf[:end].T, n_s, st["periodicity_tol"], self.mmax, self.scale)
            self.hist.append(errs)
            self.errors = errs
            if m is not None:
                self.done += j
                cut = self.buf[end - m * n_s - 1 : end - 1]  # [t_b - m T, t_b), t_b the boundary
                t_w = self.t0 - (k - j) * self.period - m * self.period + self.dt * np.arange(m * n_s)
                msg = f"periodic with {m} x T after {self.done} periods (e_{m} = {errs[m - 1]:.2e})"
                if j < k:
                    msg += f"; integrated {k - j} periods beyond"
                self.beyond = k - j
                return t_w, cut, m, Status.PERIODIC, msg
        self.done += k
        return None

    def last_chance(self):
        """After the budget: a weak subharmonic never separates clearly from its divisors;
        else the last periods, not periodic."""
        st, n_s = self.settings, self.n_s
        m, self.errors = detect_period(self.buf.T, n_s, st["periodicity_tol"], self.mmax, self.scale, separation=1.0)
        if m is not None:
            t_w = self.t0 - m * self.period + self.dt * np.arange(m * n_s)
            msg = (
                f"periodic with {m} x T at the last period {self.done} (e_{m} = {self.errors[m - 1]:.2e}; "
                "its divisors never failed by the separation factor, a weak subharmonic)"
            )
            return t_w, self.buf[-m * n_s - 1 : -1], m, Status.PERIODIC, msg
        w = min(self.mmax * n_s, self.buf.shape[0] - 1)
        t_w = self.t0 - w * self.dt + self.dt * np.arange(w)
        msg = (
            f"not periodic with any multiple 1..{self.mmax} of T after {self.done} periods "
            f"(e_1..e_{self.mmax} = {', '.join(f'{e:.1e}' for e in self.errors)}; "
            f"tolerance {st['periodicity_tol']:.0e})"
        )
        return t_w, self.buf[-w - 1 : -1], None, Status.NOT_PERIODIC, msg

    def result(self, t, y, multiple, status, message, wall) -> TimeDomainResult:
        periods = self.done + self.beyond
        res = _result(self.rhs, (t, y), (multiple, periods, self.errors), (status, message), wall, self.settings)
        if status == Status.FAILED:
            return res
        return _with_detected(res, self.done if multiple is not None else None, self.hist)


def refine_steady_state(
    system: MechanicalSystem, result: TimeDomainResult, factor: float = 100.0, max_periods: int = 600
) -> TimeDomainResult:
    """Continue a periodic steady state with tolerances ``factor`` times tighter.

    Starts from the first state of ``result``'s window that lies on a period boundary (so the
    excitation phase is 0) and integrates with rtol and atol divided by ``factor`` and the
    periodicity tolerance divided by 10, until periodic again. A steady state whose metrics
    move under this is tolerance-sensitive: on B-coast at 3000 r/min the unloaded gear leaves
    its flank by 7 nm per response period, and the default tolerances leave its P-P
    acceleration 26 % low (7.75 m/s^2; rtol 1e-10 until periodic: 10.53 m/s^2, 1496 more
    periods), while the other Table-4 cases move by at most 0.12 %.

    Parameters
    ----------
    system : MechanicalSystem
    result : TimeDomainResult
        A run of :func:`simulate_steady_state` with a window (its settings give the
        tolerances, method and sampling to tighten).
    factor : float
        > 1: how much tighter rtol and atol are.
    max_periods : int
        Periods allowed to become periodic again.

    Returns
    -------
    TimeDomainResult
        Of the tighter run (never raises on numerical failure).

    Examples
    --------
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.timedomain import refine_steady_state, simulate_steady_state
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.5]], stiffness=[[4.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> res = simulate_steady_state(osc, 1.0, samples_per_period=64, chunk_periods=2)
    >>> tight = refine_steady_state(osc, res, factor=100.0)
    >>> # amplitude 1 / |3 + 0.5 i| = 0.3288 (the 64 samples per period see 0.3286)
    >>> tight.status, f"{tight.settings['rtol']:.0e}", round(float(abs(tight.q).max()), 3)
    ('periodic', '1e-09', 0.329)
    """
    if not (isinstance(factor, (int, float)) and math.isfinite(factor) and factor > 1.0):
        raise ModelError(f"factor must be a finite number > 1, got {factor!r}")
    if not result.t.size:
        raise ModelError("the run to refine has no steady window")
    st = result.settings
    phase = np.mod(result.t / result.period + 1e-9, 1.0)
    j = int(np.argmin(phase))  # the first sample of a period in the window
    rtol = float(st["rtol"]) / factor
    atol = float(st["atol"] if st.get("atol") is not None else st["rtol"]) / factor
    return simulate_steady_state(
        system,
        result.omega,
        q0=result.q[:, j],
        qdot0=result.qdot[:, j],
        rtol=max(rtol, 1.1e-13),
        atol=max(atol, 1.1e-13),
        periodicity_tol=float(st["periodicity_tol"]) / 10.0,
        max_periods=int(max_periods),
        max_period_multiple=int(st.get("max_period_multiple", 4)),
        samples_per_period=int(st.get("samples_per_period", DEFAULT_SAMPLES)),
        method=str(st.get("method", "odeint")),
    )


def _with_detected(res: TimeDomainResult, periods_to_periodic: int | None, hist: list) -> TimeDomainResult:
    s = dict(res.settings)
    s["periods_to_periodic"] = periods_to_periodic
    h = np.array(hist, dtype=float).reshape(len(hist), -1)
    return replace(res, settings=s, error_history=h)


def validate_orbit(
    system: MechanicalSystem,
    omega: float,
    q0: ArrayLike,
    qdot0: ArrayLike,
    options: TimeDomainOptions | None = None,
    *,
    periods: int = 3,
    reference: tuple[ArrayLike, ArrayLike] | None = None,
    period_multiple: int = 1,
    **overrides: Any,
) -> OrbitValidation:
    """Integrate a few periods from a given state and measure how far the orbit drifts.

    Parameters
    ----------
    system : MechanicalSystem
    omega : float
        Excitation angular frequency [rad/s].
    q0, qdot0 : array_like, shape (n,)
        State at t = 0 (phase zero of the excitation), e.g. from a harmonic-balance solution.
    periods : int
        Periods to integrate (>= 1).
    reference : (q_ref, qdot_ref), optional
        One period of the claimed orbit, each shape (n, samples_per_period), sampled at
        t_j = j T / samples_per_period.
    options : TimeDomainOptions, optional
        Its ``rtol``, ``atol``, ``samples_per_period`` and ``method`` are used (the
        periodicity settings are not: the run has a fixed length).
    period_multiple : int
        Response period of the claimed orbit in excitation periods (a subharmonic orbit of
        order nu returns to its state after nu periods only): the period-map drift is taken
        after every ``period_multiple`` periods and the contact metrics over the last
        ``period_multiple`` periods (per excitation period). ``periods`` should be a multiple.

    Returns
    -------
    OrbitValidation
        Drifts are dimensionless (state scaled by [dof_scale, omega dof_scale]).

    Examples
    --------
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.timedomain import validate_orbit
    >>> # q'' + 0.2 q' + 4 q = cos(t) has the orbit q = a cos(t) + b sin(t), a - ib = 1 / (3 + 0.2i)
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[4.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> amp = 1 / (3 + 0.2j)
    >>> val = validate_orbit(osc, 1.0, [amp.real], [-amp.imag], periods=2, samples_per_period=64)
    >>> val.success, val.max_drift < 1e-5, val.endpoint_drift.shape
    (True, True, (2,))
    """
    start = time.perf_counter()
    omega = _check_positive("omega", omega)
    opt = TimeDomainOptions.build(options, **overrides)
    rtol, atol, n_s, method = opt.rtol, opt.atol_or_rtol, opt.samples_per_period, opt.method
    periods = _check_int("periods", periods, 1)
    mult = _check_int("period_multiple", period_multiple, 1)
    if mult > periods:
        raise ModelError(f"period_multiple = {mult} exceeds the {periods} periods integrated")
    y0 = np.concatenate([_state(system, "q0", q0), _state(system, "qdot0", qdot0)])
    ref = _reference_states(system, reference, n_s)
    settings = {"method": method, "rtol": rtol, "atol": atol, "samples_per_period": n_s, "periods": periods}
    rhs = _FirstOrder(system, omega)
    scale = state_scale(system, omega)
    period = 2.0 * math.pi / omega
    grid = period / n_s * np.arange(periods * n_s + 1)
    ys, ok, msg = _integrate(rhs, grid, y0, method, rtol, atol * scale, period / 4)
    wall = time.perf_counter() - start
    if not ok:
        no_window = (np.zeros(0), np.zeros((0, 2 * system.n_dof)))
        empty = _result(rhs, no_window, (None, 0, []), (Status.FAILED, msg), wall, settings)
        inf = np.full(periods, np.inf)
        return OrbitValidation(
            inf, inf, None, math.inf, empty, {}, Status.FAILED, f"integration failed ({method}): {msg}"
        )
    drift = _orbit_drift(ys / scale, n_s, periods)
    endpoint = np.max(np.abs(ys[mult * n_s :: mult * n_s] - y0) / scale, axis=1)
    ref_drift = None
    if ref is not None:
        cycles = ys[:-1].reshape(periods, n_s, 2 * system.n_dof) / scale
        ref_drift = np.max(np.abs(cycles - (ref / scale)[None]), axis=(1, 2))
    last = slice((periods - mult) * n_s, periods * n_s)
    window = _result(rhs, (grid[last], ys[last]), (None, periods, []), (Status.COMPLETE, msg), wall, settings)
    parts = [np.max(drift), np.max(endpoint)] + ([np.max(ref_drift)] if ref_drift is not None else [])
    return OrbitValidation(
        drift=drift,
        endpoint_drift=endpoint,
        reference_drift=ref_drift,
        max_drift=float(max(parts)),
        window=window,
        contact_metrics=contact_metrics(system, window.q, window.qddot, float(mult)),
        status=Status.COMPLETE,
        message=f"{periods} periods integrated ({method}); max scaled drift {max(parts):.2e}",
    )


def _reference_states(system: MechanicalSystem, reference, n_s: int) -> NDArray | None:
    """The claimed orbit's states (n_s, 2n) from (q_ref, qdot_ref), each (n, n_s)."""
    if reference is None:
        return None
    n = system.n_dof
    qr = np.asarray(reference[0], dtype=float)
    qdr = np.asarray(reference[1], dtype=float)
    if qr.shape != (n, n_s) or qdr.shape != (n, n_s):
        raise ModelError(f"reference must be two ({n}, {n_s}) arrays, got {qr.shape} and {qdr.shape}")
    return np.vstack([qr, qdr]).T


def _orbit_drift(z: NDArray, n_s: int, periods: int) -> NDArray:
    """d_k = max over t in [0, (P - k) T] of |z(t + k T) - z(t)|, k = 1..P (z scaled, (m, 2n))."""
    return np.array([float(np.max(np.abs(z[k * n_s :] - z[: z.shape[0] - k * n_s]))) for k in range(1, periods + 1)])
