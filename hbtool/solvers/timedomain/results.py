"""What a time-domain run returns: the steady-state result and the validation of an orbit."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hbtool.status import Status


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
        is the end of a transient, not a steady state), ``timeout`` (the wall-time budget ran
        out: the window is the end of the transient so far), ``failed`` (the integration failed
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
