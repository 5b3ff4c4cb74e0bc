"""The spurious-solution guard of any periodic solver: a short time-domain run started on a
claimed orbit's state, compared with the orbit (period-map drift, impact types, P-P
deflections). Harmonic balance (:func:`hbtool.solvers.hb.check.orbit_check`) and the exact
piecewise-linear shooting both use it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from hbtool.eom.system import MechanicalSystem
from hbtool.solvers.timedomain import OrbitValidation, validate_orbit


@dataclass(frozen=True)
class OrbitCheck:
    """A short time-domain run started on a claimed periodic orbit (:func:`state_check`).

    Attributes
    ----------
    agree : bool
        Period-map drift below the tolerance, and every contact element with the same impact
        type and a P-P deflection within the tolerance in both solvers.
    drift : float
        Largest scaled period-map drift (state after each period against the start).
    hb, time_domain : dict
        Contact metrics (:func:`hbtool.solvers.metrics.contact_metrics`) per element name, of
        the claimed orbit (``hb``: the harmonic-balance orbit, or the exact one) and of the run.
    problems : tuple of str
        What disagrees (empty when ``agree``).
    validation : OrbitValidation

    Examples
    --------
    :func:`state_check` (a linear orbit and a false one) and
    :func:`hbtool.solvers.hb.check.orbit_check` (a harmonic-balance orbit with a contact).
    """

    agree: bool
    drift: float
    hb: dict
    time_domain: dict
    problems: tuple[str, ...]
    validation: OrbitValidation = field(repr=False)


def state_check(
    system: MechanicalSystem,
    q0: ArrayLike,
    qdot0: ArrayLike,
    omega: float,
    claimed: dict,
    subharmonic: int = 1,
    periods: int = 3,
    drift_tol: float = 5e-2,
    contact_rtol: float = 0.05,
    solver: str = "HB",
) -> OrbitCheck:
    """Integrate ``periods`` response periods from a claimed orbit's state at t = 0 and compare.

    The period-map drift is the test of the orbit: the in-period drift of an impacting orbit
    is dominated by the velocity jumps of impacts shifted by a tiny timing error and says
    little about the orbit itself. Contact elements (those with a ``gap``) must also agree
    on the impact type and, within ``contact_rtol``, the P-P deflection.

    Parameters
    ----------
    system : MechanicalSystem
        The laws the time domain runs (e.g. the paper's, where the solver ran a smoothed form).
    q0, qdot0 : array_like, shape (n,)
        The claimed orbit's state at phase zero of the excitation.
    omega : float
        Excitation angular frequency [rad/s].
    claimed : dict
        The claimed orbit's contact metrics per element name
        (:func:`hbtool.solvers.metrics.contact_metrics` over one response period).
    subharmonic : int
        Response period in excitation periods.
    periods : int
        Excitation periods integrated per response period.
    drift_tol, contact_rtol : float
    solver : str
        Name of the claimed orbit's solver in the problem texts.

    Returns
    -------
    OrbitCheck

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.check import state_check
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[4.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> # F = cos t, x = Re(X e^{i t}) with X = 1 / (4 - 1 + 0.2 i): the exact periodic orbit
    >>> X = 1.0 / (3.0 + 0.2j)
    >>> state_check(osc, [X.real], [-X.imag], 1.0, {}).agree
    True
    >>> bad = state_check(osc, [2 * X.real], [-X.imag], 1.0, {})
    >>> bad.agree, bad.problems[0][:16]
    (False, 'period-map drift')
    """
    val = validate_orbit(
        system, omega, np.asarray(q0, float), np.asarray(qdot0, float), periods=periods * subharmonic,
        period_multiple=subharmonic,
    )  # fmt: skip
    end = float(np.max(val.endpoint_drift)) if np.size(val.endpoint_drift) else float("inf")
    bad = [] if np.isfinite(end) and end <= drift_tol else [f"period-map drift {end:.2e} > {drift_tol:.1e}"]
    td = {name: val.contact_metrics[name] for name in claimed if name in val.contact_metrics}
    for name, tdm in td.items():
        ours = claimed[name]
        if ours["impact"] != tdm["impact"]:
            bad.append(f"{name}: impact {ours['impact']} ({solver}) vs {tdm['impact']} (time domain)")
        elif abs(ours["pp_disp"] - tdm["pp_disp"]) > contact_rtol * max(tdm["pp_disp"], 1e-300):
            bad.append(f"{name}: P-P deflection {ours['pp_disp']:.3e} ({solver}) vs {tdm['pp_disp']:.3e}")
    return OrbitCheck(not bad, end, {name: claimed[name] for name in td}, td, tuple(bad), val)
