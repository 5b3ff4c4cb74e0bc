"""Integration from a start state to a periodic steady state (and its refinement at tighter tolerances)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hbtool.eom.system import MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.solvers.metrics import detect_period
from hbtool.solvers.timedomain.integrate import (
    BUDGET_MESSAGE,
    FirstOrderSystem,
    initial_state,
    integrate,
    state_scale,
    static_solution,
    steady_result,
    with_detected,
)
from hbtool.solvers.timedomain.options import DEFAULT_SAMPLES, TimeDomainOptions, check_positive
from hbtool.solvers.timedomain.results import TimeDomainResult
from hbtool.status import Status


# --------------------------------------------------------------------------- public solvers
def simulate_steady_state(
    system: MechanicalSystem,
    omega: float,
    options: TimeDomainOptions | None = None,
    *,
    q0: ArrayLike | None = None,
    qdot0: ArrayLike | None = None,
    progress: Callable[[int], None] | None = None,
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
    progress : callable, optional
        ``progress(periods)`` after every chunk, with the periods integrated so far.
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
    omega = check_positive("omega", omega)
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
    qd_init = initial_state(system, "qdot0", qdot0)
    q_init = static_solution(system, omega=omega) if q0 is None else initial_state(system, "q0", q0)
    run = _SteadyRun(system, omega, settings, np.concatenate([q_init, qd_init]), start + opt.max_wall_time)
    while run.done < settings["max_periods"]:
        found = run.advance() if time.perf_counter() < run.rhs.deadline else run.out_of_time()
        if progress is not None:
            progress(run.done)
        if found is not None:
            return run.result(*found, time.perf_counter() - start)
    return run.result(*run.last_chance(), time.perf_counter() - start)


class _SteadyRun:
    """The state of :func:`simulate_steady_state`: chunks integrated so far, the last samples
    kept for the periodicity test, and the test history."""

    def __init__(
        self, system: MechanicalSystem, omega: float, settings: dict, y0: NDArray, deadline: float = math.inf
    ) -> None:
        self.system, self.omega, self.settings = system, omega, settings
        self.rhs = FirstOrderSystem(system, omega, deadline)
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
        ys, ok, msg = integrate(
            self.rhs, grid, self.y, st["method"], st["rtol"], st["atol"] * self.scale, self.period / 4
        )
        if not ok and msg == BUDGET_MESSAGE:
            return self.out_of_time()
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

    def out_of_time(self):
        """The wall-time budget ran out: the last periods integrated (none within the first)."""
        t_w, y_w, *_ = self.last_chance()
        return t_w, y_w, None, Status.TIMEOUT, f"{BUDGET_MESSAGE} after {self.done} periods"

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
        res = steady_result(self.rhs, (t, y), (multiple, periods, self.errors), (status, message), wall, self.settings)
        if status == Status.FAILED:
            return res
        return with_detected(res, self.done if multiple is not None else None, self.hist)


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
