"""Benchmark: HB cold start, HB warm start and the time-domain validator, per driveline case.

All three are measured in one run on the same machine:

* TD: :func:`hbtool.solvers.timedomain.simulate_steady_state` (default settings) from the
  static state until periodic;
* HB cold: :func:`hbtool.solvers.hb.driveline.solve_case` with the solver's own strategy
  (static-state homotopy, time-domain warm-up fallback, the 3-period time-domain guard) and
  convergence control over H = 32, 64, 128, 256 -- everything included;
* HB warm: the solution at an engine speed 1 % higher, started from the converged cold
  solution at the accepted H (what a continuation step does), no guard;
* HB warm by continuation: the same 1 % step taken the way ``hbtool sweep`` takes it --
  pseudo-arc-length continuation on the sweep's laws (clutch friction at rate scale 0.1, the
  impact law where a pair clearly rattles) -- from the solution on those laws at the case's
  speed (the previous point of a sweep; not timed), timed for the solutions alone and with
  Hill stability at every point, with the errors of those laws against the time domain.

Writes ``benchmarks/results/hb.md``. Usage:
``.venv/bin/python benchmarks/bench_hb.py [CASE ...]`` (CASE like ``C-wot``). The rows of
cases not re-run are kept from the file written before; its provenance line says which run
made them.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import json  # noqa: E402
import re  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from hbtool.analysis.sweep import SweepOptions, sweep_law_width, sweep_system  # noqa: E402
from hbtool.config import load_vehicle  # noqa: E402
from hbtool.driveline.hb import DRIVELINE_LEVELS, solve_case  # noqa: E402
from hbtool.driveline.metrics import orbit_mesh_metrics, window_metrics  # noqa: E402
from hbtool.eom.driveline import driveline_model  # noqa: E402
from hbtool.provenance import provenance_line  # noqa: E402
from hbtool.solvers.hb.continuation import FrequencyParameter, continue_periodic  # noqa: E402
from hbtool.solvers.hb.residual import HBProblem  # noqa: E402
from hbtool.solvers.hb.solve import solve_periodic  # noqa: E402
from hbtool.solvers.timedomain import simulate_steady_state  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "hb.md"
CONT_TITLE = "Warm step by continuation, as `hbtool sweep` takes it"
CASES = ("B-wot", "C-wot", "C-coast", "A-wot", "A-coast", "B-coast")
#: periods of the time-domain reference at most: B-coast settles on its period-2 orbit only after ~1000
TD_MAX_PERIODS = 2400
#: the provenance line of hbtool.provenance.provenance_line, read back from the file written before
PROVENANCE_LINE = re.compile(
    r"^Provenance: hbtool \S+, commit (?P<commit>\S+), source hash (?P<hash>\w+), "
    r"generated (?P<created>[^;]+?)(?:; options: `(?P<options>.*)`)?\.$",
    re.M,
)


def err(a: float, b: float) -> str:
    return f"{100 * (a - b) / b:+.2f} %"


def kept_origins(text: str, cases: list[str]) -> dict[str, list[str]]:
    """Which run made the rows of ``cases`` kept from the file written before (``text``), from
    its provenance line: the run that wrote it for the cases it computed, the origin that run
    recorded for the rows it kept in turn. Returns ``{origin: [case, ...]}``."""
    m = PROVENANCE_LINE.search(text)
    run, before = "no provenance recorded", {}
    if m is not None:
        run = f"run of {m['created']}, commit {m['commit']}, source hash {m['hash']}"
        before = json.loads(m["options"] or "{}").get("kept", {})
    out: dict[str, list[str]] = {}
    for case in cases:
        origin = next((o for o, kept in before.items() if case in kept), run)
        out.setdefault(origin, []).append(case)
    return out


def continuation_step(case, model, levels, tm) -> tuple:
    """The 1 % speed step as the sweep takes it (see the module docstring): (H, law, errors of
    the start orbit against the time domain, points, wall time [s], status)."""
    opt = SweepOptions()
    h = int(opt.harmonics)
    lv = next((r for r in levels if r.success and r.harmonics == h and r.result.subharmonic == 1), None)
    if lv is None or not tm:
        return (h, "-", "-", "-", "-", "-", "-", "-", "-", "-", "no T-periodic solution at this H")
    width = sweep_law_width(model, opt, lv.result.coefficients)
    sysw = sweep_system(model, opt, width)
    rpm0 = float(case.operating.rpm)
    om0 = model.firing_omega
    start = solve_periodic(
        sysw,
        om0,
        harmonics=h,
        samples=opt.time_samples,
        initial=lv.result.coefficients,
        tol=opt.continuation.newton_tol,
        jacobian="auto",
    )
    law = "impact law" if width > 0 else "exact contact"
    if not start.success:
        return (h, law, "-", "-", "-", "-", "-", "-", "-", "-", f"start on the sweep laws: {start.status}")
    m = orbit_mesh_metrics(sysw, start.coefficients, om0, 1, opt.time_samples)
    errs = tuple(err(m[k][q], tm[k][q]) for q in ("pp_disp", "pp_accel") for k in ("engaged", "unloaded"))
    same = all(m[k]["impact"] == tm[k]["impact"] for k in ("engaged", "unloaded"))
    # the speed-up counts only at the accuracy (as the warm H of the first table)
    accurate = same and all(
        abs(m[k]["pp_disp"] / tm[k]["pp_disp"] - 1) < 0.02 and abs(m[k]["pp_accel"] / tm[k]["pp_accel"] - 1) < 0.10
        for k in ("engaged", "unloaded")
    )
    problem = HBProblem(sysw, harmonics=h, samples=opt.time_samples)
    par = FrequencyParameter(problem, om0 / rpm0)
    # the solutions alone (what the warm start asks for), then as the sweep takes
    # the step, with Hill's method at every point
    t0 = time.perf_counter()
    bare = continue_periodic(
        par, problem.reduce(start.coefficients), rpm0, 1.01 * rpm0, opt.continuation, stability=False
    )
    wall_bare = time.perf_counter() - t0
    t0 = time.perf_counter()
    br = continue_periodic(
        par,
        problem.reduce(start.coefficients),
        rpm0,
        1.01 * rpm0,
        opt.continuation,
        stability=opt.stability,
        stability_harmonics=opt.stability_harmonics,
    )
    wall = time.perf_counter() - t0
    ok = br.success and bare.success
    status = ("reached" if ok else (br.message if not br.success else bare.message)) + (
        "" if accurate else "; not at the issue's accuracy"
    )
    return (h, law, *errs, "yes" if same else "**no**", br.lam.size, wall_bare, wall, status)


def main(cases) -> None:
    v = load_vehicle()
    rows, cont_rows = [], []
    for label in cases:
        cl, co = label.split("-")
        case = v.case(cl, co)
        model = driveline_model(case)
        td = simulate_steady_state(model.system, model.firing_omega, max_periods=TD_MAX_PERIODS)
        tm = window_metrics(model.system, td)
        cold = solve_case(case, levels=DRIVELINE_LEVELS, validate=True, period_doubling=True)
        sol = cold.solution
        # H chosen per output: the smallest solved level that meets the accuracy
        # (P-P deflections within 2 %, accelerations within 10 % of the time domain, same
        # impact types); the warm start runs at that H
        pick = None
        for lv in sorted((r for r in cold.levels if r.success and r.outputs), key=lambda r: r.harmonics):
            m = lv.outputs
            if tm and all(
                m[k]["impact"] == tm[k]["impact"]
                and abs(m[k]["pp_disp"] / tm[k]["pp_disp"] - 1) < 0.02
                and abs(m[k]["pp_accel"] / tm[k]["pp_accel"] - 1) < 0.10
                for k in ("engaged", "unloaded")
            ):
                pick = lv
                break
        t_warm, warm_ok, h_warm = float("nan"), False, None
        if pick is not None:
            # warm start at the accuracy level; an impacting orbit may have no nearby solution
            # at that H after the speed change, then the next solved level up is used (the
            # time of the failed attempt is included)
            t0 = time.perf_counter()
            for lv in sorted(
                (r for r in cold.levels if r.success and r.harmonics >= pick.harmonics),
                key=lambda r: r.harmonics,
            ):
                warm = solve_case(
                    case.at_rpm(1.01 * case.operating.rpm),
                    harmonics=lv.harmonics,
                    initial=lv.result.coefficients,
                    initial_omega=model.firing_omega,
                    subharmonic=lv.result.subharmonic,
                )
                if warm.solution.success:
                    warm_ok, h_warm = True, lv.harmonics
                    break
            t_warm = time.perf_counter() - t0
        hm = pick.outputs if pick is not None else cold.metrics
        acc = ("-",) * 4
        if tm and hm:
            acc = tuple(err(hm[k][q], tm[k][q]) for q in ("pp_disp", "pp_accel") for k in ("engaged", "unloaded"))
        h_txt = (
            "-"
            if pick is None
            else (f"{pick.harmonics}" if h_warm in (None, pick.harmonics) else f"{pick.harmonics} (warm at {h_warm})")
        )
        rows.append(
            (
                label,
                sol.status,
                sol.harmonics,
                h_txt,
                f"{cold.wall_time_s:.2f}",
                f"{t_warm:.2f}" + ("" if warm_ok else " (failed)"),
                f"{td.wall_time_s:.1f}",
                td.status,
                f"{td.wall_time_s / cold.wall_time_s:.1f}",
                f"{td.wall_time_s / t_warm:.1f}" if warm_ok else "-",
            )
            + acc
        )
        print(rows[-1], flush=True)
        c = continuation_step(case, model, cold.levels, tm)
        ok = c[-1] == "reached"
        cont_rows.append(
            (
                label,
                *c[:-3],
                f"{c[-3]:.2f}" if c[-3] != "-" else "-",
                f"{td.wall_time_s / c[-3]:.0f}" if c[-3] != "-" and ok else "-",
                f"{c[-2]:.2f}" if c[-2] != "-" else "-",
                f"{td.wall_time_s / c[-2]:.0f}" if c[-2] != "-" and ok else "-",
                c[-1],
            )
        )
        print(cont_rows[-1], flush=True)
    hdr = [
        "case",
        "HB status",
        "H (cold, converged)",
        "H (accuracy, warm)",
        "HB cold [s]",
        "HB warm [s]",
        "TD [s]",
        "TD status",
        "TD / cold",
        "TD / warm",
        "P-P disp err engaged",
        "P-P disp err unloaded",
        "P-P accel err engaged",
        "P-P accel err unloaded",
    ]
    new = {r[0] for r in rows}
    kept: list[list[str]] = [[], []]
    before = OUT.read_text() if OUT.exists() else ""
    # keep the rows of cases not re-run (each row is one case measured in one run), per table
    table = 0
    for ln in before.splitlines():
        if ln.startswith(CONT_TITLE):
            table = 1
        if ln.startswith("| ") and ln.split(" | ")[0][2:] in CASES and ln.split(" | ")[0][2:] not in new:
            kept[table].append(ln)
    kept_cases = list(dict.fromkeys(ln.split(" | ")[0][2:] for ln in kept[0] + kept[1]))
    options = {"cases": list(cases), "levels": list(DRIVELINE_LEVELS), "td_max_periods": TD_MAX_PERIODS}
    if kept_cases:
        options["kept"] = kept_origins(before, kept_cases)
    lines = [
        "# HB benchmark (cold, warm, time domain)",
        "",
        provenance_line(options),
        "",
        "Generated by `benchmarks/bench_hb.py`; the timings of each row (each case) from one run, OPENBLAS_NUM_THREADS=1, on a "
        "2-core machine shared with other jobs (indicative). Cold: the full strategy with convergence "
        "control to the top settled level. Warm: at the smallest H meeting the issue's accuracy (P-P "
        "deflections 2 %, accelerations 10 %, same impact types), from that level's solution, at 1.01 x "
        "the speed. Errors: HB at the warm H relative to the time-domain steady state. Targets of issue 4: TD / warm >= 50 and TD / cold > 1 on every case.",
        "",
        "| " + " | ".join(hdr) + " |",
        "|" + "---|" * len(hdr),
    ]
    lines += kept[0] + ["| " + " | ".join(str(x) for x in r) + " |" for r in rows]
    chdr = [
        "case",
        "H",
        "contact law",
        "P-P disp err engaged",
        "P-P disp err unloaded",
        "P-P accel err engaged",
        "P-P accel err unloaded",
        "impact types as TD",
        "points",
        "solutions only [s]",
        "TD / solutions only",
        "with Hill at every point [s]",
        "TD / with Hill",
        "status",
    ]
    lines += [
        "",
        CONT_TITLE + ": pseudo-arc-length from the case's "
        "speed to 1.01 x, on the sweep's laws (clutch friction at rate scale 0.1; the contact law "
        "smoothed over 1e-3 b/2 where a pair clearly rattles), timed twice: the solutions alone, and "
        "with Hill stability (16 harmonics) at every point as the sweep has it; the errors are those of "
        "the orbit on these laws at the case's speed against the time domain above (the accuracy the "
        "step carries). The ratios use the TD wall time of the table above (same run).",
        "",
        "| " + " | ".join(chdr) + " |",
        "|" + "---|" * len(chdr),
    ]
    lines += kept[1] + ["| " + " | ".join(str(x) for x in r) + " |" for r in cont_rows]
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(lines) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main(sys.argv[1:] or CASES)
