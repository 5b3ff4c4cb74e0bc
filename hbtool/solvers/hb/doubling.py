"""The period-2 orbit next to a T-periodic HB orbit that is unstable by period doubling."""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any

import numpy as np

from hbtool.exceptions import ModelError
from hbtool.solvers.hb.basis import HarmonicBasis
from hbtool.solvers.hb.solve import HBSolution, solve_periodic
from hbtool.solvers.timedomain import simulate_steady_state
from hbtool.status import Status

#: Growth of the period-doubling perturbation aimed at by :func:`solve_period_doubled`'s
#: time-domain run (from the HB truncation error, ~1e-3, to the size of the new orbit).
PD_GROWTH = 1e4


#: Time-domain periods after the growth, for the transient to settle near the new orbit.
PD_SETTLE_PERIODS = 30


def doubling_multiplier(fl) -> float:
    """Largest |mu| among the Floquet multipliers with negative real part (0 if none): above 1,
    the orbit loses stability by period doubling.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.hb.doubling import doubling_multiplier
    >>> from hbtool.solvers.stability import FloquetResult
    >>> mu = np.array([-1.17 + 0j, 0.86 + 0.47j, 0.86 - 0.47j])
    >>> doubling_multiplier(FloquetResult(np.zeros(3, complex), mu, 1.17, False, "hill"))
    1.17
    """
    neg = fl.multipliers[np.real(fl.multipliers) < 0]
    return float(np.max(np.abs(neg))) if neg.size else 0.0


def solve_period_doubled(
    base: HBSolution,
    *,
    harmonics: int | None = None,
    warmup_periods: int | None = None,
    max_multiplier: float | None = None,
    validate: bool = True,
    **options: Any,
) -> HBSolution:
    """The period-2 orbit next to a T-periodic HB orbit that is unstable by period doubling.

    A multiplier mu < -1 means the time domain leaves the orbit with alternating periods, so
    the steady response (if periodic) repeats after 2T. Strategy: integrate the model from
    the unstable orbit until the perturbation has grown by :data:`PD_GROWTH` (ln(PD_GROWTH)
    / ln|mu| periods) plus :data:`PD_SETTLE_PERIODS`, take the last two periods as the guess,
    and solve HB in the subharmonic basis (nu = 2) with the time-domain guard. Measured on
    B-coast at 3000 r/min (mu = -1.166): 90 periods and H = 256 of omega/2 give the period-2
    orbit the 1008-period time-domain run from rest settles on (P-P deflections +0.2 % and
    +1.3 %, single-sided impacts every second period).

    Parameters
    ----------
    base : HBSolution
        The T-periodic orbit (subharmonic 1).
    harmonics : int, optional
        H of omega/2 (default 2 base.harmonics: the same resolution in time).
    warmup_periods : int, optional
        Time-domain periods (default from ``max_multiplier``).
    max_multiplier : float, optional
        |mu| of the doubling multiplier (default: Hill's method on 16 harmonics).
    validate : bool
        The time-domain guard on the period-2 orbit (3 response periods).
    **options
        Passed to :func:`solve_periodic`.

    Returns
    -------
    HBSolution
        With ``subharmonic = 2``; ``start`` says how it was reached. Never raises on a
        numerical outcome: a base orbit that is not unstable by period doubling is returned
        with status ``not_applicable``, a failed time-domain run with ``failed``; only a base
        orbit that is not T-periodic (bad input) raises ModelError.

    Examples
    --------
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.doubling import solve_period_doubled
    >>> from hbtool.solvers.hb.solve import solve_periodic
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 0.5),),
    ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
    >>> pd = solve_period_doubled(solve_periodic(duffing, 0.8, harmonics=5))   # a stable orbit: nothing to double
    >>> pd.success, pd.status, pd.message
    (False, 'not_applicable', 'the base orbit is not unstable by period doubling (|mu| = 0.675)')

    B-coast at 3000 r/min is the driveline case (``tests/test_hb_solve.py``).
    """
    if base.subharmonic != 1:
        raise ModelError(f"the base orbit must be T-periodic (subharmonic 1), got {base.subharmonic}")
    if max_multiplier is None:
        max_multiplier = doubling_multiplier(base.floquet(16))
    if not max_multiplier > 1.0:
        return replace(
            base,
            status=Status.NOT_APPLICABLE,
            message=f"the base orbit is not unstable by period doubling (|mu| = {max_multiplier:.3g})",
        )
    t0 = time.perf_counter()
    n_td = (
        warmup_periods
        if warmup_periods is not None
        else int(math.ceil(math.log(PD_GROWTH) / math.log(max_multiplier))) + PD_SETTLE_PERIODS
    )
    n_td += n_td % 2
    h = int(harmonics) if harmonics is not None else 2 * base.harmonics

    q0, v0 = base.state()
    spp = 1024
    # one chunk: no periodicity test on the way, the window is the last two periods
    res = simulate_steady_state(
        base.system,
        base.omega,
        q0=q0,
        qdot0=v0,
        max_periods=n_td,
        max_period_multiple=2,
        samples_per_period=spp,
        chunk_periods=n_td,
    )
    if not res.integrated or res.q.shape[1] < 2 * spp:
        return replace(
            base,
            status=Status.FAILED,
            message=f"time-domain run failed: {res.message}",
            wall_time_s=time.perf_counter() - t0,
        )
    q2 = res.q[:, -2 * spp :]
    guess = HarmonicBasis(min(h, spp - 1), 2 * spp).analyze(q2)
    sol = solve_periodic(
        base.system, base.omega, harmonics=h, subharmonic=2, initial=guess, validate=validate, **options
    )
    return replace(
        sol,
        start=f"period-2 from {n_td} time-domain periods off the unstable T-orbit",
        wall_time_s=time.perf_counter() - t0,
    )
