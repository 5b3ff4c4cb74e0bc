"""``hbtool frf``: torsional mobility FRFs of the LTI driveline."""

from __future__ import annotations

import numpy as np

from hbtool.cli.common import (
    add_model_options,
    check_memory,
    load_vehicle_from_args,
    parse_range,
    print_json,
    save_plot,
)


def register(sub) -> None:
    p = sub.add_parser(
        "frf",
        help="torsional mobilities Y_ff, Y_hf, Y_if",
        description="Mobility FRFs for a unit harmonic torque at the flywheel (log magnitude vs frequency).",
        epilog="example: hbtool frf --plot frf.png",
    )
    add_model_options(p)
    p.add_argument("--range", default="1:1000", metavar="LO:HI", help="frequency range [Hz] (default 1:1000)")
    p.add_argument("--points", type=int, default=2000, help="number of log-spaced frequencies")
    p.add_argument("--plot", metavar="FILE.png", help="write the figure")
    p.add_argument("--json", action="store_true", help="print |Y| and the resonance peaks as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    from hbtool.driveline.linear import driveline_mobility, driveline_modes
    from hbtool.exceptions import ModelError

    lo, hi = parse_range(args.range, "--range")
    if lo <= 0:
        raise ModelError(f"--range must start above 0 Hz, got {args.range!r}")
    if args.points < 2:
        raise ModelError(f"--points must be >= 2, got {args.points}")
    check_memory("--points", args.points, 4096, "frequency")  # complex n x n solves, a few copies each
    v = load_vehicle_from_args(args)
    f = np.geomspace(lo, hi, args.points)
    y = driveline_mobility(v.driveline, v.damping, f)
    modes = driveline_modes(v.driveline, v.damping).frequencies_hz
    if args.plot:
        from hbtool.plots.linear import mobility_plot

        save_plot(mobility_plot(f, y, modes), args.plot)
    if args.json:
        print_json({"frequency_hz": f, **{f"abs_{k}": np.abs(y[k]) for k in ("flywheel", "clutch_hub", "input_shaft")}})
    elif not args.plot:
        print("natural frequencies [Hz]: " + ", ".join(f"{x:.1f}" for x in modes))
    return 0
