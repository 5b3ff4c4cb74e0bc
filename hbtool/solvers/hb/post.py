"""Post-processing of harmonic-balance solutions: time histories over one period.

Accelerations are taken from the equation of motion evaluated on the HB orbit
(q, q' synthesised from the harmonics, element forces from the laws, then
q'' = M^-1 (F - C q' - K q - f_nl)): the truncated Fourier series of q'' converges much
more slowly in H when the force has kinks (impacts), while the displacement and velocity
series are already converged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hbtool.eom.system import MechanicalSystem
from hbtool.solvers.hb.basis import HarmonicBasis


@dataclass(frozen=True, eq=False)
class Orbit:
    """One period of a periodic response reconstructed from its harmonics.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Time [s] over one response period (nu excitation periods).
    q, qdot : ndarray, shape (n, N)
        Coordinates and velocities [coordinate units, per s].
    qddot : ndarray, shape (n, N)
        Accelerations from the equation of motion on the orbit [units/s^2].
    qddot_series : ndarray, shape (n, N)
        Accelerations synthesised from the harmonics (for comparison).

    Examples
    --------
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.post import Orbit, orbit
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.0]], stiffness=[[4.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> orb = orbit(osc, [[0.0, 1.0 / 3.0, 0.0]], omega=1.0, samples=4)
    >>> isinstance(orb, Orbit), orb.t.shape, orb.q.shape, orb.qddot.shape
    (True, (4,), (1, 4), (1, 4))
    """

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    qdot: NDArray[np.float64]
    qddot: NDArray[np.float64]
    qddot_series: NDArray[np.float64]


def orbit(
    system: MechanicalSystem,
    coefficients: ArrayLike,
    omega: float,
    subharmonic: int = 1,
    samples: int | None = None,
) -> Orbit:
    """Time histories of all coordinates from their Fourier coefficients.

    Parameters
    ----------
    system : MechanicalSystem
    coefficients : array_like, shape (n, 2H+1)
        Real Fourier coefficients of every coordinate (basis layout).
    omega : float
        Excitation angular frequency [rad/s]; the fundamental is omega / nu.
    subharmonic : int
        nu.
    samples : int, optional
        Samples per period (default max(8 (2H+1), 4096)).

    Returns
    -------
    Orbit

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.post import orbit
    >>> # q'' + 4 q = cos(t) has the exact periodic solution q = cos(t) / 3
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.0]], stiffness=[[4.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> orb = orbit(osc, [[0.0, 1.0 / 3.0, 0.0]], omega=1.0, samples=4)
    >>> np.round(orb.t, 4).tolist(), np.round(orb.q, 4).tolist()
    ([0.0, 1.5708, 3.1416, 4.7124], [[0.3333, 0.0, -0.3333, 0.0]])
    >>> bool(np.allclose(orb.qddot, orb.qddot_series))
    True
    """
    c = np.asarray(coefficients, dtype=float)
    h = (c.shape[1] - 1) // 2
    n = samples or max(8 * (2 * h + 1), 4096)
    b = HarmonicBasis(h, int(n))
    om = omega / subharmonic
    t = b.times(om)
    q = b.synthesize(c)
    dq = b.derivative(c, om)
    qd = b.synthesize(dq)
    qdd_s = b.synthesize(b.derivative(dq, om))
    qdd = system.acceleration(t, q, qd, omega)
    return Orbit(t, q, qd, qdd, qdd_s)
