"""Five-degree-of-freedom linear rattle criterion (spec section 9, the paper's eqs. 34-52).

The reduced model is derived symbolically (sympy) at first use, then lambdified once and
cached (:mod:`hbtool.solvers.criterion.functions`); :mod:`hbtool.solvers.criterion.evaluation`
evaluates it vectorised over parameter grids with numpy broadcasting.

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

import time
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from types import MappingProxyType

import sympy as sp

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
    >>> from hbtool.solvers.criterion.derivation import reduced_model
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
    >>> from hbtool.solvers.criterion.derivation import ReducedModel, reduced_model
    >>> # reduced_model() is derive_reduced_model() run once per process (it takes a second or two)
    >>> model = reduced_model()
    >>> isinstance(model, ReducedModel), model.wall_time_s > 0
    (True, True)
    >>> model.fold["k_VE3"]                  # the axle stiffness referred to the input side
    R_ie**2*k_VE2/R_oe**2
    """
    t0 = time.perf_counter()
    s = _symbols()
    d6, p6, m6, k6, f6 = _six_dof(s)
    q = sp.symbols(COORDINATES)
    fold, m5, k5, f5 = _fold(s, q, d6, p6, m6, k6, f6)
    p5, k_star, element_stiffness, t_mean, t_force = _relative(s, q, m5, k5, f5)
    d_mean, num, den, clutch_torque = _responses(s, k_star, t_mean, t_force)
    return ReducedModel(
        symbols=MappingProxyType(s),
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


def _symbols() -> dict[str, sp.Symbol]:
    """Every parameter as a sympy symbol: torques real (they may be negative, coast), every
    other physical constant positive; and omega."""
    pos = {"positive": True}
    syms: dict[str, sp.Symbol] = {}
    for name in SIX_DOF_PARAMETERS + REDUCED_PARAMETERS:
        if name not in syms:
            syms[name] = sp.Symbol(name, real=True) if name.startswith("T_") else sp.Symbol(name, **pos)
    syms["omega"] = sp.Symbol("omega", **pos)
    return syms


def _six_dof(s: dict):
    """Step 1: the 6DOF model, deformations from their definitions (eq. 7): d6, P6, M6, K6, F6."""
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
    return d6, p6, m6, k6, f6


def _fold(s: dict, q, d6, p6, m6, k6, f6):
    """Step 2: the engaged pair rigid, the vehicle referred to the input side with the same
    ratio; the reduced parameters read off the folded matrices (drags as magnitudes) and the
    matrices re-expressed in them. Returns (fold map, M5, K5, F5)."""
    th_i, th_o = sp.Symbol("th_i"), sp.Symbol("th_o")
    th_o_folded = sp.solve(sp.Eq(d6[2], 0), th_o)[0]
    ratio = sp.simplify(th_o_folded / th_i)
    theta_of_q = sp.Matrix([q[0], q[1], q[2], q[3], ratio * q[2], ratio * q[4]])
    t_fold = theta_of_q.jacobian(q)
    _assert_zero(p6[2, :] * t_fold, "the engaged mesh is rigid in the fold")
    m5_6 = (t_fold.T * m6 * t_fold).applyfunc(sp.cancel)
    k5_6 = (t_fold.T * k6 * t_fold).applyfunc(sp.cancel)
    f5_6 = (t_fold.T * f6).applyfunc(sp.cancel)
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
    return fold, m5, k5, f5


def _relative(s: dict, q, m5, k5, f5):
    """Step 3: relative coordinates d5 = P5 q; K5* = P5 M5^-1 K5 P5^+, the element stiffnesses,
    T_M5 and the unit-torque load. Returns (P5, K5*, element stiffness, T_M5, T_P5 per N m)."""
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
    return p5, k_star, element_stiffness, t_mean, t_force


def _responses(s: dict, k_star, t_mean, t_force):
    """Step 4: d_M5 = (K5*)^-1 T_M5 and x(w) = adj(A) b / det(A) with A = K5* - w^2 I, and the
    mean clutch torque (which must not depend on k_C)."""
    d_mean = k_star.LUsolve(t_mean).applyfunc(sp.factor)
    w = s["omega"]
    a = k_star - w**2 * sp.eye(4)
    num = (a.adjugate(method="berkowitz") * t_force).applyfunc(sp.cancel)
    det_poly = sp.Poly(sp.expand(a.det(method="berkowitz")), w)
    den = sum(sp.cancel(c) * w**k for (k,), c in det_poly.terms())
    clutch_torque = sp.factor(s["k_C"] * d_mean[0])
    if s["k_C"] in clutch_torque.free_symbols:
        raise RuntimeError("criterion derivation: the mean clutch torque depends on k_C")
    return d_mean, num, den, clutch_torque


@lru_cache(maxsize=1)
def reduced_model() -> ReducedModel:
    """The symbolic reduced model, derived once per process (see :func:`derive_reduced_model`).

    Examples
    --------
    >>> from hbtool.solvers.criterion.derivation import reduced_model
    >>> reduced_model() is reduced_model()   # derived once, then cached
    True
    """
    return derive_reduced_model()
