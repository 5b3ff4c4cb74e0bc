"""Convergence in the number of harmonics: one level loop, one comparison, one truncation residual.

- :func:`converge_levels` is the loop every convergence study in H runs: solve a level
  (warm-started from the last good one), compute its outputs, compare them with the
  previous level's, stop when they settle. A single periodic solve
  (:func:`converge_harmonics`), a driveline case (:func:`hbtool.driveline.hb.solve_case`),
  a frequency-response curve (:mod:`hbtool.analysis.frc`) and a sweep's check at 2H
  (:mod:`hbtool.analysis.sweep`) are all this loop with their own level solver and test.
- :func:`output_changes` compares two levels' outputs: relative changes of the numeric ones
  that have a tolerance, equality of the categorical ones (impact types).
- :func:`truncation_residual` is the a-posteriori indicator: the scaled residual of a
  solution padded with zero harmonics in the equations of more harmonics.

The outputs are chosen per purpose: displacement ranges converge in a few tens of harmonics
on the driveline, peak-to-peak mesh accelerations need far more, so H is chosen per output
rather than globally.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from hbtool.eom.system import MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.solvers.hb.residual import HBProblem
from hbtool.solvers.hb.solve import HBSolution, solve_periodic
from hbtool.status import Status

Outputs = Mapping[str, Any]


@dataclass(frozen=True, eq=False)
class HLevel:
    """One level of a convergence study in H.

    Attributes
    ----------
    harmonics : int
    status : Status
        The level's own outcome (the solve's status).
    message : str
    result : object
        What the level computed (an HBSolution, a branch, ...).
    outputs : dict
        The compared outputs (empty when the level failed).
    change : float
        Largest relative change of the compared outputs from the previous good level (nan
        for the first good level; inf when a categorical output changed).
    role : str
        ``"level"`` (a step of the study) or ``"check"`` (a solve that only checks another).
    """

    harmonics: int
    status: Status
    message: str
    result: Any = field(repr=False)
    outputs: dict = field(default_factory=dict)
    change: float = math.nan
    role: str = "level"

    @property
    def success(self) -> bool:
        """The level's solve succeeded."""
        return Status(self.status).success

    def record(self) -> dict[str, Any]:
        """A JSON-ready summary of the level (one key set for every level and role)."""
        r = self.result
        return {
            "harmonics": self.harmonics,
            "samples": getattr(r, "samples", None),
            "subharmonic": getattr(r, "subharmonic", 1),
            "role": self.role,
            "status": str(self.status),
            "success": self.success,
            "start": getattr(r, "start", None),
            "iterations": getattr(r, "iterations", None),
            "wall_time_s": getattr(r, "wall_time_s", None),
            "change": self.change,
            "outputs": self.outputs,
        }


@dataclass(frozen=True, eq=False)
class ConvergenceResult:
    """Outcome of a convergence study in H.

    Attributes
    ----------
    status : Status
        ``settled`` (``success``: two consecutive good levels agree within the tolerances),
        ``not_settled`` (levels converged but the outputs still change) or ``failed`` (no
        level converged).
    message : str
    levels : tuple of HLevel
        Every level solved, in order.
    wall_time_s : float
        All levels included.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.convergence import converge_harmonics
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 0.5),),
    ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
    >>> res = converge_harmonics(duffing, 1.2, lambda s: float(np.ptp(s.orbit(64).q)), rtol=1e-4, harmonics=(1, 3))
    >>> res.success, res.status, res.harmonics_tried, res.solution.harmonics
    (False, 'not_settled', (1, 3), 3)
    >>> res.message
    'no two consecutive levels within the tolerances up to H=3'
    """

    status: Status
    message: str
    levels: tuple[HLevel, ...]
    wall_time_s: float

    @property
    def success(self) -> bool:
        """True when the outputs settled."""
        return self.status.success

    @property
    def accepted(self) -> HLevel | None:
        """The last good level of the study that is not a check (the settled one when it
        settled), or None."""
        good = [lv for lv in self.levels if lv.success and lv.role != "check"]
        return good[-1] if good else None

    @property
    def solution(self) -> Any:
        """The accepted level's result (the last level's when none succeeded)."""
        lv = self.accepted
        return lv.result if lv is not None else (self.levels[-1].result if self.levels else None)

    @property
    def harmonics_tried(self) -> tuple[int, ...]:
        """H of every level solved."""
        return tuple(lv.harmonics for lv in self.levels if lv.role != "check")

    @property
    def outputs(self) -> tuple[float, ...]:
        """The first output of every level (nan where the level failed)."""
        return tuple(
            float(next(iter(lv.outputs.values()))) if lv.outputs else math.nan
            for lv in self.levels
            if lv.role != "check"
        )

    @property
    def changes(self) -> tuple[float, ...]:
        """Relative change of the outputs from the previous good level, per level."""
        return tuple(lv.change for lv in self.levels if lv.role != "check")


