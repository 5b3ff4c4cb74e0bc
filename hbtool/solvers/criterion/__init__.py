"""The five-degree-of-freedom linear rattle criterion (spec section 9): symbolic derivation
(:mod:`~hbtool.solvers.criterion.derivation`), lambdified functions
(:mod:`~hbtool.solvers.criterion.functions`) and their vectorised evaluation and boundaries
(:mod:`~hbtool.solvers.criterion.evaluation`). The driveline case adapter and the studies are
in :mod:`hbtool.driveline.criterion`.
"""

from hbtool.solvers.criterion.derivation import SIX_DOF_PARAMETERS, ReducedModel, derive_reduced_model, reduced_model
from hbtool.solvers.criterion.evaluation import (
    STUDY_PARAMETERS,
    CriterionInputs,
    CriterionOptions,
    CriterionResult,
    criterion_boundaries,
    evaluate_criterion,
    find_roots,
    with_parameter,
)
from hbtool.solvers.criterion.functions import CriterionFunctions, criterion_functions, lambdify_model

__all__ = [
    "SIX_DOF_PARAMETERS",
    "STUDY_PARAMETERS",
    "CriterionFunctions",
    "CriterionInputs",
    "CriterionOptions",
    "CriterionResult",
    "ReducedModel",
    "criterion_boundaries",
    "criterion_functions",
    "derive_reduced_model",
    "evaluate_criterion",
    "find_roots",
    "lambdify_model",
    "reduced_model",
    "with_parameter",
]
