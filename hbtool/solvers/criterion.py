"""Five-degree-of-freedom linear rattle criterion (spec section 9, the paper's eqs. 34-52).

The reduced model is derived symbolically (sympy) at first use, then lambdified once and
cached; every numerical function below evaluates it vectorised over parameter grids with
numpy broadcasting.

Derivation (:func:`derive_reduced_model`)
----------------------------------------
1. The 6DOF model of spec sections 1 and 7: relative displacements d = P theta from their
   definitions (eq. 7), M = diag(I), K = P^T diag(k_C, k_i, k_g, k_g, k_VE2) P and the mean body
   torques (T_M, 0, -T_Di, +T_Du, +T_Do, +T_DVE2).
2. The fold: the engaged pair never separates (d3 = 0 solved for th_o) and the vehicle angle
   is referred to the input-shaft side with the same gear ratio (th_VE2 = (th_o/th_i) th_VE3).
   With theta = T q, q = [th_f, th_h, th_i, th_u, th_VE3], the constrained equations of motion are
   T^T M T q'' + T^T K T q = T^T F. The reduced inertias, stiffness and drags (I_ie2, I_VE3,
   k_VE3, T_D1, T_D2, T_D3) are read off these matrices and the equations are re-expressed in
   them: these are eqs. 38-42.
3. Relative coordinates d5 = P5 q (d51 = th_f - th_h, d52 = th_h - th_i,
   d53 = R_iu th_i + R_ou th_u, d54 = th_i - th_VE3) give d5'' + K5* d5 = T_M5 + T_P5(t) with
   K5* = P5 M5^-1 K5 P5^+ (exact because K5 annihilates the rigid-body mode), T_M5 = P5 M5^-1 F5
   and T_P5 = P5 M5^-1 e_f T~_P.
4. d_M5 = (K5*)^-1 T_M5 and the unit-torque alternating response
   x(w) = (K5* - w^2 I)^-1 P5 M5^-1 e_f = adj(A) b / det(A), both simplified rationally.

Sign conventions (spec sections 1 and 7): output-side angles are counted so that mesh
deflections are sums; d53 > b/2 is drive-flank contact of the unloaded pair. Drags are
magnitudes that resist rotation; T_Du acts on the unloaded gear alone (its reaction on the
output shaft is neglected, as in the paper's reduction). The criterion measures d53 from the
backlash centre, d_M53t = b/2 + (d_M5)_3: no impact is predicted when
|d53|min = d_M53t - |d~_P53| > b/2, and ``margin`` = |d53|min - b/2 [m] (> 0: no rattle).

Paper defaults: undamped, first firing harmonic only, engine torque and drags held at the
condition's reference values across engine speed. Options (off by default): modal damping of
the 5DOF model, more harmonics.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import sympy as sp
import xarray as xr
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from hbtool.exceptions import ModelError
from hbtool.model.vehicle import DrivelineCase, Vehicle

# --------------------------------------------------------------------------------------------
# names and units
# --------------------------------------------------------------------------------------------

#: 6DOF physical inputs of the generated functions, in argument order (spec sections 1, 7).
SIX_DOF_PARAMETERS: tuple[str, ...] = (
    "I_f",
    "I_h",
    "I_ie",
    "I_ou",
    "I_OG",
    "I_VE2",
    "R_ie",
    "R_oe",
    "R_iu",
    "R_ou",
    "k_C",
    "k_i",
    "k_g",
    "k_VE2",
    "T_M",
    "T_Di",
    "T_Du",
    "T_Do",
    "T_DVE2",
)
PARAMETER_UNITS: Mapping[str, str] = MappingProxyType(
    {
        **{n: "kg m^2" for n in ("I_f", "I_h", "I_ie", "I_ou", "I_OG", "I_VE2")},
        **{n: "m" for n in ("R_ie", "R_oe", "R_iu", "R_ou")},
        "k_C": "N m/rad",
        "k_i": "N m/rad",
        "k_g": "N/m",
        "k_VE2": "N m/rad",
        **{n: "N m" for n in ("T_M", "T_Di", "T_Du", "T_Do", "T_DVE2")},
    }
)
#: Reduced (5DOF) parameters of spec section 9, in the order of eqs. 38-42.
REDUCED_PARAMETERS: tuple[str, ...] = (
    "I_f",
    "I_h",
    "I_ie2",
    "I_ou",
    "I_VE3",
    "R_iu",
    "R_ou",
    "k_C",
    "k_i",
    "k_g",
    "k_VE3",
    "T_M",
    "T_D1",
    "T_D2",
    "T_D3",
)
#: Coordinates of the reduced model and its relative coordinates.
COORDINATES: tuple[str, ...] = ("th_f", "th_h", "th_i", "th_u", "th_VE3")
RELATIVE_COORDINATES: tuple[str, ...] = ("d51", "d52", "d53", "d54")
RELATIVE_UNITS: tuple[str, ...] = ("rad", "rad", "m", "rad")

#: The parameters a study can vary: name -> (long name, units).
STUDY_PARAMETERS: Mapping[str, tuple[str, str]] = MappingProxyType(
    {
        "rpm": ("engine speed", "r/min"),
        "clutch_stiffness": ("effective clutch stiffness k_C", "N m/rad"),
        "drag_ratio": ("unloaded-gear drag torque / T_Du", "1"),
        "unloaded_inertia_ratio": ("unloaded-gear inertia / I_ou", "1"),
        "flywheel_inertia_ratio": ("flywheel inertia / I_f", "1"),
    }
)

#: Ranges of the five studies run by :func:`criterion_studies` (see docs/criterion.md).
STUDY_RANGES: Mapping[str, tuple[float, float]] = MappingProxyType(
    {
        "rpm": (600.0, 6000.0),
        "clutch_stiffness": (10.0, 10000.0),
        "drag_ratio": (0.0, 60.0),
        "unloaded_inertia_ratio": (0.02, 2.0),
        "flywheel_inertia_ratio": (0.1, 20.0),
    }
)


# --------------------------------------------------------------------------------------------
# symbolic derivation
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ReducedModel:
    """The symbolic 5DOF reduced model (sympy objects).

    Attributes
    ----------
    symbols : mapping of str to sympy.Symbol
        The 6DOF physical parameters (:data:`SIX_DOF_PARAMETERS`), the reduced parameters
        (:data:`REDUCED_PARAMETERS`) and ``omega`` (excitation angular frequency, rad/s).
    fold : mapping of str to sympy.Expr
        Each reduced parameter in terms of the 6DOF parameters (I_ie2, I_VE3, k_VE3, T_D1, T_D2,
        T_D3, and the unchanged ones as themselves).
    mass, stiffness : sympy.Matrix, 5 x 5
        M5 and K5 of eqs. 38-42 in the reduced parameters (absolute coordinates q).
    mean_load : sympy.Matrix, 5 x 1
        F5, the mean generalised torques on q (engine mean torque and drags).
    deformation : sympy.Matrix, 4 x 5
        P5 with d5 = P5 q.
    element_stiffness : sympy.Matrix, 4 x 1
        (k_C, k_i, k_g, k_VE3): K5 = P5^T diag(element_stiffness) P5, obtained from K5.
    k_star : sympy.Matrix, 4 x 4
        K5* of d5'' + K5* d5 = T_M5 + T_P5 [1/s^2 on the rad rows; mixed units].
    t_mean : sympy.Matrix, 4 x 1
        T_M5.
    t_force : sympy.Matrix, 4 x 1
        T_P5 per unit flywheel torque (T_P5 = t_force T~_P).
    d_mean : sympy.Matrix, 4 x 1
        d_M5 = (K5*)^-1 T_M5.
    d_alt_numerator : sympy.Matrix, 4 x 1
        adj(K5* - omega^2 I) t_force.
    d_alt_denominator : sympy.Expr
        det(K5* - omega^2 I); d~_P5 = numerator / denominator * T~_P.
    clutch_torque_mean : sympy.Expr
        k_C (d_M5)_1, the mean clutch torque [N m] (free of k_C).
    wall_time_s : float
        Time the derivation took.

    Examples
    --------
    >>> from hbtool.solvers.criterion import reduced_model
    >>> model = reduced_model()
    >>> model.mass.shape, model.deformation.shape, model.k_star.shape, model.equations_of_motion().shape
    ((5, 5), (4, 5), (4, 4), (5, 1))
    >>> model.element_stiffness.T.tolist()
    [[k_C, k_i, k_g, k_VE3]]
    >>> model.fold["I_ie2"]                  # engaged pair folded onto the input shaft
    (I_OG*R_ie**2 + I_ie*R_oe**2)/R_oe**2
    """

    symbols: Mapping[str, sp.Symbol]
    fold: Mapping[str, sp.Expr]
    mass: sp.Matrix
    stiffness: sp.Matrix
    mean_load: sp.Matrix
    deformation: sp.Matrix
    element_stiffness: sp.Matrix
    k_star: sp.Matrix
    t_mean: sp.Matrix
    t_force: sp.Matrix
    d_mean: sp.Matrix
    d_alt_numerator: sp.Matrix
    d_alt_denominator: sp.Expr
    clutch_torque_mean: sp.Expr
    wall_time_s: float

    def d_alt(self) -> sp.Matrix:
        """d~_P5 per unit flywheel torque as one rational expression per entry."""
        return self.d_alt_numerator / self.d_alt_denominator

    def equations_of_motion(self) -> sp.Matrix:
        """Residual M5 q'' + K5 q - F5 - e_f T_E of eqs. 38-42 (q'' as symbols ``<name>_dd``)."""
        q = sp.Matrix(sp.symbols(COORDINATES))
        qdd = sp.Matrix(sp.symbols([f"{c}_dd" for c in COORDINATES]))
        t_e = sp.Symbol("T_E")
        ext = sp.Matrix([t_e, 0, 0, 0, 0])
        # F5 holds the mean engine torque in its flywheel row; T_E replaces it
        load = self.mean_load.subs(self.symbols["T_M"], 0)
        return self.mass * qdd + self.stiffness * q - load - ext


def _assert_zero(expr: sp.Expr | sp.Matrix, what: str) -> None:
    """Fail the derivation loudly if an identity it relies on does not hold."""
    zero = expr.applyfunc(sp.cancel) if isinstance(expr, sp.MatrixBase) else sp.cancel(expr)
    ok = zero.is_zero_matrix if isinstance(zero, sp.MatrixBase) else zero == 0
    if not ok:
        raise RuntimeError(f"criterion derivation: {what} does not hold: {zero}")


def derive_reduced_model() -> ReducedModel:
    """Derive the 5DOF reduced model from the 6DOF equations (no cache; a few seconds).

    Returns
    -------
    ReducedModel

    Notes
    -----
    See the module docstring for the steps. Identities the derivation relies on (the engaged
    mesh drops out of the folded stiffness, K5 annihilates the rigid-body mode, K5 factors as
    P5^T diag(k) P5, the mean clutch torque does not depend on k_C) are asserted symbolically.

    Examples
    --------
    >>> from hbtool.solvers.criterion import ReducedModel, reduced_model
    >>> # reduced_model() is derive_reduced_model() run once per process (it takes a second or two)
    >>> model = reduced_model()
    >>> isinstance(model, ReducedModel), model.wall_time_s > 0
    (True, True)
    >>> model.fold["k_VE3"]                  # the axle stiffness referred to the input side
    R_ie**2*k_VE2/R_oe**2
    """
    t0 = time.perf_counter()
    pos = {"positive": True}
    syms: dict[str, sp.Symbol] = {}
    for name in SIX_DOF_PARAMETERS + REDUCED_PARAMETERS:
        if name not in syms:
            # torques may be negative (coast); everything else is a positive physical constant
            syms[name] = sp.Symbol(name, real=True) if name.startswith("T_") else sp.Symbol(name, **pos)
    syms["omega"] = sp.Symbol("omega", **pos)
    s = syms

    # 1. the 6DOF model, deformations from their definitions (eq. 7)
    th6 = sp.symbols("th_f th_h th_i th_u th_o th_VE2")
    th_f, th_h, th_i, th_u, th_o, th_ve2 = th6
    d6 = sp.Matrix(
        [
            th_f - th_h,
            th_h - th_i,
            s["R_ie"] * th_i + s["R_oe"] * th_o,
            s["R_iu"] * th_i + s["R_ou"] * th_u,
            th_o - th_ve2,
        ]
    )
    p6 = d6.jacobian(th6)
    m6 = sp.diag(*(s[n] for n in ("I_f", "I_h", "I_ie", "I_ou", "I_OG", "I_VE2")))
    k6 = p6.T * sp.diag(s["k_C"], s["k_i"], s["k_g"], s["k_g"], s["k_VE2"]) * p6
    f6 = sp.Matrix([s["T_M"], 0, -s["T_Di"], s["T_Du"], s["T_Do"], s["T_DVE2"]])

    # 2. fold: engaged pair rigid, vehicle referred to the input side with the same ratio
    q = sp.symbols(COORDINATES)
    th_o_folded = sp.solve(sp.Eq(d6[2], 0), th_o)[0]
    ratio = sp.simplify(th_o_folded / th_i)
    theta_of_q = sp.Matrix([q[0], q[1], q[2], q[3], ratio * q[2], ratio * q[4]])
    t_fold = theta_of_q.jacobian(q)
    _assert_zero(p6[2, :] * t_fold, "the engaged mesh is rigid in the fold")
    m5_6 = (t_fold.T * m6 * t_fold).applyfunc(sp.cancel)
    k5_6 = (t_fold.T * k6 * t_fold).applyfunc(sp.cancel)
    f5_6 = (t_fold.T * f6).applyfunc(sp.cancel)
    # read the reduced parameters off the folded matrices (signs: drags as magnitudes)
    identified = {
        "I_ie2": m5_6[2, 2],
        "I_VE3": m5_6[4, 4],
        "k_VE3": k5_6[4, 4],
        "T_D1": -f5_6[2],
        "T_D2": f5_6[3],
        "T_D3": -f5_6[4],
    }
    fold: dict[str, sp.Expr] = {n: s[n] for n in REDUCED_PARAMETERS}
    fold.update(identified)
    eliminated = ("I_OG", "I_VE2", "k_VE2", "T_Di", "T_Du", "T_DVE2")
    sol = sp.solve([sp.Eq(s[k], v) for k, v in identified.items()], [s[n] for n in eliminated], dict=True)[0]
    m5 = m5_6.subs(sol).applyfunc(sp.cancel)
    k5 = k5_6.subs(sol).applyfunc(sp.cancel)
    f5 = f5_6.subs(sol).applyfunc(sp.cancel)
    for mat, what in ((m5, "M5"), (k5, "K5"), (f5, "F5")):
        left = mat.free_symbols & {s["R_ie"], s["R_oe"], s["I_ie"], s["T_Do"], *(s[n] for n in eliminated)}
        if left:
            raise RuntimeError(f"criterion derivation: {what} still depends on {left}")

    # 3. relative coordinates
    d5 = sp.Matrix([q[0] - q[1], q[1] - q[2], s["R_iu"] * q[2] + s["R_ou"] * q[3], q[2] - q[4]])
    p5 = d5.jacobian(q)
    rigid = p5.nullspace()[0]
    _assert_zero(k5 * rigid, "K5 annihilates the rigid-body mode")
    m5_inv = sp.diag(*(1 / m5[i, i] for i in range(5)))
    _assert_zero(m5 - sp.diag(*(m5[i, i] for i in range(5))), "M5 is diagonal")
    p5_pinv = (p5.T * (p5 * p5.T).inv()).applyfunc(sp.cancel)
    k_star = (p5 * m5_inv * k5 * p5_pinv).applyfunc(sp.cancel)
    _assert_zero(k_star * p5 - p5 * m5_inv * k5, "K5* P5 = P5 M5^-1 K5")
    elem = (p5_pinv.T * k5 * p5_pinv).applyfunc(sp.cancel)
    _assert_zero(elem - sp.diag(*(elem[i, i] for i in range(4))), "K5 = P5^T diag(k) P5")
    element_stiffness = sp.Matrix([elem[i, i] for i in range(4)])
    t_mean = (p5 * m5_inv * f5).applyfunc(sp.cancel)
    t_force = (p5 * m5_inv * sp.Matrix([1, 0, 0, 0, 0])).applyfunc(sp.cancel)

    # 4. responses
    d_mean = k_star.LUsolve(t_mean).applyfunc(sp.factor)
    w = s["omega"]
    a = k_star - w**2 * sp.eye(4)
    num = (a.adjugate(method="berkowitz") * t_force).applyfunc(sp.cancel)
    det_poly = sp.Poly(sp.expand(a.det(method="berkowitz")), w)
    den = sum(sp.cancel(c) * w**k for (k,), c in det_poly.terms())
    clutch_torque = sp.factor(s["k_C"] * d_mean[0])
    if s["k_C"] in clutch_torque.free_symbols:
        raise RuntimeError("criterion derivation: the mean clutch torque depends on k_C")

    return ReducedModel(
        symbols=MappingProxyType(syms),
        fold=MappingProxyType(fold),
        mass=m5,
        stiffness=k5,
        mean_load=f5,
        deformation=p5,
        element_stiffness=element_stiffness,
        k_star=k_star,
        t_mean=t_mean,
        t_force=t_force,
        d_mean=d_mean,
        d_alt_numerator=num,
        d_alt_denominator=den,
        clutch_torque_mean=clutch_torque,
        wall_time_s=time.perf_counter() - t0,
    )


@lru_cache(maxsize=1)
def reduced_model() -> ReducedModel:
    """The symbolic reduced model, derived once per process (see :func:`derive_reduced_model`).

    Examples
    --------
    >>> from hbtool.solvers.criterion import reduced_model
    >>> reduced_model() is reduced_model()   # derived once, then cached
    True
    """
    return derive_reduced_model()


@dataclass(frozen=True, eq=False)
class CriterionFunctions:
    """Lambdified (numpy) functions of the reduced model.

    Every function takes the 6DOF parameters in the order of :data:`SIX_DOF_PARAMETERS`
    (arrays broadcast); ``d_alt_*`` take ``omega`` [rad/s] as one more, last argument. Each
    returns a list of arrays (or scalars), one per matrix entry in row-major order.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.solvers.criterion import SIX_DOF_PARAMETERS, case_parameters, criterion_functions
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
    >>> from hbtool.solvers.criterion import SIX_DOF_PARAMETERS, case_parameters, lambdify_model, reduced_model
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
    >>> from hbtool.solvers.criterion import CriterionFunctions, criterion_functions
    >>> fn = criterion_functions()
    >>> isinstance(fn, CriterionFunctions), fn is criterion_functions()
    (True, True)
    """
    return lambdify_model(reduced_model())


# --------------------------------------------------------------------------------------------
# numerical inputs and evaluation
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CriterionOptions:
    """Options of the linear criterion (defaults: the paper's).

    Parameters
    ----------
    harmonics : int
        Number of engine firing harmonics used (the paper: 1). With more than one the
        extremes of d53(t) are sampled over one firing period.
    damping_ratio : float
        Modal damping ratio on every mode of the 5DOF relative model (the paper: 0, undamped).
    samples : int
        Time samples per firing period for the extremes when ``harmonics > 1``.

    Examples
    --------
    >>> from hbtool.exceptions import ModelError
    >>> from hbtool.solvers.criterion import CriterionOptions
    >>> CriterionOptions()
    CriterionOptions(harmonics=1, damping_ratio=0.0, samples=512)
    >>> try:
    ...     CriterionOptions(damping_ratio=1.5)
    ... except ModelError as exc:
    ...     print(exc)
    criterion damping ratio must be in [0, 1), got 1.5
    """

    harmonics: int = 1
    damping_ratio: float = 0.0
    samples: int = 512

    def __post_init__(self) -> None:
        if not isinstance(self.harmonics, (int, np.integer)) or self.harmonics < 1:
            raise ModelError(f"criterion harmonics must be an integer >= 1, got {self.harmonics!r}")
        if not (math.isfinite(self.damping_ratio) and 0.0 <= self.damping_ratio < 1.0):
            raise ModelError(f"criterion damping ratio must be in [0, 1), got {self.damping_ratio!r}")
        if not isinstance(self.samples, (int, np.integer)) or self.samples < 8:
            raise ModelError(f"criterion samples must be an integer >= 8, got {self.samples!r}")


@dataclass(frozen=True, eq=False)
class CriterionInputs:
    """Numerical inputs of the 5DOF criterion.

    Parameters
    ----------
    values : mapping of str to array_like
        The 6DOF parameters (:data:`SIX_DOF_PARAMETERS`, units :data:`PARAMETER_UNITS`); arrays
        broadcast against each other and against ``firing_omega``.
    firing_omega : array_like
        Firing angular frequency w_p [rad/s].
    torque_harmonics : ndarray of complex, shape (H,)
        T~_i = T_pi exp(i phi_pi) [N m] of the harmonics used.
    half_backlash : float
        b/2 [m] of the unloaded pair.
    clutch_stiffness_source : str
        How ``values["k_C"]`` was chosen (stated in every output).
    firing_order : float
        Firings per engine revolution (w_p = 2 pi order rpm / 60); 2 for a 4-cylinder 4-stroke.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.solvers.criterion import criterion_inputs
    >>> inputs = criterion_inputs(load_vehicle().case("A", "wot", 1800.0))
    >>> inputs.shape(), inputs.half_backlash, inputs.firing_order, inputs.torque_harmonics.shape
    ((), 5e-05, 2.0, (5,))
    >>> grid = inputs.updated(k_C=[500.0, 1000.0, 2000.0])      # a grid of clutch stiffnesses
    >>> grid.shape(), len(grid.args())
    ((3,), 19)
    """

    values: Mapping[str, ArrayLike]
    firing_omega: ArrayLike
    torque_harmonics: NDArray[np.complex128]
    half_backlash: float
    clutch_stiffness_source: str = "given"
    firing_order: float = 2.0

    def __post_init__(self) -> None:
        missing = [n for n in SIX_DOF_PARAMETERS if n not in self.values]
        if missing:
            raise ModelError(f"criterion inputs miss {', '.join(missing)}")
        object.__setattr__(self, "values", MappingProxyType(dict(self.values)))
        object.__setattr__(self, "torque_harmonics", np.atleast_1d(np.asarray(self.torque_harmonics, complex)))

    def shape(self) -> tuple[int, ...]:
        """The broadcast shape of all array inputs."""
        return np.broadcast_shapes(*(np.shape(self.values[n]) for n in SIX_DOF_PARAMETERS), np.shape(self.firing_omega))

    def args(self) -> list[NDArray[np.float64]]:
        """The 6DOF parameters as float arrays in :data:`SIX_DOF_PARAMETERS` order."""
        return [np.asarray(self.values[n], dtype=float) for n in SIX_DOF_PARAMETERS]

    def updated(self, **values: ArrayLike) -> CriterionInputs:
        """A copy with some 6DOF parameters replaced."""
        unknown = set(values) - set(SIX_DOF_PARAMETERS)
        if unknown:
            raise ModelError(f"unknown criterion parameter(s) {', '.join(sorted(unknown))}")
        return replace(self, values={**self.values, **values})


@dataclass(frozen=True, eq=False)
class CriterionResult:
    """The criterion evaluated over a parameter grid (all arrays of the inputs' shape S).

    Attributes
    ----------
    d_mean : ndarray, shape S + (4,)
        d_M5 = (d51, d52, d53, d54) [rad, rad, m, rad], measured from the contact position.
    d_alt : ndarray of complex, shape S + (H, 4)
        d~_P5 of each harmonic used (complex amplitudes, same units as ``d_mean``).
    d53_mean : ndarray
        d_M53t = b/2 + (d_M5)_3 [m], the mean unloaded-mesh deflection from the backlash centre.
    d53_max, d53_min : ndarray
        |d53|max and |d53|min [m] (eqs. 51-52).
    half_backlash : float
        b/2 [m].
    clutch_torque_mean : ndarray
        Mean clutch torque [N m].

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.solvers.criterion import criterion_inputs, evaluate_criterion
    >>> res = evaluate_criterion(criterion_inputs(load_vehicle().case("A", "wot", 1800.0)))
    >>> res.d_mean.shape, res.d_alt.shape, res.half_backlash
    ((4,), (1, 4), 5e-05)
    >>> round(float(res.margin) * 1e6, 3), bool(res.rattle)                # margin in um
    (-4.81, True)
    """

    d_mean: NDArray[np.float64]
    d_alt: NDArray[np.complex128]
    d53_mean: NDArray[np.float64]
    d53_max: NDArray[np.float64]
    d53_min: NDArray[np.float64]
    half_backlash: float
    clutch_torque_mean: NDArray[np.float64]

    @property
    def margin(self) -> NDArray[np.float64]:
        """|d53|min - b/2 [m]: > 0 means no impact is predicted, <= 0 rattle."""
        return self.d53_min - self.half_backlash

    @property
    def rattle(self) -> NDArray[np.bool_]:
        """True where the criterion predicts impacts on the unloaded pair."""
        return self.margin <= 0.0


def _stack(values: Sequence[Any], shape: tuple[int, ...], dtype=float) -> NDArray:
    """Entries returned by a lambdified function -> one array of shape ``shape + (n,)``."""
    out = np.empty(shape + (len(values),), dtype=dtype)
    for i, v in enumerate(values):
        out[..., i] = v
    return out


def _modal_response(
    fn: CriterionFunctions, args: list, omega: NDArray, shape: tuple[int, ...], zeta: float
) -> NDArray[np.complex128]:
    """Damped unit-torque response (K5* + i w C5* - w^2 I)^-1 t_force with modal C5*.

    K5* = G D with G = P5 M5^-1 P5^T symmetric and D = diag(element stiffness), so
    S = D^1/2 G D^1/2 is symmetric with the same eigenvalues; C5* = D^-1/2 Q diag(2 zeta w_r) Q^T D^1/2.
    """
    k = _stack(fn.k_star(*args), shape).reshape(shape + (4, 4))
    dk = _stack(fn.element_stiffness(*args), shape)
    b = _stack(fn.t_force(*args), shape)
    r = np.sqrt(dk)
    sym = k * r[..., :, None] / r[..., None, :]
    lam, qm = np.linalg.eigh(0.5 * (sym + np.swapaxes(sym, -1, -2)))
    wr = np.sqrt(np.clip(lam, 0.0, None))
    w = omega[..., None]
    h = 1.0 / (lam - w**2 + 2j * zeta * wr * w)
    y = np.einsum("...ji,...j->...i", qm, r * b)
    return np.einsum("...ij,...j->...i", qm, h * y) / r


def evaluate_criterion(inputs: CriterionInputs, options: CriterionOptions = CriterionOptions()) -> CriterionResult:
    """Evaluate the 5DOF criterion over the (broadcast) grid of ``inputs``.

    Parameters
    ----------
    inputs : CriterionInputs
    options : CriterionOptions

    Returns
    -------
    CriterionResult

    Raises
    ------
    ModelError
        If more harmonics are requested than the torque series has.

    Notes
    -----
    Undamped (the default), the unit-torque response is the generated rational function
    adj(K5* - w^2 I) b / det(K5* - w^2 I), evaluated at each harmonic i w_p. With damping the
    modal response of the same generated K5* is used.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.solvers.criterion import criterion_inputs, evaluate_criterion, with_parameter
    >>> inputs = criterion_inputs(load_vehicle().case("A", "wot", 1800.0))
    >>> res = evaluate_criterion(with_parameter(inputs, "rpm", [1000.0, 1800.0, 3000.0]))
    >>> res.rattle.tolist(), res.d53_min.shape
    ([True, True, False], (3,))
    >>> bool(res.d53_max[1] - res.d53_mean[1] == res.d53_mean[1] - res.d53_min[1])   # one harmonic: symmetric
    True
    """
    fn = criterion_functions()
    nh = options.harmonics
    if nh > inputs.torque_harmonics.size:
        raise ModelError(f"{nh} harmonics requested but the torque series has {inputs.torque_harmonics.size}")
    shape = inputs.shape()
    args = inputs.args()
    d_mean = _stack(fn.d_mean(*args), shape)
    omega = np.broadcast_to(np.asarray(inputs.firing_omega, float), shape)
    d_alt = np.empty(shape + (nh, 4), dtype=complex)
    for i in range(nh):
        wi = (i + 1) * omega
        if options.damping_ratio > 0.0:
            unit = _modal_response(fn, args, wi, shape, options.damping_ratio)
        else:
            num = _stack(fn.d_alt_numerator(*args, wi), shape)
            unit = num / np.asarray(fn.d_alt_denominator(*args, wi))[..., None]
        d_alt[..., i, :] = unit * inputs.torque_harmonics[i]
    hb = float(inputs.half_backlash)
    d53_mean = hb + d_mean[..., 2]
    c = d_alt[..., :, 2]
    if nh == 1:
        hi = np.abs(c[..., 0])
        lo = -hi
    else:
        hi, lo = _extremes(c, options.samples)
    ct = np.broadcast_to(np.asarray(fn.clutch_torque_mean(*args), float), shape)
    return CriterionResult(d_mean, d_alt, d53_mean, d53_mean + hi, d53_mean + lo, hb, ct)


def _extremes(c: NDArray[np.complex128], samples: int) -> tuple[NDArray, NDArray]:
    """Max and min over one period of Re sum_k c_k exp(i k theta), sampled; c has shape S + (H,)."""
    theta = 2.0 * np.pi * np.arange(samples) / samples
    e = np.exp(1j * np.outer(np.arange(1, c.shape[-1] + 1), theta))
    flat = c.reshape(-1, c.shape[-1])
    hi = np.empty(flat.shape[0])
    lo = np.empty(flat.shape[0])
    # blocks keep the (points x samples) work array near 16 MB
    step = max(1, 2_000_000 // samples)
    for j in range(0, flat.shape[0], step):
        x = (flat[j : j + step] @ e).real
        hi[j : j + step] = x.max(axis=1)
        lo[j : j + step] = x.min(axis=1)
    return hi.reshape(c.shape[:-1]), lo.reshape(c.shape[:-1])


def case_parameters(case: DrivelineCase) -> dict[str, float]:
    """The 6DOF parameters of a case (k_C: the driveline's linear clutch stiffness).

    Parameters
    ----------
    case : DrivelineCase

    Returns
    -------
    dict
        Keys :data:`SIX_DOF_PARAMETERS`, SI values.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.solvers.criterion import SIX_DOF_PARAMETERS, case_parameters
    >>> p = case_parameters(load_vehicle().case("A", "wot", 1800.0))
    >>> tuple(p) == SIX_DOF_PARAMETERS, p["T_M"], p["k_C"]
    (True, 168.9, 1838.0)
    """
    dl = case.driveline
    i, r, dr = dl.inertia, dl.radius, case.drags
    return {
        "I_f": i.flywheel,
        "I_h": i.clutch_hub,
        "I_ie": i.input_shaft,
        "I_ou": i.unloaded_gear,
        "I_OG": i.output_shaft,
        "I_VE2": i.vehicle,
        "R_ie": r.engaged_input,
        "R_oe": r.engaged_output,
        "R_iu": r.unloaded_input,
        "R_ou": r.unloaded_gear,
        "k_C": dl.clutch_stiffness,
        "k_i": dl.input_shaft_stiffness,
        "k_g": dl.mesh.stiffness,
        "k_VE2": dl.axle_stiffness,
        "T_M": case.torque.mean,
        "T_Di": dr.input_shaft,
        "T_Du": dr.unloaded_gear,
        "T_Do": dr.output_shaft,
        "T_DVE2": dr.vehicle,
    }


def mean_clutch_torque(case: DrivelineCase) -> float:
    """Mean torque carried by the clutch in the 5DOF model.

    Parameters
    ----------
    case : DrivelineCase

    Returns
    -------
    float
        [N m]: T_M less the flywheel's share of any net acceleration (exactly T_M when the
        drags balance the engine). It does not depend on the clutch stiffness.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.solvers.criterion import mean_clutch_torque
    >>> round(mean_clutch_torque(load_vehicle().case("A", "wot", 1800.0)), 6)
    168.9
    """
    p = case_parameters(case)
    return float(criterion_functions().clutch_torque_mean(*(p[n] for n in SIX_DOF_PARAMETERS)))


def effective_clutch_stiffness(case: DrivelineCase) -> tuple[float, str]:
    """Default effective clutch stiffness: the stage that the mean clutch torque sits in.

    Parameters
    ----------
    case : DrivelineCase

    Returns
    -------
    stiffness : float
        [N m/rad], from :meth:`ClutchDamper.mean_stage_stiffness`.
    source : str
        A sentence stating how it was obtained.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.solvers.criterion import effective_clutch_stiffness
    >>> effective_clutch_stiffness(load_vehicle().case("A", "wot", 1800.0))
    (1838.0, 'stage stiffness of clutch A at the mean clutch torque 168.90 N m (wot)')
    """
    t = mean_clutch_torque(case)
    k = case.clutch.mean_stage_stiffness(t)
    return k, (
        f"stage stiffness of clutch {case.clutch.name} at the mean clutch torque "
        f"{t:.2f} N m ({case.operating.condition})"
    )


def criterion_inputs(case: DrivelineCase, clutch_stiffness: float | None = None) -> CriterionInputs:
    """Criterion inputs of a case at its engine speed.

    Parameters
    ----------
    case : DrivelineCase
        Torque and drags are the condition's reference values (held across engine speed).
    clutch_stiffness : float, optional
        Effective clutch stiffness k_C [N m/rad], > 0; default :func:`effective_clutch_stiffness`.

    Returns
    -------
    CriterionInputs

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.solvers.criterion import criterion_inputs
    >>> case = load_vehicle().case("A", "wot", 1800.0)
    >>> criterion_inputs(case).clutch_stiffness_source
    'stage stiffness of clutch A at the mean clutch torque 168.90 N m (wot)'
    >>> inputs = criterion_inputs(case, clutch_stiffness=500.0)
    >>> inputs.values["k_C"], inputs.clutch_stiffness_source, round(float(inputs.firing_omega), 4)
    (500.0, 'given by the caller', 376.9911)
    """
    p = case_parameters(case)
    if clutch_stiffness is None:
        k, source = effective_clutch_stiffness(case)
    else:
        k = float(clutch_stiffness)
        if not (math.isfinite(k) and k > 0):
            raise ModelError(f"clutch stiffness must be > 0 N m/rad, got {clutch_stiffness!r}")
        source = "given by the caller"
    p["k_C"] = k
    return CriterionInputs(
        p,
        case.operating.firing_omega,
        case.torque.complex_amplitudes(),
        0.5 * case.driveline.mesh.backlash,
        source,
        case.operating.firing_order,
    )


def check_parameter(parameter: str, values: ArrayLike) -> NDArray[np.float64]:
    """Validate study parameter values (name known; finite; > 0, or >= 0 for the drag multiple).

    Parameters
    ----------
    parameter : str
        Should be a key of :data:`STUDY_PARAMETERS`.
    values : array_like
        Values in the parameter's units.

    Returns
    -------
    ndarray
        The values as floats.

    Raises
    ------
    ModelError
        With a message naming the parameter and the offending value.

    Examples
    --------
    >>> from hbtool.exceptions import ModelError
    >>> from hbtool.solvers.criterion import check_parameter
    >>> check_parameter("drag_ratio", [0.0, 2.0]).tolist()
    [0.0, 2.0]
    >>> try:
    ...     check_parameter("rpm", [-100.0])
    ... except ModelError as exc:
    ...     print(exc)
    rpm value must be > 0, got -100.0
    """
    if parameter not in STUDY_PARAMETERS:
        raise ModelError(f"unknown criterion parameter {parameter!r}; use one of {', '.join(STUDY_PARAMETERS)}")
    x = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(x)):
        raise ModelError(f"{parameter} values must be finite")
    if parameter == "drag_ratio":
        if np.any(x < 0):
            raise ModelError(f"drag_ratio is a multiple of T_Du and must be >= 0, got {float(x.min())!r}")
    elif np.any(x <= 0):
        what = "multiple" if parameter.endswith("_ratio") else "value"
        raise ModelError(f"{parameter} {what} must be > 0, got {float(x.min())!r}")
    return x


def with_parameter(inputs: CriterionInputs, parameter: str, values: ArrayLike) -> CriterionInputs:
    """``inputs`` with one study parameter set to ``values`` (an array: a grid).

    Parameters
    ----------
    inputs : CriterionInputs
        The base case; multiples apply to its values.
    parameter : str
        A key of :data:`STUDY_PARAMETERS`.
    values : array_like
        r/min, N m/rad, or multiples.

    Returns
    -------
    CriterionInputs

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.solvers.criterion import criterion_inputs, with_parameter
    >>> inputs = criterion_inputs(load_vehicle().case("A", "wot", 1800.0))
    >>> np.round(with_parameter(inputs, "rpm", [900.0, 1800.0]).firing_omega, 4).tolist()   # 2 firings / rev
    [188.4956, 376.9911]
    >>> doubled = with_parameter(inputs, "unloaded_inertia_ratio", 2.0)
    >>> float(doubled.values["I_ou"]) / inputs.values["I_ou"]
    2.0
    """
    x = check_parameter(parameter, values)
    base = inputs.values
    if parameter == "rpm":
        return replace(inputs, firing_omega=2.0 * np.pi * inputs.firing_order * x / 60.0)
    if parameter == "clutch_stiffness":
        return inputs.updated(k_C=x)
    if parameter == "drag_ratio":
        return inputs.updated(T_Du=x * np.asarray(base["T_Du"]))
    if parameter == "unloaded_inertia_ratio":
        return inputs.updated(I_ou=x * np.asarray(base["I_ou"]))
    return inputs.updated(I_f=x * np.asarray(base["I_f"]))


# --------------------------------------------------------------------------------------------
# boundaries
# --------------------------------------------------------------------------------------------


def _sign_changes(y: NDArray) -> NDArray[np.intp]:
    """Indices i with y[i] and y[i+1] finite and of opposite (strict) sign, or y[i] == 0."""
    y = np.asarray(y, float)
    a, b = y[:-1], y[1:]
    ok = np.isfinite(a) & np.isfinite(b)
    return np.flatnonzero(ok & ((a == 0) | (np.sign(a) * np.sign(b) < 0)))


def find_roots(
    func: Callable[[float], float], grid: ArrayLike, values: ArrayLike | None = None, xtol: float = 1e-12
) -> list[float]:
    """Roots of a scalar function: bracket sign changes on a grid, refine with brentq.

    Parameters
    ----------
    func : callable
        Scalar function of the parameter.
    grid : array_like
        Ascending parameter grid.
    values : array_like, optional
        ``func`` on the grid (computed if not given, e.g. from a vectorised evaluation).
    xtol : float
        Relative tolerance on the root (times the bracket's scale).

    Returns
    -------
    list of float
        Ascending roots; roots between two grid points of equal sign are not found.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.criterion import find_roots
    >>> roots = find_roots(np.cos, np.linspace(0.0, 6.0, 7))
    >>> np.round(roots, 10).tolist(), np.round([np.pi / 2, 3 * np.pi / 2], 10).tolist()
    ([1.5707963268, 4.7123889804], [1.5707963268, 4.7123889804])
    """
    x = np.asarray(grid, float)
    y = np.array([func(v) for v in x]) if values is None else np.asarray(values, float)
    roots = []
    for i in _sign_changes(y):
        if y[i] == 0:
            roots.append(float(x[i]))
            continue
        fa, fb = func(x[i]), func(x[i + 1])
        if fa == 0 or fb == 0:
            roots.append(float(x[i] if fa == 0 else x[i + 1]))
            continue
        if np.sign(fa) == np.sign(fb):
            # the grid values and a scalar re-evaluation differ in the last bits: a root that
            # close to a grid point is that grid point
            roots.append(float(x[i] if abs(fa) < abs(fb) else x[i + 1]))
            continue
        scale = max(abs(x[i]), abs(x[i + 1]))
        roots.append(float(brentq(func, x[i], x[i + 1], xtol=xtol * scale, rtol=4 * np.finfo(float).eps)))
    if y.size and y[-1] == 0:
        roots.append(float(x[-1]))
    return sorted(set(roots))


def _margin_function(
    inputs: CriterionInputs, parameter: str, options: CriterionOptions
) -> Callable[[ArrayLike], NDArray]:
    def margin(v: ArrayLike) -> NDArray:
        return evaluate_criterion(with_parameter(inputs, parameter, v), options).margin

    return margin


def _critical_points(inputs: CriterionInputs, parameter: str, grid: NDArray, options: CriterionOptions) -> list[float]:
    """Resonances (det changes sign) and antiresonances of d~_P53 (numerator changes sign).

    The undamped margin is -inf at a resonance and jumps to d_M53 at an antiresonance; both
    can hide a rattle band or a no-rattle window between two grid points, so these parameter
    values are added to the grid before bracketing.
    """
    fn = criterion_functions()
    pts: list[float] = []
    for k in range(1, options.harmonics + 1):

        def parts(v: ArrayLike, k=k):
            inp = with_parameter(inputs, parameter, v)
            args = inp.args()
            w = k * np.broadcast_to(np.asarray(inp.firing_omega, float), inp.shape())
            num = np.broadcast_to(np.asarray(fn.d_alt_numerator(*args, w)[2], float), inp.shape())
            den = np.broadcast_to(np.asarray(fn.d_alt_denominator(*args, w), float), inp.shape())
            return num, den

        num, den = parts(grid)
        for which, y in ((1, den), (0, num)):

            def f(v: float, which=which) -> float:
                return float(parts(np.asarray(v))[which])

            pts += find_roots(f, grid, y)
    return pts


def criterion_boundaries(
    inputs: CriterionInputs, parameter: str, grid: ArrayLike, options: CriterionOptions = CriterionOptions()
) -> tuple[list[float], NDArray[np.float64]]:
    """Rattle / no-rattle boundaries over a parameter range (zeros of the margin).

    Parameters
    ----------
    inputs, parameter
        As for :func:`with_parameter`.
    grid : array_like
        Ascending parameter grid spanning the range.
    options : CriterionOptions

    Returns
    -------
    boundaries : list of float
        Parameter values where |d53|min = b/2, ascending.
    margin : ndarray
        The margin [m] on ``grid``.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.solvers.criterion import criterion_boundaries, criterion_inputs
    >>> inputs = criterion_inputs(load_vehicle().case("A", "wot", 1800.0))
    >>> bounds, margin = criterion_boundaries(inputs, "rpm", np.linspace(600.0, 6000.0, 101))
    >>> [round(b, 1) for b in bounds], margin.shape
    ([962.6, 2400.8], (101,))
    """
    x = np.asarray(grid, float)
    margin_fn = _margin_function(inputs, parameter, options)
    m = margin_fn(x)
    crit = [p for p in _critical_points(inputs, parameter, x, options) if x[0] < p < x[-1]]
    if not crit:
        return find_roots(lambda v: float(margin_fn(v)), x, m), m
    # a resonance is approached from both sides (margin -> -inf there); an antiresonance is a point
    eps = 1e-9 * (x[-1] - x[0])
    extra = []
    for p in crit:
        extra += [p - eps, p + eps, p]
    xa = np.unique(np.concatenate([x, np.clip(extra, x[0], x[-1])]))
    ma = margin_fn(xa)
    return find_roots(lambda v: float(margin_fn(v)), xa, ma), m


def rattle_regions(
    lo: float, hi: float, boundaries: Sequence[float], is_rattle: Callable[[float], bool]
) -> tuple[list[dict], list[dict]]:
    """Split [lo, hi] at the boundaries and classify each interval at its midpoint.

    Parameters
    ----------
    lo, hi : float
        The range.
    boundaries : sequence of float
        Ascending boundary values (those outside (lo, hi) are ignored).
    is_rattle : callable
        Parameter value -> whether the criterion predicts rattle there.

    Returns
    -------
    rattle, no_rattle : list of dict
        ``[{"from": a, "to": b}, ...]``; adjacent intervals of the same kind are merged.

    Examples
    --------
    >>> from hbtool.solvers.criterion import rattle_regions
    >>> rattle, quiet = rattle_regions(0.0, 10.0, [3.0, 7.0, 12.0], lambda v: 3.0 < v < 7.0)
    >>> rattle, quiet
    ([{'from': 3.0, 'to': 7.0}], [{'from': 0.0, 'to': 3.0}, {'from': 7.0, 'to': 10.0}])
    """
    edges = [lo, *[b for b in boundaries if lo < b < hi], hi]
    rattle: list[dict] = []
    quiet: list[dict] = []
    last = None
    for a, b in zip(edges[:-1], edges[1:]):
        kind = bool(is_rattle(0.5 * (a + b)))
        target = rattle if kind else quiet
        if last is kind and target:
            target[-1]["to"] = float(b)
        else:
            target.append({"from": float(a), "to": float(b)})
        last = kind
    return rattle, quiet


# --------------------------------------------------------------------------------------------
# studies
# --------------------------------------------------------------------------------------------


def criterion_study(
    case: DrivelineCase,
    parameter: str,
    lo: float,
    hi: float,
    *,
    points: int = 801,
    clutch_stiffness: float | None = None,
    options: CriterionOptions = CriterionOptions(),
) -> xr.Dataset:
    """One parameter study: the criterion over [lo, hi] and its boundaries.

    Parameters
    ----------
    case : DrivelineCase
        Clutch, condition and the engine speed used when ``parameter`` is not ``"rpm"``.
    parameter : str
        A key of :data:`STUDY_PARAMETERS`.
    lo, hi : float
        Range (lo < hi), in the parameter's units (r/min, N m/rad or a multiple).
    points : int
        Grid points (linear spacing) for bracketing; boundaries are refined with brentq.
    clutch_stiffness : float, optional
        Effective clutch stiffness [N m/rad] for the studies that do not vary it; default
        :func:`effective_clutch_stiffness`.
    options : CriterionOptions

    Returns
    -------
    xarray.Dataset
        Along the parameter: ``d53_mean`` (d_M53t), ``d53_max``, ``d53_min``, ``d53_alt``
        (half the peak-to-peak of the alternating part), ``margin``, ``rattle`` (1/0); attrs:
        the boundaries, the rattle / no-rattle intervals (as ``"a:b"`` strings), b/2, the
        clutch stiffness and its source, and the options.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.solvers.criterion import criterion_study
    >>> ds = criterion_study(load_vehicle().case("A", "wot", 1800.0), "rpm", 600.0, 6000.0, points=101)
    >>> ds.sizes["rpm"], sorted(ds.data_vars)[:4], ds.attrs["n_boundaries"]
    (101, ['clutch_torque_mean', 'd53_alt', 'd53_max', 'd53_mean'], 2)
    >>> ds.attrs["clutch_stiffness_N_m_per_rad"], int(ds["rattle"].sel(rpm=1800.0, method="nearest"))
    (1838.0, 1)
    """
    t0 = time.perf_counter()
    check_parameter(parameter, [lo, hi])
    if not lo < hi:
        raise ModelError(f"{parameter} range needs LO < HI, got {lo!r}:{hi!r}")
    if not isinstance(points, (int, np.integer)) or points < 3:
        raise ModelError(f"points must be an integer >= 3, got {points!r}")
    inputs = criterion_inputs(case, clutch_stiffness)
    grid = np.linspace(lo, hi, int(points))
    res = evaluate_criterion(with_parameter(inputs, parameter, grid), options)
    bounds, _ = criterion_boundaries(inputs, parameter, grid, options)
    margin_fn = _margin_function(inputs, parameter, options)
    rattle, quiet = rattle_regions(lo, hi, bounds, lambda v: bool(margin_fn(v) <= 0))
    long_name, units = STUDY_PARAMETERS[parameter]
    ds = xr.Dataset(
        {
            "d53_mean": (
                parameter,
                res.d53_mean,
                {"long_name": "mean unloaded-mesh deflection from the backlash centre d_M53t", "units": "m"},
            ),
            "d53_max": (parameter, res.d53_max, {"long_name": "|d53|max", "units": "m"}),
            "d53_min": (parameter, res.d53_min, {"long_name": "|d53|min", "units": "m"}),
            "d53_alt": (
                parameter,
                0.5 * (res.d53_max - res.d53_min),
                {"long_name": "alternating amplitude of d53 (|d~_P53| for one harmonic)", "units": "m"},
            ),
            "margin": (parameter, res.margin, {"long_name": "|d53|min - b/2 (> 0: no impact predicted)", "units": "m"}),
            "rattle": (
                parameter,
                res.rattle.astype(np.int8),
                {"long_name": "impact predicted (1) or not (0)", "units": "1"},
            ),
            "clutch_torque_mean": (
                parameter,
                res.clutch_torque_mean,
                {"long_name": "mean clutch torque", "units": "N m"},
            ),
        },
        coords={parameter: (parameter, grid, {"long_name": long_name, "units": units})},
    )
    clutch_k = float(inputs.values["k_C"])
    ds.attrs.update(_study_attrs(case, parameter, bounds, rattle, quiet, inputs, clutch_k, options))
    ds.attrs["wall_time_s"] = time.perf_counter() - t0
    return ds


def _study_attrs(case, parameter, bounds, rattle, quiet, inputs, clutch_k, options) -> dict:
    def iv(items):
        return "; ".join(f"{float(r['from'])!r}:{float(r['to'])!r}" for r in items)

    return {
        "title": f"5DOF linear rattle criterion vs {STUDY_PARAMETERS[parameter][0]}",
        "parameter": parameter,
        "boundaries": np.asarray(bounds, float) if bounds else "none",
        "n_boundaries": len(bounds),
        "rattle_intervals": iv(rattle) or "none",
        "no_rattle_intervals": iv(quiet) or "none",
        "half_backlash_m": float(inputs.half_backlash),
        "clutch": case.clutch.name,
        "condition": case.operating.condition,
        "rpm": float(case.operating.rpm) if parameter != "rpm" else "varied",
        "reference_rpm": float(case.operating.rpm),
        "clutch_stiffness_N_m_per_rad": clutch_k,
        "clutch_stiffness_source": inputs.clutch_stiffness_source
        if parameter != "clutch_stiffness"
        else f"varied (reference: {clutch_k:g} N m/rad, {inputs.clutch_stiffness_source})",
        "harmonics": int(options.harmonics),
        "damping_ratio": float(options.damping_ratio),
        "torque": "condition reference harmonics held across engine speed (first harmonic unless harmonics > 1)",
    }


def study_summary(ds: xr.Dataset) -> dict:
    """The CLI/JSON summary of a study Dataset.

    Parameters
    ----------
    ds : xarray.Dataset
        From :func:`criterion_study` (or read back from its NetCDF file).

    Returns
    -------
    dict
        ``{"parameter", "boundaries", "rattle", "no_rattle", "clutch_stiffness", "wall_time_s"}``.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.solvers.criterion import criterion_study, study_summary
    >>> ds = criterion_study(load_vehicle().case("A", "wot", 1800.0), "rpm", 600.0, 6000.0, points=101)
    >>> s = study_summary(ds)
    >>> s["parameter"], [round(b, 1) for b in s["boundaries"]], len(s["rattle"]), len(s["no_rattle"])
    ('rpm', [962.6, 2400.8], 1, 2)
    """

    def parse(text: str) -> list[dict]:
        if text == "none":
            return []
        return [{"from": float(a), "to": float(b)} for a, b in (p.split(":") for p in text.split("; "))]

    b = ds.attrs["boundaries"]
    return {
        "parameter": ds.attrs["parameter"],
        "boundaries": [] if isinstance(b, str) else [float(x) for x in np.atleast_1d(b)],
        "rattle": parse(ds.attrs["rattle_intervals"]),
        "no_rattle": parse(ds.attrs["no_rattle_intervals"]),
        "clutch_stiffness": float(ds.attrs["clutch_stiffness_N_m_per_rad"]),
        "wall_time_s": float(ds.attrs["wall_time_s"]),
    }


def criterion_time_history(
    case: DrivelineCase,
    parameter: str,
    value: float,
    *,
    clutch_stiffness: float | None = None,
    options: CriterionOptions = CriterionOptions(),
    periods: float = 2.0,
    samples: int = 400,
) -> xr.Dataset:
    """The criterion's d53(t) at one parameter value (the paper's panels b and c).

    d53(t) = d_M53t + Re sum_i d~_P53,i exp(i i w_p t) over ``periods`` firing periods.

    Parameters
    ----------
    case : DrivelineCase
    parameter : str
        A key of :data:`STUDY_PARAMETERS`.
    value : float
        The parameter value.
    clutch_stiffness : float, optional
        As for :func:`criterion_study`.
    options : CriterionOptions
    periods : float
        Length in firing periods.
    samples : int
        Time samples.

    Returns
    -------
    xarray.Dataset
        ``d53`` [m] vs ``time`` [s]; attrs: b/2, margin, rattle, the parameter and its value.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.solvers.criterion import criterion_time_history
    >>> hist = criterion_time_history(load_vehicle().case("A", "wot", 1800.0), "rpm", 1800.0, samples=100)
    >>> hist["d53"].shape, hist.attrs["rattle"], round(hist.attrs["firing_frequency_hz"], 6)
    ((100,), 1, 60.0)
    """
    inp = with_parameter(criterion_inputs(case, clutch_stiffness), parameter, np.asarray(float(value)))
    res = evaluate_criterion(inp, options)
    w = float(np.asarray(inp.firing_omega))
    t = np.linspace(0.0, periods * 2.0 * np.pi / w, int(samples))
    k = np.arange(1, options.harmonics + 1)
    alt = (res.d_alt[..., :, 2][..., None] * np.exp(1j * np.outer(k, w * t))).real.sum(axis=-2)
    d53 = float(res.d53_mean) + alt
    long_name, units = STUDY_PARAMETERS[parameter]
    ds = xr.Dataset(
        {"d53": ("time", d53, {"long_name": "unloaded-mesh deflection d53 from the backlash centre", "units": "m"})},
        coords={"time": ("time", t, {"long_name": "time", "units": "s"})},
    )
    ds.attrs.update(
        {
            "parameter": parameter,
            "parameter_long_name": long_name,
            "parameter_units": units,
            "value": float(value),
            "half_backlash_m": res.half_backlash,
            "d53_mean_m": float(res.d53_mean),
            "d53_max_m": float(res.d53_max),
            "d53_min_m": float(res.d53_min),
            "margin_m": float(res.margin),
            "rattle": int(bool(res.rattle)),
            "firing_frequency_hz": w / (2 * np.pi),
            "clutch_stiffness_N_m_per_rad": float(inp.values["k_C"])
            if parameter != "clutch_stiffness"
            else float(value),
        }
    )
    return ds


def study_reference(ds: xr.Dataset) -> float:
    """The design point of a study.

    Parameters
    ----------
    ds : xarray.Dataset
        From :func:`criterion_study`.

    Returns
    -------
    float
        The case's engine speed [r/min], the effective clutch stiffness of the case
        [N m/rad], or 1 for the multiples.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.solvers.criterion import criterion_study, study_reference
    >>> case = load_vehicle().case("A", "wot", 1800.0)
    >>> study_reference(criterion_study(case, "rpm", 600.0, 6000.0, points=21))
    1800.0
    >>> study_reference(criterion_study(case, "drag_ratio", 0.0, 60.0, points=21))
    1.0
    """
    par = ds.attrs["parameter"]
    if par == "rpm":
        return float(ds.attrs["reference_rpm"])
    if par == "clutch_stiffness":
        return float(ds.attrs["clutch_stiffness_N_m_per_rad"])
    return 1.0


def default_time_history_values(ds: xr.Dataset) -> list[float]:
    """Two parameter values to show as time histories.

    Parameters
    ----------
    ds : xarray.Dataset
        From :func:`criterion_study`.

    Returns
    -------
    list of float
        The middles of the widest rattle and the widest no-rattle interval, ascending (an end
        of the range stands in for a kind that is absent).

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.solvers.criterion import criterion_study, default_time_history_values
    >>> ds = criterion_study(load_vehicle().case("A", "wot", 1800.0), "rpm", 600.0, 6000.0, points=101)
    >>> [round(v, 1) for v in default_time_history_values(ds)]   # mid rattle band, mid of 2400-6000 r/min
    [1681.7, 4200.4]
    """
    s = study_summary(ds)
    out = []
    for kind in ("rattle", "no_rattle"):
        if s[kind]:
            r = max(s[kind], key=lambda r: r["to"] - r["from"])
            out.append(0.5 * (r["from"] + r["to"]))
    x = ds[ds.attrs["parameter"]].values
    for v in (float(x[0]), float(x[-1])):
        if len(out) < 2:
            out.append(v)
    return sorted(out)


def criterion_studies(
    vehicle: Vehicle,
    out_dir: str | Path,
    *,
    clutch: str = "A",
    condition: str = "wot",
    rpm: float = 1800.0,
    clutch_stiffness: float | None = None,
    options: CriterionOptions = CriterionOptions(),
    ranges: Mapping[str, tuple[float, float]] = STUDY_RANGES,
    points: int = 801,
) -> list[dict]:
    """Run the five parameter studies and write their figures and NetCDF files.

    Parameters
    ----------
    vehicle : Vehicle
    out_dir : str or Path
        Receives ``criterion_<parameter>.png`` and ``criterion_<parameter>.nc`` per study.
    clutch, condition : str
        The case (default: clutch A under WOT).
    rpm : float
        Engine speed [r/min] of the studies that do not vary it.
    clutch_stiffness : float, optional
        Effective clutch stiffness [N m/rad]; default the stage of the mean clutch torque.
    options : CriterionOptions
    ranges : mapping
        Parameter -> (lo, hi); default :data:`STUDY_RANGES`.
    points : int
        Grid points per study.

    Returns
    -------
    list of dict
        Per study: the :func:`study_summary` keys plus ``"files"`` (names in ``out_dir``) and
        ``"time_history_values"``.

    Examples
    --------
    >>> import os, tempfile
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.solvers.criterion import criterion_studies
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = criterion_studies(load_vehicle(), tmp, ranges={"rpm": (600.0, 6000.0)}, points=21)
    ...     written = sorted(os.listdir(tmp))
    >>> written, out[0]["files"], [round(b, 1) for b in out[0]["boundaries"]]
    (['criterion_rpm.nc', 'criterion_rpm.png'], ['criterion_rpm.png', 'criterion_rpm.nc'], [962.6, 2400.8])
    """
    from hbtool.plots._style import save_figure
    from hbtool.plots.criterion import criterion_figure

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    case = vehicle.case(clutch, condition, rpm)
    results = []
    for parameter, (lo, hi) in ranges.items():
        ds = criterion_study(case, parameter, lo, hi, points=points, clutch_stiffness=clutch_stiffness, options=options)
        at = default_time_history_values(ds)
        hist = [
            criterion_time_history(case, parameter, v, clutch_stiffness=clutch_stiffness, options=options) for v in at
        ]
        png, nc = f"criterion_{parameter}.png", f"criterion_{parameter}.nc"
        save_figure(criterion_figure(ds, hist, reference=study_reference(ds)), out / png)
        ds.to_netcdf(out / nc)
        results.append({**study_summary(ds), "files": [png, nc], "time_history_values": at})
    return results
