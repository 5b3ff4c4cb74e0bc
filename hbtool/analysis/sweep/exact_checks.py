"""Time-domain spot checks of the exact sweep's orbits: the short validator on the paper's laws
started on the exact orbit's state (:func:`hbtool.solvers.check.state_check`), at the same
points as the HB sweep's (:func:`hbtool.analysis.sweep.dataset.spot_indices`) and at the middle
of every rattle band of every period-2 branch. The records have the HB spot checks' keys, so
the dataset, the summary and the report read them alike."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from typing import Any

import numpy as np

from hbtool.analysis.sweep.dataset import doubled_spot_indices, spot_indices
from hbtool.driveline.metrics import MESHES
from hbtool.results.branch import IMPACT_CODES
from hbtool.solvers.check import state_check
from hbtool.solvers.metrics import contact_metrics


def exact_spot_check(td_system, system, point, omega: float, index: int, periods: int = 3) -> dict[str, Any]:
    """One spot check of a shooting point (its recorded orbit over its period multiple).

    Parameters
    ----------
    td_system : MechanicalSystem
        The laws of the time-domain run (the paper's).
    system : MechanicalSystem
        The sweep's laws (the orbit's contact metrics are computed on them).
    point : ShootingPoint
    omega : float
        Excitation angular frequency [rad/s].
    index : int
        The point's index in its dataset dimension.
    periods : int
        Excitation periods of the run per response period.
    """
    t0 = time.perf_counter()
    n, m = system.n_dof, int(point.period_multiple)
    orb = point.orbit
    claimed = contact_metrics(system, orb.samples[:-1, :n].T, orb.accelerations[:-1].T, periods=float(m))
    chk = state_check(td_system, point.state[:n], point.state[n:], omega, claimed, m, periods, solver="exact")
    codes = [IMPACT_CODES[claimed[f"{k}_mesh"]["impact"]] for k in MESHES]
    td = {k: chk.time_domain.get(f"{k}_mesh", {}) for k in MESHES}
    td_codes = [IMPACT_CODES.get(td[k].get("impact"), -1) for k in MESHES]
    return {
        "rpm": float(point.parameter),
        "point": int(index),
        "agree": chk.agree,
        "drift": chk.drift,
        "impact_agree": td_codes == codes,
        "hb_impact": codes,
        "td_impact": td_codes,
        "td_pp_disp": [float(td[k].get("pp_disp", math.nan)) for k in MESHES],
        "problems": "; ".join(chk.problems),
        "periods": int(periods),
        "wall_time_s": time.perf_counter() - t0,
    }


def exact_spot_checks(
    td_system,
    system,
    factor: float,
    points: list,
    impact: np.ndarray,
    spread: int,
    periods: int = 3,
    deadline: float = math.inf,
) -> Iterator[dict[str, Any]]:
    """Spot checks of the T-branch, one record at a time (a caller interrupted keeps those
    done): the middle of every rattle band of either pair and ``spread`` points spread over the
    sweep's speeds (none started past the ``deadline``)."""
    rpm = np.array([p.parameter for p in points], float)
    for i in spot_indices(rpm, impact, spread) if rpm.size else ():
        if time.perf_counter() > deadline:
            return
        yield exact_spot_check(td_system, system, points[i], factor * float(rpm[i]), i, periods)


def exact_doubled_checks(
    td_system,
    system,
    factor: float,
    points: list,
    branch: np.ndarray,
    impact: np.ndarray,
    periods: int = 3,
    deadline: float = math.inf,
) -> Iterator[dict[str, Any]]:
    """Spot checks at the middle of every rattle band of either pair on every period-2 branch
    (``points`` along dim ``pd_point``, ``branch`` their branch numbers from 1), one at a time."""
    rpm = np.array([p.parameter for p in points], float)
    for k, i in doubled_spot_indices(rpm, branch, impact):
        if time.perf_counter() > deadline:
            return
        yield {"branch": k, **exact_spot_check(td_system, system, points[i], factor * float(rpm[i]), i, periods)}
