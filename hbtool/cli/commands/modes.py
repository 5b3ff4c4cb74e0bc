"""``hbtool modes``: natural frequencies and damping ratios of the LTI driveline."""

from __future__ import annotations

from hbtool.cli.common import add_model_options, load_vehicle_from_args, print_json


def register(sub) -> None:
    p = sub.add_parser(
        "modes",
        help="natural frequencies of the linear driveline",
        description="Flexible-mode natural frequencies [Hz] and damping ratios of the "
        "linear driveline (linear clutch stiffness, meshes in contact).",
        epilog="example: hbtool modes --set driveline.stiffness.clutch=7352 --json",
    )
    add_model_options(p)
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run)


def run(args) -> int:
    from hbtool.driveline.linear import driveline_modes

    v = load_vehicle_from_args(args)
    res = driveline_modes(v.driveline, v.damping)
    if args.json:
        print_json({"natural_frequencies_hz": res.frequencies_hz, "damping_ratios": res.damping_ratios})
        return 0
    print("mode  frequency [Hz]  damping ratio")
    for i, (f, z) in enumerate(zip(res.frequencies_hz, res.damping_ratios), start=1):
        print(f"{i:4d}  {f:14.2f}  {z:13.4f}")
    return 0
