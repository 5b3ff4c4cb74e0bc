"""``hbtool map``: rattle map over engine speed x a design parameter."""

from __future__ import annotations

import numpy as np

from hbtool.cli.common import (
    add_model_options,
    add_wall_time_option,
    case_builder,
    check_memory,
    check_speed,
    count_bar,
    parse_range,
    positive_seconds,
    print_json,
    save_dataset,
    save_plot,
    vary_key,
)
from hbtool.exceptions import ModelError


def register(sub) -> None:
    p = sub.add_parser(
        "map",
        help="rattle map: engine speed x a design parameter",
        description="Run one engine-speed sweep (as `hbtool sweep`) per value of a config key and map the "
        "impact type of the unloaded and engaged pairs over (engine speed, value).",
        epilog="example: hbtool map --clutch C --condition wot --rpm 2000:2600 "
        "--vary clutch.C.stiffness[3] --range 400:850 --values 4 --plot map.png",
    )
    p.add_argument("--clutch", default="A", help="clutch name from the config (default: A)")
    p.add_argument("--condition", default="wot", help="wot or coast (default: wot)")
    p.add_argument("--rpm", default="1000:4000", metavar="LO:HI", help="engine-speed range [r/min]")
    p.add_argument(
        "--vary",
        required=True,
        metavar="KEY",
        help="dotted config key (as for --set), e.g. driveline.inertia.flywheel, or load: the WOT engine load",
    )
    p.add_argument("--range", required=True, metavar="LO:HI", help="values of KEY")
    p.add_argument("--values", type=int, default=5, help="number of values of KEY (default 5)")
    add_model_options(p)
    p.add_argument("--harmonics", type=int, default=128, help="harmonics H (default 128)")
    p.add_argument("--no-stability", action="store_true", help="skip Hill's method in the sweeps")
    p.add_argument(
        "--period-doubling",
        action="store_true",
        help="trace the period-2 branches from the period doublings, so that the map shows their rattle "
        "where the T-periodic orbit is unstable",
    )
    p.add_argument(
        "--boundaries",
        action="store_true",
        help="also continue the first sweep's band edges and doublings over the range (hbtool boundary "
        "from that sweep) and draw them over the map",
    )
    p.add_argument("--out", metavar="FILE.nc", help="write the map as NetCDF")
    p.add_argument("--plot", metavar="FILE.png", help="write the figure (unloaded and engaged pairs)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    add_wall_time_option(p, "of the whole map: the sweeps then stop with status timeout, every point kept")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from hbtool.analysis.rattle_map import rattle_map
    from hbtool.analysis.sweep import SweepOptions

    args.vary = vary_key(args.vary, args.condition)
    lo, hi = parse_range(args.rpm, "--rpm")
    check_speed(lo), check_speed(hi)
    if lo <= 0:
        raise ModelError(f"engine speeds must be > 0 r/min, got --rpm {args.rpm}")
    vlo, vhi = parse_range(args.range, "--range")
    if args.values < 1:
        raise ModelError(f"--values must be >= 1, got {args.values}")
    check_memory("--values", args.values, 1 << 16, "value")  # a vehicle, a sweep's result and the map's row each
    values = np.linspace(vlo, vhi, args.values)

    # the whole range must give valid vehicles before any work
    build = case_builder(args, lo, values)

    if args.period_doubling and args.no_stability:
        raise ModelError("--period-doubling needs the stability of the sweeps (drop --no-stability)")
    opt = SweepOptions(
        harmonics=args.harmonics,
        stability=not args.no_stability,
        check_points=0,
        period_doubling=args.period_doubling,
    )
    budget = positive_seconds(args.max_wall_time, "--max-wall-time")
    update, close = count_bar(len(values), f"map {args.vary}", args.no_progress or args.json)
    try:
        ds = rattle_map(build, args.vary, values, (lo, hi), opt, progress=update, max_wall_time=budget,
                        boundaries=args.boundaries)  # fmt: skip
    finally:
        close()
    if args.out:
        save_dataset(ds, args.out)
    if args.plot:
        from hbtool.analysis.rattle_map import boundary_curves
        from hbtool.plots.boundary import boundary_plot
        from hbtool.plots.style import new_axes
        from hbtool.plots.sweep import rattle_map_plot

        fig, axes = new_axes(2, 1, figsize=(8.0, 7.0), sharex=True)
        curves = boundary_curves(ds)
        for ax, j in zip(axes, (1, 0)):
            mesh = str(ds["mesh"].values[j])
            rattle_map_plot(
                ds["rpm"].values,
                ds["value"].values,
                ds["impact"].values[:, :, j],
                args.vary,
                mesh=mesh,
                ax=ax,
                coexisting=ds["coexisting"].values,
            )
            mine = [c for c in curves if c["pair"] in (None, mesh)]
            if mine:  # the continued curves over the brute-force cells
                title = ax.get_title()
                boundary_plot({"parameter": args.vary, "curves": mine}, ax=ax)
                ax.set_title(title + " and continued boundaries", fontsize=9)
        save_plot(fig, args.plot)
    summary = {
        "parameter": args.vary,
        "values": ds["value"].values,
        "rpm_min": lo,
        "rpm_max": hi,
        "status": [str(s) for s in ds["sweep_status"].values],
        "complete": bool(ds.attrs["complete"]),
        "map_status": ds.attrs["status"],
        "message": ds.attrs["message"],
        "wall_time_s": ds.attrs["wall_time_s"],
        # (value, rpm) cells where several stable responses coexist (impact: the worst of them)
        "coexisting_points": int(ds["coexisting"].values.sum()),
        # cells where no traced response is stable (impact code -2)
        "no_stable_response_points": int((ds["impact"].values == -2).any(axis=-1).sum()),
    }
    if args.boundaries:
        from hbtool.analysis.rattle_map import boundary_curves

        summary["boundaries"] = {
            "status": ds.attrs.get("boundaries_status", "not run"),
            "message": ds.attrs.get("boundaries_message", "the first sweep did not finish"),
            "curves": boundary_curves(ds),
        }
    if args.json:
        print_json(summary)
    else:
        for v, s, n in zip(ds["value"].values, ds["sweep_status"].values, ds["sweep_points"].values):
            print(f"{args.vary} = {v:g}: {s}, {n} points")
    return 0 if all(str(s) == "complete" for s in ds["sweep_status"].values) and summary["complete"] else 1
