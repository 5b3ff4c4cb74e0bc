"""Validation of a periodic orbit (e.g. one from harmonic balance) by integrating from its state."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hbtool.eom.system import MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.solvers.metrics import contact_metrics
from hbtool.solvers.timedomain.integrate import FirstOrderSystem, initial_state, integrate, state_scale, steady_result
from hbtool.solvers.timedomain.options import TimeDomainOptions, check_int, check_positive
from hbtool.solvers.timedomain.results import OrbitValidation
from hbtool.status import Status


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
    omega = check_positive("omega", omega)
    opt = TimeDomainOptions.build(options, **overrides)
    rtol, atol, n_s, method = opt.rtol, opt.atol_or_rtol, opt.samples_per_period, opt.method
    periods = check_int("periods", periods, 1)
    mult = check_int("period_multiple", period_multiple, 1)
    if mult > periods:
        raise ModelError(f"period_multiple = {mult} exceeds the {periods} periods integrated")
    y0 = np.concatenate([initial_state(system, "q0", q0), initial_state(system, "qdot0", qdot0)])
    ref = _reference_states(system, reference, n_s)
    settings = {"method": method, "rtol": rtol, "atol": atol, "samples_per_period": n_s, "periods": periods}
    rhs = FirstOrderSystem(system, omega)
    scale = state_scale(system, omega)
    period = 2.0 * math.pi / omega
    grid = period / n_s * np.arange(periods * n_s + 1)
    ys, ok, msg = integrate(rhs, grid, y0, method, rtol, atol * scale, period / 4)
    wall = time.perf_counter() - start
    if not ok:
        no_window = (np.zeros(0), np.zeros((0, 2 * system.n_dof)))
        empty = steady_result(rhs, no_window, (None, 0, []), (Status.FAILED, msg), wall, settings)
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
    window = steady_result(rhs, (grid[last], ys[last]), (None, periods, []), (Status.COMPLETE, msg), wall, settings)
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
