"""A generic second-order mechanical system with nonlinear elements.

    M q'' + C q' + K q + sum_e w_e f_e(w_e^T q, w_e^T q') = F(t)

with the periodic excitation F(t) = F_0 + sum_{k=1..H_F} (F_ck cos(k w t) + F_sk sin(k w t)),
w the excitation (fundamental) angular frequency. Every solver of hbtool (time domain,
harmonic balance, continuation, stability) works on this description.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hbtool.eom.elements import NonlinearElement
from hbtool.exceptions import ModelError


def _matrix(name: str, a: ArrayLike, n: int | None = None) -> NDArray[np.float64]:
    try:
        m = np.array(a, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a numeric matrix") from None
    if m.ndim != 2 or m.shape[0] != m.shape[1]:
        raise ModelError(f"{name} must be a square matrix, got shape {m.shape}")
    if n is not None and m.shape[0] != n:
        raise ModelError(f"{name} must be {n} x {n}, got {m.shape[0]} x {m.shape[1]}")
    if not np.all(np.isfinite(m)):
        raise ModelError(f"{name} has non-finite entries")
    m.setflags(write=False)
    return m


@dataclass(frozen=True, eq=False)
class HarmonicExcitation:
    """Periodic forcing F(t) = mean + sum_k cos[k-1] cos(k w t) + sin[k-1] sin(k w t).

    Parameters
    ----------
    mean : array_like, shape (n,)
        Static force F_0.
    cos, sin : array_like, shape (H_F, n)
        Coefficients of harmonics k = 1..H_F of the excitation frequency w.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.system import HarmonicExcitation
    >>> force = HarmonicExcitation(mean=[0.5], cos=[[1.0]], sin=[[0.0]])   # 0.5 + cos(w t)
    >>> force.n_harmonics
    1
    >>> np.round(force([0.0, np.pi / 2], 1.0), 12).tolist()
    [[1.5, 0.5]]
    """

    mean: NDArray[np.float64]
    cos: NDArray[np.float64]
    sin: NDArray[np.float64]

    def __post_init__(self) -> None:
        mean = np.atleast_1d(np.asarray(self.mean, dtype=float))
        n = mean.size
        c = np.asarray(self.cos, dtype=float).reshape(-1, n) if np.size(self.cos) else np.zeros((0, n))
        s = np.asarray(self.sin, dtype=float).reshape(-1, n) if np.size(self.sin) else np.zeros((0, n))
        h = max(c.shape[0], s.shape[0])
        c = np.vstack([c, np.zeros((h - c.shape[0], n))])
        s = np.vstack([s, np.zeros((h - s.shape[0], n))])
        for name, a in (("mean", mean), ("cos", c), ("sin", s)):
            if not np.all(np.isfinite(a)):
                raise ModelError(f"excitation {name} has non-finite entries")
            a.setflags(write=False)
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "cos", c)
        object.__setattr__(self, "sin", s)

    @property
    def n_harmonics(self) -> int:
        """Highest excitation harmonic H_F."""
        return self.cos.shape[0]

    def __call__(self, t: ArrayLike, omega: float) -> NDArray[np.float64]:
        """F(t), shape (n,) for scalar t, else (n, len(t))."""
        t = np.asarray(t, dtype=float)
        k = np.arange(1, self.n_harmonics + 1)
        ph = np.multiply.outer(t, k * omega)
        f = np.cos(ph) @ self.cos + np.sin(ph) @ self.sin + self.mean
        return np.moveaxis(f, -1, 0)


@dataclass(frozen=True, eq=False)
class MechanicalSystem:
    """M q'' + C q' + K q + sum_e w_e f_e(w_e^T q, w_e^T q') = F(t).

    Parameters
    ----------
    mass, damping, stiffness : array_like, shape (n, n)
        Linear part; ``mass`` must be symmetric positive definite.
    elements : tuple of NonlinearElement
        Each with a direction vector of length n.
    excitation : HarmonicExcitation
        Forcing at harmonics of the excitation frequency.
    dof_names, dof_units : tuple of str
        Labels and units of the coordinates q.
    dof_scale : array_like, shape (n,)
        Typical magnitude of each coordinate (solvers scale unknowns by it).
    excitation_schedule : callable, optional
        ``schedule(omega) -> HarmonicExcitation``: forcing that changes with the excitation
        frequency itself (an engine torque map over speed, the drags rebalanced at every speed);
        ``excitation`` is then its value at the reference frequency, and every solver evaluates
        the forcing at its own frequency (:meth:`excitation_at`), HB continuation with its
        derivative in the tangent (:meth:`excitation_rate`).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> duffing = MechanicalSystem(
    ...     mass=[[1.0]], damping=[[0.1]], stiffness=[[4.0]],
    ...     elements=(CubicSpring([1.0], 2.0),),
    ...     excitation=HarmonicExcitation(mean=[0.5], cos=[[1.0]], sin=[[0.0]]))
    >>> duffing.n_dof, duffing.dof_names, duffing.directions.tolist()
    (1, ('q1',), [[1.0]])
    >>> duffing.nonlinear_force(np.array([[1.0, 2.0]]), np.zeros((1, 2))).tolist()
    [[2.0, 16.0]]
    >>> duffing.acceleration(0.0, np.array([1.0]), np.array([0.0]), 1.0).tolist()   # 1.5 - 4 - 2
    [-4.5]
    """

    mass: NDArray[np.float64]
    damping: NDArray[np.float64]
    stiffness: NDArray[np.float64]
    elements: tuple[NonlinearElement, ...]
    excitation: HarmonicExcitation
    dof_names: tuple[str, ...] = ()
    dof_units: tuple[str, ...] = ()
    dof_scale: NDArray[np.float64] | None = None
    excitation_schedule: Callable[[float], HarmonicExcitation] | None = field(default=None, compare=False, repr=False)
    _w: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        m = _matrix("mass", self.mass)
        n = m.shape[0]
        object.__setattr__(self, "mass", m)
        object.__setattr__(self, "damping", _matrix("damping", self.damping, n))
        object.__setattr__(self, "stiffness", _matrix("stiffness", self.stiffness, n))
        # both triangles: a mass matrix that is not symmetric has no energy meaning, and the
        # solvers (Hill's quadratic eigenproblem, modal damping) assume it
        if not np.allclose(m, m.T, rtol=1e-12, atol=1e-14 * max(float(np.max(np.abs(m))), 1e-300)):
            raise ModelError(f"mass matrix must be symmetric, got {m.tolist()!r}")
        try:
            np.linalg.cholesky(m)
        except np.linalg.LinAlgError:
            raise ModelError("mass matrix must be symmetric positive definite") from None
        els = tuple(self.elements)
        for i, e in enumerate(els):
            if not isinstance(e, NonlinearElement):
                raise ModelError(f"elements[{i}] does not provide name/direction/degree/law")
            if e.direction.shape != (n,):
                raise ModelError(f"element {e.name!r} acts on {e.direction.size} coordinates but the system has {n}")
        object.__setattr__(self, "elements", els)
        if self.excitation.mean.size != n:
            raise ModelError(f"excitation has {self.excitation.mean.size} DOFs but the system has {n}")
        names = tuple(self.dof_names) or tuple(f"q{i + 1}" for i in range(n))
        units = tuple(self.dof_units) or ("1",) * n
        if len(names) != n or len(units) != n:
            raise ModelError("dof_names and dof_units need one entry per coordinate")
        object.__setattr__(self, "dof_names", names)
        object.__setattr__(self, "dof_units", units)
        scale = np.ones(n) if self.dof_scale is None else np.asarray(self.dof_scale, dtype=float)
        if scale.shape != (n,) or not np.all(scale > 0) or not np.all(np.isfinite(scale)):
            raise ModelError(f"dof_scale must be {n} positive finite numbers, got {self.dof_scale!r}")
        scale.setflags(write=False)
        object.__setattr__(self, "dof_scale", scale)
        w = np.array([e.direction for e in els]).reshape(len(els), n)
        w.setflags(write=False)
        object.__setattr__(self, "_w", w)

    def excitation_at(self, omega: float) -> HarmonicExcitation:
        """The forcing at excitation frequency ``omega`` [rad/s] (``excitation`` without a schedule).

        Examples
        --------
        >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
        >>> def schedule(omega):                       # amplitude growing with frequency
        ...     return HarmonicExcitation([0.0], [[0.5 * omega]], [[0.0]])
        >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]], elements=(),
        ...                        excitation=schedule(1.0), excitation_schedule=schedule)
        >>> osc.excitation_at(2.0).cos.tolist(), osc.excitation_rate(2.0)[1].round(9).tolist()
        ([[1.0]], [[0.5]])
        """
        if self.excitation_schedule is None:
            return self.excitation
        exc = self.excitation_schedule(float(omega))
        if exc.mean.shape != self.excitation.mean.shape or exc.cos.shape != self.excitation.cos.shape:
            raise ModelError(f"the excitation schedule changed the forcing's shape at omega = {omega!r} rad/s")
        return exc

    def excitation_rate(self, omega: float) -> tuple[NDArray, NDArray, NDArray] | None:
        """d(mean, cos, sin)/d omega of the scheduled forcing: the schedule's own ``rate(omega)``
        where it has one (it knows where its table ends), else a central difference (step 1e-6
        omega); None without a schedule."""
        if self.excitation_schedule is None:
            return None
        rate = getattr(self.excitation_schedule, "rate", None)
        if rate is not None:
            return rate(float(omega))
        h = 1e-6 * max(abs(float(omega)), 1e-12)
        up, dn = self.excitation_at(omega + h), self.excitation_at(omega - h)
        return tuple((getattr(up, k) - getattr(dn, k)) / (2 * h) for k in ("mean", "cos", "sin"))

    @property
    def n_dof(self) -> int:
        """Number of coordinates n."""
        return self.mass.shape[0]

    @property
    def directions(self) -> NDArray[np.float64]:
        """Element directions stacked, shape (n_elements, n)."""
        return self._w

    def element_forces(self, q: ArrayLike, qdot: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
        """Element forces and partials at samples.

        Parameters
        ----------
        q, qdot : array_like, shape (n, ...)
            Coordinates and velocities (extra axes are samples).

        Returns
        -------
        f, dfdz, dfdzdot : ndarray, shape (n_elements, ...)
        """
        q = np.asarray(q, dtype=float)
        qdot = np.asarray(qdot, dtype=float)
        z = np.tensordot(self._w, q, axes=(1, 0))
        zd = np.tensordot(self._w, qdot, axes=(1, 0))
        out = [e.law(z[i], zd[i]) for i, e in enumerate(self.elements)]
        shape = (len(self.elements),) + q.shape[1:]
        if not out:
            zero = np.zeros(shape)
            return zero, zero, zero
        return tuple(np.stack([o[j] for o in out]).reshape(shape) for j in range(3))

    def nonlinear_force(self, q: ArrayLike, qdot: ArrayLike) -> NDArray[np.float64]:
        """sum_e w_e f_e, shape like ``q``."""
        f, _, _ = self.element_forces(q, qdot)
        return np.tensordot(self._w, f, axes=(0, 0)) if len(self.elements) else np.zeros_like(np.asarray(q, float))

    def acceleration(self, t: ArrayLike, q: ArrayLike, qdot: ArrayLike, omega: float) -> NDArray[np.float64]:
        """q'' from the equation of motion, shape like ``q`` (samples along the last axes)."""
        q = np.asarray(q, dtype=float)
        qdot = np.asarray(qdot, dtype=float)
        force = (
            self.excitation_at(omega)(t, omega).reshape(q.shape)
            - np.tensordot(self.damping, qdot, axes=(1, 0))
            - np.tensordot(self.stiffness, q, axes=(1, 0))
            - self.nonlinear_force(q, qdot)
        )
        return np.linalg.solve(self.mass, force.reshape(self.n_dof, -1)).reshape(q.shape)
