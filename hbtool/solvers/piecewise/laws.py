"""Element laws as piecewise-linear functions of (z, zdot): the cells of the exact solver.

A :class:`PiecewiseLinearLaw` is affine, f = k z + c zdot + f0, on each cell of a grid cut by
breakpoints in z and in zdot. Between two crossings of cell borders a system whose elements all
have such laws is linear with harmonic forcing, which :mod:`hbtool.solvers.piecewise.flow`
propagates in closed form.

:func:`piecewise_linear_law` converts the generic elements whose law is piecewise linear: the
exact :class:`~hbtool.eom.elements.Backlash` and :class:`~hbtool.eom.elements.UnilateralSpring`;
other laws (cubic springs, tanh or softplus contacts) raise :class:`~hbtool.exceptions.ModelError`.
A model with laws of its own converts them (:mod:`hbtool.driveline.piecewise`: the clutch damper).
:class:`PiecewiseLinearElement` makes a law a generic element again, so that harmonic balance
and the time-domain integrator can run on exactly the laws the exact solver propagates.
"""

from __future__ import annotations

from bisect import bisect_left
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from hbtool.eom.elements import Backlash, UnilateralSpring
from hbtool.exceptions import ModelError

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
        return bisect_left(self.z_breaks, z), bisect_left(self.rate_breaks, zdot)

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


def as_piecewise_linear(system, laws=None):
    """``system`` with every element replaced by a :class:`PiecewiseLinearElement` of its law
    (``laws``, one per element, or :func:`piecewise_linear_law` of each; same names): the exact
    solver's laws for the other solvers."""
    laws = tuple(laws) if laws is not None else tuple(piecewise_linear_law(e) for e in system.elements)
    if len(laws) != len(system.elements):
        raise ModelError(f"{len(laws)} laws for {len(system.elements)} elements")
    els = tuple(PiecewiseLinearElement(e.direction, law, name=e.name) for e, law in zip(system.elements, laws))
    return replace(system, elements=els)


def _contact(stiffness: float, gap: float, two_sided: bool) -> PiecewiseLinearLaw:
    k, g = float(stiffness), float(gap)
    if two_sided:
        coef = [[(k, 0.0, k * g)], [(0.0, 0.0, 0.0)], [(k, 0.0, -k * g)]]
        return PiecewiseLinearLaw((-g, g), (), np.array(coef))
    return PiecewiseLinearLaw((g,), (), np.array([[(0.0, 0.0, 0.0)], [(k, 0.0, -k * g)]]))


def piecewise_linear_law(element) -> PiecewiseLinearLaw:
    """The piecewise-linear law of a generic element: the exact contacts, or a
    :class:`PiecewiseLinearElement`'s own; ModelError for any other law (a model with laws of its
    own converts them, as :mod:`hbtool.driveline.piecewise` does for the clutch damper).

    Examples
    --------
    >>> from hbtool.eom.elements import CubicSpring, UnilateralSpring
    >>> from hbtool.solvers.piecewise.laws import piecewise_linear_law
    >>> piecewise_linear_law(UnilateralSpring(direction=[1.0], stiffness=3.0, gap=0.2)).z_breaks
    (0.2,)
    >>> piecewise_linear_law(CubicSpring([1.0], 2.0))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    hbtool.exceptions.ModelError: 'cubic_spring' has no piecewise-linear law ...
    """
    if isinstance(element, PiecewiseLinearElement):
        return element.pwl
    if isinstance(element, Backlash | UnilateralSpring):
        if element.law_type != "exact":
            raise ModelError(f"{element.name}: the exact solver needs the exact contact law, not {element.law_type!r}")
        return _contact(element.stiffness, element.gap, isinstance(element, Backlash))
    raise ModelError(f"{getattr(element, 'name', element)!r} has no piecewise-linear law (the exact solver supports "
                     "exact contacts and piecewise-linear elements)")  # fmt: skip
