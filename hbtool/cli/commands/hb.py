"""``hbtool hb``: harmonic-balance steady state of one driveline case."""

from __future__ import annotations

import argparse
from typing import Any

from hbtool.cli.common import (
    add_case_options,
    add_model_options,
    add_wall_time_option,
    case_from_args,
    ensure_parent,
    positive_seconds,
    print_json,
    save_plot,
)
from hbtool.exceptions import ModelError


def register(sub) -> None:
    p = sub.add_parser(
        "hb",
        help="harmonic-balance steady state of one case",
        description="Periodic steady state of the nonlinear driveline by multi-harmonic balance with AFT "
        "(exact backlash and the paper's clutch law), with a cold start of its own, and the same mesh "
        "metrics as `hbtool simulate` (SI units: m, m/s^2).",
        epilog="example: hbtool hb --clutch C --condition wot --rpm 1800 --harmonics 128 --validate --json",
    )
    add_case_options(p)
    add_model_options(p)
    p.add_argument("--harmonics", type=int, default=128, help="harmonics H of the firing frequency (default 128)")
    p.add_argument(
        "--samples",
        type=int,
        default=None,
        help="AFT time samples N (default: next power of two >= 16 H for these nonsmooth laws)",
    )
    p.add_argument(
        "--converge",
        action="store_true",
        help="raise H over 32, 64, 128, 256 until the mesh metrics settle (then --harmonics is ignored)",
    )
    p.add_argument(
        "--start",
        default="auto",
        choices=("auto", "static", "time"),
        help="cold start: homotopy from the static state, time-domain warm-up, or auto (default)",
    )
    p.add_argument("--validate", action="store_true", help="check the orbit with a short time-domain run started on it")
    p.add_argument(
        "--period-doubling",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="when the T-periodic orbit is unstable by period doubling, solve and report the "
        "period-2 orbit next to it (default on)",
    )
    add_wall_time_option(p, "the solve then stops with status timeout (exit 1)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--plot", metavar="FILE.png", help="plot mesh deflections and accelerations over one period")
    p.set_defaults(func=run)


def _validation_json(val: Any, hb_metrics: dict) -> dict | None:
    if val is None:
        return None
    td = {"engaged": val.contact_metrics.get("engaged_mesh"), "unloaded": val.contact_metrics.get("unloaded_mesh")}
    agree = {k: (td[k] or {}).get("impact") == hb_metrics.get(k, {}).get("impact") for k in td}
    return {
        "max_drift": val.max_drift,
        "period_map_drift": float(max(val.endpoint_drift)),
        "message": val.message,
        "engaged": td["engaged"],
        "unloaded": td["unloaded"],
        "impact_types_agree": all(agree.values()),
        "agreement": agree,
    }


def _stability_json(sol) -> dict:
    from hbtool.solvers.hb.floquet import classify_crossing

    fl = sol.floquet(STABILITY_HARMONICS)
    out = {
        "method": "hill",
        "harmonics": STABILITY_HARMONICS,
        "stable": bool(fl.stable),
        "max_multiplier": fl.max_multiplier,
    }
    if not fl.stable:
        out["instability"] = classify_crossing(fl, which="largest")
    return out


#: Perturbation harmonics of the Hill stability of the solution (as the sweeps' check uses).
STABILITY_HARMONICS = 16


def run(args) -> int:
    from hbtool.driveline.hb import DRIVELINE_LEVELS, solve_case

    if args.harmonics < 1:
        raise ModelError(f"harmonics must be >= 1, got {args.harmonics}")
    case = case_from_args(args)
    res = solve_case(
        case,
        harmonics=args.harmonics,
        levels=DRIVELINE_LEVELS if args.converge else None,
        start=args.start,
        validate=args.validate,
        samples=args.samples,
        period_doubling=args.period_doubling,
        max_wall_time=positive_seconds(args.max_wall_time, "--max-wall-time"),
    )
    sol = res.solution
    m = res.metrics
    if args.plot and m:
        _plot(case, sol, ensure_parent(args.plot))
    out = _summary(case, res, args)
    if args.json:
        print_json(out)
    else:
        _print_text(case, res, out, args)
    return 0 if sol.success else 1


