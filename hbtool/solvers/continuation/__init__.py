"""Pseudo-arc-length continuation of the solutions of R(x, lam) = 0 in a scalar parameter.

Generic: ``fun(x, lam) -> (R, dR/dx, dR/dlam)`` with R of length n and x of length n,
in well-scaled (order-one) variables; the harmonic-balance residual is one such function.

Method
------
Tangent predictor: t solves [dR/dx, dR/dlam; t_prev^T] t = [0; 1], normalised in the
weighted norm ||(dx, w dlam)||, so the orientation never flips at a fold. Corrector: Newton
on the bordered system [R = 0; t^T W ((x, lam) - (x_p, lam_p)) = 0] (the pseudo-arc-length
hyperplane orthogonal to the tangent). Step control: the step grows or shrinks with the
ratio of a target to the actual Newton iteration count and shrinks when the tangent turns
by more than ``max_turn`` between points (a turn that does not shrink with the step, or
persists at ``ds_min``, is accepted as a kink of a piecewise-smooth branch); a failed
corrector halves the step, and the run stops with an explicit message when the step falls
below ``ds_min``. Every accepted point
is kept, whatever ends the run.

Test functions along the branch: the parameter component of the tangent (a sign change is
a fold) and the sign of det of the bordered Jacobian (a sign change without a fold is a
branch point); further user test functions (e.g. Floquet-based) come in through
``monitors``. Each detected change is located by bisection along the arc to ``locate_tol``.
"""

from hbtool.solvers.continuation.arclength import newton_fixed
from hbtool.solvers.continuation.branch import STUCK_FOLDS, STUCK_LAM, continue_branch
from hbtool.solvers.continuation.options import ContinuationOptions
from hbtool.solvers.continuation.results import STATUS_MESSAGES, ContinuationResult, Residual, SpecialPoint

__all__ = [
    "STATUS_MESSAGES",
    "STUCK_FOLDS",
    "STUCK_LAM",
    "ContinuationOptions",
    "ContinuationResult",
    "Residual",
    "SpecialPoint",
    "continue_branch",
    "newton_fixed",
]
