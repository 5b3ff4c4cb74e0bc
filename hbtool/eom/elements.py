"""Nonlinear elements of a generic mechanical system.

An element acts on the scalar z = w^T q (and zdot = w^T qdot) of the coordinates q and
applies the force w f(z, zdot). Every law returns the value and both exact partials,
vectorised over samples, so that harmonic balance and implicit time integration share
them. ``degree`` is the polynomial degree of a smooth polynomial law (used by the AFT
sampling rule) and ``None`` for nonsmooth or non-polynomial laws.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from hbtool.exceptions import ModelError
from hbtool.model import validate as v
from hbtool.model.backlash import mesh_force
from hbtool.model.clutch import ClutchDamper, ScalarClutchLaw, clutch_torque
from hbtool.model.smooth import smooth_sign

Law = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]


@runtime_checkable
class NonlinearElement(Protocol):
    """What a solver needs of a nonlinear element.

    Examples
    --------
    >>> from hbtool.eom.elements import CubicSpring, NonlinearElement
    >>> isinstance(CubicSpring([1.0], 2.0), NonlinearElement)
    True
    """

    name: str
    direction: NDArray[np.float64]
    degree: int | None
    uses_velocity: bool

    def law(self, z: NDArray, zdot: NDArray) -> Law:
        """Force f and partials df/dz, df/dzdot at the samples (z, zdot)."""
        ...


def _direction(name: str, w) -> NDArray[np.float64]:
    a = np.asarray(w, dtype=float)
    if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)) or not np.any(a):
        raise ModelError(f"{name}.direction must be a non-zero finite vector, got {w!r}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class CubicSpring:
    """f = coefficient * z^3.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import CubicSpring
    >>> spring = CubicSpring(direction=[1.0], coefficient=2.0)
    >>> spring.degree
    3
    >>> f, dfdz, dfdzdot = spring.law(np.array([1.0, -2.0]), np.zeros(2))
    >>> f.tolist(), dfdz.tolist()
    ([2.0, -16.0], [6.0, 24.0])
    """

    direction: NDArray[np.float64]
    coefficient: float
    name: str = "cubic_spring"
    degree: int | None = field(default=3, init=False)
    uses_velocity: bool = field(default=False, init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "direction", _direction(self.name, self.direction))
        object.__setattr__(self, "coefficient", v.finite(f"{self.name}.coefficient", self.coefficient))

    def law(self, z, zdot) -> Law:
        z = np.asarray(z, float)
        return self.coefficient * z**3, 3.0 * self.coefficient * z**2, np.zeros_like(z)


@dataclass(frozen=True, eq=False)
class UnilateralSpring:
    """f = stiffness * (z - gap) for z >= gap, else 0.

    ``law_type="tanh"`` is the one-sided counterpart of the paper's eq. 24,
    f = k (z - gap) (1 + tanh(s (z - gap))) / 2; ``"softplus"`` is
    f = k w log(1 + exp((z - gap)/w)), w = 1/s (monotone and convex); ``sharpness`` s [1/z].

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import UnilateralSpring
    >>> stop = UnilateralSpring(direction=[1.0], stiffness=100.0, gap=0.5)
    >>> f, dfdz, _ = stop.law(np.array([0.0, 1.0]), np.zeros(2))
    >>> f.tolist(), dfdz.tolist()
    ([0.0, 50.0], [0.0, 100.0])
    """

    direction: NDArray[np.float64]
    stiffness: float
    gap: float
    law_type: str = "exact"
    sharpness: float = np.inf
    name: str = "unilateral_spring"
    degree: int | None = field(default=None, init=False)
    uses_velocity: bool = field(default=False, init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "direction", _direction(self.name, self.direction))
        object.__setattr__(self, "stiffness", v.positive(f"{self.name}.stiffness", self.stiffness))
        object.__setattr__(self, "gap", v.finite(f"{self.name}.gap", self.gap))
        v.choice(f"{self.name}.law", self.law_type, ("exact", "tanh", "softplus"))
        object.__setattr__(self, "sharpness", v.sharpness(f"{self.name}.sharpness", self.sharpness))

    def law(self, z, zdot) -> Law:
        u = np.asarray(z, float) - self.gap
        if self.law_type == "exact":
            on = u >= 0
            return np.where(on, self.stiffness * u, 0.0), np.where(on, self.stiffness, 0.0), np.zeros_like(u)
        if self.law_type == "softplus":
            w = 1.0 / self.sharpness
            return (
                self.stiffness * w * np.logaddexp(0.0, u / w),
                self.stiffness * 0.5 * (1.0 + np.tanh(0.5 * u / w)),
                np.zeros_like(u),
            )
        th, dth = smooth_sign(u, self.sharpness)
        k = self.stiffness
        return 0.5 * k * u * (1.0 + th), 0.5 * k * (1.0 + th + u * dth), np.zeros_like(u)


@dataclass(frozen=True, eq=False)
class Backlash:
    """Two-sided clearance: f = k (z - gap) for z > gap, k (z + gap) for z < -gap, 0 inside.

    ``law="tanh"`` uses the smoothed form of the paper's eq. 24 with ``sharpness`` [1/z];
    ``gap`` is the half-clearance (b/2 of a gear mesh).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import Backlash
    >>> mesh = Backlash(direction=[1.0, -1.0], stiffness=10.0, gap=1.0)
    >>> f, dfdz, _ = mesh.law(np.array([-3.0, 0.5, 3.0]), np.zeros(3))
    >>> f.tolist(), dfdz.tolist()
    ([-20.0, 0.0, 20.0], [10.0, 0.0, 10.0])
    """

    direction: NDArray[np.float64]
    stiffness: float
    gap: float
    law_type: str = "exact"
    sharpness: float = np.inf
    name: str = "backlash"
    degree: int | None = field(default=None, init=False)
    uses_velocity: bool = field(default=False, init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "direction", _direction(self.name, self.direction))
        object.__setattr__(self, "stiffness", v.positive(f"{self.name}.stiffness", self.stiffness))
        object.__setattr__(self, "gap", v.nonnegative(f"{self.name}.gap", self.gap))
        v.choice(f"{self.name}.law", self.law_type, ("exact", "tanh", "softplus"))
        object.__setattr__(self, "sharpness", v.sharpness(f"{self.name}.sharpness", self.sharpness))

    def law(self, z, zdot) -> Law:
        f, k = mesh_force(z, self.stiffness, 2.0 * self.gap, self.law_type, self.sharpness)
        return f, k, np.zeros_like(f)

    def scalar_law(self) -> ScalarLaw | None:
        """The exact law on floats (see :func:`scalar_law`); None for the smoothed laws."""
        return _ScalarBacklash(self.stiffness, self.gap) if self.law_type == "exact" else None


@dataclass(frozen=True, eq=False)
class TanhFriction:
    """Regularised dry friction f = force * tanh(zdot / eps).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import TanhFriction
    >>> friction = TanhFriction(direction=[1.0], force=2.0, eps=0.01)
    >>> f, _, dfdzdot = friction.law(np.zeros(3), np.array([-1.0, 0.0, 1.0]))
    >>> np.round(f, 6).tolist(), float(dfdzdot[1])
    ([-2.0, 0.0, 2.0], 200.0)
    """

    direction: NDArray[np.float64]
    force: float
    eps: float
    name: str = "tanh_friction"
    degree: int | None = field(default=None, init=False)
    uses_velocity: bool = field(default=True, init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "direction", _direction(self.name, self.direction))
        object.__setattr__(self, "force", v.nonnegative(f"{self.name}.force", self.force))
        object.__setattr__(self, "eps", v.positive(f"{self.name}.eps", self.eps))

    def law(self, z, zdot) -> Law:
        zdot = np.asarray(zdot, float)
        t = np.tanh(zdot / self.eps)
        e = np.exp(-2.0 * np.abs(zdot / self.eps))
        return self.force * t, np.zeros_like(t), self.force / self.eps * 4.0 * e / (1.0 + e) ** 2


@dataclass(frozen=True, eq=False)
class ClutchElement:
    """The multi-staged clutch damper law T_C(z, zdot) of :mod:`hbtool.model.clutch`.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import ClutchElement
    >>> from hbtool.model.clutch import ClutchDamper
    >>> damper = ClutchDamper("X", stiffness=(10.0, 100.0), hysteresis=(1.0, 4.0),
    ...                       positive_angles=(0.1, 0.3), negative_angles=(-0.1, -0.3), sharpness=np.inf)
    >>> element = ClutchElement(direction=[1.0, 0.0], clutch=damper)
    >>> element.name, [float(x) for x in element.law(0.2, 1.0)]
    ('clutch', [14.5, 100.0, 0.0])
    """

    direction: NDArray[np.float64]
    clutch: ClutchDamper
    name: str = "clutch"
    degree: int | None = field(default=None, init=False)
    uses_velocity: bool = field(default=True, init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "direction", _direction(self.name, self.direction))

    def law(self, z, zdot) -> Law:
        return clutch_torque(self.clutch, z, zdot)

    def scalar_law(self) -> ScalarLaw:
        """The law on floats (see :func:`scalar_law`)."""
        return ScalarClutchLaw(self.clutch)


#: f, df/dz, df/dzdot of one (z, zdot) pair of floats
ScalarLaw = Callable[[float, float], tuple[float, float, float]]


class _ScalarBacklash:
    """The exact backlash law on floats (the same operations as :func:`mesh_force`)."""

    def __init__(self, stiffness: float, gap: float) -> None:
        self.k, self.h = float(stiffness), float(gap)

    def __call__(self, z: float, zdot: float) -> tuple[float, float, float]:
        if abs(z) > self.h:
            return self.k * (z - math.copysign(self.h, z)), self.k, 0.0
        return 0.0, 0.0, 0.0


def scalar_law(element) -> ScalarLaw:
    """``element``'s law on one (z, zdot) pair of floats, for one-state-at-a-time callers (an
    ODE right-hand side): its own ``scalar_law()`` where it has one (the clutch, the exact
    backlash; the array laws spend most of a scalar call creating arrays), else its array
    law, whose 0-d results the caller reads as floats.

    Examples
    --------
    >>> from hbtool.eom.elements import Backlash, CubicSpring, scalar_law
    >>> scalar_law(Backlash([1.0], stiffness=10.0, gap=1.0))(3.0, 0.0)
    (20.0, 10.0, 0.0)
    >>> [float(x) for x in scalar_law(CubicSpring([1.0], 2.0))(1.0, 0.0)]
    [2.0, 6.0, 0.0]
    """
    own = getattr(element, "scalar_law", None)
    law = own() if own is not None else None
    return law if law is not None else element.law


def smoothed_contacts(elements, width: float, law: str = "softplus") -> tuple:
    """Elements with every exact contact law (backlash, unilateral spring) replaced by a
    smooth form of width ``width``; other elements unchanged.

    ``width`` is in the unit of each element's coordinate. ``law="softplus"`` (default) is
    monotone and convex on each flank and exceeds the exact force by at most k width log 2
    (at the contact point); ``law="tanh"`` is the paper's eq. 24 form. Either way the contact
    instants move continuously with the orbit, which the AFT-sampled exact law does not: its
    residual is only piecewise smooth, with a kink whenever a contact instant crosses a
    sample, and near folds a continuation then breaks into a staircase of spurious folds.

    Examples
    --------
    >>> from hbtool.eom.elements import Backlash, CubicSpring, smoothed_contacts
    >>> mesh, spring = Backlash([1.0], stiffness=10.0, gap=1.0), CubicSpring([1.0], 2.0)
    >>> smooth = smoothed_contacts((mesh, spring), width=1e-3)
    >>> smooth[0].law_type, smooth[0].sharpness, smooth[1] is spring
    ('softplus', 1000.0, True)
    """
    if not (np.isfinite(width) and width > 0):
        raise ModelError(f"contact smoothing width must be > 0, got {width!r}")
    if law not in ("softplus", "tanh"):
        raise ModelError(f"contact smoothing law must be 'softplus' or 'tanh', got {law!r}")
    out = []
    for e in elements:
        if isinstance(e, Backlash) and e.law_type == "exact":
            e = Backlash(e.direction, e.stiffness, e.gap, law, 1.0 / width, name=e.name)
        elif isinstance(e, UnilateralSpring) and e.law_type == "exact":
            e = UnilateralSpring(e.direction, e.stiffness, e.gap, law, 1.0 / width, name=e.name)
        out.append(e)
    return tuple(out)
