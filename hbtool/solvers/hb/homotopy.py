"""The homotopy of a periodic solve: a path of Newton stages from regularised laws (and few
harmonics) to the laws as given at H, with step rejection and recovery.

A stage is (H, alpha, width): the harmonics, the rate scale of the friction switches and the
relative smoothing width of exact backlash (:func:`hbtool.solvers.hb.laws.stage_elements`).
:func:`homotopy_path` lists the stages of a cold or warm start; :func:`run_path` runs them,
each by :func:`solve_stage` (Newton with the Jacobian policy), inserting an intermediate stage
after a failure. Every Newton run is recorded as a :class:`NewtonStage`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hbtool.eom.system import MechanicalSystem
from hbtool.solvers.hb.laws import has_exact_backlash, rate_dependent, stage_elements
from hbtool.solvers.hb.newton import NewtonResult, newton
from hbtool.solvers.hb.residual import HBProblem
from hbtool.status import Status

#: Rate scales of the cold-start friction homotopy on the coarse level.
COLD_RATE_PATH = (1e-3, 1e-2, 1e-1)
#: Rate scales of the final stages at the target H (alpha = 1 is the law as given).
WARM_RATE_PATH = (0.3, 1.0)
#: Backlash smoothing widths of the homotopy, relative to each backlash half-gap.
COLD_WIDTH_PATH = (0.1, 0.02, 0.004)
#: Intermediate homotopy stages inserted after failures, per homotopy run.
MAX_REFINEMENTS = 6
#: Harmonics of the coarse level on which the cold-start homotopy runs.
COARSE_HARMONICS = 32
#: Unknowns from which ``linear_solver="auto"`` takes Newton's steps by matrix-free GMRES
#: instead of dense LU (:mod:`hbtool.solvers.hb.krylov`).
KRYLOV_MIN_UNKNOWNS = 7000

Stage = tuple[int, float, float]


@dataclass(frozen=True)
class NewtonStage:
    """The record of one Newton run of a solve.

    Attributes
    ----------
    label : str
        ``"H=<h> alpha=<a> width=<w>/<jacobian mode>"`` (" krylov" for matrix-free steps).
    status : Status
    iterations, jacobians : int
    residual : float
        Final max scaled residual.
    wall_time_s : float
    gmres_iterations : int
        GMRES iterations of the matrix-free steps (0 with dense LU).
    """

    label: str
    status: Status
    iterations: int
    jacobians: int
    residual: float
    wall_time_s: float
    gmres_iterations: int = 0

    @classmethod
    def of(cls, label: str, r: NewtonResult) -> NewtonStage:
        """The record of the Newton result ``r``."""
        return cls(label, r.status, r.iterations, r.jacobians, r.residual, r.wall_time_s, r.linear_iterations)


def homotopy_path(system: MechanicalSystem, harmonics: int, cold: bool) -> list[Stage]:
    """Stages (H, alpha, relative backlash width) ending at the laws as given at H.

    Cold: on a coarse level H0 = min(H, 32) the friction switches are first solved with
    rate scale alpha = 1e-3 (switches 1000x wider) and the backlash smoothed over 10 % of
    its half-gap; alpha is raised to 0.1, the backlash width cut to 2 %, 0.4 % and 0 (exact),
    H is doubled up to the target at alpha = 0.1, and finally alpha goes 0.3 -> 1 at H.
    Warm: alpha 0.3 -> 1 at H (measured on the driveline: 18 Newton iterations instead of
    44 for alpha = 1 directly, because the alpha = 1 Jacobian is nearly blind to the
    sub-sample friction switches). Stages that do not apply are skipped; the last stage is
    always the laws as given.

    Examples
    --------
    >>> from hbtool.eom.elements import Backlash, CubicSpring, TanhFriction
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.homotopy import homotopy_path
    >>> def oscillator(*elements):
    ...     return MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[4.0]], elements=elements,
    ...                             excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> homotopy_path(oscillator(CubicSpring([1.0], 0.5)), 64, cold=True)     # smooth laws: one stage
    [(64, 1.0, 0.0)]
    >>> rattle = oscillator(TanhFriction([1.0], 2.0, 0.01), Backlash([1.0], 10.0, 0.5))
    >>> homotopy_path(rattle, 64, cold=False)
    [(64, 0.3, 0.0), (64, 1.0, 0.0)]
    >>> homotopy_path(rattle, 64, cold=True)
    [(32, 0.001, 0.1), (32, 0.01, 0.1), (32, 0.1, 0.1), (32, 0.1, 0.02), (32, 0.1, 0.004), (32, 0.1, 0.0),
     (64, 0.1, 0.0), (64, 0.3, 0.0), (64, 1.0, 0.0)]
    """
    rate = rate_dependent(system)
    bl = has_exact_backlash(system.elements)
    finish = [(harmonics, a, 0.0) for a in WARM_RATE_PATH] if rate else [(harmonics, 1.0, 0.0)]
    if not cold or not (rate or bl):
        return finish
    h0 = min(harmonics, COARSE_HARMONICS)
    a_mid = COLD_RATE_PATH[-1] if rate else 1.0
    w0 = COLD_WIDTH_PATH[0] if bl else 0.0
    path = [(h0, a, w0) for a in (COLD_RATE_PATH if rate else (1.0,))]
    path += [(h0, a_mid, w) for w in (COLD_WIDTH_PATH[1:] if bl else ())]
    path.append((h0, a_mid, 0.0))
    h = h0
    while h < harmonics:
        # doubling ladder: each level starts close, so the expensive top level needs few iterations
        h = min(2 * h, harmonics)
        path.append((h, a_mid, 0.0))
    return path + finish


def width_path(harmonics: int) -> list[Stage]:
    """The backlash-smoothing stages after the coarsest width, then the exact law, at H (the
    recovery of a start that failed on the exact backlash).

    Examples
    --------
    >>> from hbtool.solvers.hb.homotopy import width_path
    >>> width_path(64)
    [(64, 1.0, 0.02), (64, 1.0, 0.004), (64, 1.0, 0.0)]
    """
    return [(harmonics, 1.0, w) for w in COLD_WIDTH_PATH[1:]] + [(harmonics, 1.0, 0.0)]


def problem_args(system: MechanicalSystem, options, harmonics: int, alpha: float = 1.0, width: float = 0.0) -> dict:
    """Keyword arguments of the :class:`HBProblem` of a stage (N of the options only at their H;
    the linear solver resolved: ``"auto"`` is matrix-free GMRES from :data:`KRYLOV_MIN_UNKNOWNS`
    unknowns on)."""
    args = dict(
        system=system,
        subharmonic=options.subharmonic,
        condense=options.condense,
        harmonics=harmonics,
        samples=options.samples if harmonics == options.harmonics else None,
        elements=stage_elements(system, alpha, width),
    )
    solver = options.linear_solver
    if solver == "auto":
        # sized without a dense problem (whose memory check would refuse what GMRES can do)
        big = HBProblem(**args, linear_solver="krylov").n_unknowns >= KRYLOV_MIN_UNKNOWNS
        solver = "krylov" if big else "direct"
    return {**args, "linear_solver": solver}


def solve_stage(args: dict, x0: NDArray, omega: float, options, records: list, label: str, deadline: float = math.inf):
    """Newton on one stage (``args`` of :func:`problem_args`) with the Jacobian policy of
    ``options``, until ``deadline`` (a ``time.perf_counter()`` value); returns (problem, result).

    ``jacobian="auto"`` tries the exact Jacobian, then the sampling-resolved one from where
    the first stopped. The residual scale is taken at the stage's starting
    point, so every stage reports its residual relative to forces of the orbit it starts from.
    """
    modes = {"exact": ["exact"], "resolved": ["resolved"], "auto": ["exact", "resolved"]}[options.jacobian]
    if args["linear_solver"] == "krylov":
        label += " krylov"
    x, best = x0, None
    for mode in modes:
        prob = HBProblem(**args, jacobian=mode)
        fs = prob.force_scale(x, omega)
        r = newton(
            lambda v, j, prob=prob: prob.residual(v, omega, j)[:2],
            x,
            prob.scale,
            fs,
            tol=options.tol,
            max_iter=options.max_iter,
            deadline=deadline,
        )
        records.append(NewtonStage.of(f"{label}/{mode}", r))
        if r.success or r.status == Status.TIMEOUT:
            return prob, r
        if best is None or r.residual < best[1].residual:
            best = (prob, r)
        x = r.x if np.all(np.isfinite(r.x)) else x
    return best


@dataclass
class PathRun:
    """What :func:`run_path` leaves: the last problem and Newton result, the coefficients
    reached, and the last converged coefficients (None if no stage converged)."""

    problem: HBProblem
    result: NewtonResult
    coefficients: NDArray[np.float64]
    converged: NDArray[np.float64] | None


def run_path(
    system: MechanicalSystem,
    omega: float,
    c0: NDArray,
    path: list[Stage],
    options,
    records: list,
    deadline: float = math.inf,
) -> PathRun:
    """Run the stages of ``path`` from the coefficients ``c0`` (any H).

    A failed stage is retried after an intermediate one (geometric mean of the homotopy
    parameters, or a fifth of the last width when the target is the exact law), at most
    :data:`MAX_REFINEMENTS` times per call: step rejection and recovery. A stage that fails
    beyond recovery ends the path (it leaves no good start for the next one).
    """
    c, good = c0, None
    todo, prev, refinements = list(path), None, 0
    prob = r = None
    while todo:
        h, alpha, w = todo[0]
        args = problem_args(system, options, h, alpha, w)
        x0 = HBProblem(**args).reduce(c)
        prob, r = solve_stage(args, x0, omega, options, records, f"H={h} alpha={alpha:g} width={w:g}", deadline)
        stop = r.status == Status.TIMEOUT
        if r.success or stop or prev is None or refinements >= MAX_REFINEMENTS or prev[0] != h:
            todo.pop(0)
            if np.all(np.isfinite(r.x)) and (r.success or not todo):
                c = prob.expand(r.x, omega)
            if not r.success:
                break
            prev, good = (h, alpha, w), c
            continue
        refinements += 1
        _, a0, w0 = prev
        am = float(np.sqrt(a0 * alpha))
        wm = float(np.sqrt(w0 * w)) if w > 0 else w0 / 5.0
        todo.insert(0, (h, am, wm))
    return PathRun(prob, r, c, good)
