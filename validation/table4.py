"""Reproduce the paper's Table 4 (spec section 8) with the time-domain solver.

Runs the six cases (clutches A, B, C x WOT 1800 r/min and coast 3000 r/min) from the static
equilibrium to a periodic steady state with the default solver settings, repeats the
impacting cases with every tolerance tightened 10x (convergence evidence), and writes
``validation/results/table4.md`` (and the raw numbers to ``table4.json``).

Usage::

    .venv/bin/python validation/table4.py              # full run (~10-20 min on 2 cores)
    .venv/bin/python validation/table4.py --render     # rewrite the .md from table4.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from hbtool.config import load_vehicle
from hbtool.driveline.metrics import window_metrics
from hbtool.eom.driveline import driveline_model
from hbtool.model.reference import TABLE4, TABLE4_CASES
from hbtool.provenance import provenance, provenance_line
from hbtool.solvers import timedomain as td
from hbtool.solvers.metrics import relative_change

HERE = Path(__file__).resolve().parent
OUT = HERE / "results"

# spec section 8 (the paper's Table 4): P-P relative acceleration [m/s^2] and impact type
PAPER = TABLE4
CASES = list(TABLE4_CASES)

# documented alternatives of the spec, run to show their effect (none is tuned to the paper)
EXTRA = [
    ("A", "wot", ("damping.ratio=0.025",)),  # half the modal damping: sensitivity of the impacting case
    ("B", "wot", ("clutch.B.sharpness=1e4",)),  # friction switch 10x sharper: P-P accel sensitivity
    ("A", "coast", ("condition.coast.drag=literal",)),  # spec section 7, literal coast drags
    ("B", "coast", ("condition.coast.drag=literal",)),
    ("C", "coast", ("condition.coast.drag=literal",)),
]

DEFAULT = {
    "rtol": td.DEFAULT_RTOL,
    "atol": None,
    "periodicity_tol": td.DEFAULT_PERIODICITY_TOL,
    "samples_per_period": td.DEFAULT_SAMPLES,
    "max_periods": 600,
    "method": "odeint",
}
TIGHT = {
    "rtol": td.DEFAULT_RTOL / 10,
    "atol": None,
    "periodicity_tol": td.DEFAULT_PERIODICITY_TOL / 10,
    "samples_per_period": 2 * td.DEFAULT_SAMPLES,
    "max_periods": 900,
    "method": "odeint",
}


# Written after inspecting the results of this script. Numbers come from the tables above /
# table4.json, except the cumulative harmonic split and the resampling of B WOT, which were
# computed from the window of a repeated B WOT default run (identical settings) with an FFT.
DISCUSSION = """
## Discussion

**Impact types.** The unloaded pair's impact type agrees with the paper in five cases without
qualification: A WOT and A coast double-sided, B WOT, C WOT and C coast none (the engaged pair
never loses contact in any case: drive flank at WOT, coast flank under coast). In the no-impact
cases the unloaded gear stays pressed on its drive flank by the drag T_Du only by a small
margin: its minimum deflection exceeds b/2 by 8.2e-9 m (B WOT), 3.4e-8 m (C WOT) and
6e-8 m (C coast), against a static preload of T_Du/(R_ou k_g) = 1.4e-7 m.

**B coast is not reproduced.** By the classification rule it is "single-sided", as in the
paper, but in substance it is a graze: the unloaded mesh leaves its flank by 1.6e-11 m
(minimum d4 = 4.99998e-5 m; the mesh atol is 5e-12 m) on one period in four, and the P-P
accelerations are 8.4 and 1.9 m/s^2 against the paper's 808.5 and 3961.1. The response is not
periodic: after 600 periods e_2 = 8.7e-3 while e_1 = 0.63 (nearly period-2), and with every
tolerance tightened 10x (900 periods) it is still not periodic (e_2 = 5.9e-3); the engaged
pair's metrics agree to 4e-4 between the two runs, but the unloaded pair's P-P acceleration
(1.9 vs 11.6 m/s^2) and impacts per period (0.25 vs 0.5) do not: over a non-periodic window
they depend on which intermittent grazes the window contains, so they are not steady values
(the convergence table shows it). Evidence on why the paper sees rattle: clutch B under
coast rides the edge of its negative stopper: the static equilibrium is d1 = -0.2354 rad,
4.6 mrad short of the stopper at -0.24 rad, and the steady motion reaches -0.2441 rad, 4 mrad
into the stopper stage (d1 from -0.2441 to -0.2139 rad). The response therefore hinges on how
deep the stopper is entered, i.e. on the mean
coast torque, the drag bookkeeping and the hysteresis, which the paper leaves ambiguous (spec
section 7). The literal coast-drag reading (T_Ec plus all four drags at their 3000 r/min
values; last table) keeps clutch B off its stopper (d1 >= -0.2296 rad) and the unloaded pair
in contact ("none", P-P 7.97 / 1.85 m/s^2), and turns A coast from double-sided into
single-sided (the paper: double-sided), so it does not reproduce the paper either, as the
spec anticipated. We did not change any parameter to make B coast rattle.

