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

from hbtool.solvers.timedomain.integrate import state_scale, static_solution
from hbtool.solvers.timedomain.options import (
    DEFAULT_PERIODICITY_TOL,
    DEFAULT_RTOL,
    DEFAULT_SAMPLES,
    METHODS,
    TimeDomainOptions,
)
from hbtool.solvers.timedomain.results import OrbitValidation, TimeDomainResult
from hbtool.solvers.timedomain.steady import refine_steady_state, simulate_steady_state
from hbtool.solvers.timedomain.validate import validate_orbit

__all__ = [
    "DEFAULT_PERIODICITY_TOL",
    "DEFAULT_RTOL",
    "DEFAULT_SAMPLES",
    "METHODS",
    "OrbitValidation",
    "TimeDomainOptions",
    "TimeDomainResult",
    "refine_steady_state",
    "simulate_steady_state",
    "state_scale",
    "static_solution",
    "validate_orbit",
]
