"""Multi-harmonic balance with alternating frequency-time evaluation.

Public API::

    from hbtool.solvers.hb import HBOptions, HBProblem, solve_periodic, converge_harmonics
    sol = solve_periodic(system, omega, harmonics=64)          # HBSolution
    sol.success, sol.status, sol.residual, sol.coefficients    # (n, 2H+1)
    orb = sol.orbit()                                          # t, q, qdot, qddot (EOM)

Modules, from the bottom up: ``basis`` (Fourier layout, FFT), ``aft`` (element forces by
AFT), ``blocks`` (dense block assembly), ``krylov`` (matrix-free Jacobian), ``residual``
(:class:`HBProblem`), ``newton``, ``laws`` and ``homotopy`` (regularised stages), ``guess``,
``check`` (time-domain guard), ``start`` (start stages), ``solve`` (:func:`solve_periodic`),
``floquet`` (Hill stability), ``continuation`` (branches), ``convergence`` (in H),
``doubling`` (period-2 orbits by a time-domain run), ``switching`` (the period-doubled branch
from a located bifurcation), ``post`` (time histories). See ``docs/harmonic-balance.md``.
"""

from hbtool.solvers.hb.basis import HarmonicBasis, default_samples, minimum_samples
from hbtool.solvers.hb.convergence import ConvergenceResult, converge_harmonics
from hbtool.solvers.hb.homotopy import homotopy_path
from hbtool.solvers.hb.laws import RateScaled
from hbtool.solvers.hb.newton import NewtonResult, newton
from hbtool.solvers.hb.post import Orbit, orbit
from hbtool.solvers.hb.residual import HBProblem, LinearBlocks
from hbtool.solvers.hb.solve import HBOptions, HBSolution, solve_periodic

__all__ = [
    "ConvergenceResult",
    "HBOptions",
    "HBProblem",
    "HBSolution",
    "HarmonicBasis",
    "LinearBlocks",
    "NewtonResult",
    "Orbit",
    "RateScaled",
    "converge_harmonics",
    "default_samples",
    "homotopy_path",
    "minimum_samples",
    "newton",
    "orbit",
    "solve_periodic",
]
