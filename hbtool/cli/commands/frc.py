"""``hbtool frc PROBLEM.toml``: HB continuation in the excitation frequency of a generic system."""

from __future__ import annotations

import sys

from hbtool.cli.common import add_wall_time_option, positive_seconds, print_json, save_dataset, save_plot


def register(sub) -> None:
    p = sub.add_parser(
        "frc",
        help="frequency-response curve of any MDOF system given as TOML",
        description="Trace the periodic response of a generic system (TOML: [system], [[nonlinearity]], "
        "[forcing], [continuation]) by harmonic balance and pseudo-arc-length continuation in the "
        "excitation frequency, with Hill stability and bifurcation detection.",
        epilog="example: hbtool frc examples/two_dof_unilateral.toml --plot frc.png --json",
    )
    p.add_argument("problem", metavar="PROBLEM.toml", help="problem file (see docs/user-guide.md)")
    p.add_argument(
        "--contact-smoothing",
        type=float,
        default=None,
        metavar="REL",
        help="smoothing width of exact contact laws relative to their gap (default 3e-3)",
    )
    p.add_argument("--no-stability", action="store_true", help="skip Hill's method")
    p.add_argument("--out", metavar="FILE.nc", help="write the branch as NetCDF")
    p.add_argument("--plot", metavar="FILE.png", help="write the figure")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_wall_time_option(p, "the branch then ends with status timeout (exit 1), every point kept")
    p.set_defaults(func=run)


def run(args) -> int:
    from dataclasses import replace

    from hbtool.analysis.frc import DEFAULT_CONTACT_SMOOTHING, DEFAULT_CONTINUATION, frequency_response
    from hbtool.config.problem import load_problem

    budget = positive_seconds(args.max_wall_time, "--max-wall-time")
    system, sweep = load_problem(args.problem)
    bar = None
    if not args.no_progress and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=100, desc="frc", unit="%", file=sys.stderr)
    span = sweep.omega_end - sweep.omega_start

    def progress(i, omega):
        if bar is not None:
            bar.n = int(max(0, min(100, 100 * (omega - sweep.omega_start) / span)))
            bar.set_postfix(omega=f"{omega:.4g}", points=i + 1)
            bar.refresh()

    try:
        res = frequency_response(
            system,
            sweep,
            stability=not args.no_stability,
            progress=progress,
            contact_smoothing=args.contact_smoothing or DEFAULT_CONTACT_SMOOTHING,
            options=replace(DEFAULT_CONTINUATION, max_wall_time=budget),
        )
    finally:
        if bar is not None:
            bar.close()
    ds = res.dataset
    if args.out:
        save_dataset(ds, args.out)
    if args.plot:
        from hbtool.plots.frc import frc_plot

        save_plot(frc_plot(ds), args.plot)
    br = res.branch
    if args.json:
        print_json(
            {
                "points": int(br.lam.size),
                "status": br.status,
                "message": br.message,
                "omega": br.lam,
                "dofs": [
                    {k: ds[k].values[:, i] for k in ("amplitude_h1", "max", "min", "mean")} for i in range(system.n_dof)
                ],
                "stable": [bool(s) for s in br.stable],
                "bifurcations": [{"type": p.kind, "omega": p.lam} for p in br.special_points],
                "harmonics": br.harmonics,
                "time_samples": br.samples,
                "contact_smoothing": res.contact_smoothing,
                "wall_time_s": res.wall_time_s,
            }
        )
    else:
        print(f"{br.message}: {br.lam.size} points, H = {br.harmonics}, N = {br.samples}, {res.wall_time_s:.1f} s")
        for p in br.special_points:
            print(f"  {p.kind:16s} omega = {p.lam:.6g} rad/s")
    return 0 if br.success else 1
