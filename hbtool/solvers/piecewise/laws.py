"""Element laws as piecewise-linear functions of (z, zdot): the cells of the exact solver.

A :class:`PiecewiseLinearLaw` is affine, f = k z + c zdot + f0, on each cell of a grid cut by
breakpoints in z and in zdot. Between two crossings of cell borders a system whose elements all
have such laws is linear with harmonic forcing, which :mod:`hbtool.solvers.piecewise.flow`
propagates in closed form.

:func:`piecewise_linear_law` converts the generic elements whose law is, or has a natural
piecewise-linear regularisation:

- exact :class:`~hbtool.eom.elements.Backlash` and :class:`~hbtool.eom.elements.UnilateralSpring`:
  exactly their law;
- the clutch damper (:class:`~hbtool.eom.elements.ClutchElement`, also rate-scaled by
  :class:`~hbtool.solvers.hb.laws.RateScaled`): its displacement dependence (stages, pre-load,
  hysteresis levels, each switch smoothed by tanh(s_C u)) interpolated linearly on knots around
  every switch (``SWITCH_OFFSETS``), and the friction's tanh(s zdot) replaced by the ramp
  clip(s zdot, -1, 1) of the same slope at zero rate, with the friction amplitude of each
  displacement cell taken at its middle (so it steps, by a fraction of a hysteresis increment,
  between knots). The ramp and the tanh regularise the sign of the rate over the same width and
  differ inside |zdot| < 1/s (measured against the time domain in
  ``validation/results/exact_checks.md``).

Other laws (cubic springs, tanh or softplus contacts) raise :class:`~hbtool.exceptions.ModelError`.
:class:`PiecewiseLinearElement` makes a law a generic element again, so that harmonic balance
and the time-domain integrator can run on exactly the laws the exact solver propagates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from hbtool.eom.elements import Backlash, ClutchElement, UnilateralSpring
from hbtool.exceptions import ModelError
from hbtool.model.clutch import ClutchDamper, elastic_torque, hysteresis_torque, preload_torque
from hbtool.solvers.hb.laws import RateScaled

#: A cell border row (a_z, a_zdot, a_0): the cell holds while a_z z + a_zdot zdot + a_0 >= 0.
Border = tuple[float, float, float]


@dataclass(frozen=True, eq=False)
class PiecewiseLinearLaw:
    """f(z, zdot) = k z + c zdot + f0 on the cells of a breakpoint grid.

    Attributes
    ----------
    z_breaks : tuple of float
        Increasing breakpoints in z [element unit].
    rate_breaks : tuple of float
        Increasing breakpoints in zdot [element unit/s].
    coefficients : ndarray, shape (len(z_breaks) + 1, len(rate_breaks) + 1, 3)
        (k, c, f0) of each cell (i, j): i counts the z breakpoints below z, j the rate ones.

    Examples
    --------
    >>> from hbtool.eom.elements import Backlash
    >>> from hbtool.solvers.piecewise.laws import piecewise_linear_law
    >>> law = piecewise_linear_law(Backlash(direction=[1.0], stiffness=10.0, gap=0.5))
    >>> law.z_breaks, law.cell(1.0, 0.0), law.affine((2, 0))
    ((-0.5, 0.5), (2, 0), (10.0, 0.0, -5.0))
    """

    z_breaks: tuple[float, ...]
    rate_breaks: tuple[float, ...]
    coefficients: NDArray[np.float64]

    def __post_init__(self) -> None:
        zb, rb = np.asarray(self.z_breaks, float).ravel(), np.asarray(self.rate_breaks, float).ravel()
        object.__setattr__(self, "z_breaks", tuple(float(b) for b in zb))
        object.__setattr__(self, "rate_breaks", tuple(float(b) for b in rb))
        coef = np.asarray(self.coefficients, float)
        object.__setattr__(self, "coefficients", coef)
        if not np.all(np.isfinite(coef)):
            raise ModelError("piecewise-linear law: the coefficients must be finite")
        if (
            np.any(np.diff(zb) <= 0)
            or np.any(np.diff(rb) <= 0)
            or not (np.all(np.isfinite(zb)) and np.all(np.isfinite(rb)))
        ):
            raise ModelError("piecewise-linear law: breakpoints must be finite and strictly increasing")
        if np.shape(self.coefficients) != (zb.size + 1, rb.size + 1, 3):
            raise ModelError("piecewise-linear law: one (k, c, f0) per cell")

    def cell(self, z: float, zdot: float) -> tuple[int, int]:
        """The cell (i, j) holding (z, zdot)."""
        return int(np.searchsorted(self.z_breaks, z)), int(np.searchsorted(self.rate_breaks, zdot))

    def affine(self, cell: tuple[int, int]) -> tuple[float, float, float]:
        """(k, c, f0) of a cell."""
        k, c, f0 = self.coefficients[cell]
        return float(k), float(c), float(f0)

    def borders(self, cell: tuple[int, int]) -> list[Border]:
        """The rows whose sign change means leaving the cell."""
        i, j = cell
        zb, rb = self.z_breaks, self.rate_breaks
        rows: list[Border] = []
        if i > 0:
            rows.append((1.0, 0.0, -zb[i - 1]))
        if i < len(zb):
            rows.append((-1.0, 0.0, zb[i]))
        if j > 0:
            rows.append((0.0, 1.0, -rb[j - 1]))
        if j < len(rb):
            rows.append((0.0, -1.0, rb[j]))
        return rows

    def force(self, z, zdot) -> NDArray[np.float64]:
        """f at samples (vectorised; for checks against the element's own law)."""
        return self.law(z, zdot)[0]

    def law(self, z, zdot) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """f, df/dz, df/dzdot at samples (the cell's slopes; vectorised)."""
        z, zdot = np.broadcast_arrays(np.asarray(z, float), np.asarray(zdot, float))
        i = np.searchsorted(self.z_breaks, z)
        j = np.searchsorted(self.rate_breaks, zdot)
        k, c, f0 = np.moveaxis(self.coefficients[i, j], -1, 0)
        return k * z + c * zdot + f0, k, c


@dataclass(frozen=True, eq=False)
class PiecewiseLinearElement:
    """A generic nonlinear element with a :class:`PiecewiseLinearLaw` (f on z = w^T q).

    Examples
    --------
    >>> from hbtool.eom.elements import Backlash
    >>> from hbtool.solvers.piecewise.laws import PiecewiseLinearElement, piecewise_linear_law
    >>> mesh = Backlash(direction=[1.0], stiffness=10.0, gap=0.5, name="mesh")
    >>> element = PiecewiseLinearElement(mesh.direction, piecewise_linear_law(mesh), name="mesh")
    >>> [float(x) for x in element.law(1.0, 0.0)], element.uses_velocity
    ([5.0, 10.0, 0.0], False)
    """

    direction: NDArray[np.float64]
    pwl: PiecewiseLinearLaw
    name: str = "piecewise_linear"
    degree: int | None = field(default=None, init=False)
    uses_velocity: bool = field(init=False)

    def __post_init__(self) -> None:
        d = np.asarray(self.direction, float)
        if d.ndim != 1 or not np.any(d) or not np.all(np.isfinite(d)):
            raise ModelError(f"{self.name}.direction must be a non-zero finite vector")
        object.__setattr__(self, "direction", d)
        object.__setattr__(
            self, "uses_velocity", bool(self.pwl.rate_breaks) or bool(np.any(self.pwl.coefficients[..., 1]))
        )

    def law(self, z, zdot):
        """f, df/dz, df/dzdot."""
        return self.pwl.law(z, zdot)


def as_piecewise_linear(system):
    """``system`` with every element replaced by its :class:`PiecewiseLinearElement` (same
    names): the exact solver's laws for the other solvers."""
    els = tuple(PiecewiseLinearElement(e.direction, piecewise_linear_law(e), name=e.name) for e in system.elements)
    return replace(system, elements=els)


def _contact(stiffness: float, gap: float, two_sided: bool) -> PiecewiseLinearLaw:
    k, g = float(stiffness), float(gap)
    if two_sided:
        coef = [[(k, 0.0, k * g)], [(0.0, 0.0, 0.0)], [(k, 0.0, -k * g)]]
        return PiecewiseLinearLaw((-g, g), (), np.array(coef))
    return PiecewiseLinearLaw((g,), (), np.array([[(0.0, 0.0, 0.0)], [(k, 0.0, -k * g)]]))


#: Knots around every displacement switch of the clutch law, in units of 1/s_C: the law's own
#: tanh smoothing is interpolated linearly between them (its sharp limit lies beyond
#: 3.5/s_C, where tanh is within 2e-3 of +-1). Measured in validation/results/exact_checks.md:
#: where an orbit dwells in a switch's smoothing, these 13 knots put the P-P deflections within
#: 2 % of 33 equally spaced ones, and the sharp switches (no knots) 13-20 % off.
SWITCH_OFFSETS = (-3.5, -2.5, -1.75, -1.25, -0.8, -0.4, 0.0, 0.4, 0.8, 1.25, 1.75, 2.5, 3.5)


def _clutch(c: ClutchDamper, rate_scale: float, offsets=SWITCH_OFFSETS) -> PiecewiseLinearLaw:
    if not math.isfinite(c.sharpness):
        raise ModelError("the exact solver needs a finite friction sharpness (the ramp's slope)")
    slope = rate_scale * c.sharpness
    phi_p, phi_n, dk_p, dk_n = c._switches()
    switches = {float(p) for p, k in zip(phi_p, dk_p) if k} | {float(-p) for p, k in zip(phi_n, dk_n) if k}
    if c.preload_positive or c.preload_negative:
        switches.add(0.0)
    dh = np.diff(np.asarray(c.hysteresis, float))
    switches |= {float(p) for p, d in zip(c.positive_angles[:-1], dh) if d}
    switches |= {float(p) for p, d in zip(c.negative_angles[:-1], dh) if d}
    # the displacement switches keep the law's own tanh smoothing: knots around each, the law
    # interpolated linearly between them (its sharp limit beyond the outermost knots)
    if not len(offsets):
        return _sharp_clutch(c, slope, switches)
    offsets = np.asarray(offsets, float) / c.sharpness
    zb = np.unique(np.concatenate([sw + offsets for sw in sorted(switches)])) if switches else np.zeros(0)
    if zb.size:  # knots of two nearby switches that coincide to rounding: one knot
        zb = zb[np.concatenate([[True], np.diff(zb) > 1e-9 / c.sharpness])]
    edges = np.concatenate([[zb[0] - 1.0], zb, [zb[-1] + 1.0]]) if zb.size else np.array([-1.0, 1.0])
    d_edges = edges  # in d = d1 - preload angle
    t_el = elastic_torque(c, d_edges)[0] + preload_torque(c, d_edges)[0]
    h_up = hysteresis_torque(c, d_edges, np.full_like(d_edges, np.inf))[0]
    h_down = hysteresis_torque(c, d_edges, np.full_like(d_edges, -np.inf))[0]
    mid_e = 0.5 * (h_up + h_down)  # T_H = mid(d) + half(d) sign(rate) outside the friction band
    coef = np.empty((zb.size + 1, 3, 3))
    for i in range(zb.size + 1):
        lo, hi = d_edges[i], d_edges[i + 1]
        k = (t_el[i + 1] + mid_e[i + 1] - t_el[i] - mid_e[i]) / (hi - lo)
        base = t_el[i] + mid_e[i] - k * lo - k * c.preload_angle
        dm = np.array([0.5 * (lo + hi)])
        half = 0.5 * float(
            hysteresis_torque(c, dm, np.array([np.inf]))[0][0] - hysteresis_torque(c, dm, np.array([-np.inf]))[0][0]
        )
        coef[i, 0] = (k, 0.0, base - half)
        coef[i, 1] = (k, half * slope, base)
        coef[i, 2] = (k, 0.0, base + half)
    return PiecewiseLinearLaw(tuple(float(b) for b in zb + c.preload_angle), (-1.0 / slope, 1.0 / slope), coef)


def _sharp_clutch(c: ClutchDamper, slope: float, switches: set[float]) -> PiecewiseLinearLaw:
    """The clutch law with sharp displacement switches (``switch_offsets=()``): affine on each
    stage, the pre-load and hysteresis levels stepping at the switches."""
    sharp = replace(c, sharpness=math.inf)
    zb = np.array(sorted(switches))
    edges = np.concatenate([[zb[0] - 1.0], zb, [zb[-1] + 1.0]]) if zb.size else np.array([-1.0, 1.0])
    coef = np.empty((zb.size + 1, 3, 3))
    for i in range(zb.size + 1):
        dm = np.array([0.5 * (edges[i] + edges[i + 1])])
        ts, ks = elastic_torque(sharp, dm)
        tp, _ = preload_torque(sharp, dm)
        hp = hysteresis_torque(sharp, dm, np.array([1.0]))[0][0]
        hm = hysteresis_torque(sharp, dm, np.array([-1.0]))[0][0]
        mid, half = 0.5 * (hp + hm), 0.5 * (hp - hm)  # T_H = mid + half * sign(rate)
        k = float(ks[0])
        base = float(ts[0] + tp[0]) - k * (dm[0] + c.preload_angle) + mid
        coef[i, 0] = (k, 0.0, base - half)
        coef[i, 1] = (k, half * slope, base)
        coef[i, 2] = (k, 0.0, base + half)
    return PiecewiseLinearLaw(tuple(float(b) for b in zb + c.preload_angle), (-1.0 / slope, 1.0 / slope), coef)


def piecewise_linear_law(element, switch_offsets=SWITCH_OFFSETS) -> PiecewiseLinearLaw:
    """The piecewise-linear law of a generic element (module docstring), or ModelError.

    Parameters
    ----------
    element : NonlinearElement
    switch_offsets : sequence of float
        Knots around each displacement switch of a clutch law, in 1/s_C (``()``: sharp switches).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import ClutchElement
    >>> from hbtool.model.clutch import ClutchDamper
    >>> from hbtool.solvers.piecewise.laws import piecewise_linear_law
    >>> damper = ClutchDamper("X", stiffness=(10.0, 100.0), hysteresis=(1.0, 4.0),
    ...                       positive_angles=(0.1, 0.3), negative_angles=(-0.1, -0.3), sharpness=1e3)
    >>> law = piecewise_linear_law(ClutchElement(direction=[1.0], clutch=damper))
    >>> law = piecewise_linear_law(ClutchElement(direction=[1.0], clutch=damper), switch_offsets=())
    >>> [float(b) for b in law.z_breaks], float(law.force(0.2, 1.0))   # sharp switches; stage 2, sliding: 11 + 3.5 N m
    ([-0.1, 0.1], 14.5)
    >>> law = piecewise_linear_law(ClutchElement(direction=[1.0], clutch=damper))
    >>> len(law.z_breaks), round(float(law.force(0.2, 1.0)), 2)          # 13 knots around each switch
    (26, 14.5)
    """
    if isinstance(element, PiecewiseLinearElement):
        return element.pwl
    if isinstance(element, RateScaled) and isinstance(element.element, ClutchElement):
        return _clutch(element.element.clutch, float(element.alpha), switch_offsets)
    if isinstance(element, ClutchElement):
        return _clutch(element.clutch, 1.0, switch_offsets)
    if isinstance(element, Backlash | UnilateralSpring):
        if element.law_type != "exact":
            raise ModelError(f"{element.name}: the exact solver needs the exact contact law, not {element.law_type!r}")
        return _contact(element.stiffness, element.gap, isinstance(element, Backlash))
    raise ModelError(f"{getattr(element, 'name', element)!r} has no piecewise-linear law (the exact solver supports "
                     "exact contacts and the clutch damper)")  # fmt: skip
