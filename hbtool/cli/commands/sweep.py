"""``hbtool sweep``: engine-speed sweep of one clutch and condition by HB continuation, or by the
exact piecewise-linear solver (``--solver exact``)."""

from __future__ import annotations

import os

from hbtool.cli.common import (
    add_model_options,
    add_wall_time_option,
    check_speed,
    load_vehicle_from_args,
    parse_range,
    positive_seconds,
    print_json,
    progress_bar,
    save_dataset,
    save_plot,
)
from hbtool.exceptions import ModelError


def register(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="engine-speed sweep: rattle zones, stability, bifurcations",
        description="Trace the periodic response over engine speed by harmonic balance (AFT, exact contact "
        "laws) and pseudo-arc-length continuation, with stability and bifurcation detection; report where "
        "each gear pair rattles, its band edges located. A sweep that stops early, or is interrupted "
        "(Ctrl-C), keeps and writes every point computed. --solver exact: the same branches without "
        "harmonic truncation, by shooting on the exact period map (docs/sweeps.md).",
        epilog="example: hbtool sweep --clutch B --condition wot --rpm 1000:4000 --plot sweep.png --out sweep.nc",
    )
    _add_solver_options(p)
    p.add_argument("--clutch", default="A", help="clutch name from the config (default: A)")
    p.add_argument("--condition", default="wot", help="wot or coast (default: wot)")
    p.add_argument("--rpm", default="1000:4000", metavar="LO:HI", help="engine-speed range [r/min] (default 1000:4000)")
    add_model_options(p)
    p.add_argument("--harmonics", type=int, default=128, help="harmonics H of the firing frequency (default 128)")
    p.add_argument("--samples", type=int, default=None, help="AFT samples N (default 32 H)")
    p.add_argument(
        "--harmonics-min",
        type=int,
        default=None,
        metavar="HMIN",
        help="choose H per stretch between HMIN and --harmonics: the lowest whose P-P deflections and impact "
        "types agree with the next level's within --harmonics-rtol (default: H = --harmonics throughout)",
    )
    p.add_argument(
        "--harmonics-rtol",
        type=float,
        default=0.01,
        metavar="REL",
        help="relative change of the P-P deflections between levels of H under which the lower is used "
        "(with --harmonics-min; default 0.01)",
    )
    p.add_argument(
        "--friction-rate",
        type=float,
        default=None,
        help="rate scale of the clutch friction switches (1 = the paper's s_C; default 0.1 with hb, 1 with exact)",
    )
    p.add_argument(
        "--contact-width",
        type=float,
        default=0.0,
        metavar="REL",
        help="softplus smoothing of both contact laws relative to b/2 (default 0: exact; smoothing "
        "changes the unloaded pair's impact type near grazing, see docs)",
    )
    p.add_argument("--no-stability", action="store_true", help="skip the Floquet multipliers and bifurcation detection")
    p.add_argument(
        "--stability-method",
        choices=("sampled-monodromy", "hill"),
        default="sampled-monodromy",
        help="Floquet multipliers at every point: the sampled monodromy (default) or Hill's method",
    )
    p.add_argument(
        "--period-doubling",
        action="store_true",
        help="at every period doubling of the T-periodic branch, trace the branch of twice the period "
        "(HB branch switching; with --solver exact, shooting on the two-period map) with its stability "
        "and rattle bands",
    )
    p.add_argument(
        "--non-periodic-periods",
        type=int,
        default=0,
        metavar="N",
        help="where no traced response is stable, run the time domain N periods from the unstable orbit and "
        "take its verdict (default 0: none)",
    )
    p.add_argument(
        "--no-events",
        action="store_true",
        help="do not locate the rattle-band edges (grazing) by bisection; edges fall on the points",
    )
    p.add_argument(
        "--stretches",
        type=int,
        default=1,
        metavar="K",
        help="cut the range into K stretches of equal span, each traced from its own start point and "
        "joined where they meet (default 1)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="W",
        help="processes tracing the stretches at once (default: the cores, at most K); the points depend on "
        "--stretches only",
    )
    p.add_argument(
        "--check-points", type=int, default=4, help="points re-solved at 2H to check convergence (default 4)"
    )
    p.add_argument("--out", metavar="FILE.nc", help="write the sweep as NetCDF")
    p.add_argument("--plot", metavar="FILE.png", help="write the figure")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    add_wall_time_option(p, "the sweep then stops with status timeout, every point kept")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _add_solver_options(p) -> None:
    """``--solver`` and the exact solver's ``--steps``."""
    p.add_argument(
        "--solver",
        choices=("hb", "exact"),
        default="hb",
        help="hb: harmonic balance (default); exact: the exact piecewise-linear solver (the T-branch and, "
        "with --period-doubling, the period-2 branches; no period-4 branches, non-periodic verdicts or check in H)",
    )
    p.add_argument("--steps", type=int, default=None, help="--solver exact: samples per period (default 2048)")
    p.add_argument(
        "--knots",
        choices=("default", "fine"),
        default=None,
        help="--solver exact: knots of the clutch's tanh switches (default: 13 within 3.5/s_C; fine: 89 within "
        "5.5/s_C, for orbits whose pair separates by nanometres, docs/sweeps.md)",
    )


