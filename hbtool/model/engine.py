"""Engine torque (spec section 6, eq. 25) and the operating condition.

T_E(t) = T_M + sum_i T_pi cos(i w_p t + phi_pi), w_p = 2 pi f_p, with the firing
frequency f_p = (cylinders / strokes * 2) * rpm / 60 (4-cylinder 4-stroke: 2 rpm/60 Hz).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hbtool.exceptions import ModelError
from hbtool.model import validate as v

CONDITIONS = ("wot", "coast")


#: How the engine torque changes with load (``condition.wot.load``): the firing harmonics of a
#: spark-ignition engine at 1800 r/min are dominated by the gas-pressure torque, which scales
#: with the cylinder pressure and so, roughly, with the mean (indicated) torque; the inertia
#: torque of the reciprocating masses, which does not, is not separated in the paper's data.
PART_LOAD_RULE = (
    "mean torque and every firing-harmonic amplitude scale with the load fraction, phases kept "
    "(gas-pressure torque assumed to dominate the harmonics; the inertia torque is not separated)"
)


def load_fraction(name: str, value: float) -> float:
    """``value`` checked as a fraction of full load in (0, 1]."""
    x = v.finite(name, value)
    if not 0.0 < x <= 1.0:
        raise ModelError(f"{name} must be in (0, 1] (a fraction of full load), got {value!r}")
    return x


@dataclass(frozen=True)
class EngineTorque:
    """Mean torque plus a series of firing harmonics.

    Parameters
    ----------
    mean : float
        T_M [N m].
    amplitudes : tuple of float
        T_p1..T_pn [N m], >= 0; harmonic i is at i times the firing frequency.
    phases : tuple of float
        phi_p1..phi_pn [rad].

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.model.engine import EngineTorque
    >>> torque = EngineTorque(mean=100.0, amplitudes=(10.0, 5.0), phases=(0.0, -np.pi / 2))
    >>> torque.n_harmonics
    2
    >>> torque([0.0], 2 * np.pi).tolist()
    [110.0]
    >>> a, b = torque.cos_sin()
    >>> bool(np.allclose(a, [10.0, 0.0]) and np.allclose(b, [0.0, 5.0]))
    True
    >>> EngineTorque.from_complex(50.0, [3 + 4j]).amplitudes
    (5.0,)
    """

    mean: float
    amplitudes: tuple[float, ...]
    phases: tuple[float, ...]
    _field: str = "engine"

    def __post_init__(self) -> None:
        f = self._field
        object.__setattr__(self, "mean", v.finite(f"{f}.mean", self.mean))
        a = v.float_tuple(f"{f}.amplitudes", self.amplitudes)
        p = v.float_tuple(f"{f}.phases", self.phases)
        if len(a) != len(p):
            raise ModelError(f"{f}.amplitudes has {len(a)} entries but {f}.phases has {len(p)}")
        for i, x in enumerate(a):
            v.nonnegative(f"{f}.amplitudes[{i}]", x)
        object.__setattr__(self, "amplitudes", a)
        object.__setattr__(self, "phases", p)

    @property
    def n_harmonics(self) -> int:
        """Number of firing harmonics in the series."""
        return len(self.amplitudes)

    def complex_amplitudes(self) -> NDArray[np.complex128]:
        """T~_i = T_pi exp(i phi_pi), so that T_E = T_M + Re sum T~_i exp(i i w_p t)."""
        return np.asarray(self.amplitudes) * np.exp(1j * np.asarray(self.phases))

    def cos_sin(self) -> tuple[NDArray, NDArray]:
        """Real Fourier coefficients (a_i, b_i) with T_E = T_M + sum a_i cos + b_i sin."""
        c = self.complex_amplitudes()
        return c.real.copy(), -c.imag

    def __call__(self, t: ArrayLike, firing_omega: float) -> NDArray[np.float64]:
        """Torque [N m] at times ``t`` [s] for the firing angular frequency [rad/s]."""
        t = np.asarray(t, dtype=float)
        out = np.full_like(t, self.mean)
        for i, (a, p) in enumerate(zip(self.amplitudes, self.phases), start=1):
            out = out + a * np.cos(i * firing_omega * t + p)
        return out

    def at_load(self, fraction: float) -> EngineTorque:
        """The torque at part load: the mean and every firing harmonic scaled by ``fraction``
        of full load (the part-load rule of :data:`PART_LOAD_RULE`), phases kept.

        Examples
        --------
        >>> from hbtool.model.engine import EngineTorque
        >>> EngineTorque(160.0, (200.0, 80.0), (0.5, -1.0)).at_load(0.5)
        EngineTorque(mean=80.0, amplitudes=(100.0, 40.0), phases=(0.5, -1.0), _field='engine')
        >>> EngineTorque(160.0, (200.0,), (0.0,)).at_load(0.0)
        Traceback (most recent call last):
        ...
        hbtool.exceptions.ModelError: engine load must be in (0, 1] (a fraction of full load), got 0.0
        """
        f = load_fraction(f"{self._field} load", fraction)
        return EngineTorque(self.mean * f, tuple(a * f for a in self.amplitudes), self.phases, self._field)

    @classmethod
    def from_complex(cls, mean: float, amplitudes: ArrayLike, field: str = "engine") -> EngineTorque:
        """Build from complex amplitudes T~_i."""
        c = np.asarray(amplitudes, dtype=complex)
        return cls(float(mean), tuple(np.abs(c).tolist()), tuple(np.angle(c).tolist()), field)


def coast_effective_torque(idle: EngineTorque, drive: EngineTorque) -> EngineTorque:
    """Effective coast (tip-out) torque T_Ec = T_idle - T_drive, harmonic by harmonic (eqs. 32-33).

    Both series are subtracted with complex amplitudes at the same firing frequency; a
    series shorter than the other is padded with zeros.

    Parameters
    ----------
    idle : EngineTorque
        The 700 r/min (idle) torque.
    drive : EngineTorque
        The torque before tip-out (3000 r/min WOT).

    Returns
    -------
    EngineTorque
        The effective torque applied at the flywheel under coast.

    Examples
    --------
    >>> from hbtool.model.engine import EngineTorque, coast_effective_torque
    >>> idle = EngineTorque(20.0, (10.0,), (0.0,))
    >>> drive = EngineTorque(150.0, (30.0, 2.0), (0.0, 0.0))
    >>> coast = coast_effective_torque(idle, drive)
    >>> coast.mean, coast.amplitudes
    (-130.0, (20.0, 2.0))
    >>> [round(p, 4) for p in coast.phases]
    [3.1416, 3.1416]
    """
    a, b = idle.complex_amplitudes(), drive.complex_amplitudes()
    n = max(a.size, b.size)
    a = np.pad(a, (0, n - a.size))
    b = np.pad(b, (0, n - b.size))
    return EngineTorque.from_complex(idle.mean - drive.mean, a - b, field="engine.coast")


@dataclass(frozen=True)
class OperatingCondition:
    """Engine condition and speed.

    Parameters
    ----------
    condition : {"wot", "coast"}
        Wide-open throttle or coast (tip-out).
    rpm : float
        Engine speed [r/min], > 0.
    cylinders : int
        Number of cylinders (4).
    strokes : int
        2 or 4 (four-stroke: one firing per cylinder every two revolutions).

    Examples
    --------
    >>> from hbtool.model.engine import OperatingCondition
    >>> op = OperatingCondition("wot", 1800)
    >>> op.firing_order, op.firing_frequency
    (2.0, 60.0)
    >>> round(op.firing_omega, 3), round(op.shaft_speed, 3)
    (376.991, 188.496)
    """

    condition: str
    rpm: float
    cylinders: int = 4
    strokes: int = 4

    def __post_init__(self) -> None:
        v.choice("condition", self.condition, CONDITIONS)
        object.__setattr__(self, "rpm", v.positive("rpm", self.rpm))
        if not isinstance(self.cylinders, int) or self.cylinders < 1:
            raise ModelError(f"engine.cylinders must be a positive integer, got {self.cylinders!r}")
        if self.strokes not in (2, 4):
            raise ModelError(f"engine.strokes must be 2 or 4, got {self.strokes!r}")

    @property
    def firing_order(self) -> float:
        """Firings per crankshaft revolution (engine order of the firing frequency)."""
        return self.cylinders * 2.0 / self.strokes

    @property
    def firing_frequency(self) -> float:
        """f_p [Hz]."""
        return self.firing_order * self.rpm / 60.0

    @property
    def firing_omega(self) -> float:
        """w_p = 2 pi f_p [rad/s]."""
        return 2.0 * np.pi * self.firing_frequency

    @property
    def shaft_speed(self) -> float:
        """Input-shaft (engine) angular speed w_i = 2 pi rpm/60 [rad/s]."""
        return 2.0 * np.pi * self.rpm / 60.0


@dataclass(frozen=True)
class EngineTorqueMap:
    """Engine torque harmonics tabulated against engine speed, interpolated C1 (piecewise-cubic
    Hermite, PCHIP: continuous slopes, so that a continuation in engine speed has the forcing's
    derivative everywhere, and no overshoot between table speeds).

    Amplitudes and phases are interpolated through the complex amplitudes
    T~_i = T_pi exp(i phi_pi) (so a phase wrap between two table speeds does no harm);
    outside the table the end values are held (sweeps stay inside it).

    Parameters
    ----------
    rpm : tuple of float
        Strictly increasing engine speeds [r/min], at least two.
    mean : tuple of float
        T_M at each speed [N m].
    amplitudes, phases : tuple of tuple of float
        One row per speed, one column per firing harmonic [N m], [rad].

    Examples
    --------
    >>> from hbtool.model.engine import EngineTorqueMap
    >>> table = EngineTorqueMap(rpm=(1000.0, 2000.0), mean=(100.0, 200.0),
    ...                         amplitudes=((10.0,), (30.0,)), phases=((0.0,), (0.0,)))
    >>> torque = table(1500.0)
    >>> torque.mean, torque.amplitudes
    (150.0, (20.0,))
    """

    rpm: tuple[float, ...]
    mean: tuple[float, ...]
    amplitudes: tuple[tuple[float, ...], ...]
    phases: tuple[tuple[float, ...], ...]
    _field: str = "torque_map"

    def __post_init__(self) -> None:
        f = self._field
        rpm = v.float_tuple(f"{f}.rpm", self.rpm)
        if len(rpm) < 2:
            raise ModelError(f"{f}.rpm needs at least two speeds, got {list(self.rpm)!r}")
        if any(b <= a for a, b in zip(rpm, rpm[1:])) or rpm[0] <= 0:
            raise ModelError(f"{f}.rpm must be positive and strictly increasing, got {list(self.rpm)!r}")
        mean = v.float_tuple(f"{f}.mean", self.mean)
        if len(mean) != len(rpm):
            raise ModelError(f"{f}.mean has {len(mean)} entries but {f}.rpm has {len(rpm)}")
        rows = []
        for key in ("amplitudes", "phases"):
            table = getattr(self, key)
            if len(table) != len(rpm):
                raise ModelError(f"{f}.{key} has {len(table)} rows but {f}.rpm has {len(rpm)}")
            rows.append(tuple(v.float_tuple(f"{f}.{key}[{i}]", r) for i, r in enumerate(table)))
        widths = {len(r) for r in rows[0] + rows[1]}
        if len(widths) != 1:
            raise ModelError(f"{f}.amplitudes and {f}.phases rows must all have the same number of harmonics")
        if any(a < 0 for r in rows[0] for a in r):
            raise ModelError(f"{f}.amplitudes must be >= 0")
        object.__setattr__(self, "rpm", rpm)
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "amplitudes", rows[0])
        object.__setattr__(self, "phases", rows[1])

    def at_load(self, fraction: float) -> EngineTorqueMap:
        """The map at part load (:meth:`EngineTorque.at_load` at every speed).

        Examples
        --------
        >>> from hbtool.model.engine import EngineTorqueMap
        >>> m = EngineTorqueMap(rpm=(1000.0, 2000.0), mean=(100.0, 200.0), amplitudes=((10.0,), (30.0,)),
        ...                     phases=((0.0,), (0.0,))).at_load(0.5)
        >>> m.mean, m.amplitudes
        ((50.0, 100.0), ((5.0,), (15.0,)))
        """
        f = load_fraction(f"{self._field} load", fraction)
        return EngineTorqueMap(
            self.rpm,
            tuple(x * f for x in self.mean),
            tuple(tuple(a * f for a in row) for row in self.amplitudes),
            self.phases,
            self._field,
        )

    def __call__(self, rpm: float) -> EngineTorque:
        """The interpolated torque series at ``rpm`` [r/min]."""
        from scipy.interpolate import PchipInterpolator

        x = np.asarray(self.rpm)
        c = np.asarray(self.amplitudes) * np.exp(1j * np.asarray(self.phases))
        table = np.column_stack([np.asarray(self.mean), c.real, c.imag])
        row = PchipInterpolator(x, table, axis=0)(float(np.clip(rpm, x[0], x[-1])))
        h = c.shape[1]
        return EngineTorque.from_complex(float(row[0]), row[1 : 1 + h] + 1j * row[1 + h :], field=self._field)