def output_changes(new: Outputs, old: Outputs, rtol: float | Mapping[str, float]) -> tuple[bool, float]:
    """Whether ``new`` agrees with ``old`` within the tolerances, and the largest change.

    Parameters
    ----------
    new, old : mapping of str to float, str or mapping
        Outputs of two levels (nested mappings are compared by their dotted keys:
        ``{"engaged": {"pp_disp": ...}}`` as ``"engaged.pp_disp"``).
    rtol : float or mapping
        One relative tolerance for every numeric output, or a tolerance per output name
        (matched exactly or by its last dotted part: ``{"pp_disp": 5e-3}`` applies to
        ``"engaged.pp_disp"``); numeric outputs without a tolerance are not compared.
        Categorical (str) outputs must be equal.

    Returns
    -------
    agree : bool
    worst : float
        Largest relative change (inf when a categorical output differs).

    Examples
    --------
    >>> from hbtool.solvers.hb.convergence import output_changes
    >>> old = {"u.pp_disp": 1.0, "u.pp_accel": 10.0, "u.impact": "none"}
    >>> agree, worst = output_changes({"u.pp_disp": 1.001, "u.pp_accel": 10.2, "u.impact": "none"}, old,
    ...                               {"pp_disp": 5e-3, "pp_accel": 3e-2})
    >>> agree, round(worst, 9)
    (True, 0.02)
    >>> output_changes({"u.pp_disp": 1.001, "u.pp_accel": 10.2, "u.impact": "single-sided"}, old, 1.0)
    (False, inf)
    """
    new, old = _flat(new), _flat(old)
    agree, worst = True, 0.0
    for key, v in new.items():
        if key not in old:
            continue
        if isinstance(v, str) or isinstance(old[key], str):
            if v != old[key]:
                agree, worst = False, math.inf
            continue
        tol = rtol if not isinstance(rtol, Mapping) else rtol.get(key, rtol.get(key.rsplit(".", 1)[-1]))
        if tol is None:
            continue
        ch = abs(float(v) - float(old[key])) / max(abs(float(old[key])), 1e-300)
        worst = max(worst, ch)
        agree = agree and ch < tol
    return agree, worst


def _flat(outputs: Outputs, prefix: str = "") -> dict[str, Any]:
    """Nested output mappings as one level with dotted keys."""
    out: dict[str, Any] = {}
    for k, v in outputs.items():
        if isinstance(v, Mapping):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def converge_levels(
    levels: Sequence[int],
    solve: Callable[[int, Any], Any],
    outputs: Callable[[Any], Outputs],
    settled: Callable[[Outputs, Outputs | None], tuple[bool, float]],
    *,
    first: Any = None,
    stop_on_failure: bool = False,
    roles: Sequence[str] | None = None,
) -> ConvergenceResult:
    """The level loop of every convergence study in H.

    Parameters
    ----------
    levels : sequence of int
        H of each level, in the order solved (distinct).
    solve : callable
        ``solve(h, previous) -> result`` with ``result.success`` and ``result.status``;
        ``previous`` is the last good level's result (None before the first).
    outputs : callable
        ``outputs(result) -> dict`` of a good level.
    settled : callable
        ``settled(outputs, previous_outputs_or_None) -> (bool, change)``: whether the study
        may stop at this level.
    first : object, optional
        The result of ``levels[0]``, already computed (it is not solved again).
    stop_on_failure : bool
        End the study at the first failed level (else go on from the last good one).
    roles : sequence of str, optional
        The role of each level (default all ``"level"``); a ``"check"`` level only checks
        the one before it and is never the accepted solution.

    Returns
    -------
    ConvergenceResult
    """
    t0 = time.perf_counter()
    hs = [int(h) for h in levels]
    if not hs or len(set(hs)) != len(hs) or min(hs) < 1:
        raise ModelError(f"harmonic levels must be distinct integers >= 1, got {list(levels)!r}")
    roles = list(roles) if roles is not None else ["level"] * len(hs)
    if len(roles) != len(hs):
        raise ModelError(f"{len(roles)} roles for {len(hs)} levels")
    recs: list[HLevel] = []
    prev: HLevel | None = None
    for i, h in enumerate(hs):
        res = first if (i == 0 and first is not None) else solve(h, prev.result if prev is not None else None)
        status, msg = Status(res.status), str(getattr(res, "message", ""))
        if not res.success:
            recs.append(HLevel(h, status, msg, res, role=roles[i]))
            if stop_on_failure:
                break
            continue
        outs = dict(outputs(res))
        ok, change = settled(outs, prev.outputs if prev is not None else None)
        recs.append(HLevel(h, status, msg, res, outs, change if prev is not None or ok else math.nan, roles[i]))
        if ok:
            what = f"from H={prev.harmonics} to H={h}" if prev is not None else f"at H={h}"
            return ConvergenceResult(
                Status.SETTLED, f"outputs settled {what} (change {change:.2e})", tuple(recs), time.perf_counter() - t0
            )
        prev = recs[-1]
    if prev is None:
        return ConvergenceResult(Status.FAILED, "no level converged", tuple(recs), time.perf_counter() - t0)
    return ConvergenceResult(
        Status.NOT_SETTLED,
        f"no two consecutive levels within the tolerances up to H={recs[-1].harmonics}",
        tuple(recs),
        time.perf_counter() - t0,
    )