def run(args) -> int:
    from hbtool.analysis.sweep import SweepOptions, sweep_case, sweep_summary
    from hbtool.analysis.sweep.summary import rattle_text

    lo, hi = parse_range(args.rpm, "--rpm")
    check_speed(lo), check_speed(hi)
    if args.solver == "exact":
        return run_exact(args, lo, hi)
    if args.steps is not None or args.knots is not None:
        raise ModelError("--steps and --knots are options of --solver exact (HB's samples: --samples)")
    if args.friction_rate is None:
        args.friction_rate = 0.1
    opt = SweepOptions(
        harmonics=args.harmonics,
        samples=args.samples,
        harmonics_min=args.harmonics_min,
        harmonics_rtol=args.harmonics_rtol,
        friction_rate=args.friction_rate,
        contact_width=args.contact_width,
        stability=not args.no_stability,
        stability_method=args.stability_method,
        locate_events=not args.no_events,
        period_doubling=args.period_doubling,
        non_periodic_periods=args.non_periodic_periods,
        stretches=args.stretches,
        check_points=args.check_points,
        max_wall_time=positive_seconds(args.max_wall_time, "--max-wall-time"),
    )
    workers = min(os.cpu_count() or 1, opt.stretches) if args.workers is None else args.workers
    vehicle = load_vehicle_from_args(args)
    case = vehicle.case(args.clutch, args.condition, lo)
    update, close = progress_bar(lo, hi, f"{args.clutch}-{args.condition}", args.no_progress)
    try:
        res = sweep_case(case, lo, hi, opt, progress=update, labels={"clutch": args.clutch}, workers=workers)
    finally:
        close()
    ds = res.dataset
    _write(ds, args)
    summary = sweep_summary(ds)
    if args.json:
        print_json(summary)
    else:
        hs = ", ".join(str(h) for h in summary["harmonics_used"])
        print(
            f"{args.clutch}-{args.condition} {lo:g}-{hi:g} r/min: {res.status} ({res.message}); "
            f"{summary['points']} points, H = {hs or summary['harmonics']}, {res.wall_time_s:.1f} s"
        )
        for mesh, bands in summary["rattle"].items():
            text = ", ".join(rattle_text(b) for b in bands) or "no impacts"
            print(f"  {mesh:9s}: {text}")
        if ds.attrs.get("stability_method", "none") != "none":
            text = (
                ", ".join(
                    f"{b['rpm_from']:.0f}-{b['rpm_to']:.0f} r/min (|mu| <= {b['max_multiplier']:.2f}"
                    f"{', marginal' if b['marginal'] else ''})"
                    for b in summary["unstable"]
                )
                or "none"
            )
            print(f"  unstable : {text}")
        for b in summary["bifurcations"]:
            print(f"  {b['type']:16s} at {b['rpm']:.1f} r/min")
        if summary["gaps"]:
            print(f"  {len(summary['gaps'])} short gaps bridged by direct solves (see the dataset's gaps_rpm)")
    if res.status == "interrupted":
        return 130
    return 0 if res.success else 1


