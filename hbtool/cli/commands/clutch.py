"""``hbtool clutch``: clutch torque vs deflection with hysteresis loops."""

from __future__ import annotations

from hbtool.cli.common import add_model_options, load_vehicle_from_args, print_json, save_plot


def register(sub) -> None:
    p = sub.add_parser(
        "clutch",
        help="clutch damper curves T_C(d1)",
        description="Clutch torque vs deflection, loading and unloading branches, for "
        "every clutch of the config (or those named).",
        epilog="example: hbtool clutch --plot clutch.png",
    )
    add_model_options(p)
    p.add_argument("names", nargs="*", help="clutch names (default: all)")
    p.add_argument(
        "--condition",
        default="coast",
        help="condition whose stopper use is shown (default: coast, which uses the stoppers)",
    )
    p.add_argument("--plot", metavar="FILE.png", help="write the figure")
    p.add_argument("--json", action="store_true", help="print the stage data as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    v = load_vehicle_from_args(args)
    names = args.names or list(v.clutches)
    clutches = [v.case(n, args.condition).clutch for n in names]
    if args.plot:
        from hbtool.plots.clutch import clutch_curves_plot

        save_plot(clutch_curves_plot(clutches), args.plot)
    if args.json:
        print_json(
            {
                c.name: {
                    "stiffness": c.stiffness,
                    "hysteresis": c.hysteresis,
                    "positive_angles": c.positive_angles,
                    "negative_angles": c.negative_angles,
                    "stopper_positive": c.stopper_positive,
                    "stopper_negative": c.stopper_negative,
                    "hysteresis_law": c.hysteresis_law,
                }
                for c in clutches
            }
        )
    elif not args.plot:
        for c in clutches:
            print(f"clutch {c.name}: {c.n_stages} stages, k = {list(c.stiffness)} N m/rad")
    return 0
