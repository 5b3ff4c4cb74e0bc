"""Lambdified (numpy) functions of the symbolic reduced model, generated once per process."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import sympy as sp

from hbtool.solvers.criterion.derivation import REDUCED_PARAMETERS, SIX_DOF_PARAMETERS, ReducedModel, reduced_model


@dataclass(frozen=True, eq=False)
class CriterionFunctions:
    """Lambdified (numpy) functions of the reduced model.

    Every function takes the 6DOF parameters in the order of :data:`SIX_DOF_PARAMETERS`
    (arrays broadcast); ``d_alt_*`` take ``omega`` [rad/s] as one more, last argument. Each
    returns a list of arrays (or scalars), one per matrix entry in row-major order.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.criterion import case_parameters
    >>> from hbtool.solvers.criterion.derivation import SIX_DOF_PARAMETERS
    >>> from hbtool.solvers.criterion.functions import criterion_functions
    >>> p = case_parameters(load_vehicle().case("A", "wot", 1800.0))
    >>> fn = criterion_functions()
    >>> k_c, k_i, k_g, k_ve3 = fn.element_stiffness(*(p[n] for n in SIX_DOF_PARAMETERS))
    >>> float(k_c) == p["k_C"], float(k_g) == p["k_g"], round(float(k_ve3), 2)
    (True, True, 394.87)
    """

    k_star: Callable[..., list]
    t_mean: Callable[..., list]
    t_force: Callable[..., list]
    element_stiffness: Callable[..., list]
    d_mean: Callable[..., list]
    d_alt_numerator: Callable[..., list]
    d_alt_denominator: Callable[..., Any]
    clutch_torque_mean: Callable[..., Any]
    reduced: Callable[..., list]


def lambdify_model(model: ReducedModel) -> CriterionFunctions:
    """Generate the numpy functions of ``model`` in terms of the 6DOF parameters.

    Parameters
    ----------
    model : ReducedModel

    Returns
    -------
    CriterionFunctions

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.criterion import case_parameters
    >>> from hbtool.solvers.criterion.derivation import SIX_DOF_PARAMETERS, reduced_model
    >>> from hbtool.solvers.criterion.functions import lambdify_model
    >>> fn = lambdify_model(reduced_model())
    >>> p = case_parameters(load_vehicle().case("A", "wot", 1800.0))
    >>> args = [p[n] for n in SIX_DOF_PARAMETERS]
    >>> round(float(fn.clutch_torque_mean(*args)), 6), p["T_M"]       # drags balance the engine
    (168.9, 168.9)
    >>> len(fn.k_star(*args)), len(fn.d_alt_numerator(*args, 377.0))
    (16, 4)
    """
    s = model.symbols
    args = [s[n] for n in SIX_DOF_PARAMETERS]
    wargs = args + [s["omega"]]
    to_6dof = {s[n]: model.fold[n] for n in REDUCED_PARAMETERS}

    def gen(exprs, a=args):
        flat = [sp.sympify(e).xreplace(to_6dof) for e in exprs]
        return sp.lambdify(a, flat, modules="numpy", cse=True)

    return CriterionFunctions(
        k_star=gen(list(model.k_star)),
        t_mean=gen(list(model.t_mean)),
        t_force=gen(list(model.t_force)),
        element_stiffness=gen(list(model.element_stiffness)),
        d_mean=gen(list(model.d_mean)),
        d_alt_numerator=gen(list(model.d_alt_numerator), wargs),
        d_alt_denominator=sp.lambdify(wargs, model.d_alt_denominator.xreplace(to_6dof), modules="numpy", cse=True),
        clutch_torque_mean=sp.lambdify(args, model.clutch_torque_mean.xreplace(to_6dof), modules="numpy"),
        reduced=gen([model.fold[n] for n in REDUCED_PARAMETERS]),
    )


@lru_cache(maxsize=1)
def criterion_functions() -> CriterionFunctions:
    """The lambdified functions of :func:`reduced_model`, generated once per process.

    Examples
    --------
    >>> from hbtool.solvers.criterion.functions import CriterionFunctions, criterion_functions
    >>> fn = criterion_functions()
    >>> isinstance(fn, CriterionFunctions), fn is criterion_functions()
    (True, True)
    """
    return lambdify_model(reduced_model())
