"""Contact events of an HB orbit: the test functions whose sign changes are where the contact
pattern of a clearance element changes.

The impact type of a clearance element with half gap g (:func:`hbtool.solvers.metrics.impact_type`)
is set by four facts about its sampled deflection z(t_j): whether it reaches the upper flank
(max z >= g), stays on it (min z >= g), reaches the lower flank (min z <= -g) or stays on it
(max z <= -g). The four test functions (extreme - edge) / g therefore change sign exactly where
the impact type can change (a flank is grazed), and they are continuous in the unknowns (an
extreme over the samples is), so the continuation can locate them by bisection
(:func:`hbtool.solvers.continuation.continue_branch`, ``events``). A one-sided stop (gap g)
has the first two.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from hbtool.eom.elements import UnilateralSpring
from hbtool.solvers.hb.residual import HBProblem

#: (name, extreme, sign of the flank edge) of the four grazing test functions
GRAZINGS = (
    ("reaches-upper", "max", 1.0),
    ("leaves-upper", "min", 1.0),
    ("reaches-lower", "min", -1.0),
    ("leaves-lower", "max", -1.0),
)


def contact_events(problem: HBProblem) -> dict[str, Callable[[NDArray, float], float]]:
    """Grazing test functions ``g(x, lam)`` of every clearance element of ``problem``.

    An element counts when it has a ``gap`` and does not use the velocity (as in
    :func:`hbtool.solvers.metrics.contact_metrics`); a two-sided one (``Backlash``, any law)
    gets the four functions of the module docstring, named ``"graze:<element>:<which>"``, a
    one-sided one (a ``UnilateralSpring``) the two of its upper flank. ``x`` are the retained
    unknowns in physical units.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import Backlash
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.events import contact_events
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> mesh = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                         elements=(Backlash([1.0], stiffness=10.0, gap=0.5),),
    ...                         excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> problem = HBProblem(mesh, harmonics=1, samples=8)
    >>> events = contact_events(problem)
    >>> x = np.array([0.2, 0.6, 0.0])     # z = 0.2 + 0.6 cos t: up to 0.8, down to -0.4
    >>> {k.split(":")[-1]: round(g(x, 1.0), 3) for k, g in events.items()}
    {'reaches-upper': 0.6, 'leaves-upper': -1.8, 'reaches-lower': 0.2, 'leaves-lower': 2.6}
    """
    out: dict[str, Callable[[NDArray, float], float]] = {}
    for i, name, gap, two_sided in clearance_elements(problem.system):
        for which, extreme, sign in GRAZINGS if two_sided else GRAZINGS[:2]:
            out[f"graze:{name}:{which}"] = _grazing(problem, i, gap, extreme, sign)
    return out


def clearance_elements(system) -> list[tuple[int, str, float, bool]]:
    """(index, name, gap, two_sided) of the elements with a clearance: a positive ``gap`` and a
    law of the displacement only (a ``UnilateralSpring`` is one-sided)."""
    out = []
    for i, e in enumerate(system.elements):
        if hasattr(e, "gap") and not e.uses_velocity and float(e.gap) > 0:
            out.append((i, e.name, float(e.gap), not isinstance(e, UnilateralSpring)))
    return out


def _grazing(
    problem: HBProblem, index: int, gap: float, extreme: str, sign: float
) -> Callable[[NDArray, float], float]:
    basis = problem.basis
    direction = problem.element_directions[index]
    retained, n_coef = problem.n_retained, basis.n_coef
    pick = np.max if extreme == "max" else np.min

    def g(x: NDArray, lam: float) -> float:
        z = basis.synthesize(direction @ np.asarray(x, float).reshape(retained, n_coef))
        return float((pick(z) - sign * gap) / gap)

    return g
