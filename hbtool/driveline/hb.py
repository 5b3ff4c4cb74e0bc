"""Harmonic balance of the driveline cases: solve, metrics, per-output convergence in H.

Thin layer over the generic solver for :class:`~hbtool.model.vehicle.DrivelineCase`: the
mesh metrics are those of the time-domain validator
(:func:`hbtool.results.metrics.driveline_mesh_metrics`), evaluated on the HB orbit with
accelerations from the equation of motion.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from numpy.typing import ArrayLike

from hbtool.driveline.metrics import orbit_mesh_metrics
from hbtool.eom.driveline import DrivelineModel, driveline_model
from hbtool.solvers.hb.solve import HBSolution, doubling_multiplier, solve_period_doubled, solve_periodic

#: Default H levels of the driveline convergence control.
DRIVELINE_LEVELS = (32, 64, 128, 256)


@dataclass(frozen=True, eq=False)
class DrivelineHB:
    """HB result of one driveline case.

    Attributes
    ----------
    model : DrivelineModel
    solution : HBSolution
        The accepted (last) level.
    metrics : dict
        ``{"engaged": {...}, "unloaded": {...}}`` of the accepted level (empty on failure).
    levels : tuple of dict
        Per H level: harmonics, samples, status, success, start, coefficients, iterations,
        wall time and metrics.
    converged_in_h : bool or None
        Whether the outputs settled within the tolerances (None without convergence control).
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
    >>> type(res.model).__name__, res.solution.success, res.converged_in_h, len(res.levels)
    ('DrivelineModel', True, None, 1)
    >>> sorted(res.metrics), res.levels[0]["harmonics"], res.levels[0]["status"]
    (['engaged', 'unloaded'], 12, 'converged')
    """

    model: DrivelineModel
    solution: HBSolution
    metrics: dict[str, dict[str, Any]]
    levels: tuple[dict[str, Any], ...]
    converged_in_h: bool | None
    wall_time_s: float
    unstable_orbit: HBSolution | None = None


def hb_metrics(sol: HBSolution, samples: int | None = None) -> dict[str, dict[str, Any]]:
    """Mesh metrics of an HB solution (EOM accelerations on the orbit).

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.hb import hb_metrics, solve_case
    >>> case = load_vehicle().case("B", "wot", 1800.0)
    >>> sol = solve_case(case, harmonics=12, start="static").solution
    >>> m = hb_metrics(sol, samples=256)
    >>> m["engaged"]["impact"], m["unloaded"]["impact"], round(m["engaged"]["pp_disp"] * 1e6, 2)   # P-P in um
    ('none', 'none', 1.65)
    """
    return orbit_mesh_metrics(sol.system, sol.coefficients, sol.omega, sol.subharmonic, samples)


def _rel(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-300)


def _settled_at_double_h(system, omega, sol, half_gap, disp_rtol, accel_rtol, recs, options) -> bool:
    """Solve the orbit ``sol`` again at 2H (same subharmonic order, warm), record that level
    as a check, and say whether the P-P outputs and impact types stayed within tolerance."""
    h2 = 2 * sol.harmonics
    chk = solve_periodic(
        system,
        omega,
        harmonics=h2,
        subharmonic=sol.subharmonic,
        initial=sol.coefficients,
        **{k: v for k, v in options.items() if k != "samples"},
    )
    met = hb_metrics(sol)
    mc = hb_metrics(chk) if chk.success else {}
    recs.append(
        {
            "harmonics": h2,
            "samples": chk.samples,
            "status": chk.status,
            "success": chk.success,
            "start": chk.start,
            "coefficients": chk.coefficients,
            "iterations": chk.iterations,
            "wall_time_s": chk.wall_time_s,
            "metrics": mc,
            "subharmonic": sol.subharmonic,
            "check_only": True,
        }
    )
    return bool(mc) and all(
        _rel(met[k]["pp_disp"], mc[k]["pp_disp"]) < disp_rtol
        and _rel(met[k]["pp_accel"], mc[k]["pp_accel"]) < accel_rtol
        and met[k]["impact"] == mc[k]["impact"]
        for k in ("engaged", "unloaded")
    )


def solve_case(
    case,
    *,
    harmonics: int | None = 128,
    levels: tuple[int, ...] | None = None,
    disp_rtol: float = 5e-3,
    accel_rtol: float = 3e-2,
    initial: ArrayLike | None = None,
    start: str = "auto",
    validate: bool = False,
    period_doubling: bool = False,
    **options: Any,
) -> DrivelineHB:
    """HB steady state of a driveline case, optionally with convergence control in H.

    Parameters
    ----------
    case : DrivelineCase
    harmonics : int, optional
        H of a single solve (ignored when ``levels`` is given).
    levels : tuple of int, optional
        Convergence control: solve at each H in turn (warm-started) until the P-P
        deflections of both meshes change by less than ``disp_rtol`` and the P-P
        accelerations by less than ``accel_rtol`` between two levels, and the impact types
        agree. If the first (coarse) level fails from a cold start, the top level is
        solved from the solver's time-domain warm-up instead and checked against the level
        below it.
    disp_rtol, accel_rtol : float
        Relative tolerances of the convergence control.
    initial : array_like, shape (5, P'), optional
        Warm start.
    start : str
        Cold-start mode of :func:`~hbtool.solvers.hb.solve.solve_periodic`.
    validate : bool
        Time-domain guard on the first level (cold start) and on the accepted level.
    period_doubling : bool
        When the accepted T-periodic orbit is unstable with a multiplier below -1 (Hill's
        method, 16 harmonics), solve the period-2 orbit next to it
        (:func:`~hbtool.solvers.hb.solve.solve_period_doubled`, H doubled, with the
        time-domain guard) and return that one if it is confirmed; with ``levels``, its
        convergence in H is then checked against a solve at twice its H (recorded as a
        ``check_only`` level, and what ``converged_in_h`` reports).
    **options
        Passed to :func:`~hbtool.solvers.hb.solve.solve_periodic` (``jacobian`` defaults
        to ``"auto"`` here).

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
    >>> [(lev["harmonics"], lev["status"]) for lev in res.levels], res.converged_in_h
    ([(12, 'converged'), (24, 'converged')], False)
    >>> res.solution.harmonics, {k: m["impact"] for k, m in res.metrics.items()}
    (24, {'engaged': 'none', 'unloaded': 'none'})
    """
    t0 = time.perf_counter()
    # the paper's friction switch (s_C = 1e3) leaves the exact Jacobian nearly blind where
    # it stalls; "auto" retries such a stage with sampling-resolved slopes (measured on
    # A-WOT, warm start 1 % faster at H = 128: fails on "exact", converges on "auto")
    options.setdefault("jacobian", "auto")
    model = driveline_model(case)
    half_gap = 0.5 * case.driveline.mesh.backlash
    om = model.firing_omega
    hs = tuple(levels) if levels else (int(harmonics),)
    recs: list[dict[str, Any]] = []
    guess = initial
    sol = None
    prev = None
    settled = None
    for i, h in enumerate(hs):
        last = i == len(hs) - 1
        # the time-domain fallback of a cold start belongs to the top level (impacting orbits
        # have no nearby solution at coarse H), so the first of several levels tries the
        # static homotopy only
        first_start = "static" if (guess is None and start == "auto" and len(hs) > 1) else start
        sol = solve_periodic(
            model.system,
            om,
            harmonics=h,
            initial=guess,
            start=first_start,
            validate=validate and (guess is None or last),
            **options,
        )
        met = hb_metrics(sol) if sol.success else {}
        recs.append(
            {
                "harmonics": h,
                "samples": sol.samples,
                "status": sol.status,
                "success": sol.success,
                "start": sol.start,
                "coefficients": sol.coefficients,
                "iterations": sol.iterations,
                "wall_time_s": sol.wall_time_s,
                "metrics": met,
            }
        )
        if not sol.success:
            if i == 0 and initial is None and start == "auto" and len(hs) > 1:
                # impacting orbits need many harmonics: a coarse level may have no nearby
                # solution at all. Restart at the top level from the time-domain warm-up
                # (started on the coarse homotopy orbit) and check convergence against the
                # level below it instead.
                t_fb = time.perf_counter()
                top = solve_periodic(model.system, om, harmonics=hs[-1], start="auto", validate=validate, **options)
                met = hb_metrics(top) if top.success else {}
                recs.append(
                    {
                        "harmonics": hs[-1],
                        "samples": top.samples,
                        "status": top.status,
                        "coefficients": top.coefficients,
                        "success": top.success,
                        "start": top.start,
                        "iterations": top.iterations,
                        "wall_time_s": time.perf_counter() - t_fb,
                        "metrics": met,
                    }
                )
                sol = top
                if top.success:
                    below = solve_periodic(model.system, om, harmonics=hs[-2], initial=top.coefficients, **options)
                    mb = hb_metrics(below) if below.success else {}
                    recs.append(
                        {
                            "harmonics": hs[-2],
                            "samples": below.samples,
                            "status": below.status,
                            "coefficients": below.coefficients,
                            "success": below.success,
                            "start": below.start,
                            "iterations": below.iterations,
                            "wall_time_s": below.wall_time_s,
                            "metrics": mb,
                            "check_only": True,
                        }
                    )
                    settled = bool(mb) and all(
                        _rel(met[k]["pp_disp"], mb[k]["pp_disp"]) < disp_rtol
                        and _rel(met[k]["pp_accel"], mb[k]["pp_accel"]) < accel_rtol
                        and met[k]["impact"] == mb[k]["impact"]
                        for k in ("engaged", "unloaded")
                    )
            break
        guess = sol.coefficients
        if prev is not None and levels:
            ok = all(
                _rel(met[k]["pp_disp"], prev[k]["pp_disp"]) < disp_rtol
                and _rel(met[k]["pp_accel"], prev[k]["pp_accel"]) < accel_rtol
                and met[k]["impact"] == prev[k]["impact"]
                for k in ("engaged", "unloaded")
            )
            if ok:
                settled = True
                if validate and sol.validation is None:
                    sol = solve_periodic(model.system, om, harmonics=h, initial=guess, validate=True, **options)
                break
        prev = met
    if levels and settled is None:
        settled = False
    unstable = None
    if period_doubling and sol is not None and sol.success and sol.subharmonic == 1:
        fl = sol.floquet(16)
        mu = doubling_multiplier(fl)
        if not fl.stable and mu > 1.0:
            pd = solve_period_doubled(
                sol, max_multiplier=mu, validate=True, **{k: v for k, v in options.items() if k != "samples"}
            )
            recs.append(
                {
                    "harmonics": pd.harmonics,
                    "samples": pd.samples,
                    "status": pd.status,
                    "success": pd.success,
                    "start": pd.start,
                    "coefficients": pd.coefficients,
                    "iterations": pd.iterations,
                    "wall_time_s": pd.wall_time_s,
                    "metrics": hb_metrics(pd) if pd.success else {},
                    "subharmonic": 2,
                }
            )
            if pd.success:
                unstable, sol = sol, pd
                if levels:
                    # the T-orbit's convergence control says nothing about the period-2 orbit:
                    # check it against 2H of omega/2 (B-coast: its unloaded P-P acceleration
                    # still changes by several per cent there)
                    settled = _settled_at_double_h(model.system, om, pd, half_gap, disp_rtol, accel_rtol, recs, options)
    metrics = hb_metrics(sol) if sol is not None and sol.success else {}
    return DrivelineHB(model, sol, metrics, tuple(recs), settled, time.perf_counter() - t0, unstable)
