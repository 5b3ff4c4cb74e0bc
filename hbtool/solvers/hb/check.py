"""The spurious-solution guard of a periodic solve: a short time-domain run started on the HB
orbit, compared with it (period-map drift, impact types, P-P deflections)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from hbtool.eom.system import MechanicalSystem
from hbtool.solvers.hb.basis import HarmonicBasis
from hbtool.solvers.hb.post import orbit
from hbtool.solvers.metrics import contact_metrics
from hbtool.solvers.timedomain import OrbitValidation, validate_orbit


@dataclass(frozen=True)
class OrbitCheck:
    """A short time-domain run started on an HB orbit (:func:`orbit_check`).

    Attributes
    ----------
    agree : bool
        Period-map drift below the tolerance, and every contact element with the same impact
        type and a P-P deflection within the tolerance in both solvers.
    drift : float
        Largest scaled period-map drift (state after each period against the start).
    hb, time_domain : dict
        Contact metrics (:func:`hbtool.solvers.metrics.contact_metrics`) per element name.
    problems : tuple of str
        What disagrees (empty when ``agree``).
    validation : OrbitValidation

    Examples
    --------
    >>> from hbtool.eom.elements import Backlash
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.check import orbit_check
    >>> from hbtool.solvers.hb.solve import solve_periodic
    >>> # a mean force keeps the mass on one flank of the backlash (no impacts)
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[4.0]],
    ...                        elements=(Backlash([1.0], stiffness=10.0, gap=0.5),),
    ...                        excitation=HarmonicExcitation([10.0], [[1.0]], [[0.0]]))
    >>> chk = orbit_check(osc, solve_periodic(osc, 1.0, harmonics=5).coefficients, 1.0)
    >>> chk.agree, chk.drift < 1e-4, chk.problems, chk.hb["backlash"]["impact"], chk.time_domain["backlash"]["impact"]
    (True, True, (), 'none', 'none')
    """

    agree: bool
    drift: float
    hb: dict
    time_domain: dict
    problems: tuple[str, ...]
    validation: OrbitValidation = field(repr=False)


def orbit_check(
    system: MechanicalSystem,
    coefficients: ArrayLike,
    omega: float,
    subharmonic: int = 1,
    periods: int = 3,
    drift_tol: float = 5e-2,
    contact_rtol: float = 0.05,
) -> OrbitCheck:
    """Integrate ``periods`` periods from the HB state at t = 0 and compare with the HB orbit.

    The period-map drift is the test of the orbit: the in-period drift of an impacting orbit
    is dominated by the velocity jumps of impacts shifted by a tiny timing error and says
    little about the orbit itself. Contact elements (those with a ``gap``) must also agree
    on the impact type and, within ``contact_rtol``, the P-P deflection.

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
    >>> orbit_check(osc, c, 1.0).agree
    True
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
    val = validate_orbit(system, omega, q0, v0, periods=periods * subharmonic, period_multiple=subharmonic)
    end = float(np.max(val.endpoint_drift)) if np.size(val.endpoint_drift) else float("inf")
    bad = [] if np.isfinite(end) and end <= drift_tol else [f"period-map drift {end:.2e} > {drift_tol:.1e}"]
    orb = orbit(system, c, omega, subharmonic)
    hb = contact_metrics(system, orb.q, orb.qddot, periods=float(subharmonic))
    td = {name: val.contact_metrics[name] for name in hb if name in val.contact_metrics}
    for name, tdm in td.items():
        hbm = hb[name]
        if hbm["impact"] != tdm["impact"]:
            bad.append(f"{name}: impact {hbm['impact']} (HB) vs {tdm['impact']} (time domain)")
        elif abs(hbm["pp_disp"] - tdm["pp_disp"]) > contact_rtol * max(tdm["pp_disp"], 1e-300):
            bad.append(f"{name}: P-P deflection {hbm['pp_disp']:.3e} (HB) vs {tdm['pp_disp']:.3e}")
    hb = {name: hb[name] for name in td}
    return OrbitCheck(not bad, end, hb, td, tuple(bad), val)
