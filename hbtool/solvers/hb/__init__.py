"""Multi-harmonic balance with alternating frequency-time evaluation (issue 4).

Public API::

    from hbtool.solvers.hb import HBProblem, solve_periodic, converge_harmonics
    sol = solve_periodic(system, omega, harmonics=64)          # HBSolution
    sol.success, sol.status, sol.residual, sol.coefficients    # (n, 2H+1)
    orb = sol.orbit()                                          # t, q, qdot, qddot (EOM)

See ``docs/harmonic-balance.md``.
"""

from hbtool.solvers.hb.basis import HarmonicBasis, default_samples, minimum_samples
from hbtool.solvers.hb.convergence import ConvergenceResult, converge_harmonics
from hbtool.solvers.hb.newton import NewtonResult, newton
from hbtool.solvers.hb.post import Orbit, orbit
from hbtool.solvers.hb.residual import HBProblem, LinearBlocks
from hbtool.solvers.hb.solve import HBSolution, RateScaled, homotopy_path, solve_periodic

__all__ = [
    "ConvergenceResult",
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