def between_levels(rtol: float | Mapping[str, float]) -> Callable[[Outputs, Outputs | None], tuple[bool, float]]:
    """The usual stopping test: the outputs agree with the previous level's within ``rtol``."""

    def settled(new: Outputs, old: Outputs | None) -> tuple[bool, float]:
        if old is None:
            return False, math.nan
        return output_changes(new, old, rtol)

    return settled


def converge_harmonics(
    system: MechanicalSystem,
    omega: float,
    output: Callable[[HBSolution], float | Outputs],
    *,
    rtol: float | Mapping[str, float] = 1e-3,
    harmonics: Sequence[int] = (8, 16, 32, 64, 128, 256),
    initial: ArrayLike | None = None,
    samples_per_harmonic: int | None = None,
    **solve_options: Any,
) -> ConvergenceResult:
    """Raise H until ``output`` settles (:func:`converge_levels` with :func:`solve_periodic`).

    Parameters
    ----------
    system : MechanicalSystem
    omega : float
        Excitation angular frequency [rad/s].
    output : callable
        ``output(solution) -> float`` (e.g. the P-P unloaded-mesh deflection [m]) or a dict of
        named outputs (numbers and categories, see :func:`output_changes`).
    rtol : float or mapping
        Relative change that ends the sequence, > 0 (or per output).
    harmonics : sequence of int
        Increasing H levels to try.
    initial : array_like, shape (n, P'), optional
        Guess for the first level (else the solver's cold start).
    samples_per_harmonic : int, optional
        N = samples_per_harmonic * H (else the default sampling rule).
    **solve_options
        Passed to :func:`~hbtool.solvers.hb.solve.solve_periodic`.

    Returns
    -------
    ConvergenceResult

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.convergence import converge_harmonics
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 0.5),),
    ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
    >>> peak_to_peak = lambda sol: float(np.ptp(sol.orbit(64).q))
    >>> res = converge_harmonics(duffing, 1.2, peak_to_peak, rtol=1e-4, harmonics=(1, 3, 5, 7))
    >>> res.success, res.harmonics_tried, res.solution.harmonics
    (True, (1, 3, 5, 7), 7)
    >>> np.round(res.outputs, 4).tolist()
    [2.4272, 2.4502, 2.4509, 2.4509]
    """
    hs = [int(h) for h in harmonics]
    if not hs or any(b <= a for a, b in zip(hs, hs[1:])):
        raise ModelError(f"harmonics must be a non-empty increasing sequence, got {list(harmonics)!r}")
    if not isinstance(rtol, Mapping) and not (np.isfinite(rtol) and rtol > 0):
        raise ModelError(f"rtol must be > 0, got {rtol!r}")
    guess = None if initial is None else np.asarray(initial, dtype=float)

    def solve(h: int, previous: HBSolution | None) -> HBSolution:
        n = None if samples_per_harmonic is None else int(samples_per_harmonic) * h
        start = previous.coefficients if previous is not None else guess
        return solve_periodic(system, omega, harmonics=h, samples=n, initial=start, **solve_options)

    def outputs(sol: HBSolution) -> Outputs:
        val = output(sol)
        return dict(val) if isinstance(val, Mapping) else {"output": float(val)}

    return converge_levels(hs, solve, outputs, between_levels(rtol))


def truncation_residual(problem: HBProblem, coefficients: ArrayLike, omega: float) -> float:
    """The scaled residual of ``coefficients`` (any H, zero-padded) in the equations of
    ``problem`` (usually 2H): how far the neglected harmonics are from balance.

    Parameters
    ----------
    problem : HBProblem
        The finer problem (its H and N).
    coefficients : array_like, shape (n, P')
        Fourier coefficients of a solution at fewer harmonics.
    omega : float
        Excitation angular frequency [rad/s].

    Returns
    -------
    float
        max |R / force scale| (dimensionless).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.convergence import truncation_residual
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> from hbtool.solvers.hb.solve import solve_periodic
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 0.5),),
    ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
    >>> coarse, fine = (solve_periodic(duffing, 1.2, harmonics=h).coefficients for h in (1, 5))
    >>> twice = HBProblem(duffing, harmonics=10)
    >>> f"{truncation_residual(twice, coarse, 1.2):.1e}", truncation_residual(twice, fine, 1.2) < 1e-4
    ('5.5e-02', True)
    """
    c = np.asarray(coefficients, dtype=float)
    x = problem.reduce(c)
    r, _, _ = problem.residual(x, omega, jacobian=False)
    return float(np.max(np.abs(r / problem.force_scale(x, omega))))
