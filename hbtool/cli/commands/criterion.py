"""``hbtool criterion``: the 5DOF linear rattle criterion over one parameter (spec section 9)."""

from __future__ import annotations

import argparse
import math
import time

from hbtool.cli.common import (
    add_model_options,
    check_memory,
    check_speed,
    load_vehicle_from_args,
    parse_range,
    print_json,
    save_plot,
)

EPILOG = """examples:
  hbtool criterion --vary rpm --range 600:6000 --json
  hbtool criterion --vary clutch_stiffness --range 10:10000 --plot kc.png
  hbtool criterion --vary drag_ratio --range 0:60 --rpm 2000 --clutch-stiffness 1838

parameters: rpm [r/min], clutch_stiffness [N m/rad], drag_ratio (x T_Du),
unloaded_inertia_ratio (x I_ou), flywheel_inertia_ratio (x I_f).
The JSON "clutch_stiffness" is the effective clutch stiffness used; when it is the varied
parameter, it is the reference value (the clutch's stage at the mean clutch torque, or --clutch-stiffness)."""


def register(sub) -> None:
    p = sub.add_parser(
        "criterion",
        help="5DOF linear rattle criterion: rattle / no-rattle boundaries",
        description="Evaluate the paper's linear rattle criterion (no impact when |d53|min > b/2)\n"
        "over a range of one parameter and locate the rattle / no-rattle boundaries\n"
        "(grid bracketing + brentq). Undamped, first harmonic, torque held at the condition's\n"
        "reference values, as the paper; see --harmonics and --damping-ratio.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_model_options(p)
    p.add_argument(
        "--vary",
        required=True,
        metavar="PARAMETER",
        help="rpm | clutch_stiffness | drag_ratio | unloaded_inertia_ratio | flywheel_inertia_ratio",
    )
    p.add_argument("--range", required=True, metavar="LO:HI", help="parameter range (LO < HI)")
    p.add_argument(
        "--rpm",
        type=float,
        default=1800.0,
        help="engine speed [r/min] of the studies that do not vary it (default 1800)",
    )
    p.add_argument(
        "--clutch-stiffness",
        type=float,
        default=None,
        metavar="K",
        help="effective clutch stiffness [N m/rad] (default: the stiffness of the stage "
        "that the mean clutch torque sits in)",
    )
    p.add_argument("--clutch", default="A", help="clutch name from the config (default: A)")
    p.add_argument("--condition", default="wot", help="wot or coast (default: wot)")
    p.add_argument("--points", type=int, default=801, help="grid points for bracketing (default 801)")
    p.add_argument("--harmonics", type=int, default=1, help="engine firing harmonics used (default 1, the paper)")
    p.add_argument(
        "--damping-ratio", type=float, default=0.0, help="modal damping ratio of the 5DOF model (default 0, the paper)"
    )
    p.add_argument(
        "--at",
        type=float,
        action="append",
        default=None,
        metavar="VALUE",
        help="parameter value(s) of the time-history panels of --plot (repeatable; "
        "default: the middle of the widest rattle and no-rattle intervals)",
    )
    p.add_argument("--plot", metavar="FILE.png", help="write the figure (panel a + time histories)")
    p.add_argument("--json", action="store_true", help="machine-readable summary")
    p.set_defaults(func=run)


def run(args) -> int:
    from hbtool.driveline.criterion import (
        criterion_study,
        criterion_time_history,
        default_time_history_values,
        study_reference,
        study_summary,
    )
    from hbtool.exceptions import ModelError
    from hbtool.solvers.criterion.evaluation import CriterionOptions, check_parameter

    t0 = time.perf_counter()
    check_parameter(args.vary, [])
    lo, hi = parse_range(args.range, "--range")
    check_parameter(args.vary, [lo, hi])
    check_speed(args.rpm)
    check_memory("--points", args.points, 4096, "grid point")  # 5 x 5 complex systems per point, vectorised
    if args.clutch_stiffness is not None and not (math.isfinite(args.clutch_stiffness) and args.clutch_stiffness > 0):
        raise ModelError(f"--clutch-stiffness must be > 0 N m/rad, got {args.clutch_stiffness!r}")
    if args.at is not None:
        check_parameter(args.vary, args.at)
        outside = [v for v in args.at if not lo <= v <= hi]
        if outside:
            raise ModelError(f"--at {outside[0]:g} is outside --range {args.range} (the points of the study)")
    options = CriterionOptions(harmonics=args.harmonics, damping_ratio=args.damping_ratio)
    case = load_vehicle_from_args(args).case(args.clutch, args.condition, args.rpm)
    ds = criterion_study(
        case, args.vary, lo, hi, points=args.points, clutch_stiffness=args.clutch_stiffness, options=options
    )
    summary = study_summary(ds)
    if args.plot:
        from hbtool.plots.criterion import criterion_figure

        at = args.at if args.at is not None else default_time_history_values(ds)
        hist = [
            criterion_time_history(case, args.vary, v, clutch_stiffness=args.clutch_stiffness, options=options)
            for v in at
        ]
        save_plot(criterion_figure(ds, hist, reference=study_reference(ds)), args.plot)
    summary["wall_time_s"] = time.perf_counter() - t0
    if args.json:
        print_json(summary)
        return 0
    units = ds[args.vary].attrs["units"]
    print(
        f"criterion vs {args.vary} [{units}] over {lo:g}:{hi:g}; clutch {case.clutch.name}, {case.operating.condition}"
        + ("" if args.vary == "rpm" else f", {args.rpm:g} r/min")
    )
    print(
        f"effective clutch stiffness: {summary['clutch_stiffness']:.6g} N m/rad ({ds.attrs['clutch_stiffness_source']})"
    )
    print("boundaries: " + (", ".join(f"{b:.6g}" for b in summary["boundaries"]) or "none in range"))
    for kind in ("rattle", "no_rattle"):
        print(
            f"{kind.replace('_', '-')}: "
            + (", ".join(f"{r['from']:.6g}..{r['to']:.6g}" for r in summary[kind]) or "none")
        )
    if args.plot:
        print(f"figure: {args.plot}")
    return 0
