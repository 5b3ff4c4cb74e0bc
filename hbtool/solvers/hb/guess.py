"""Initial guesses of a periodic solve: the static equilibrium, a time-domain warm-up, the
linear response.

Each is a small function on a system (or an HB problem) that returns coefficients or states
to start Newton from; :mod:`hbtool.solvers.hb.start` combines them into the start stages of
:func:`hbtool.solvers.hb.solve.solve_periodic`.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hbtool.eom.system import MechanicalSystem
from hbtool.solvers.hb.residual import HBProblem
from hbtool.solvers.timedomain import TimeDomainResult, simulate_steady_state, static_solution


def static_guess(system: MechanicalSystem, omega: float | None = None) -> NDArray[np.float64]:
    """The static equilibrium (:func:`hbtool.solvers.timedomain.static_solution`; under the forcing
    at ``omega`` for a forcing scheduled over frequency), shape (n,).

    Its non-convergence warning is silenced: it is only a starting point for Newton.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.guess import static_guess
    >>> # q + q^3 = 2 under the mean force: q = 1
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 1.0),),
    ...                            excitation=HarmonicExcitation([2.0], [[0.2]], [[0.0]]))
    >>> np.round(static_guess(duffing), 9).tolist()
    [1.0]
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return static_solution(system, omega=omega)


def warmup_guess(
    system: MechanicalSystem,
    omega: float,
    periods: int,
    q0: ArrayLike | None = None,
    qdot0: ArrayLike | None = None,
    max_wall_time: float = math.inf,
) -> tuple[NDArray[np.float64], TimeDomainResult]:
    """The last period of a time-domain run of ``periods`` excitation periods.

    Parameters
    ----------
    system : MechanicalSystem
    omega : float
        Excitation angular frequency [rad/s].
    periods : int
        Periods to integrate (the run stops earlier if it is already periodic).
    q0, qdot0 : array_like, shape (n,), optional
        Initial state (default: the static state at rest).
    max_wall_time : float
        Wall-time budget [s]; a finite budget is checked after every period.

    Returns
    -------
    q : ndarray, shape (n, 1024)
        Coordinates over the last period, uniformly sampled from phase 0 (fewer samples, or
        none, when the run failed or ran out of time within its first period).
    result : TimeDomainResult

    Examples
    --------
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.guess import warmup_guess
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[4.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> q, res = warmup_guess(osc, 1.0, periods=3)
    >>> q.shape, res.periods_simulated, res.status
    ((1, 1024), 3, 'not_periodic')
    """
    res = simulate_steady_state(
        system,
        omega,
        q0=q0,
        qdot0=qdot0,
        max_periods=max(int(periods), 2),
        max_period_multiple=1,
        samples_per_period=1024,
        chunk_periods=max(int(periods), 2) if math.isinf(max_wall_time) else 1,
        max_wall_time=max_wall_time,
    )
    s = res.q.shape[1]
    per = 1024 if s >= 1024 else s
    return res.q[:, -per:], res


def linear_guess(problem: HBProblem, omega: float) -> NDArray[np.float64]:
    """Retained unknowns of the linear response (elements left out), a cold-start guess.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> from hbtool.solvers.hb.guess import linear_guess
    >>> # q'' + 0.2 q' + 4 q = cos(t): q = a cos(t) + b sin(t) with (3 + 0.2i)(a - ib) = 1
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[4.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> problem = HBProblem(osc, harmonics=1)
    >>> x = linear_guess(problem, 1.0)
    >>> np.round(x, 6).tolist()
    [0.0, 0.331858, 0.022124]
    >>> float(np.max(np.abs(problem.residual(x, 1.0)[0]))) < 1e-12
    True
    """
    lb = problem.linear_blocks(omega)
    q = np.linalg.solve(lb.op, lb.rhs[:, :, None])[:, :, 0]  # (H+1, m) complex
    return problem.basis.from_complex(q.T).ravel()