**No-impact magnitudes (B WOT, C WOT, C coast).** Ours are 1.3-1.6x (engaged) and 2.0-2.6x
(unloaded) the paper's. The spectra show where the excess is: keeping only the firing
harmonics up to 10 gives 3.97 / 0.57 (B WOT; paper 3.9 / 0.6), 3.90 / 0.56 (C WOT; paper
3.7 / 0.5) and 4.99 / 0.68 m/s^2 (C coast; paper 4.7 / 0.7), within 2-12 % of the paper. The
rest is the ringing of the mesh modes (B WOT, from an FFT of the steady window of the same
default run, not stored in table4.json; cumulative P-P of d3'': 3.97 up to harmonic
10, 4.13 up to 20, 4.52 up to 30, 5.22 up to 50; the 1.85 kHz mode is harmonic 31 and the
4.5 kHz mode harmonic 76, which brings d4'' from 0.78 at 50 to 1.16 at 100 harmonics). In
these cases nothing but the clutch's dry friction is nonsmooth, and its torque steps by the
hysteresis H twice per period (at d1' = 0), which rings the mesh modes. The step is
effectively instantaneous already at s_C = 1e3: with s_C = 1e4 the P-P accelerations change
by 0.03 % and 0.14 % (B WOT, last table). The ringing is resolved: it does not change by more
than 8e-4 when the samples are doubled and the tolerances tightened 10x. The paper's values
behave as if the mesh-mode content were absent; one way to get that is a coarse output step:
resampling our B WOT window at 32-64 samples per period (2-4 kHz) gives 3.6-5.1 and
0.5-0.8 m/s^2 depending on the sample phase. The paper does not state its output step, so
this is an inference, not a demonstrated cause.

**Impacting magnitudes (A WOT, A coast).** Ours are 0.73 / 0.68 (A WOT) and 0.61 / 0.84 (A
coast) of the paper's, with the impact types right. Here the mesh-mode content is nearly all
of the signal (harmonics up to 10 give 4.5 / 118 of 558 / 3289 m/s^2 for A WOT), so the P-P
acceleration is governed by the impacts and by the damping of the 1.85 and 4.5 kHz mesh
modes. The paper states 5 % but writes the nonlinear model's damping with element
coefficients (c_ge, c_gu) it does not list; the modal 5 % of the LTI model used inside the
backlash is the spec's default, not a verified reproduction of the paper's damping. A
coarse output step would only lower our values further. The P-P acceleration is very
sensitive to that damping: with `damping.ratio=0.025` (half; last table) A WOT is no longer
periodic after 600 periods (e_1 = 3.1) and the P-P accelerations over its last 4 periods are
1097 / 7669 m/s^2 with 24 contact re-establishments per period, d1 swinging over 0.283-0.386
rad (the 60.6 Hz clutch mode sits at the 60 Hz firing frequency). The paper's 769.5 / 4845
lie between our 5 % and 2.5 % results, so the gap is within the damping-form uncertainty,
but that is a bracket, not an explanation; no damping value was adopted to approach the
paper (the 2.5 % metrics are over a non-periodic window and are not steady values).

**Convergence.** With rtol 1e-8 (10x), periodicity tolerance 1e-4 (10x) and 4096 samples
per period (2x), every metric of A WOT (double-sided impacts) changes by less than 1.5e-4 and
of B WOT by less than 8e-4 (relative), and the impact types are unchanged. At rtol 1e-7 the
period-to-period difference of an impacting orbit has a noise floor of 2-6e-4 (see
`docs/timedomain.md`), which is why the default periodicity tolerance is 1e-3.
"""


LOW_HARMONICS = 10


def low_harmonic_pp(res, h: int) -> dict:
    """P-P of d3'', d4'' keeping only firing harmonics 0..h (FFT of the periodic window).

    Shows how much of the P-P acceleration is high-frequency content (mesh modes at 31-75
    firing orders rung by impacts and by the clutch friction switch) rather than the forced
    response at the engine's harmonics.
    """
    m = max(res.window_periods, 1)
    out = {}
    for name, dof in (("engaged", 2), ("unloaded", 3)):
        spec = np.fft.rfft(res.qddot[dof])
        spec[h * m + 1 :] = 0.0
        out[name] = float(np.ptp(np.fft.irfft(spec, n=res.qddot.shape[1])))
    return out


def run_case(
    clutch: str, condition: str, settings: dict, overrides: tuple[str, ...] = (), figure: Path | None = None
) -> dict:
    """One steady-state run; returns a JSON-ready record (and writes its figure if asked)."""
    case = load_vehicle(None, overrides).case(clutch, condition)
    model = driveline_model(case)
    res = td.simulate_steady_state(model.system, model.firing_omega, **settings)
    rec = {
        "clutch": clutch,
        "condition": condition,
        "rpm": case.operating.rpm,
        "overrides": list(overrides),
        "settings": {k: v for k, v in res.settings.items()},
        "status": res.status,
        "message": res.message,
        "periodic": res.periodic,
        "period_multiple": res.period_multiple,
        "periods_simulated": res.periods_simulated,
        "periods_to_periodic": res.settings.get("periods_to_periodic"),
        "wall_time_s": res.wall_time_s,
        "n_rhs": res.n_rhs,
        "n_jac": res.n_jac,
        "periodicity_errors": [float(e) for e in res.periodicity_errors],
    }
    if res.integrated and res.t.size:
        rec["metrics"] = window_metrics(model.system, res)
        rec["d1_range"] = [float(res.q[0].min()), float(res.q[0].max())]
        rec["low_harmonic_pp_accel"] = low_harmonic_pp(res, LOW_HARMONICS)
        if figure is not None:
            from hbtool.plots.style import save_figure
            from hbtool.plots.timedomain import timedomain_plot

            fig = timedomain_plot(
                res,
                model.system,
                0.5 * case.driveline.mesh.backlash,
                title=f"{case.label}: {res.status}",
                metrics=rec["metrics"],
            )
            save_figure(fig, figure)
            rec["figure"] = figure.name
    print(f"{clutch}-{condition}: {res.message} [{res.wall_time_s:.1f} s]", flush=True)
    return rec


def _fmt(x: float, digits: int = 4) -> str:
    return f"{x:.{digits}g}"


def described(record: dict | None) -> str:
    """A stored provenance record in a few words (the run that made a result)."""
    if not record:
        return "no provenance recorded"
    return f"run of {record['created']}, commit {record['commit']}, source hash {record['source_hash']}"


def render(data: dict, options: dict) -> str:
    """The markdown report from the stored records; ``options`` go into its provenance line."""
    base = {(r["clutch"], r["condition"]): r for r in data["default"]}
    tight = {(r["clutch"], r["condition"]): r for r in data.get("tight", [])}
    extra = data.get("extra", [])
    lines = [
        "# Table 4 reproduction (time domain)",
        "",
        provenance_line(options),
        "",
        "Generated by `validation/table4.py` on " + data["when"] + f" ({data['machine']}). Do not edit by hand.",
        "",
        "Peak-to-peak relative acceleration of the gear pairs (d3'' engaged, d4'' unloaded, m/s^2, over "
        "the steady window, acceleration from the equation of motion) and the impact types, ours "
        "against the paper's Table 4 (spec section 8). Ratio = ours / paper.",
        "",
        "| case | engaged ours | paper | ratio | unloaded ours | paper | ratio | unloaded impact ours | paper "
        "| engaged impact ours | periodic | periods | wall [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key in CASES:
        r = base[key]
        pe, pu, pt = PAPER[key]
        if "metrics" not in r:
            lines.append(f"| {key[0]}-{key[1]} | failed: {r['message']} |||||||||||")
            continue
        e, u = r["metrics"]["engaged"], r["metrics"]["unloaded"]
        ok = "" if u["impact"] == pt else " **(differs)**"
        per = f"{r['period_multiple']} T" if r["periodic"] else "not periodic"
        lines.append(
            f"| {key[0]} {key[1].upper()} {r['rpm']:g} | {_fmt(e['pp_accel'])} | {pe} | {e['pp_accel'] / pe:.2f} | "
            f"{_fmt(u['pp_accel'])} | {pu} | {u['pp_accel'] / pu:.2f} | {u['impact']}{ok} | {pt} | {e['impact']} | "
            f"{per} | {r['periods_simulated']} | {r['wall_time_s']:.1f} |"
        )
    lines += [
        "",
        "Mesh deflections (m) of the steady window (b/2 = 5e-5 m; drive-flank contact is d > b/2):",
        "",
        "| case | engaged min | engaged max | engaged P-P | unloaded min | unloaded max | unloaded P-P "
        "| impacts/period (eng., unl.) | d1 range [rad] | P-P accel of harmonics <= 10 only (eng., unl.) [m/s^2] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key in CASES:
        r = base[key]
        if "metrics" not in r:
            continue
        e, u = r["metrics"]["engaged"], r["metrics"]["unloaded"]
        lines.append(
            f"| {key[0]} {key[1].upper()} | {e['min_disp']:.4e} | {e['max_disp']:.4e} | {e['pp_disp']:.3e} | "
            f"{u['min_disp']:.4e} | {u['max_disp']:.4e} | {u['pp_disp']:.3e} | "
            f"{e['impacts_per_period']:g}, {u['impacts_per_period']:g} | "
            f"{r['d1_range'][0]:.4f} .. {r['d1_range'][1]:.4f} | "
            f"{_fmt(r['low_harmonic_pp_accel']['engaged'], 3)}, {_fmt(r['low_harmonic_pp_accel']['unloaded'], 3)} |"
        )
    s = data["default_settings"]
    t = data["tight_settings"]
    figs = sorted(p.name for p in OUT.glob("table4_*.png"))
    if figs:
        lines += [
            "",
            "Figures (like the paper's Figures 7-12; written by this script, or by `hbtool simulate "
            "--plot` with the same default settings): " + ", ".join(f"[{f}]({f})" for f in figs) + ".",
        ]
    lines += [
        "",
        "## Assumptions",
        "",
        "- Model: spec sections 1-7 through `hbtool.eom.driveline` (5 relative coordinates, exact "
        "closed reduction, no pseudo-inverse).",
        "- Final drive 4.79 (R_od/R_d = 0.2089, spec section 7; the paper does not give it): WOT drags "
        "T_Di = 26.12, T_Do = 20.16, T_Du = 1.352, T_DVE2 = 162.60 N m.",
        "- Coast drags: T_Ec at the flywheel plus the unloaded-gear drag T_Du = 2.080 N m only "
        '(`condition.coast.drag = "unloaded_only"`, the spec default).',
        "- Damping: 5 % modal on every flexible mode of the LTI model (k_C = 1838, meshes in contact), "
        "used unchanged in the nonlinear model (also inside the backlash).",
        "- Clutch: the paper's hysteresis law (eqs. 18-21) with s_C = 1e3; stoppers as the paper "
        "(negative side of A and B under coast, 4 x 1838 N m/rad; none at WOT; none for C).",
        "- Backlash: the exact piecewise-linear law (b = 0.1 mm, k_g = 2.7e8 N/m), no smoothing.",
        "- Engine torque: the spec's harmonics (5 at WOT, 6 effective coast harmonics).",
        f"- Integrator: {s['method']} (ODEPACK LSODA, exact Jacobian), rtol = {s['rtol']:g}, atol = "
        f"{s['atol'] if s['atol'] is not None else s['rtol']:g} x dof_scale (x omega for velocities); "
        f"start from the static equilibrium at rest; periodic when the scaled period-to-period difference "
        f"< {s['periodicity_tol']:g}; {s['samples_per_period']} samples per firing period; at most "
        f"{s['max_periods']} periods.",
        "",
        "## Convergence (tolerances tightened 10x)",
        "",
        f"Tight run: rtol = {t['rtol']:g}, periodicity tolerance {t['periodicity_tol']:g}, "
        f"{t['samples_per_period']} samples per period. Relative change of each metric, "
        "|default - tight| / |tight|:",
        "",
        "| case | mesh | P-P accel | P-P disp | min disp | max disp | impact default / tight "
        "| periods to periodic default / tight | wall tight [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for key, r in tight.items():
        b = base[key]
        if "metrics" not in r or "metrics" not in b:
            lines.append(f"| {key[0]}-{key[1]} | {r['message']} ||||||||")
            continue
        for mesh in ("engaged", "unloaded"):
            ch = relative_change(b["metrics"][mesh], r["metrics"][mesh])
            lines.append(
                f"| {key[0]} {key[1].upper()} | {mesh} | {ch['pp_accel']:.2e} | {ch['pp_disp']:.2e} | "
                f"{ch['min_disp']:.2e} | {ch['max_disp']:.2e} | {b['metrics'][mesh]['impact']} / "
                f"{r['metrics'][mesh]['impact']} | {b['periods_to_periodic'] or 'not periodic'} / "
                f"{r['periods_to_periodic'] or 'not periodic'} | {r['wall_time_s']:.1f} |"
            )
    if extra:
        lines += [
            "",
            "## Alternative model readings and sensitivities (documented options; none adopted)",
            "",
            "| case | overrides | engaged P-P accel | unloaded P-P accel | unloaded impact | periodic |",
            "|---|---|---|---|---|---|",
        ]
        for r in extra:
            if "metrics" not in r:
                lines.append(f"| {r['clutch']} {r['condition']} | {' '.join(r['overrides'])} | {r['message']} |||")
                continue
            e, u = r["metrics"]["engaged"], r["metrics"]["unloaded"]
            lines.append(
                f"| {r['clutch']} {r['condition'].upper()} | `{' '.join(r['overrides'])}` | "
                f"{_fmt(e['pp_accel'])} | {_fmt(u['pp_accel'])} | {u['impact']} | "
                f"{str(r['period_multiple']) + ' T' if r['periodic'] else 'not periodic'} |"
            )
    done = {(r["clutch"], r["condition"], tuple(r["overrides"])) for r in extra}
    missing = [f"{c} {k} `{' '.join(o)}`" for c, k, o in EXTRA if (c, k, tuple(o)) not in done]
    if options.get("extra") and missing:  # a run stopped before its last alternative reading (e.g. for time)
        lines += ["", f"Not run in this run (it was stopped before them): {', '.join(missing)}."]
    lines += ["", DISCUSSION.strip()]
    if options.get("extra") and missing:
        lines += [
            "",
            "The discussion above was written for a complete run (tight repeats of A WOT, B WOT and B COAST "
            "and every alternative reading); where it cites a row that this run's tables do not have, this "
            "run does not back it (rerun `validation/table4.py --extra --tight A-wot,B-wot,B-coast`).",
        ]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--render", action="store_true", help="only rewrite the markdown from table4.json")
    ap.add_argument("--tight", default="A-wot,A-coast", help="cases repeated with tight tolerances")
    ap.add_argument("--extra", action="store_true", help="also run the literal coast-drag reading")
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    jpath = OUT / "table4.json"
    if args.render:
        data = json.loads(jpath.read_text())
        # the numbers are those of the run recorded in the file (whose record is kept as it is),
        # the markdown is this code's: the provenance line names both
        recorded = data.get("provenance")
        options = {"rendered_from": f"table4.json, {described(recorded)}", **((recorded or {}).get("options") or {})}
    else:
        options = {
            "default": DEFAULT,
            "tight_cases": list(filter(None, args.tight.split(","))),
            "tight": TIGHT,
            "extra": args.extra,
        }
        data = {
            "when": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "machine": f"{platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}",
            "provenance": provenance(options),
            "default_settings": DEFAULT,
            "tight_settings": TIGHT,
            "default": [],
            "tight": [],
            "extra": [],
        }
        for clutch, cond in CASES:
            data["default"].append(run_case(clutch, cond, DEFAULT, figure=OUT / f"table4_{clutch}_{cond}.png"))
            jpath.write_text(json.dumps(data, indent=1, default=float))
        for item in filter(None, args.tight.split(",")):
            clutch, cond = item.split("-")
            data["tight"].append(run_case(clutch, cond, TIGHT))
            jpath.write_text(json.dumps(data, indent=1, default=float))
        if args.extra:
            for clutch, cond, over in EXTRA:
                data["extra"].append(run_case(clutch, cond, DEFAULT, over))
                jpath.write_text(json.dumps(data, indent=1, default=float))
    jpath.write_text(json.dumps(data, indent=1, default=float))
    (OUT / "table4.md").write_text(render(data, options))
    print(f"wrote {OUT / 'table4.md'}")


if __name__ == "__main__":
    main()
