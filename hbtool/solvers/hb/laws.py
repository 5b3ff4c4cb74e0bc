"""Regularised forms of the element laws used by the start homotopy of a periodic solve.

:class:`RateScaled` widens the friction switches (a rate scale alpha < 1), and
:func:`smoothed_backlash` replaces an exact backlash by its tanh form; :func:`stage_elements`
combines both for one homotopy stage. The last stage of every solve uses the laws as given.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hbtool.eom.elements import Backlash, NonlinearElement, scalar_law
from hbtool.eom.system import MechanicalSystem
from hbtool.exceptions import ModelError


@dataclass(frozen=True, eq=False)
class RateScaled:
    """An element evaluated at a scaled rate: f(z, alpha z') (a friction-regularisation homotopy).

    For laws in which the rate enters only through switches tanh(s z') (the clutch
    hysteresis, tanh friction) this is the same law with switch sharpness alpha s, while the
    displacement dependence (stage transitions, stiffness) is untouched. alpha = 1 is the law
    itself.

    Parameters
    ----------
    element : NonlinearElement
    alpha : float
        Rate scale, > 0.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import TanhFriction
    >>> from hbtool.solvers.hb.laws import RateScaled
    >>> friction = TanhFriction(direction=[1.0], force=2.0, eps=0.01)
    >>> wide = RateScaled(friction, alpha=0.1)        # the switch is 10 times wider
    >>> wide.name, wide.uses_velocity, wide.degree
    ('tanh_friction', True, None)
    >>> f, _, dfdzdot = wide.law(np.zeros(1), np.array([0.01]))
    >>> round(float(f[0]), 6), round(float(2.0 * np.tanh(0.1)), 6), round(float(dfdzdot[0]), 4)
    (0.199336, 0.199336, 19.8013)
    """

    element: NonlinearElement
    alpha: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.alpha) and self.alpha > 0):
            raise ModelError(f"rate scale alpha must be > 0, got {self.alpha!r}")

    @property
    def name(self) -> str:
        """Name of the wrapped element."""
        return self.element.name

    @property
    def direction(self) -> NDArray[np.float64]:
        """Direction w of the wrapped element, shape (n,)."""
        return self.element.direction

    @property
    def degree(self) -> int | None:
        """Polynomial degree of the wrapped law (None: nonsmooth)."""
        return self.element.degree

    @property
    def uses_velocity(self) -> bool:
        """Whether the wrapped law depends on z'."""
        return self.element.uses_velocity

    def law(self, z: ArrayLike, zdot: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
        """f(z, alpha z'), df/dz and alpha df/dz' at the samples."""
        f, gz, gv = self.element.law(z, self.alpha * np.asarray(zdot, dtype=float))
        return f, gz, self.alpha * gv

    def scalar_law(self) -> _ScalarRateScaled:
        """The law on one (z, z') pair of floats (:func:`hbtool.eom.elements.scalar_law`), for the
        time domain on the sweep's laws (its start guards and warm-ups)."""
        return _ScalarRateScaled(scalar_law(self.element), self.alpha)


class _ScalarRateScaled:
    """f(z, alpha z') of a float law, as :meth:`RateScaled.law`."""

    def __init__(self, law, alpha: float) -> None:
        self.law, self.alpha = law, float(alpha)

    def __call__(self, z: float, zdot: float) -> tuple[float, float, float]:
        f, gz, gv = self.law(z, self.alpha * zdot)
        return f, gz, self.alpha * gv


def rate_scaled(elements: Sequence[NonlinearElement], alpha: float) -> tuple[NonlinearElement, ...]:
    """Every rate-dependent element wrapped in :class:`RateScaled` (others unchanged).

    Examples
    --------
    >>> from hbtool.eom.elements import CubicSpring, TanhFriction
    >>> from hbtool.solvers.hb.laws import rate_scaled
    >>> elements = (TanhFriction([1.0], force=2.0, eps=0.01), CubicSpring([1.0], 0.5))
    >>> [type(e).__name__ for e in rate_scaled(elements, 0.1)]
    ['RateScaled', 'CubicSpring']
    >>> rate_scaled(elements, 1.0) == elements
    True
    """
    if alpha == 1.0:
        return tuple(elements)
    return tuple(RateScaled(e, alpha) if e.uses_velocity else e for e in elements)


def smoothed_backlash(elements: Sequence[NonlinearElement], width: float) -> tuple[NonlinearElement, ...]:
    """Elements with every exact backlash replaced by the tanh law of sharpness 1/width.

    ``width`` is in the unit of the element coordinate (m for a mesh); the tanh law then
    differs from the exact one by at most about 0.28 k width.

    Examples
    --------
    >>> from hbtool.eom.elements import Backlash, CubicSpring
    >>> from hbtool.solvers.hb.laws import smoothed_backlash
    >>> mesh, spring = Backlash([1.0], stiffness=10.0, gap=1.0), CubicSpring([1.0], 0.5)
    >>> smooth = smoothed_backlash((mesh, spring), width=0.01)
    >>> smooth[0].law_type, smooth[0].sharpness, smooth[0].gap, smooth[1] is spring
    ('tanh', 100.0, 1.0, True)
    """
    out = []
    for e in elements:
        if isinstance(e, Backlash) and e.law_type == "exact":
            e = Backlash(e.direction, e.stiffness, e.gap, "tanh", 1.0 / width, name=e.name)
        out.append(e)
    return tuple(out)


def rate_dependent(system: MechanicalSystem) -> bool:
    """True when a nonsmooth element law depends on the rate (a friction switch)."""
    return any(e.uses_velocity and e.degree is None for e in system.elements)


def has_exact_backlash(elements: Sequence[NonlinearElement]) -> bool:
    """True when an element is an exact (piecewise-linear) backlash."""
    return any(isinstance(e, Backlash) and e.law_type == "exact" for e in elements)


def stage_elements(system: MechanicalSystem, alpha: float, width_rel: float) -> tuple[NonlinearElement, ...]:
    """The system's elements at one homotopy stage: friction switches at rate scale ``alpha``
    and every exact backlash smoothed over ``width_rel`` of its half-gap (0: exact).

    Examples
    --------
    >>> from hbtool.eom.elements import Backlash, TanhFriction
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.laws import stage_elements
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[4.0]],
    ...                        elements=(TanhFriction([1.0], 2.0, 0.01), Backlash([1.0], 10.0, 0.5)),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> friction, mesh = stage_elements(osc, 0.1, 0.02)
    >>> type(friction).__name__, friction.alpha, mesh.law_type, round(1.0 / mesh.sharpness, 4)
    ('RateScaled', 0.1, 'tanh', 0.01)
    """
    els = rate_scaled(system.elements, alpha)
    if width_rel > 0:
        out = []
        for e in els:
            base = e.element if isinstance(e, RateScaled) else e
            if isinstance(base, Backlash) and base.law_type == "exact":
                w = width_rel * (base.gap if base.gap > 0 else 1.0)
                e = Backlash(base.direction, base.stiffness, base.gap, "tanh", 1.0 / w, name=base.name)
            out.append(e)
        els = tuple(out)
    return els