def _plot(case, sol, path) -> None:
    """Mesh deflections and accelerations over one period of the HB orbit."""
    from hbtool.eom.driveline import ENGAGED, UNLOADED
    from hbtool.plots.style import new_axes

    o = sol.orbit()
    fig, ax = new_axes(2, 1, figsize=(7.0, 6.0), sharex=True)
    hg = 0.5 * case.driveline.mesh.backlash
    for i, name in ((ENGAGED, "engaged"), (UNLOADED, "unloaded")):
        ax[0].plot(o.t * 1e3, o.q[i] * 1e6, label=name)
        ax[1].plot(o.t * 1e3, o.qddot[i], label=name)
    for y in (hg, -hg):
        ax[0].axhline(y * 1e6, color="k", lw=0.6, ls="--")
    ax[0].set_ylabel("mesh deflection [um]")
    ax[1].set_ylabel("mesh acceleration [m/s^2]")
    ax[1].set_xlabel("time [ms]")
    ax[0].legend()
    ax[0].set_title(f"{case.label}: HB H={sol.harmonics} ({sol.status})")
    save_plot(fig, path)


def _summary(case, res, args) -> dict:
    """The ``--json`` object."""
    sol, m = res.solution, res.metrics
    out = {
        "clutch": case.clutch.name,
        "condition": case.operating.condition,
        "rpm": case.operating.rpm,
        # a periodic orbit only where HB converged (and, with --validate, was confirmed)
        "periodic": sol.success,
        "period_multiple": sol.subharmonic,
        "engaged": m.get("engaged"),
        "unloaded": m.get("unloaded"),
        "converged": sol.success,
        "residual": sol.residual,
        "harmonics": sol.harmonics,
        "time_samples": sol.samples,
        "iterations": sol.iterations,
        "wall_time_s": res.wall_time_s,
        "status": sol.status,
        "message": sol.message,
        "start": sol.start,
    }
    out["stability"] = _stability_json(sol) if sol.success else None
    if res.unstable_orbit is not None:
        from hbtool.driveline.hb import hb_metrics

        u = res.unstable_orbit
        um = hb_metrics(u)
        out["unstable_t_orbit"] = {
            "harmonics": u.harmonics,
            "stability": _stability_json(u),
            "engaged": um.get("engaged"),
            "unloaded": um.get("unloaded"),
        }
    if args.converge:
        out["harmonics_settled"] = res.converged_in_h
        out["levels"] = [{k: v for k, v in lv.record().items() if k != "outputs"} for lv in res.levels]
    if args.validate:
        out["validation"] = _validation_json(sol.validation, m)
    return out


def _print_text(case, res, out: dict, args) -> None:
    """The text report."""
    sol, m = res.solution, res.metrics
    basis = f"H={sol.harmonics}" + (f" of omega/{sol.subharmonic}" if sol.subharmonic > 1 else "")
    print(
        f"{case.label}: HB {basis} N={sol.samples}: {sol.status} ({sol.message}); "
        f"{sol.iterations} iterations, {res.wall_time_s:.2f} s, start {sol.start}"
    )
    if m:
        print(
            f"{'mesh':9s} {'P-P accel [m/s^2]':>18s} {'P-P disp [m]':>13s} {'min [m]':>11s} "
            f"{'max [m]':>11s}  impact (per period)"
        )
        for name, mm in m.items():
            print(
                f"{name:9s} {mm['pp_accel']:18.4g} {mm['pp_disp']:13.4g} {mm['min_disp']:11.4g} "
                f"{mm['max_disp']:11.4g}  {mm['impact']} ({mm['impacts_per_period']:g})"
            )
    if "unstable_t_orbit" in out:
        ut = out["unstable_t_orbit"]
        print(
            f"the T-periodic orbit (impacts {ut['engaged']['impact']} / {ut['unloaded']['impact']}) is unstable "
            f"(multiplier {ut['stability']['max_multiplier']:.3f}, period doubling); shown: the period-2 orbit "
            f"({sol.start})"
        )
    st = out["stability"]
    if st is not None:
        print(
            f"stability (Hill, {st['harmonics']} harmonics): "
            + (
                f"stable, max |multiplier| {st['max_multiplier']:.3f}"
                if st["stable"]
                else f"UNSTABLE, max |multiplier| {st['max_multiplier']:.3f} ({st['instability']}): this orbit "
                "is not the steady response; `hbtool simulate` shows what the driveline does"
            )
        )
    if args.validate and out["validation"]:
        v = out["validation"]
        print(f"validation: drift {v['max_drift']:.2e}; impact types agree: {v['impact_types_agree']}")
