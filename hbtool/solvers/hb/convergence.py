"""Convergence control in the number of harmonics.

:func:`converge_harmonics` solves on an increasing sequence of H (each level warm-started
from the previous one, N from the sampling rule unless ``samples_per_harmonic`` is given)
and stops when a chosen scalar output changes by less than ``rtol`` (relative) between two
consecutive converged levels. The output is chosen per purpose: displacement ranges
converge in a few tens of harmonics on the driveline, peak-to-peak mesh accelerations need
far more, so H is chosen per output rather than globally.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from hbtool.eom.system import MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.solvers.hb.solve import HBSolution, solve_periodic


@dataclass(frozen=True, eq=False)
class ConvergenceResult:
    """Outcome of :func:`converge_harmonics`.

    Attributes
    ----------
    converged : bool
        The output changed by less than ``rtol`` between the last two levels, both converged.
    solution : HBSolution
        The last converged level (or the last attempted one when none converged).
    harmonics_tried : tuple of int
        H of every solved level.
    outputs : tuple of float
        The output at every level (nan where the level did not converge).
    changes : tuple of float
        Relative change of the output from the previous level.
    message : str
    wall_time_s : float
        All levels included.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.convergence import converge_harmonics
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 0.5),),
    ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
    >>> res = converge_harmonics(duffing, 1.2, lambda s: float(np.ptp(s.orbit(64).q)), rtol=1e-4, harmonics=(1, 3))
    >>> res.converged, res.harmonics_tried, res.solution.harmonics
    (False, (1, 3), 3)
    >>> res.message
    'no two consecutive levels within 1.0e-04 up to H=3'
    """

    converged: bool
    solution: HBSolution
    harmonics_tried: tuple[int, ...]
    outputs: tuple[float, ...]
    changes: tuple[float, ...]
    message: str
    wall_time_s: float


def converge_harmonics(
    system: MechanicalSystem,
    omega: float,
    output: Callable[[HBSolution], float],
    *,
    rtol: float = 1e-3,
    harmonics: Sequence[int] = (8, 16, 32, 64, 128, 256),
    initial: ArrayLike | None = None,
    samples_per_harmonic: int | None = None,
    **solve_options: Any,
) -> ConvergenceResult:
    """Raise H until ``output`` changes by less than ``rtol``.

    Parameters
    ----------
    system : MechanicalSystem
    omega : float
        Excitation angular frequency [rad/s].
    output : callable
        ``output(solution) -> float``, e.g. the peak-to-peak unloaded-mesh deflection [m].
    rtol : float
        Relative change that ends the sequence, > 0.
    harmonics : sequence of int
        Increasing H levels to try.
    initial : array_like, shape (n, P'), optional
        Guess for the first level (else the solver's cold start).
    samples_per_harmonic : int, optional
        N = samples_per_harmonic * H (else the default sampling rule).
    **solve_options
        Passed to :func:`~hbtool.solvers.hb.solve.solve_periodic`.

    Returns
    -------
    ConvergenceResult

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.convergence import converge_harmonics
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 0.5),),
    ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
    >>> peak_to_peak = lambda sol: float(np.ptp(sol.orbit(64).q))
    >>> res = converge_harmonics(duffing, 1.2, peak_to_peak, rtol=1e-4, harmonics=(1, 3, 5, 7))
    >>> res.converged, res.harmonics_tried, res.solution.harmonics
    (True, (1, 3, 5, 7), 7)
    >>> np.round(res.outputs, 4).tolist()
    [2.4272, 2.4502, 2.4509, 2.4509]
    """
    t0 = time.perf_counter()
    hs = [int(h) for h in harmonics]
    if not hs or any(b <= a for a, b in zip(hs, hs[1:])):
        raise ModelError(f"harmonics must be a non-empty increasing sequence, got {list(harmonics)!r}")
    if not (np.isfinite(rtol) and rtol > 0):
        raise ModelError(f"rtol must be > 0, got {rtol!r}")
    guess = None if initial is None else np.asarray(initial, dtype=float)
    outs: list[float] = []
    changes: list[float] = []
    tried: list[int] = []
    last_ok: HBSolution | None = None
    sol: HBSolution | None = None
    prev = float("nan")
    for h in hs:
        n = None if samples_per_harmonic is None else int(samples_per_harmonic) * h
        sol = solve_periodic(system, omega, harmonics=h, samples=n, initial=guess, **solve_options)
        tried.append(h)
        if not sol.success:
            outs.append(float("nan"))
            changes.append(float("nan"))
            continue
        val = float(output(sol))
        outs.append(val)
        ch = abs(val - prev) / abs(val) if np.isfinite(prev) and val != 0 else float("nan")
        changes.append(ch)
        last_ok = sol
        guess = sol.coefficients
        prev = val
        if np.isfinite(ch) and ch < rtol:
            return ConvergenceResult(
                True,
                sol,
                tuple(tried),
                tuple(outs),
                tuple(changes),
                f"output changed by {ch:.2e} < {rtol:.1e} from H={tried[-2]} to H={h}",
                time.perf_counter() - t0,
            )
    final = last_ok if last_ok is not None else sol
    return ConvergenceResult(
        False,
        final,
        tuple(tried),
        tuple(outs),
        tuple(changes),
        f"no two consecutive levels within {rtol:.1e} up to H={tried[-1]}",
        time.perf_counter() - t0,
    )
