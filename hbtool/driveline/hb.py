"""Harmonic balance of the driveline cases: solve, metrics, per-output convergence in H.

Thin layer over the generic solver for :class:`~hbtool.model.vehicle.DrivelineCase`: the
mesh metrics are those of the time-domain validator
(:func:`hbtool.driveline.metrics.orbit_mesh_metrics`: the contact metrics by element),
evaluated on the HB orbit with accelerations from the equation of motion; the convergence
control is the generic level loop of :mod:`hbtool.solvers.hb.convergence`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

from numpy.typing import ArrayLike

from hbtool.driveline.metrics import orbit_mesh_metrics
from hbtool.eom.driveline import DrivelineModel, driveline_model
from hbtool.solvers.hb.convergence import ConvergenceResult, HLevel, between_levels, converge_levels
from hbtool.solvers.hb.doubling import doubling_multiplier, solve_period_doubled
from hbtool.solvers.hb.solve import HBOptions, HBSolution, solve_periodic
from hbtool.status import Status

#: Default H levels of the driveline convergence control.
DRIVELINE_LEVELS = (32, 64, 128, 256)
#: Relative tolerances of the driveline convergence control: P-P deflections and P-P
#: accelerations of both pairs between two levels (impact types must be the same).
H_TOLERANCES = {"pp_disp": 5e-3, "pp_accel": 3e-2}


@dataclass(frozen=True, eq=False)
class DrivelineHB:
    """HB result of one driveline case.

    Attributes
    ----------
    model : DrivelineModel
    solution : HBSolution
        The accepted level (the period-2 orbit when ``period_doubling`` replaced the T-orbit).
    metrics : dict
        ``{"engaged": {...}, "unloaded": {...}}`` of the accepted level (empty on failure).
    levels : tuple of HLevel
        Every solve, in order, with its role: ``"level"`` (convergence control),
        ``"fallback"`` (the top level from the time-domain warm-up after the coarse level
        failed), ``"check"`` (a solve that only checks the one before, at another H),
        ``"period-2"`` (the period-doubled orbit).
    converged_in_h : bool or None
        Whether the outputs settled within the tolerances (None without convergence control).
    status : Status
        The accepted solution's status (``converged`` is ``success``).
    message : str
        The solution's message, and the convergence control's verdict.
    wall_time_s : float
        Everything included (cold start, all levels, validation, period doubling).
    unstable_orbit : HBSolution or None
        With ``period_doubling``: the T-periodic orbit that Hill's method found unstable by
        period doubling, when ``solution`` is the period-2 orbit that replaced it.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.hb import solve_case
    >>> case = load_vehicle().case("B", "wot", 1800.0)
    >>> res = solve_case(case, harmonics=12, start="static")
    >>> type(res.model).__name__, res.success, res.status, res.converged_in_h, len(res.levels)
    ('DrivelineModel', True, 'converged', None, 1)
    >>> sorted(res.metrics), res.levels[0].harmonics, res.levels[0].status
    (['engaged', 'unloaded'], 12, 'converged')
    """

    model: DrivelineModel
    solution: HBSolution
    metrics: dict[str, dict[str, Any]]
    levels: tuple[HLevel, ...]
    converged_in_h: bool | None
    status: Status
    message: str
    wall_time_s: float
    unstable_orbit: HBSolution | None = None

    @property
    def success(self) -> bool:
        """The accepted solution converged (and, when validated, was confirmed)."""
        return self.status.success


def hb_metrics(sol: HBSolution, samples: int | None = None) -> dict[str, dict[str, Any]]:
    """Mesh metrics of an HB solution (EOM accelerations on the orbit; empty when not finite).

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.hb import hb_metrics, solve_case
    >>> sol = solve_case(load_vehicle().case("B", "wot", 1800.0), harmonics=12, start="static").solution
    >>> m = hb_metrics(sol, samples=256)
    >>> m["engaged"]["impact"], m["unloaded"]["impact"], round(m["engaged"]["pp_disp"] * 1e6, 2)   # P-P in um
    ('none', 'none', 1.65)
    """
    return orbit_mesh_metrics(sol.system, sol.coefficients, sol.omega, sol.subharmonic, samples)


def check_at_double_h(sol: HBSolution, tolerances: dict = H_TOLERANCES, **overrides: Any) -> ConvergenceResult:
    """Solve the orbit ``sol`` again at 2H (same subharmonic order, warm) and compare the P-P
    outputs and impact types: the convergence check of an orbit that no level loop produced
    (the period-2 orbit). Its second level has role ``"check"``.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.hb import check_at_double_h, solve_case
    >>> sol = solve_case(load_vehicle().case("B", "wot", 1800.0), harmonics=12, start="static").solution
    >>> chk = check_at_double_h(sol)           # 12 -> 24 still moves the P-P accelerations by > 3 %
    >>> chk.status, [(lv.harmonics, lv.role) for lv in chk.levels], chk.solution is sol
    ('not_settled', [(12, 'level'), (24, 'check')], True)
    """
    over = {k: v for k, v in overrides.items() if k != "samples"}

    def solve(h: int, previous: HBSolution) -> HBSolution:
        return solve_periodic(
            sol.system,
            sol.omega,
            sol.options,
            harmonics=h,
            subharmonic=sol.subharmonic,
            initial=previous.coefficients,
            samples=None,
            validate=False,
            **over,
        )

    return converge_levels(
        (sol.harmonics, 2 * sol.harmonics),
        solve,
        hb_metrics,
        between_levels(tolerances),
        first=sol,
        roles=("level", "check"),
    )


def solve_case(
    case,
    options: HBOptions | None = None,
    *,
    levels: tuple[int, ...] | None = None,
    tolerances: dict = H_TOLERANCES,
    initial: ArrayLike | None = None,
    initial_omega: float | None = None,
    period_doubling: bool = False,
    **overrides: Any,
) -> DrivelineHB:
    """HB steady state of a driveline case, optionally with convergence control in H.

    Parameters
    ----------
    case : DrivelineCase
    options : HBOptions, optional
        Of every solve (default: :class:`HBOptions` with ``jacobian="auto"``: the paper's
        friction switch (s_C = 1e3) leaves the exact Jacobian nearly blind where it stalls;
        "auto" retries such a stage with sampling-resolved slopes, measured on A-WOT, warm
        start 1 % faster at H = 128: fails on "exact", converges on "auto"). ``harmonics``
        is the H of a single solve (ignored when ``levels`` is given); ``validate`` the
        time-domain guard on the first level (cold start) and on the accepted level.
    levels : tuple of int, optional
        Convergence control: solve at each H in turn (warm-started) until the outputs of
        both meshes change by less than ``tolerances`` between two levels and the impact
        types agree. If the first (coarse) level fails from a cold start, the top level is
        solved from the solver's time-domain warm-up instead and checked against the level
        below it.
    tolerances : dict
        Relative tolerances of the convergence control (default :data:`H_TOLERANCES`).
    initial : array_like, shape (5, P'), optional
        Warm start.
    initial_omega : float, optional
        Excitation frequency [rad/s] of ``initial`` (see :func:`solve_periodic`).
    period_doubling : bool
        When the accepted T-periodic orbit is unstable with a multiplier below -1 (Hill's
        method, 16 harmonics), solve the period-2 orbit next to it
        (:func:`~hbtool.solvers.hb.doubling.solve_period_doubled`, H doubled, with the
        time-domain guard) and return that one if it is confirmed; with ``levels``, its
        convergence in H is then checked against a solve at twice its H
        (:func:`check_at_double_h`, what ``converged_in_h`` reports).
    **overrides
        Fields of :class:`HBOptions` for this call (``harmonics=128``, ``validate=True``, ...).

    Returns
    -------
    DrivelineHB

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.hb import solve_case
    >>> case = load_vehicle().case("B", "wot", 1800.0)
    >>> res = solve_case(case, levels=(12, 24), start="static")     # convergence control over two levels
    >>> # both levels solve, but the P-P outputs still change by more than 0.5 % / 3 % from H = 12 to 24
    >>> [(lev.harmonics, lev.status) for lev in res.levels], res.converged_in_h
    ([(12, 'converged'), (24, 'converged')], False)
    >>> res.solution.harmonics, {k: m["impact"] for k, m in res.metrics.items()}
    (24, {'engaged': 'none', 'unloaded': 'none'})
    """
    t0 = time.perf_counter()
    if options is None and "jacobian" not in overrides:
        overrides["jacobian"] = "auto"
    opt = HBOptions.build(options, **overrides)
    model = driveline_model(case)
    hs = tuple(int(h) for h in levels) if levels else (opt.harmonics,)
    deadline = t0 + opt.max_wall_time
    study = _levels(model, opt, hs, tolerances, (initial, initial_omega), deadline)
    recs = list(study.levels)
    first = study.levels[0]
    if not first.success and first.status != Status.TIMEOUT and initial is None and opt.start == "auto" and len(hs) > 1:
        study = _fallback(model, opt, hs, tolerances, deadline)
        recs += list(study.levels)
    sol = study.solution
    settled = study.success if levels else None
    if levels and settled and opt.validate and sol.validation is None:
        sol = solve_periodic(
            model.system,
            model.firing_omega,
            opt,
            harmonics=sol.harmonics,
            initial=sol.coefficients,
            validate=True,
            max_wall_time=_left(deadline),
        )
    unstable = None
    budget = replace(opt, max_wall_time=_left(deadline))
    pd, check = _period_doubled(sol, budget, tolerances, bool(levels)) if period_doubling else (None, None)
    if pd is not None:
        recs += [HLevel(pd.harmonics, pd.status, pd.message, pd, hb_metrics(pd) if pd.success else {}, role="period-2")]
        if pd.success:
            unstable, sol = sol, pd
            if check is not None:
                recs += [lv for lv in check.levels if lv.role == "check"]
                settled = check.success
    metrics = hb_metrics(sol) if sol.success else {}
    message = sol.message + ("" if settled is None else f"; convergence in H: {study.message}")
    return DrivelineHB(
        model, sol, metrics, tuple(recs), settled, sol.status, message, time.perf_counter() - t0, unstable
    )


def _left(deadline: float) -> float:
    """Seconds of the budget left for the next solve (a solve always gets a moment, so that an
    exhausted budget ends in a ``timeout`` result rather than an error)."""
    return max(deadline - time.perf_counter(), 1e-3)


def _levels(model, opt: HBOptions, hs, tolerances, start, deadline: float) -> ConvergenceResult:
    """The convergence-control levels: warm-started from the previous one (the first from
    ``start`` = (initial, initial_omega)); the first of several levels tries the static
    homotopy only (the time-domain fallback belongs to the top level: impacting orbits have no
    nearby solution at coarse H); the cold first and the last level are validated when the
    options say so."""
    initial, initial_omega = start

    def solve(h: int, previous: HBSolution | None) -> HBSolution:
        guess = previous.coefficients if previous is not None else initial
        cold = guess is None
        start = "static" if (cold and opt.start == "auto" and len(hs) > 1) else opt.start
        return solve_periodic(
            model.system,
            model.firing_omega,
            opt,
            harmonics=h,
            start=start,
            validate=opt.validate and (cold or h == hs[-1]),
            initial=guess,
            initial_omega=initial_omega if previous is None else None,
            max_wall_time=_left(deadline),
        )

    return converge_levels(hs, solve, hb_metrics, between_levels(tolerances), stop_on_failure=True)


def _fallback(model, opt: HBOptions, hs, tolerances, deadline: float) -> ConvergenceResult:
    """Impacting orbits need many harmonics: a coarse level may have no nearby solution at all.
    The top level from the solver's full cold start (time-domain warm-up fallback), checked
    against the level below it."""

    def solve(h: int, previous: HBSolution | None) -> HBSolution:
        budget = {"max_wall_time": _left(deadline)}
        if previous is None:
            return solve_periodic(model.system, model.firing_omega, opt, harmonics=h, start="auto", **budget)
        return solve_periodic(
            model.system, model.firing_omega, opt, harmonics=h, initial=previous.coefficients, validate=False, **budget
        )

    return converge_levels(
        (hs[-1], hs[-2]),
        solve,
        hb_metrics,
        between_levels(tolerances),
        stop_on_failure=True,
        roles=("fallback", "check"),
    )


def _period_doubled(sol: HBSolution, opt: HBOptions, tolerances, check_h: bool):
    """The period-2 orbit next to ``sol`` if Hill's method finds it unstable by period doubling,
    and (``check_h``) its check at twice its H; (None, None) when that does not apply."""
    if not (sol.success and sol.subharmonic == 1):
        return None, None
    fl = sol.floquet(16)
    mu = doubling_multiplier(fl)
    if fl.stable or not mu > 1.0:
        return None, None
    pd = solve_period_doubled(sol, max_multiplier=mu, validate=True, **_solve_options(opt))
    # the T-orbit's convergence control says nothing about the period-2 orbit: check it
    # against 2H of omega/2 (B-coast: its unloaded P-P acceleration still changes by several
    # per cent there)
    check = check_at_double_h(pd, tolerances, **_solve_options(opt)) if (pd.success and check_h) else None
    return pd, check


def _solve_options(opt: HBOptions) -> dict[str, Any]:
    """The options a follow-up solve at another H or order inherits (not H, N, nu)."""
    keep = (
        "condense",
        "jacobian",
        "linear_solver",
        "tol",
        "max_iter",
        "validate_periods",
        "drift_tol",
        "contact_rtol",
        "max_wall_time",
    )
    return {k: getattr(opt, k) for k in keep}
