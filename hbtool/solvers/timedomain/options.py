"""The time-domain options: tolerances, method, periodicity rule and budgets, validated where built."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from hbtool.exceptions import ModelError

METHODS = ("odeint", "LSODA", "DOP853", "RK45", "Radau", "BDF")


DEFAULT_RTOL = 1e-7


DEFAULT_PERIODICITY_TOL = 1e-3


DEFAULT_SAMPLES = 2048


# --------------------------------------------------------------------------- checks
def check_positive(name: str, x: Any, upper: float | None = None) -> float:
    """``x`` as a finite float > 0 (and <= ``upper``), or a ModelError naming ``name``."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a number, got {x!r}") from None
    if not (math.isfinite(v) and v > 0) or (upper is not None and v >= upper):
        rng = f"in (0, {upper:g})" if upper is not None else "> 0"
        raise ModelError(f"{name} must be {rng}, got {x!r}")
    return v


def check_int(name: str, x: Any, lo: int) -> int:
    """``x`` as an integer >= ``lo`` (bools refused), or a ModelError naming ``name``."""
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or int(x) < lo:
        raise ModelError(f"{name} must be an integer >= {lo}, got {x!r}")
    return int(x)


def _check_tolerances(rtol: Any, atol: Any) -> tuple[float, float]:
    r = check_positive("rtol", rtol, 0.1)
    if r < 1e-13:
        raise ModelError(f"rtol must be >= 1e-13 (double precision), got {rtol!r}")
    a = r if atol is None else check_positive("atol", atol, 1.0)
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
    max_wall_time : float
        Wall-time budget [s] (inf for none), checked between chunks: the run then ends with
        status ``timeout`` and the last periods integrated.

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
    max_wall_time: float = math.inf

    def __post_init__(self) -> None:
        rtol, atol = _check_tolerances(self.rtol, self.atol)
        object.__setattr__(self, "rtol", rtol)
        object.__setattr__(self, "atol", None if self.atol is None else atol)
        object.__setattr__(self, "periodicity_tol", check_positive("periodicity_tol", self.periodicity_tol, 1.0))
        object.__setattr__(self, "max_periods", check_int("max_periods", self.max_periods, 2))
        object.__setattr__(self, "max_period_multiple", check_int("max_period_multiple", self.max_period_multiple, 1))
        object.__setattr__(self, "samples_per_period", check_int("samples_per_period", self.samples_per_period, 16))
        object.__setattr__(self, "chunk_periods", check_int("chunk_periods", self.chunk_periods, 1))
        _check_method(self.method)
        mw = self.max_wall_time
        if isinstance(mw, bool) or not isinstance(mw, (int, float)) or not mw > 0 or math.isnan(mw):
            raise ModelError(f"max_wall_time must be > 0 s (inf for none), got {mw!r}")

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
