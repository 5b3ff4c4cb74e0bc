"""The spurious-solution guard of a periodic solve: a short time-domain run started on the HB
orbit, compared with it (period-map drift, impact types, P-P deflections)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from hbtool.eom.system import MechanicalSystem
from hbtool.solvers.check import OrbitCheck, state_check
from hbtool.solvers.hb.basis import HarmonicBasis
from hbtool.solvers.hb.post import orbit
from hbtool.solvers.metrics import contact_metrics

__all__ = ["OrbitCheck", "orbit_check"]


def orbit_check(
    system: MechanicalSystem,
    coefficients: ArrayLike,
    omega: float,
    subharmonic: int = 1,
    periods: int = 3,
    drift_tol: float = 5e-2,
    contact_rtol: float = 0.05,
) -> OrbitCheck:
    """Integrate ``periods`` periods from the HB state at t = 0 and compare with the HB orbit
    (:func:`hbtool.solvers.check.state_check`: what is compared, and why the period-map drift).

    Parameters
    ----------
    system : MechanicalSystem
    coefficients : array_like, shape (n, 2H+1)
        Fourier coefficients of every coordinate (fundamental omega / subharmonic).
    omega : float
        Excitation angular frequency [rad/s].
    subharmonic : int
    periods : int
        Excitation periods integrated per response period.
    drift_tol, contact_rtol : float

    Returns
    -------
    OrbitCheck

    Examples
    --------
    >>> from hbtool.eom.elements import Backlash
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.check import orbit_check
    >>> from hbtool.solvers.hb.solve import solve_periodic
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[4.0]],
    ...                        elements=(Backlash([1.0], stiffness=10.0, gap=0.5),),
    ...                        excitation=HarmonicExcitation([10.0], [[1.0]], [[0.0]]))
    >>> c = solve_periodic(osc, 1.0, harmonics=5).coefficients
    >>> chk = orbit_check(osc, c, 1.0)
    >>> chk.agree, chk.drift < 1e-4, chk.problems, chk.hb["backlash"]["impact"], chk.time_domain["backlash"]["impact"]
    (True, True, (), 'none', 'none')
    >>> bad = orbit_check(osc, 2.0 * c, 1.0)          # not an orbit: caught by the drift and the deflection
    >>> bad.agree, bad.problems
    (False, ('period-map drift 1.75e+00 > 5.0e-02', 'backlash: P-P deflection 3.077e-01 (HB) vs 6.284e-01'))
    """
    c = np.asarray(coefficients, dtype=float)
    h = (c.shape[1] - 1) // 2
    b = HarmonicBasis(h, 2 * h + 1)
    om = omega / subharmonic
    q0 = b.synthesize(c)[:, 0]
    v0 = b.synthesize(b.derivative(c, om))[:, 0]
    orb = orbit(system, c, omega, subharmonic)
    hb = contact_metrics(system, orb.q, orb.qddot, periods=float(subharmonic))
    return state_check(system, q0, v0, omega, hb, subharmonic, periods, drift_tol, contact_rtol)
