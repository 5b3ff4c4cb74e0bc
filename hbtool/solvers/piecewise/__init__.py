"""Exact solver for systems whose element laws are piecewise linear: closed-form propagation
between cell-border crossings, shooting, continuation through folds, located events
(docs/sweeps.md, docs/theory.md)."""

from hbtool.solvers.piecewise.flow import PeriodResult, PiecewiseLinearFlow, PropagationError
from hbtool.solvers.piecewise.laws import (
    PiecewiseLinearElement,
    PiecewiseLinearLaw,
    as_piecewise_linear,
    piecewise_linear_law,
)
from hbtool.solvers.piecewise.shooting import (
    ExactBranch,
    ShootingPoint,
    continue_exact,
    doubled_orbit,
    shoot,
)

__all__ = [
    "ExactBranch",
    "PeriodResult",
    "PiecewiseLinearElement",
    "PiecewiseLinearFlow",
    "PiecewiseLinearLaw",
    "PropagationError",
    "ShootingPoint",
    "as_piecewise_linear",
    "continue_exact",
    "doubled_orbit",
    "piecewise_linear_law",
    "shoot",
]