def _write(ds, args) -> None:
    """The sweep's NetCDF (``--out``) and figure (``--plot``), either solver."""
    if args.out:
        save_dataset(ds, args.out)
    if args.plot and ds.sizes["point"]:
        from hbtool.plots.sweep import sweep_plot

        save_plot(sweep_plot(ds), args.plot)


def run_exact(args, lo: float, hi: float) -> int:
    """``--solver exact``: :func:`hbtool.analysis.sweep.exact.exact_sweep`."""
    from hbtool.analysis.sweep.exact import exact_summary, exact_sweep
    from hbtool.driveline.piecewise import KNOT_SETS

    hb_only = {
        "--samples": args.samples is not None,
        "--harmonics-min": args.harmonics_min is not None,
        "--contact-width": args.contact_width != 0.0,
        "--stretches": args.stretches != 1,
        "--workers": args.workers is not None,
        "--non-periodic-periods": args.non_periodic_periods != 0,
        "--no-stability": args.no_stability,
    }
    given = [k for k, v in hb_only.items() if v]
    if given:
        raise ModelError(f"{', '.join(given)}: options of the HB sweep, not of --solver exact (docs/sweeps.md)")
    vehicle = load_vehicle_from_args(args)
    case = vehicle.case(args.clutch, args.condition, lo)
    rate = 1.0 if args.friction_rate is None else args.friction_rate
    budget = positive_seconds(args.max_wall_time, "--max-wall-time")
    update, close = progress_bar(lo, hi, f"{args.clutch}-{args.condition} (exact)", args.no_progress)
    try:
        ds = exact_sweep(case, lo, hi, friction_rate=rate, steps=args.steps or 2048, locate_events=not args.no_events,
                         max_wall_time=budget, progress=update, period_doubling=args.period_doubling,
                         switch_offsets=KNOT_SETS[args.knots or "default"])  # fmt: skip
    finally:
        close()
    ds.attrs.update({"clutch": args.clutch, "condition": args.condition, "harmonics": "none (exact)"})
    _write(ds, args)
    summary = exact_summary(ds)
    if args.json:
        print_json(summary)
    else:
        print(
            f"{args.clutch}-{args.condition} {lo:g}-{hi:g} r/min (exact solver): {summary['status']} "
            f"({summary['message']}); {summary['points']} points, {summary['wall_time_s']:.1f} s"
        )
        for mesh, found in summary["rattle"].items():
            text = ", ".join(f"{b['rpm_from']:.1f}-{b['rpm_to']:.1f} r/min {b['impact']}" for b in found)
            print(f"  {mesh:9s}: {text or 'no impacts'}")
        text = ", ".join(f"{b['rpm_from']:.1f}-{b['rpm_to']:.1f} r/min" for b in summary["unstable"])
        print(f"  unstable : {text or 'none'}")
        for b in summary["bifurcations"]:
            print(f"  {b['type']:16s} at {b['rpm']:.1f} r/min")
        if summary["gaps"]:
            print(f"  {len(summary['gaps'])} gaps bridged (see the dataset's gaps_rpm)")
        for b in summary["period_doubled"]:
            stable = ", ".join(f"{s['rpm_from']:.1f}-{s['rpm_to']:.1f}" for s in b["stable"]) or "nowhere"
            print(f"  period-2 branch from {b['from_rpm']:.1f} r/min: {b['status']} ({b['points']} points), "
                  f"stable {stable}")  # fmt: skip
    if summary["status"] == "interrupted":
        return 130
    return 0 if summary["status"] == "complete" else 1
