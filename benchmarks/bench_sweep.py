"""Benchmark: one engine-speed sweep 1000-4000 r/min against the time domain on the same grid.

Measured in one run on this machine:

* the sweep (:func:`hbtool.analysis.sweep.sweep_case`, everything included: cold start with
  its time-domain guard, continuation, bridges, the stability by the sampled monodromy, the
  located rattle-band edges, the per-point metrics and truncation residuals, the convergence
  check at 2H) at H = 32, 64 and 128 (default);
* the time-domain validator (:func:`simulate_steady_state` from the static state, default
  settings) at ``--td-points`` engine speeds spread over the range; its cost on the sweep's
  own grid (one run per sweep point) is that mean times the number of points (stated as
  scaled);
* the cost per point split into its parts (AFT, linear solves, stability, post-processing,
  rest; exclusive timers, ``costsplit.py``) on the stretch ``--profile`` (default 1150:1450
  r/min, impacting from 1198 r/min) at H = 128, before (Hill's method at every point, no
  events: the sweep up to commit 2a41093) and after (the defaults), with no check at 2H;
* the same sweep at H = 128 cut into ``--stretches`` stretches traced on 2 processes;
* the cost split of the coast stretch ``--coast-profile`` (default C-coast 1000-1600 r/min,
  where H = 128 is too few near 1000 r/min) with the restart policies before the escalation
  in place (cold starts and a 200-period time-domain run) and after.

Writes ``benchmarks/results/sweep.md``. Usage:
``.venv/bin/python benchmarks/bench_sweep.py [--case B-wot] [--td-points 4] [--harmonics 32,64,128]
[--profile 1150:1450] [--stretches 8] [--coast-profile C-coast:1000:1600]`` (``none`` or 0 skips a
part).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from hbtool.analysis.sweep import SweepOptions, sweep_case, sweep_summary  # noqa: E402
from hbtool.config import load_vehicle  # noqa: E402
from hbtool.eom.driveline import driveline_model  # noqa: E402
from hbtool.provenance import provenance_line  # noqa: E402
from hbtool.solvers.timedomain import simulate_steady_state  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))  # costsplit.py, beside this script
from costsplit import CostSplit  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "sweep.md"
RPM_RANGE = (1000.0, 4000.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="B-wot")
    ap.add_argument("--td-points", type=int, default=4)
    ap.add_argument("--harmonics", default="32,64,128")
    ap.add_argument("--profile", default="1150:1450", help="LO:HI [r/min] of the cost split, or 'none'")
    ap.add_argument("--stretches", type=int, default=8, help="stretches of the split sweep on 2 processes (0: none)")
    ap.add_argument(
        "--coast-profile",
        default="C-coast:1000:1600",
        help="CASE:LO:HI of the cost split before/after the escalation in place, or 'none'",
    )
    a = ap.parse_args()
    clutch, cond = a.case.split("-")
    v = load_vehicle()
    rows = []
    load = [os.getloadavg()[0]]  # wall times scale with the other jobs on the machine; the ratio less so
    for h in (int(x) for x in a.harmonics.split(",")):
        t0 = time.perf_counter()
        res = sweep_case(v.case(clutch, cond), *RPM_RANGE, SweepOptions(harmonics=h), labels={"clutch": clutch})
        wall = time.perf_counter() - t0
        s = sweep_summary(res.dataset)
        ds = res.dataset
        rows.append(
            {
                "H": h,
                "wall": wall,
                "points": s["points"],
                "status": s["status"],
                "gaps": len(s["gaps"]),
                "rattle": s["rattle"]["unloaded"],
                "hmax": ds.attrs.get("h_check_max_pp_disp_change", float("nan")),
                "hsame": ds.attrs.get("h_check_impacts_same", ""),
                "trunc": float(np.nanmax(ds["truncation_residual"].values)) if s["points"] else float("nan"),
            }
        )
        print(rows[-1], flush=True)
    before = None
    if 128 in [r["H"] for r in rows]:  # the whole sweep before issue 16's changes, same run
        t0 = time.perf_counter()
        kw = SPLIT_SETTINGS["before: Hill at every point, no events"]
        res = sweep_case(v.case(clutch, cond), *RPM_RANGE, SweepOptions(**kw), labels={"clutch": clutch})
        s = sweep_summary(res.dataset)
        before = {
            "wall": time.perf_counter() - t0,
            "points": s["points"],
            "status": s["status"],
            "rattle": s["rattle"]["unloaded"],
        }
        print(before, flush=True)
    split_run = None
    if a.stretches > 0 and 128 in [r["H"] for r in rows]:  # the same sweep as stretches on both cores
        t0 = time.perf_counter()
        res = sweep_case(
            v.case(clutch, cond),
            *RPM_RANGE,
            SweepOptions(stretches=a.stretches),
            labels={"clutch": clutch},
            workers=2,
        )
        s = sweep_summary(res.dataset)
        split_run = {
            "wall": time.perf_counter() - t0,
            "points": s["points"],
            "status": s["status"],
            "rattle": s["rattle"]["unloaded"],
            "stretches": s["stretches"],
            "joins": s["stretch_joins"],
        }
        print(split_run, flush=True)
    td = []
    for rpm in np.linspace(*RPM_RANGE, a.td_points):
        case = v.case(clutch, cond).at_rpm(float(rpm))
        m = driveline_model(case)
        r = simulate_steady_state(m.system, m.firing_omega)
        td.append((float(rpm), r.wall_time_s, r.status))
        print(td[-1], flush=True)
    td_mean = float(np.mean([t[1] for t in td]))
    splits = cost_splits(v.case(clutch, cond), a.profile)
    coast = coast_splits(v, a.coast_profile)
    load.append(os.getloadavg()[0])
    options = {
        "case": a.case,
        "rpm": list(RPM_RANGE),
        "harmonics": [r["H"] for r in rows],
        "td_points": a.td_points,
        "profile": a.profile,
        "stretches": a.stretches,
        "coast_profile": a.coast_profile,
    }
    lines = [
        f"# Engine-speed sweep benchmark ({a.case}, {RPM_RANGE[0]:.0f}-{RPM_RANGE[1]:.0f} r/min)",
        "",
        provenance_line(options),
        "",
        "Generated by `benchmarks/bench_sweep.py`, all numbers from one run on this 2-core machine "
        f"(single-threaded BLAS; 1-minute load average {load[0]:.1f} at the start, {load[1]:.1f} at the end). Sweep wall time includes everything (cold start and its time-domain guard, "
        "continuation, bridges, stability by the sampled monodromy at every point and Hill's method on 16 "
        "harmonics at the 4 check points, the located rattle-band edges, metrics, truncation residuals, the "
        "re-solve of 4 points at 2H). The time-domain cost on the same grid is the measured mean per speed times the "
        "sweep's number of points (scaled, not run at every point).",
        "",
        "| H | N | points | sweep wall [s] | wall per point [s] | status | bridged gaps | max P-P disp change at 2H "
        "(4 points) | impact types same at 2H | max truncation residual | unloaded rattle bands | "
        "TD on the same grid [s] (scaled) | speed-up |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        bands = ", ".join(f"{b['rpm_from']:.0f}-{b['rpm_to']:.0f} {b['impact']}" for b in r["rattle"]) or "none"
        tdg = td_mean * r["points"]
        lines.append(
            f"| {r['H']} | {32 * r['H']} | {r['points']} | {r['wall']:.1f} | {r['wall'] / max(r['points'], 1):.3f} | "
            f"{r['status']} | {r['gaps']} | {100 * r['hmax']:.2f} % | {r['hsame']} | {r['trunc']:.1e} | {bands} | "
            f"{tdg:.0f} | {tdg / r['wall']:.0f}x |"
        )
    if before is not None:
        after = next(r for r in rows if r["H"] == 128)
        lines += [
            "",
            "The whole sweep at H = 128 before (Hill's method at every point, no events: the sweep up to "
            "commit 2a41093) and after (the defaults), in this run:",
            "",
            "| settings | points | status | sweep wall [s] | wall per point [s] | unloaded rattle bands |",
            "|---|---|---|---|---|---|",
        ]
        for label, r in (("before: Hill at every point, no events", before), ("after: the defaults", after)):
            bands = ", ".join(f"{b['rpm_from']:.1f}-{b['rpm_to']:.1f} {b['impact']}" for b in r["rattle"]) or "none"
            lines.append(
                f"| {label} | {r['points']} | {r['status']} | {r['wall']:.1f} | "
                f"{r['wall'] / max(r['points'], 1):.3f} | {bands} |"
            )
    if split_run is not None:
        serial = next(r for r in rows if r["H"] == 128)
        lines += [
            "",
            f"The same sweep at H = 128 cut into {a.stretches} stretches traced on 2 processes "
            "(`SweepOptions(stretches=...)`, `sweep_case(..., workers=2)`; post-processing on the same 2 processes), "
            "beside the one-stretch sweep above, in this run:",
            "",
            "| sweep | points | status | sweep wall [s] | speed-up | unloaded rattle bands |",
            "|---|---|---|---|---|---|",
        ]
        for label, r in (("1 stretch, 1 process", serial), (f"{a.stretches} stretches, 2 processes", split_run)):
            bands = ", ".join(f"{b['rpm_from']:.1f}-{b['rpm_to']:.1f} {b['impact']}" for b in r["rattle"]) or "none"
            lines.append(
                f"| {label} | {r['points']} | {r['status']} | {r['wall']:.1f} | "
                f"{serial['wall'] / r['wall']:.2f}x | {bands} |"
            )
        lines += [
            "",
            "Stretches of the split sweep (each with its own start, traced on one of the 2 processes):",
            "",
            "| r/min | status | points | wall [s] | join at its start |",
            "|---|---|---|---|---|",
        ]
        joins = [None] + split_run["joins"]
        for st, j in zip(split_run["stretches"], joins):
            jt = "" if j is None else f"{j['action']} (distance {j['distance']:.1e})"
            lines.append(
                f"| {st['rpm_from']:.0f}-{st['rpm_to']:.0f} | {st['status']} | {st['points']} | "
                f"{st['seconds']:.1f} | {jt} |"
            )
    lines += ["", "Time-domain validator at the sampled speeds:", "", "| r/min | wall [s] | status |", "|---|---|---|"]
    lines += [f"| {t[0]:.0f} | {t[1]:.1f} | {t[2]} |" for t in td]
    lines += ["", f"Mean time-domain cost per speed: {td_mean:.1f} s.", ""]
    lines += split_table(splits, a.profile)
    lines += split_table(
        coast,
        a.coast_profile,
        "the escalation to 2H before (the cold restart: cold starts, then a 200-period time-domain run) and "
        "after (the stop re-solved at 2H in place, `escalate_in_place`), defaults otherwise",
    )
    OUT.write_text("\n".join(lines) + "\n")
    print(OUT.read_text())


#: the two settings of the cost split: the sweep before issue 16 and the defaults now
SPLIT_SETTINGS = {
    "before: Hill at every point, no events": {"stability_method": "hill", "locate_events": False},
    "after: sampled monodromy, events located": {},
}


def measured(label: str, run) -> dict:
    """``run()`` (a sweep) under the exclusive timers: its points, status, wall and parts."""
    split = CostSplit()
    with split.measure():
        res = run()
    out = {
        "label": label,
        "points": res.dataset.sizes["point"],
        "status": str(res.status),
        "wall": split.wall,
        "parts": split.split(),
    }
    print(out, flush=True)
    return out


def cost_splits(case, profile: str) -> list[dict]:
    """The cost split of each of :data:`SPLIT_SETTINGS` on the stretch ``profile``."""
    if profile == "none":
        return []
    lo, hi = (float(x) for x in profile.split(":"))
    return [
        measured(label, lambda kw=kw: sweep_case(case, lo, hi, SweepOptions(check_points=0, **kw)))
        for label, kw in SPLIT_SETTINGS.items()
    ]


def coast_splits(v, profile: str) -> list[dict]:
    """Cost split of a coast stretch with the restart policies before the escalation in place
    (without :func:`~hbtool.analysis.sweep.tracer.escalate_in_place`) and after."""
    if profile == "none":
        return []
    from hbtool.analysis.sweep import tracer

    name, lo, hi = profile.split(":")
    clutch, cond = name.split("-")
    saved = tracer.RESTART_POLICIES
    before = tuple(p for p in saved if p is not tracer.escalate_in_place)
    out = []
    for label, policies in (
        ("before: cold restart (time domain) at 2H", before),
        ("after: escalation in place", saved),
    ):
        tracer.RESTART_POLICIES = policies
        try:
            out.append(
                measured(
                    label,
                    lambda: sweep_case(v.case(clutch, cond), float(lo), float(hi), SweepOptions(check_points=0)),
                )
            )
        finally:
            tracer.RESTART_POLICIES = saved
    return out


def split_table(splits: list[dict], profile: str, what: str = "") -> list[str]:
    if not splits:
        return []
    names = list(splits[0]["parts"])
    lines = [
        f"## Cost per point, {profile} r/min at H = 128 (no check at 2H)",
        "",
        *([what[0].upper() + what[1:] + ".", ""] if what else []),
        "Exclusive timers (`benchmarks/costsplit.py`): a part's time excludes the timed parts called "
        "inside it; rest = what no timer covers (predictor, step control, tracer, Python).",
        "",
        "| settings | points | status | wall [s] | per point [ms] | "
        + " | ".join(f"{n} [ms/point]" for n in names)
        + " |",
        "|---|---|---|---|---|" + "---|" * len(names),
    ]
    for s in splits:
        n = max(s["points"], 1)
        lines.append(
            f"| {s['label']} | {s['points']} | {s['status']} | {s['wall']:.1f} | {1e3 * s['wall'] / n:.0f} | "
            + " | ".join(f"{1e3 * s['parts'][k] / n:.0f} ({100 * s['parts'][k] / s['wall']:.0f} %)" for k in names)
            + " |"
        )
    return lines + [""]


if __name__ == "__main__":
    main()
