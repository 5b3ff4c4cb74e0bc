"""``hbtool simulate``: time-domain steady state of one driveline case."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from hbtool.cli.common import (
    add_case_options,
    add_model_options,
    add_wall_time_option,
    case_from_args,
    check_memory,
    period_bar,
    positive_seconds,
    print_json,
    save_dataset,
    save_plot,
)

if TYPE_CHECKING:
    from hbtool.eom.driveline import DrivelineModel
    from hbtool.model.vehicle import DrivelineCase
    from hbtool.solvers.timedomain import TimeDomainResult


def register(sub: Any) -> None:
    """Add the ``simulate`` parser to the subcommands ``sub``."""
    p = sub.add_parser(
        "simulate",
        help="time-domain steady state of one case (the validator)",
        description="Integrate the nonlinear driveline from its static equilibrium until the response "
        "is periodic, then report the mesh metrics of the steady window (SI units: m, m/s^2).",
        epilog="example: hbtool simulate --clutch B --condition wot --rpm 1800 --json --plot b.png",
    )
    add_case_options(p)
    add_model_options(p)
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--plot", metavar="FILE.png", help="write the Figures 7-12 style plot")
    p.add_argument("--out", metavar="FILE.nc", help="write the steady window as NetCDF")
    p.add_argument("--rtol", type=float, default=None, help="integrator relative tolerance (default 1e-7)")
    p.add_argument(
        "--atol", type=float, default=None, help="absolute tolerance relative to the coordinate scales (default: rtol)"
    )
    p.add_argument(
        "--periodicity-tol",
        type=float,
        default=None,
        help="scaled period-to-period difference that counts as periodic (default 1e-3)",
    )
    p.add_argument("--max-periods", type=int, default=600, help="give up after this many periods (default 600)")
    p.add_argument("--max-period-multiple", type=int, default=4, help="largest period multiple tried (default 4)")
    p.add_argument("--samples-per-period", type=int, default=None, help="output samples per period (default 2048)")
    p.add_argument("--method", default="odeint", help="odeint (LSODA, default), LSODA, DOP853, RK45, Radau, BDF")
    add_wall_time_option(p, "the run then stops with status timeout (exit 1), its last periods reported as transient")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--check-tolerance",
        action="store_true",
        help="continue the steady state with 100x tighter tolerances until periodic again and report "
        "how much the metrics move (near-grazing orbits can be tolerance-sensitive)",
    )
    p.set_defaults(func=run)


#: Relative change of a P-P metric under 100x tighter tolerances above which a steady state
#: is reported as tolerance-sensitive.
SENSITIVE_CHANGE = 0.05


def tolerance_check(case, model, res, metrics, max_periods: int) -> dict[str, Any]:
    """The ``"tolerance_check"`` object of ``hbtool simulate --check-tolerance``."""
    from hbtool.driveline.metrics import window_metrics
    from hbtool.solvers.timedomain import refine_steady_state

    tight = refine_steady_state(model.system, res, factor=100.0, max_periods=max_periods)
    out: dict[str, Any] = {
        "rtol": tight.settings["rtol"],
        "periodicity_tol": tight.settings["periodicity_tol"],
        "status": tight.status,
        "periods": tight.periods_simulated,
        "wall_time_s": tight.wall_time_s,
    }
    if not (tight.success and tight.t.size and metrics):
        out["sensitive"] = None
        return out
    m2 = window_metrics(model.system, tight)
    change = {
        k: {q: abs(m2[k][q] / metrics[k][q] - 1.0) if metrics[k][q] else float("inf") for q in ("pp_disp", "pp_accel")}
        for k in m2
    }
    same = all(m2[k]["impact"] == metrics[k]["impact"] for k in m2)
    out.update(
        {
            "engaged": m2["engaged"],
            "unloaded": m2["unloaded"],
            "relative_change": change,
            "impact_types_same": same,
            "sensitive": (not same) or any(v > SENSITIVE_CHANGE for c in change.values() for v in c.values()),
        }
    )
    return out


def simulate_case(
    case: DrivelineCase, args: argparse.Namespace
) -> tuple[DrivelineModel, TimeDomainResult, dict[str, dict[str, Any]]]:
    """Run the steady-state simulation of ``case`` with the options of ``args``.

    Returns (model, result, metrics) where metrics is ``{"engaged": ..., "unloaded": ...}``
    or ``{}`` when the integration failed.
    """
    from hbtool.driveline.metrics import window_metrics
    from hbtool.eom.driveline import driveline_model
    from hbtool.solvers import timedomain as td

    kw = {
        "rtol": td.DEFAULT_RTOL if args.rtol is None else args.rtol,
        "atol": args.atol,
        "periodicity_tol": td.DEFAULT_PERIODICITY_TOL if args.periodicity_tol is None else args.periodicity_tol,
        "max_periods": args.max_periods,
        "max_period_multiple": args.max_period_multiple,
        "samples_per_period": td.DEFAULT_SAMPLES if args.samples_per_period is None else args.samples_per_period,
        "method": args.method,
        "max_wall_time": positive_seconds(args.max_wall_time, "--max-wall-time"),
    }
    # the integration grid of a chunk and the windows kept: about (chunk + 2 x multiple) periods
    # of 2n states (n <= 6 inertias), a few copies each
    samples, multiple = kw["samples_per_period"], max(args.max_period_multiple, 1)
    check_memory("--samples-per-period", samples, 4 * 8 * 2 * 6 * (8 + 2 * min(multiple, 4)), "sample")
    check_memory("--max-period-multiple", multiple, 4 * 8 * 2 * 6 * (8 / multiple + 2) * samples, "period multiple")
    model = driveline_model(case)
    update, close = period_bar(args.max_periods, case.label, args.no_progress or args.json)
    try:
        res = td.simulate_steady_state(model.system, model.firing_omega, progress=update, **kw)
    finally:
        close()
    return model, res, window_metrics(model.system, res)


def run(args: argparse.Namespace) -> int:
    """Handler of ``hbtool simulate``; exit code 0 for a periodic steady state, 1 when the
    integration failed or no period was found (the metrics are then of the transient's last
    periods, and say so: ``"window": "transient"``)."""
    case = case_from_args(args)
    model, res, metrics = simulate_case(case, args)
    label = case.label
    if args.out and res.t.size:
        from hbtool.results.timeseries import to_dataset

        ds = to_dataset(
            res,
            system=model.system,
            label=label,
            metrics=metrics,
            attrs={"clutch": case.clutch.name, "condition": case.operating.condition, "rpm": case.operating.rpm},
        )
        save_dataset(ds, args.out)
    if args.plot:
        from hbtool.plots.timedomain import timedomain_plot

        fig = timedomain_plot(
            res, model.system, 0.5 * case.driveline.mesh.backlash, title=f"{label}: {res.status}", metrics=metrics
        )
        save_plot(fig, args.plot)
    out = {
        "clutch": case.clutch.name,
        "condition": case.operating.condition,
        "rpm": case.operating.rpm,
        "periodic": res.periodic,
        "period_multiple": res.period_multiple,
        # what the metrics describe: the steady state, or the last periods of a transient
        "window": "steady" if res.periodic else ("transient" if metrics else None),
        "engaged": metrics.get("engaged"),
        "unloaded": metrics.get("unloaded"),
        "periods_simulated": res.periods_simulated,
        "wall_time_s": res.wall_time_s,
        "status": res.status,
        "message": res.message,
    }
    if args.check_tolerance and res.periodic:
        out["tolerance_check"] = tolerance_check(case, model, res, metrics, args.max_periods)
    if args.json:
        print_json(out)
    else:
        print(f"{label}: {res.message}; {res.periods_simulated} periods in {res.wall_time_s:.1f} s")
        if metrics and not res.periodic:
            print("NOT a steady state: the metrics below are of the transient's last periods")
        if metrics:
            print(
                f"{'mesh':9s} {'P-P accel [m/s^2]':>18s} {'P-P disp [m]':>13s} {'min [m]':>11s} "
                f"{'max [m]':>11s}  impact (per period)"
            )
            for name, m in metrics.items():
                print(
                    f"{name:9s} {m['pp_accel']:18.4g} {m['pp_disp']:13.4g} {m['min_disp']:11.4g} "
                    f"{m['max_disp']:11.4g}  {m['impact']} ({m['impacts_per_period']:g})"
                )
        tc = out.get("tolerance_check")
        if tc is not None:
            if tc["sensitive"] is None:
                print(f"tolerance check (rtol {tc['rtol']:.0e}): {tc['status']} after {tc['periods']} periods")
            else:
                worst = max(v for c in tc["relative_change"].values() for v in c.values())
                verdict = "SENSITIVE: trust the tighter run" if tc["sensitive"] else "insensitive"
                print(
                    f"tolerance check (rtol {tc['rtol']:.0e}, {tc['periods']} periods, {tc['wall_time_s']:.1f} s): "
                    f"largest P-P change {100 * worst:.2f} %, {verdict}"
                )
    return 0 if res.success else 1
