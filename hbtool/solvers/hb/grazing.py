"""Grazing boundaries by continuation: where a clearance element's contact pattern changes,
traced directly in two parameters (the excitation frequency and a model parameter).

At a grazing a flank of a clearance element (a backlash or a one-sided stop) is touched with
zero rate at one instant: the deflection z(t) = w^T q(t) has an extreme exactly at the flank
edge. On the side of the boundary where that flank is either always in contact or never, the
orbit solves the harmonic balance with that flank's piece of the law *held* linear (in
contact) or zero (free) for all z, a smooth problem; at the boundary the held law and the exact
law give the same forces on the orbit (it stays on the held side). So the boundary is the
solution curve of the extended system

    R_held(x, omega; p) = 0,    gamma(x) = (z(t*) - s g) / g = 0,

with x the HB unknowns, s g the flank edge (s = +1 upper, -1 lower), t* the instant of the
extreme of z (minimum where the held flank is in contact on the upper side, maximum where it
is free, mirrored on the lower side), found on the trigonometric polynomial itself (the best
sample, refined by Newton on z'(t*) = 0), so gamma is smooth and its gradient exact: by the
envelope theorem d gamma / dx = dz(t*)/dx / g. The curve of (x, omega, p) is traced by the
generic pseudo-arc-length driver with p as its parameter (through folds of p), omega an
unknown; dR/domega is exact, dR/dp a central finite difference of the model build.
:func:`continue_grazing` does this for any MDOF system; the driveline's rattle boundaries
(:mod:`hbtool.analysis.boundary`) are one use.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from hbtool.eom.elements import Backlash, UnilateralSpring
from hbtool.exceptions import ModelError
from hbtool.solvers.continuation import ContinuationOptions, ContinuationResult
from hbtool.solvers.hb.continuation import model_derivative
from hbtool.solvers.hb.extended import ScaledExtension, continue_in_parameter, solve_at_parameter
from hbtool.solvers.hb.residual import HBProblem
from hbtool.status import Status

#: Newton iterations refining the instant of the extreme on the trigonometric polynomial.
EXTREME_ITERATIONS = 8


@dataclass(frozen=True, eq=False)
class HeldFlank:
    """A clearance element (exact ``Backlash`` or ``UnilateralSpring``) with one flank's piece
    of the law held: ``"contact"`` (k (z - s g) for every z) or ``"free"`` (no force), the other
    flank exact.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import Backlash
    >>> from hbtool.solvers.hb.grazing import HeldFlank
    >>> mesh = Backlash([1.0], stiffness=10.0, gap=1.0)
    >>> f, k, _ = HeldFlank(mesh, +1, "contact").law(np.array([-2.0, 0.0, 2.0]), np.zeros(3))
    >>> f.tolist(), k.tolist()                   # the upper flank pushes even off contact
    ([-40.0, -10.0, 10.0], [20.0, 10.0, 10.0])
    >>> HeldFlank(mesh, -1, "free").law(np.array([-2.0, 2.0]), np.zeros(2))[0].tolist()
    [0.0, 10.0]
    """

    base: Backlash | UnilateralSpring
    flank: int
    held: str
    name: str = field(init=False)
    direction: NDArray[np.float64] = field(init=False, repr=False)
    degree: int | None = field(default=None, init=False)
    uses_velocity: bool = field(default=False, init=False)

    def __post_init__(self) -> None:
        if not isinstance(self.base, (Backlash, UnilateralSpring)) or self.base.law_type != "exact":
            raise ModelError("a held flank needs an exact backlash or one-sided stop law")
        if self.flank not in (1, -1) or (self.flank == -1 and isinstance(self.base, UnilateralSpring)):
            raise ModelError(f"flank must be +1 (upper) or -1 (lower, backlash only), got {self.flank!r}")
        if self.held not in ("contact", "free"):
            raise ModelError(f"held must be 'contact' or 'free', got {self.held!r}")
        object.__setattr__(self, "name", self.base.name)
        object.__setattr__(self, "direction", self.base.direction)

    @property
    def gap(self) -> float:
        return float(self.base.gap)

    def law(self, z, zdot):
        z = np.asarray(z, float)
        f, dfdz, dfdv = self.base.law(z, zdot)
        k, u = float(self.base.stiffness), z - self.flank * self.gap
        on = (u >= 0) if isinstance(self.base, UnilateralSpring) else (u > 0 if self.flank > 0 else u < 0)
        f = f - np.where(on, k * u, 0.0)
        dfdz = dfdz - np.where(on, k, 0.0)
        if self.held == "contact":
            f, dfdz = f + k * u, dfdz + k
        return f, dfdz, dfdv


@dataclass(frozen=True)
class GrazingCondition:
    """Which grazing: element ``element`` (index in the system's elements), its ``flank``
    (+1 upper edge +g, -1 lower edge -g) and the side of the boundary whose law is held
    (``held``: ``"contact"``, the flank always touched there, or ``"free"``, never).

    Examples
    --------
    >>> from hbtool.solvers.hb.grazing import GrazingCondition
    >>> GrazingCondition(0, +1, "free").extreme, GrazingCondition(0, -1, "free").extreme
    ('max', 'min')
    """

    element: int
    flank: int
    held: str

    @property
    def extreme(self) -> str:
        """The extreme of z that touches the edge: the upper edge is reached from below (max)
        on the free side, left from above (min) on the contact side; mirrored below."""
        up = (self.flank > 0) == (self.held == "free")
        return "max" if up else "min"


def held_problem(problem: HBProblem, condition: GrazingCondition) -> HBProblem:
    """The same HB problem with the condition's flank held (:class:`HeldFlank`)."""
    els = list(problem.elements)
    if not 0 <= condition.element < len(els):
        raise ModelError(f"no element {condition.element} in a system of {len(els)} elements")
    els[condition.element] = HeldFlank(els[condition.element], condition.flank, condition.held)
    return replace(problem, elements=tuple(els))


def _row(harmonics: int, tau: float, order: int = 0) -> NDArray[np.float64]:
    """e(tau) with z(tau) = e . c for coefficients c (a0, a1, b1, a2, b2, ...), or its
    ``order``-th derivative in tau."""
    k = np.arange(1, harmonics + 1)
    c, s = np.cos(k * tau), np.sin(k * tau)
    e = np.zeros(2 * harmonics + 1)
    if order == 0:
        e[0], e[1::2], e[2::2] = 1.0, c, s
    elif order == 1:
        e[1::2], e[2::2] = -k * s, k * c
    else:
        e[1::2], e[2::2] = -k * k * c, -k * k * s
    return e


def grazing_function(problem: HBProblem, condition: GrazingCondition) -> Callable[[NDArray], tuple[float, NDArray]]:
    """gamma(x) = (z(t*) - s g) / g and its gradient in the retained unknowns x (physical units),
    t* the extreme of z on the trigonometric polynomial.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import UnilateralSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.grazing import GrazingCondition, grazing_function
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> stop = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                         elements=(UnilateralSpring([1.0], 100.0, 1.0),),
    ...                         excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> gamma = grazing_function(HBProblem(stop, harmonics=2, samples=16), GrazingCondition(0, 1, "free"))
    >>> g, grad = gamma(np.array([0.1, 0.5, 0.5, 0.0, 0.0]))   # max of 0.1 + 0.5 cos + 0.5 sin: 0.807
    >>> round(g, 6), (np.round(grad, 6) + 0.0).tolist()       # at t* = pi/4
    (-0.192893, [1.0, 0.707107, 0.707107, 0.0, 1.0])
    """
    basis, h = problem.basis, problem.basis.harmonics
    w = problem.element_directions[condition.element]
    m, p = problem.n_retained, basis.n_coef
    gap = float(problem.elements[condition.element].gap)
    edge = condition.flank * gap
    pick = np.argmax if condition.extreme == "max" else np.argmin

    def gamma(x: NDArray) -> tuple[float, NDArray]:
        c = w @ np.asarray(x, float).reshape(m, p)
        zs = basis.synthesize(c)
        tau = 2.0 * np.pi * int(pick(zs)) / zs.size
        for _ in range(EXTREME_ITERATIONS):
            d1, d2 = _row(h, tau, 1) @ c, _row(h, tau, 2) @ c
            if d2 == 0.0:
                break
            step = d1 / d2
            tau -= step
            if abs(step) < 1e-14:
                break
        e = _row(h, tau)
        return float((e @ c - edge) / gap), np.kron(w, e) / gap

    return gamma


@dataclass(frozen=True, eq=False)
class GrazingCurve:
    """A traced grazing boundary.

    Attributes
    ----------
    condition : GrazingCondition
    parameter : ndarray, shape (n,)
        The model parameter along the curve.
    omega : ndarray, shape (n,)
        The excitation frequency [rad/s] along it.
    coefficients : ndarray, shape (n, n_retained * P)
        The HB unknowns of the grazing orbits (physical units).
    result : ContinuationResult
        The driver's record (its lam is the scaled parameter).
    status : Status
    message : str
    """

    condition: GrazingCondition
    parameter: NDArray[np.float64]
    omega: NDArray[np.float64]
    coefficients: NDArray[np.float64]
    result: ContinuationResult
    status: Status
    message: str


class _Extended(ScaledExtension):
    """F(u, mu) = [R_held / f; gamma] in scaled unknowns u = (x / s, omega / omega_ref), mu =
    p / p_ref, with its exact Jacobian in u and dF/dmu by a forward difference of the build."""

    def __init__(self, build, condition, x0, omega0, p0, rel_step, abs_floor):
        self.build, self.condition = build, condition
        self.rel_step, self.abs_floor = rel_step, abs_floor

        def make(p: float) -> tuple[HBProblem, Callable]:
            prob = held_problem(build(p), condition)
            return prob, grazing_function(prob, condition)

        prob = held_problem(build(float(p0)), condition)
        super().__init__(make, prob.scale, omega0, p0, abs_floor)
        self._cache[float(p0)] = (prob, grazing_function(prob, condition))
        self.f = prob.force_scale(x0, omega0)

    def __call__(self, u: NDArray, mu: float):
        x, om, p = self.physical(u, mu)
        try:
            prob, gamma = self.at(p)
        except ModelError:
            return self.failed_step(u.size)  # a trial point outside the parameter's valid range
        try:
            r, jx, jw = prob.residual(x, om)
            drdp = model_derivative(lambda q: self.at(q)[0].residual(x, om, jacobian=False)[0], p, r,
                                    self.rel_step * max(abs(p), self.abs_floor), central=False)  # fmt: skip
        except ModelError:
            return self.failed_step(u.size)  # the forcing has no operating point at the trial speed
        g, dg = gamma(x)
        n = x.size
        jac = np.zeros((n + 1, n + 1))
        jac[:n, :n] = jx * self.xs[None, :] / self.f[:, None]
        jac[:n, n] = jw * self.om_ref / self.f
        jac[n, :n] = dg * self.xs
        dmu = np.concatenate([drdp * self.p_ref / self.f, [0.0]])
        return np.concatenate([r / self.f, [g]]), jac, dmu


def continue_grazing(
    build: Callable[[float], HBProblem],
    condition: GrazingCondition,
    x0: NDArray,
    omega0: float,
    p0: float,
    p_end: float,
    options: ContinuationOptions | None = None,
    omega_bounds: tuple[float, float] | None = None,
    p_bounds: tuple[float, float] | None = None,
    rel_step: float = 1e-6,
    abs_floor: float = 1e-3,
) -> GrazingCurve:
    """Trace the grazing boundary of ``condition`` in (omega, p) from near (``omega0``, ``p0``)
    towards ``p_end`` (through folds in p, within ``p_bounds``, default between p0 and p_end)
    until it leaves ``omega_bounds`` [rad/s] (status ``stopped``) or the p range (``complete``).

    Parameters
    ----------
    build : callable
        ``build(p) -> HBProblem`` of the system at parameter value p (exact clearance laws; the
        same harmonics, samples and retained coordinates for every p).
    condition : GrazingCondition
    x0 : array_like
        HB unknowns near a grazing orbit at (omega0, p0) on the held side (corrected first, at
        fixed p0, with omega free).
    omega0, p0, p_end : float
    options : ContinuationOptions, optional
    omega_bounds, p_bounds : (float, float), optional
    rel_step, abs_floor : float
        dR/dp by a forward difference (backward at the end of the valid range) with step
        rel_step * max(|p|, abs_floor).

    Returns
    -------
    GrazingCurve
        Every point traced, whatever ended the run; never raises on numerical failure.

    Examples
    --------
    A linear oscillator q'' + 0.1 q' + q = F cos(omega t) with a stop at q = 1: it grazes the
    stop where its amplitude F / |1 - omega^2 + 0.1 i omega| is 1.

    >>> import numpy as np
    >>> from hbtool.eom.elements import UnilateralSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.grazing import GrazingCondition, continue_grazing
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> def build(force):
    ...     return HBProblem(MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                      elements=(UnilateralSpring([1.0], 100.0, 1.0),),
    ...                      excitation=HarmonicExcitation([0.0], [[force]], [[0.0]])), harmonics=3)
    >>> x0 = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    >>> curve = continue_grazing(build, GrazingCondition(0, 1, "free"), x0, 0.5, 0.75, 0.3)
    >>> exact = np.abs(1.0 - curve.omega**2 + 0.1j * curve.omega)
    >>> str(curve.status), bool(np.allclose(curve.parameter, exact, rtol=1e-9))
    ('complete', True)
    """
    x0 = np.asarray(x0, float)
    ext = _Extended(build, condition, x0, float(omega0), float(p0), rel_step, abs_floor)
    res, x, om, par, message = continue_in_parameter(ext, x0, omega0, p0, p_end, options, omega_bounds, p_bounds)
    return GrazingCurve(condition, par, om, x, res, res.status, message)


def solve_grazing(
    build: Callable[[float], HBProblem],
    condition: GrazingCondition,
    x0: NDArray,
    omega0: float,
    p: float,
    tol: float = 1e-9,
    max_iter: int = 20,
) -> tuple[NDArray, float, bool]:
    """The grazing orbit at a fixed parameter value ``p``: Newton on the extended system with
    the frequency free, from ``x0`` at ``omega0`` (e.g. the nearest point of a traced curve).

    Returns
    -------
    (x, omega, converged)
        HB unknowns (physical units), the grazing frequency [rad/s], and whether Newton met
        ``tol`` (scaled residual max-norm).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import UnilateralSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.grazing import GrazingCondition, solve_grazing
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> def build(force):                 # q'' + 0.1 q' + q = F cos(omega t), a stop at q = 1
    ...     return HBProblem(MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                      elements=(UnilateralSpring([1.0], 100.0, 1.0),),
    ...                      excitation=HarmonicExcitation([0.0], [[force]], [[0.0]])), harmonics=3)
    >>> x, omega, ok = solve_grazing(build, GrazingCondition(0, 1, "free"), np.eye(7)[1], 0.5, 0.75)
    >>> ok, round(omega, 9), round(abs(1 - omega**2 + 0.1j * omega), 9)    # F = 0.75 there
    (True, 0.501676934, 0.75)
    """
    x0 = np.asarray(x0, float)
    ext = _Extended(build, condition, x0, float(omega0), float(p), 1e-6, 1e-3)
    return solve_at_parameter(ext, x0, omega0, p, tol, max_iter)
