"""Events along an exact branch: grazing of a flank and stability changes, located in the
parameter by regula falsi with a shooting solve at every trial.

The grazing test functions are those of :mod:`hbtool.solvers.hb.events` evaluated on the
propagated period's uniform samples: (extreme - edge) / g of every clearance element, named
``"graze:<element>:<which>"``; their signs set the impact type. The stability test function is
max |mu| - 1 of the monodromy matrix. Between two traced points where a test function changes
sign, the event's parameter is found to ``xtol`` (the bracket is returned with it), so a band
edge does not depend on the continuation's step.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from hbtool.eom.system import MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.solvers.hb.events import GRAZINGS, clearance_elements
from hbtool.solvers.piecewise.flow import PiecewiseLinearFlow, PropagationError
from hbtool.solvers.piecewise.shooting import REAL, ShootingPoint, shoot


def grazing_values(system: MechanicalSystem, q: NDArray) -> dict[str, float]:
    """The grazing test functions of sampled coordinates ``q`` (shape (samples, n)).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import Backlash
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.piecewise.events import grazing_values
    >>> mesh = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                         elements=(Backlash([1.0], stiffness=10.0, gap=0.5),),
    ...                         excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> q = (0.2 + 0.6 * np.cos(np.linspace(0, 2 * np.pi, 9)))[:, None]
    >>> {k.split(":")[-1]: round(v, 3) for k, v in grazing_values(mesh, q).items()}
    {'reaches-upper': 0.6, 'leaves-upper': -1.8, 'reaches-lower': 0.2, 'leaves-lower': 2.6}
    """
    w = np.asarray(system.directions, float)
    out = {}
    for i, name, gap, two_sided in clearance_elements(system):
        z = q @ w[i]
        ext = {"max": float(z.max()), "min": float(z.min())}
        for which, extreme, sign in GRAZINGS if two_sided else GRAZINGS[:2]:
            out[f"graze:{name}:{which}"] = (ext[extreme] - sign * gap) / gap
    return out


def orbit_grazing(flow: PiecewiseLinearFlow, point: ShootingPoint) -> dict[str, float]:
    """:func:`grazing_values` of a converged orbit (its recorded period)."""
    res = point.orbit if point.orbit is not None else flow.period(point.state, record=True)
    return grazing_values(flow.system, res.samples[:, : flow.n])


def locate_event(
    flow_at: Callable[[float], PiecewiseLinearFlow],
    a: ShootingPoint,
    b: ShootingPoint,
    value: Callable[[PiecewiseLinearFlow, ShootingPoint], float],
    *,
    xtol: float = 1e-2,
    max_trials: int = 30,
) -> tuple[float, float, float, str, tuple[ShootingPoint, ShootingPoint]]:
    """The parameter where ``value`` changes sign between the points a and b.

    Returns
    -------
    (estimate, lo, hi, message, ends)
        The bracket [lo, hi] holds the sign change; ``estimate`` is its linear root; the
        message says whether it was located to ``xtol`` or why the search stopped; ``ends``
        the orbits at the bracket's ends, a's side first (a or b where that side never moved).
    """
    fa, fb = value(flow_at(a.parameter), a), value(flow_at(b.parameter), b)
    pa, pb = a.parameter, b.parameter
    if not (math.isfinite(fa) and math.isfinite(fb)) or np.sign(fa) == np.sign(fb):
        return 0.5 * (pa + pb), min(pa, pb), max(pa, pb), "no sign change", (a, b)
    side = 0
    for _ in range(max_trials):
        if abs(pb - pa) <= xtol:
            break
        w = fa / (fa - fb)
        # Illinois: keep the estimate off a bracket end that has not moved
        w = min(max(w, 0.05), 0.95)
        p = pa + w * (pb - pa)
        fl = flow_at(p)
        pt, _ = shoot(fl, (1 - w) * a.state + w * b.state, p)
        if pt is None:
            return pa + w * (pb - pa), min(pa, pb), max(pa, pb), f"no orbit at {p:.6g}: bracket kept", (a, b)
        try:
            fp = value(fl, pt)
        except (PropagationError, ModelError) as exc:
            return p, min(pa, pb), max(pa, pb), f"propagation failed at {p:.6g}: {exc}", (a, b)
        if np.sign(fp) == np.sign(fa):
            pa, fa, a = p, fp, pt
            if side == -1:
                fb *= 0.5
            side = -1
        else:
            pb, fb, b = p, fp, pt
            if side == 1:
                fa *= 0.5
            side = 1
    est = pa + fa / (fa - fb) * (pb - pa) if fa != fb else 0.5 * (pa + pb)
    located = abs(pb - pa) <= xtol
    msg = "located" if located else f"bracket {abs(pb - pa):.3g} wide"
    return float(est), min(pa, pb), max(pa, pb), msg, (a, b)


def stability_value(flow: PiecewiseLinearFlow, point: ShootingPoint) -> float:
    """max |mu| - 1 (the stability test function)."""
    return point.max_multiplier - 1.0


def crossing_kind(point: ShootingPoint) -> str:
    """How the largest multiplier of an orbit just past a stability change left the unit
    circle: ``"period-doubling"`` (real, < 0), ``"neimark-sacker"`` (complex) or ``"fold"``."""
    mu = point.multipliers[0]
    if abs(mu.imag) > REAL * abs(mu):
        return "neimark-sacker"
    return "period-doubling" if mu.real < 0 else "fold"


def branch_events(
    flow_at: Callable[[float], PiecewiseLinearFlow],
    points: list[ShootingPoint],
    grazing: list[dict[str, float]],
    *,
    turning: frozenset[int] = frozenset(),
    xtol: float = 1e-2,
) -> list[dict]:
    """Every grazing and stability change between consecutive points of a branch, located.

    Parameters
    ----------
    points : list of ShootingPoint
        The branch, in the order traced.
    grazing : list of dict
        :func:`grazing_values` of each point.
    turning : set of int
        Indices of the points where the parameter's direction reversed (folds): a change
        next to one is reported there (kind ``"fold"`` for stability), not searched in the
        parameter, which is not monotone across it.

    Returns
    -------
    list of dict
        ``kind`` (``"graze:<element>:<which>"``, ``"period-doubling"``, ``"neimark-sacker"``,
        ``"fold"``), ``value`` (located parameter), ``lo``, ``hi`` (bracket), ``index`` (the
        point before), ``message`` and ``ends`` (the orbits at the bracket's ends, in branch
        order: the two points themselves where it was not searched).
    """
    out = []
    for i in range(len(points) - 1):
        a, b = points[i], points[i + 1]
        at_fold = i in turning or i + 1 in turning
        for name, ga in grazing[i].items():
            gb = grazing[i + 1].get(name, math.nan)
            if np.sign(ga) != np.sign(gb) and math.isfinite(gb):
                if at_fold:
                    lo, hi = sorted((a.parameter, b.parameter))
                    est, msg, ends = b.parameter, "between two points at a fold (not searched)", (a, b)
                else:
                    est, lo, hi, msg, ends = locate_event(
                        flow_at, a, b, lambda fl, pt, name=name: orbit_grazing(fl, pt)[name], xtol=xtol
                    )
                out.append({"kind": name, "value": est, "lo": lo, "hi": hi, "index": i, "message": msg, "ends": ends})
        if a.stable != b.stable:
            if at_fold:
                f = points[i if i in turning else i + 1].parameter
                lo, hi = sorted((a.parameter, b.parameter))
                out.append({"kind": "fold", "value": f, "lo": lo, "hi": hi, "index": i,
                            "message": "the parameter's turning point", "ends": (a, b)})  # fmt: skip
                continue
            est, lo, hi, msg, ends = locate_event(flow_at, a, b, stability_value, xtol=xtol)
            kind = crossing_kind(b if a.stable else a)
            out.append({"kind": kind, "value": est, "lo": lo, "hi": hi, "index": i, "message": msg, "ends": ends})
    return out
