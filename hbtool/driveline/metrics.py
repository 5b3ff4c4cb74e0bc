"""Mesh figures of merit of the driveline's two gear pairs, from any response of its system.

The driveline's contact elements are named ``engaged_mesh`` and ``unloaded_mesh``
(:func:`hbtool.eom.driveline.driveline_model`); every metric here is the generic
:func:`hbtool.solvers.metrics.contact_metrics` of those elements, renamed to the pair names
``engaged`` and ``unloaded`` used in reports, datasets and JSON.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from hbtool.eom.system import MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.solvers.hb.post import Orbit, orbit
from hbtool.solvers.metrics import contact_metrics
from hbtool.solvers.timedomain import TimeDomainResult

#: Gear pair name -> name of its contact element in the driveline system.
MESH_ELEMENTS = {"engaged": "engaged_mesh", "unloaded": "unloaded_mesh"}
#: The gear pairs, in the order of every ``mesh`` dimension.
MESHES = tuple(MESH_ELEMENTS)


def mesh_metrics(
    system: MechanicalSystem, q: ArrayLike, qddot: ArrayLike, periods: float = 1.0, periodic: bool = True
) -> dict[str, dict[str, Any]]:
    """Contact metrics of both gear pairs over a window of a driveline response.

    Parameters
    ----------
    system : MechanicalSystem
        A driveline system (any laws: exact, smoothed or rate-scaled elements keep their names).
    q, qddot : array_like, shape (5, n_samples)
        Relative coordinates d and their second derivatives over the window.
    periods, periodic
        As in :func:`hbtool.solvers.metrics.mesh_metrics`.

    Returns
    -------
    dict
        ``{"engaged": {...}, "unloaded": {...}}``.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.metrics import mesh_metrics
    >>> from hbtool.eom.driveline import driveline_model
    >>> system = driveline_model(load_vehicle().case("B", "wot")).system
    >>> q, qddot = np.zeros((5, 4)), np.zeros((5, 4))
    >>> q[2] = 7e-5                              # engaged mesh: always on the drive flank
    >>> q[3] = [6e-5, -6e-5, 6e-5, -6e-5]        # unloaded mesh: flank to flank
    >>> qddot[3] = [10.0, -10.0, 10.0, -10.0]
    >>> m = mesh_metrics(system, q, qddot)
    >>> m["engaged"]["impact"], m["unloaded"]["impact"], m["unloaded"]["pp_accel"]
    ('none', 'double-sided', 20.0)
    """
    by_element = contact_metrics(system, q, qddot, periods, periodic)
    missing = [e for e in MESH_ELEMENTS.values() if e not in by_element]
    if missing:
        raise ModelError(f"not a driveline system with samples: no contact element(s) {missing}")
    return {pair: by_element[e] for pair, e in MESH_ELEMENTS.items()}


def orbit_mesh_metrics(
    system: MechanicalSystem,
    coefficients: ArrayLike,
    omega: float,
    subharmonic: int = 1,
    samples: int | None = None,
) -> dict[str, dict[str, Any]]:
    """:func:`mesh_metrics` of an HB orbit (accelerations from the equation of motion).

    Parameters
    ----------
    system : MechanicalSystem
    coefficients : array_like, shape (5, 2H+1)
    omega : float
        Excitation (firing) angular frequency [rad/s].
    subharmonic : int
        nu: the orbit spans nu excitation periods (impacts are counted per excitation period).
    samples : int, optional
        Samples of the reconstructed period (default of :func:`hbtool.solvers.hb.post.orbit`).

    Returns
    -------
    dict
        ``{"engaged": {...}, "unloaded": {...}}``; empty when the coefficients are not finite.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.hb import solve_case
    >>> from hbtool.driveline.metrics import orbit_mesh_metrics
    >>> res = solve_case(load_vehicle().case("B", "wot", 1800.0), harmonics=12, start="static")
    >>> sol = res.solution
    >>> m = orbit_mesh_metrics(sol.system, sol.coefficients, sol.omega, samples=256)
    >>> m["engaged"]["impact"], m["unloaded"]["impact"], round(m["engaged"]["pp_disp"] * 1e6, 2)   # P-P in um
    ('none', 'none', 1.65)
    """
    c = np.asarray(coefficients, dtype=float)
    if not np.all(np.isfinite(c)):
        return {}
    o = orbit(system, c, omega, subharmonic, samples)
    return mesh_metrics(system, o.q, o.qddot, periods=float(subharmonic), periodic=True)


def clutch_torque_range(system: MechanicalSystem, orb: Orbit) -> tuple[float, float]:
    """(min, max) of the clutch torque [N m] over an orbit, with the system's clutch law.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.metrics import clutch_torque_range
    >>> from hbtool.eom.driveline import driveline_model
    >>> from hbtool.solvers.hb.post import orbit
    >>> system = driveline_model(load_vehicle().case("B", "wot")).system
    >>> c = np.zeros((5, 3))
    >>> c[0, 0] = 0.02                           # clutch wound up by 0.02 rad, at rest
    >>> lo, hi = clutch_torque_range(system, orbit(system, c, 100.0, samples=8))
    >>> round(lo, 6) == round(hi, 6), lo > 0
    (True, True)
    """
    clutch = next((e for e in system.elements if e.name == "clutch"), None)
    if clutch is None:
        raise ModelError("not a driveline system: no element named 'clutch'")
    d = np.asarray(clutch.direction)
    torque, _, _ = clutch.law(d @ orb.q, d @ orb.qdot)
    return float(np.min(torque)), float(np.max(torque))


def window_metrics(system: MechanicalSystem, result: TimeDomainResult) -> dict[str, dict[str, Any]]:
    """:func:`mesh_metrics` of the window a time-domain run returned (empty when the
    integration failed or left no window).

    The window is the steady state when ``result.periodic``; otherwise it is the end of a
    transient (``status="not_periodic"``) and its metrics must be labelled as such.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.metrics import window_metrics
    >>> from hbtool.eom.driveline import driveline_model
    >>> from hbtool.solvers.timedomain import simulate_steady_state
    >>> model = driveline_model(load_vehicle().case("B", "wot", 1800.0))
    >>> res = simulate_steady_state(model.system, model.firing_omega, max_periods=4)
    >>> sorted(window_metrics(model.system, res))
    ['engaged', 'unloaded']
    """
    if not (result.integrated and result.t.size):
        return {}
    return mesh_metrics(system, result.q, result.qddot, result.window_periods, periodic=result.periodic)
