"""``hbtool boundary``: rattle boundaries continued over engine speed x a design parameter."""

from __future__ import annotations

import numpy as np

from hbtool.cli.common import (
    add_model_options,
    add_wall_time_option,
    case_builder,
    check_speed,
    parse_from_to,
    parse_range,
    positive_seconds,
    print_json,
    save_dataset,
    save_plot,
    vary_key,
)
from hbtool.exceptions import ModelError

#: values of the parameter at which the vehicle is built before any work (the whole range must be valid)
RANGE_CHECKS = 5


def register(sub) -> None:
    p = sub.add_parser(
        "boundary",
        help="rattle boundaries: grazing, fold and period-doubling curves over engine speed x a design parameter",
        description="Sweep engine speed at the first value of a config key, then continue every located "
        "rattle-band edge (a grazing of a gear-pair flank), fold (a jump of the response) and, with --stability, "
        "period doubling in the key with the engine speed free: one curve per edge, jump or doubling, instead "
        "of one sweep per value (`hbtool map`).",
        epilog="example: hbtool boundary --clutch C --condition wot --rpm 1800:3400 "
        "--vary 'clutch.C.stiffness[3]' --range 400:900 --json",
    )
    p.add_argument("--clutch", default="A", help="clutch name from the config (default: A)")
    p.add_argument("--condition", default="wot", help="wot or coast (default: wot)")
    p.add_argument("--rpm", default="1000:4000", metavar="LO:HI", help="engine-speed range [r/min]")
    p.add_argument(
        "--vary",
        required=True,
        metavar="KEY",
        help="dotted config key (as for --set), or load: the WOT engine load (condition.wot.load)",
    )
    p.add_argument("--range", required=True, metavar="FROM:TO", help="values of KEY: the start sweep runs at FROM")
    add_model_options(p)
    p.add_argument("--harmonics", type=int, default=128, help="harmonics H (default 128)")
    p.add_argument(
        "--at",
        default="",
        metavar="V1,V2,...",
        help="also solve every curve exactly at these values of KEY (each curve's at_values: value, rpm)",
    )
    p.add_argument(
        "--from-sweep",
        metavar="SWEEP.nc",
        help="start from the band edges of this sweep (hbtool sweep --out, made at FROM with the same "
        "clutch, condition and config) instead of running the start sweep",
    )
    p.add_argument(
        "--stability",
        action="store_true",
        help="compute the start sweep's stability, so that its period doublings start curves too",
    )
    p.add_argument("--folds", action="store_true", help="also continue the start sweep's folds (jumps)")
    p.add_argument("--out", metavar="FILE.nc", help="write the curves as NetCDF")
    p.add_argument("--plot", metavar="FILE.png", help="write the figure")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    add_wall_time_option(p, "of the whole run: the curves then end with status timeout, every point kept")
    p.add_argument("--no-progress", action="store_true", help="no progress messages")
    p.set_defaults(func=run)


def run(args) -> int:
    import sys

    from hbtool.analysis.boundary import boundary_dataset, rattle_boundaries
    from hbtool.analysis.sweep import SweepOptions

    args.vary = vary_key(args.vary, args.condition)
    lo, hi = parse_range(args.rpm, "--rpm")
    check_speed(lo), check_speed(hi)
    if lo <= 0:
        raise ModelError(f"engine speeds must be > 0 r/min, got --rpm {args.rpm}")
    v0, v1 = parse_from_to(args.range)
    if args.harmonics < 1:
        raise ModelError(f"--harmonics must be >= 1, got {args.harmonics}")

    # the whole range must give valid vehicles before any work
    build = case_builder(args, lo, np.linspace(v0, v1, RANGE_CHECKS))
    budget = positive_seconds(args.max_wall_time, "--max-wall-time")

    def say(text: str) -> None:
        if not (args.no_progress or args.json):
            print(text, file=sys.stderr, flush=True)

    start = _start_sweep(args.from_sweep, args.condition) if args.from_sweep else None
    opt = SweepOptions(harmonics=args.harmonics)
    try:
        at = tuple(float(v) for v in args.at.split(",") if v.strip())
    except ValueError:
        raise ModelError(f"--at must be comma-separated numbers, got {args.at!r}") from None
    res = rattle_boundaries(
        build,
        args.vary,
        (v0, v1),
        (lo, hi),
        opt,
        max_wall_time=budget,
        progress=say,
        at_values=at,
        start_sweep=start,
        stability=args.stability,
        folds=args.folds,
    )
    if args.out:
        save_dataset(boundary_dataset(res), args.out)
    if args.plot:
        from hbtool.plots.boundary import boundary_plot

        save_plot(boundary_plot(res).figure, args.plot)
    if args.json:
        print_json(res)
    else:
        print(f"{args.vary} {v0:g} -> {v1:g}, {lo:g}-{hi:g} r/min: {res['status']} ({res['message']}), "
              f"{res['wall_time_s']:.1f} s")  # fmt: skip
        for c in res["curves"]:
            pts = c["points"]
            ends = f"{pts[0]['rpm']:.1f} -> {pts[-1]['rpm']:.1f} r/min at {pts[-1]['value']:g}" if pts else "no points"
            print(f"  {c['pair'] or '':9s} {c['kind']:15s} from {c['start_rpm']:.1f} r/min: {ends} ({c['status']})")
            for a in c["at_values"]:
                print(f"    at {a['value']:g}: {a['rpm']:.2f} r/min" + ("" if a["converged"] else " (not converged)"))
    return 0 if res["status"] == "complete" else 1


def _start_sweep(path: str, condition: str):
    """The sweep of ``--from-sweep``, checked to be one of ``condition`` with located band edges."""
    from pathlib import Path

    import xarray as xr

    if not Path(path).is_file():
        raise ModelError(f"--from-sweep: no such file {path!r}")
    try:
        ds = xr.load_dataset(path, engine="scipy")
    except (OSError, ValueError, TypeError) as exc:
        raise ModelError(f"--from-sweep: {path!r} is not a NetCDF sweep ({exc})") from None
    if "rpm" not in ds or "impact" not in ds:
        raise ModelError(f"--from-sweep: {path!r} is not a sweep (hbtool sweep --out)")
    if str(ds.attrs.get("condition", condition)) != condition:
        raise ModelError(f"--from-sweep: {path!r} is a {ds.attrs.get('condition')} sweep, not {condition}")
    if "special_orbit" not in ds and "grazing_orbit" not in ds:  # (the name before folds and doublings)
        raise ModelError(f"--from-sweep: {path!r} has no located band edges, folds or doublings (special_orbit)")
    return ds
