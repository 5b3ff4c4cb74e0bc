"""``hbtool vary``: the periodic response continued in a model parameter at a fixed engine speed."""

from __future__ import annotations

import numpy as np

from hbtool.cli.common import (
    add_model_options,
    add_wall_time_option,
    case_builder,
    check_speed,
    parse_from_to,
    positive_seconds,
    print_json,
    save_dataset,
    save_plot,
    vary_key,
)
from hbtool.exceptions import ModelError

#: values of the parameter at which the vehicle is built before any work
RANGE_CHECKS = 5


def register(sub) -> None:
    p = sub.add_parser(
        "vary",
        help="continuation in a model parameter at fixed engine speed",
        description="Trace the periodic response at one engine speed by pseudo-arc-length continuation in a "
        "config key (the vehicle rebuilt for each value), with stability, bifurcations and located "
        "rattle onsets in the key.",
        epilog="example: hbtool vary --clutch C --condition wot --rpm 2280 --vary 'clutch.C.stiffness[3]' "
        "--range 400:600 --json",
    )
    p.add_argument("--clutch", default="A", help="clutch name from the config (default: A)")
    p.add_argument("--condition", default="wot", help="wot or coast (default: wot)")
    p.add_argument("--rpm", required=True, type=float, help="engine speed [r/min]")
    p.add_argument(
        "--vary",
        required=True,
        metavar="KEY",
        help="dotted config key (as for --set), or load: the WOT engine load (condition.wot.load)",
    )
    p.add_argument("--range", required=True, metavar="FROM:TO", help="values of KEY, continued from FROM")
    add_model_options(p)
    p.add_argument("--harmonics", type=int, default=128, help="harmonics H (default 128)")
    p.add_argument("--no-stability", action="store_true", help="skip the Floquet multipliers")
    p.add_argument("--out", metavar="FILE.nc", help="write the branch as NetCDF")
    p.add_argument("--plot", metavar="FILE.png", help="write the figure")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    add_wall_time_option(p, "of the run: the branch then ends with status timeout, every point kept")
    p.set_defaults(func=run)


def run(args) -> int:
    from hbtool.analysis.sweep import SweepOptions
    from hbtool.analysis.vary import vary_parameter, vary_summary

    args.vary = vary_key(args.vary, args.condition)
    check_speed(args.rpm)
    if args.rpm <= 0:
        raise ModelError(f"the engine speed must be > 0 r/min, got --rpm {args.rpm:g}")
    v0, v1 = parse_from_to(args.range)
    if args.harmonics < 1:
        raise ModelError(f"--harmonics must be >= 1, got {args.harmonics}")

    # the whole range must give valid vehicles before any work
    build = case_builder(args, args.rpm, np.linspace(v0, v1, RANGE_CHECKS))
    budget = positive_seconds(args.max_wall_time, "--max-wall-time")
    opt = SweepOptions(harmonics=args.harmonics, stability=not args.no_stability)
    ds = vary_parameter(build, args.vary, (v0, v1), args.rpm, opt, max_wall_time=budget)
    if args.out:
        save_dataset(ds, args.out)
    if args.plot:
        from hbtool.plots.vary import vary_plot

        save_plot(vary_plot(ds), args.plot)
    s = vary_summary(ds)
    if args.json:
        print_json(s)
    else:
        print(f"{args.vary} {v0:g} -> {v1:g} at {args.rpm:g} r/min: {s['status']} ({s['message']}); "
              f"{s['points']} points, {s['wall_time_s']:.1f} s")  # fmt: skip
        for g in s["grazings"]:
            print(f"  {g['pair']:9s} {g['which']:14s} at {g['value']:.6g}")
        for b in s["bifurcations"]:
            print(f"  {b['type']:16s} at {b['value']:.6g}")
    return 0 if s["status"] == "complete" else 1
