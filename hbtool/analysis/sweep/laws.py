"""The contact laws of a sweep: the exact law and the smoothed impact law, their HB problems, and
the test that says which one applies to an orbit."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hbtool.analysis.sweep.options import IMPACT_LAW_CLEARANCE, SweepOptions
from hbtool.eom.driveline import DrivelineModel
from hbtool.eom.elements import Backlash, smoothed_contacts
from hbtool.solvers.hb.continuation import FrequencyParameter
from hbtool.solvers.hb.events import contact_events
from hbtool.solvers.hb.laws import rate_scaled
from hbtool.solvers.hb.residual import HBProblem


def sweep_system(model: DrivelineModel, options: SweepOptions, width: float | None = None):
    """The driveline system with the sweep's laws (friction rate, contact width; ``width``
    [m] overrides the options' contact width, 0 for the exact law).

    Examples
    --------
    >>> from hbtool.analysis.sweep import SweepOptions, sweep_system
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.eom.driveline import driveline_model
    >>> model = driveline_model(load_vehicle().case("B", "wot"))
    >>> [e.law_type for e in sweep_system(model, SweepOptions()).elements[1:]]
    ['exact', 'exact']
    >>> [e.law_type for e in sweep_system(model, SweepOptions(), width=5e-8).elements[1:]]
    ['softplus', 'softplus']
    """
    els = rate_scaled(model.system.elements, options.friction_rate)
    w = options.contact_width * 0.5 * model.case.driveline.mesh.backlash if width is None else width
    if w > 0:
        els = smoothed_contacts(els, w)
    return replace(model.system, elements=tuple(els))


@dataclass(frozen=True, eq=False)
class SweepLaw:
    """One contact law of a sweep: its system, HB problem and continuation parameter.

    Attributes
    ----------
    system : MechanicalSystem
    problem : HBProblem
    param : FrequencyParameter
        lam = engine speed [r/min] -> firing frequency.
    width : float
        Softplus width of the contact laws [m] (0: exact).
    """

    system: Any
    problem: HBProblem
    param: FrequencyParameter
    width: float  # softplus width [m], 0: exact

    @classmethod
    def build(
        cls,
        model: DrivelineModel,
        opt: SweepOptions,
        factor: float,
        width: float | None = None,
        harmonics: int | None = None,
    ) -> SweepLaw:
        """The law of the options at H (``width`` [m]: the options' contact width unless given)."""
        sysw = sweep_system(model, opt, width)
        h = int(opt.harmonics) if harmonics is None else int(harmonics)
        prob = HBProblem(sysw, harmonics=h, samples=samples_at(opt, h))
        w = opt.contact_width * 0.5 * model.case.driveline.mesh.backlash if width is None else width
        return cls(sysw, prob, FrequencyParameter(prob, factor), float(w))


def samples_at(opt: SweepOptions, harmonics: int) -> int:
    """AFT samples at H: the options' N scaled with H (the same samples per harmonic)."""
    return opt.time_samples * int(harmonics) // int(opt.harmonics)


class SweepLaws:
    """The sweep's exact and smoothed-impact laws, built once per H (:meth:`at`)."""

    def __init__(self, model: DrivelineModel, opt: SweepOptions, factor: float) -> None:
        self.model, self.opt, self.factor = model, opt, factor
        self._cache: dict[int, tuple[SweepLaw, SweepLaw | None]] = {}

    def at(self, harmonics: int) -> tuple[SweepLaw, SweepLaw | None]:
        """(exact law, smoothed impact law or None) at H."""
        h = int(harmonics)
        if h not in self._cache:
            opt, model = self.opt, self.model
            exact = SweepLaw.build(model, opt, self.factor, harmonics=h)
            smooth = None
            if opt.impact_width > 0 and opt.contact_width == 0:
                smooth = SweepLaw.build(
                    model, opt, self.factor, opt.impact_width * 0.5 * model.case.driveline.mesh.backlash, harmonics=h
                )
            self._cache[h] = (exact, smooth)
        return self._cache[h]


def impacting(problem: HBProblem, x: np.ndarray, clearance: float) -> bool:
    """True when some contact element's orbit touches a flank and also leaves it by more
    than ``clearance`` (relative to the gap): a clear single- or double-sided rattle, from
    the retained unknowns ``x`` in physical units. Drag-loaded contact and near-grazing
    orbits (the cases a smoothed law misclassifies) are not."""
    b = problem.basis
    q = np.asarray(x, float).reshape(problem.n_retained, b.n_coef)
    z = b.synthesize(problem.element_directions @ q)
    for i, e in enumerate(problem.system.elements):
        if not isinstance(e, Backlash):
            continue
        g, c = e.gap, clearance * e.gap
        lo, hi = float(z[i].min()), float(z[i].max())
        if (hi > g and lo < g - c) or (lo < -g and hi > -g + c):
            return True
    return False


def contact_pattern(problem: HBProblem, x: np.ndarray) -> tuple[bool, ...]:
    """Signs of the grazing test functions (:func:`hbtool.solvers.hb.events.contact_events`)
    of the retained unknowns ``x`` (physical units): which flanks every pair reaches and
    leaves. The impact type of a pair can change only where this changes."""
    return tuple(g(x, 0.0) >= 0 for g in contact_events(problem).values())


def sweep_law_width(model: DrivelineModel, options: SweepOptions, coefficients: np.ndarray) -> float:
    """Softplus width [m] of the contact laws the sweep uses on the orbit ``coefficients``
    (shape (n, 2H + 1)): the impact law's where a pair clearly rattles (leaves a flank it
    touches by more than :data:`IMPACT_LAW_CLEARANCE` b/2), else the options' contact width.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.analysis.sweep import SweepOptions, sweep_law_width
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.eom.driveline import driveline_model
    >>> from hbtool.solvers.hb.guess import static_guess
    >>> model = driveline_model(load_vehicle().case("B", "wot"))
    >>> at_rest = np.zeros((model.system.n_dof, 25))
    >>> at_rest[:, 0] = static_guess(model.system)       # static state: both pairs on a flank, no rattle
    >>> sweep_law_width(model, SweepOptions(harmonics=12), at_rest)
    0.0
    """
    c = np.asarray(coefficients, float)
    exact = SweepLaw.build(model, options, 1.0, harmonics=(c.shape[1] - 1) // 2)
    if (
        options.impact_width > 0
        and options.contact_width == 0
        and impacting(exact.problem, exact.problem.reduce(c), IMPACT_LAW_CLEARANCE)
    ):
        return options.impact_width * 0.5 * model.case.driveline.mesh.backlash
    return exact.width
