"""Benchmark: the exact piecewise-linear sweep of all six cases against the time domain on a
100 r/min grid, and against the HB sweep of B-WOT, in one run on this machine.

Measured:

* the exact sweep 1000-4000 r/min of each case (:func:`hbtool.analysis.sweep.exact.exact_sweep`,
  defaults; everything included: the start by shooting from rest, the continuation with its
  bridges, the per-point metrics, the located band edges and stability changes), with its time
  split (start, trace, post-processing, events) and the one-period propagations it made;
* the time-domain validator (:func:`simulate_steady_state` from the static state, default
  settings, the paper's laws) at ``--td-points`` speeds of each case spread over the range; its
  cost on the 100 r/min grid (31 speeds) is the mean times 31 (stated as scaled);
* the exact sweep of ``--doubled-cases`` (B-coast) again with its period-2 branches
  (``period_doubling=True``);
* the HB sweep of B-WOT (:func:`hbtool.analysis.sweep.sweep_case`, defaults) in the same run;
* the exact solver's compiled loop: its compile in a fresh environment (a subprocess with an
  empty numba cache) and its load from the cache in a new process, before the sweeps.

Writes ``benchmarks/results/exact_sweep.md``. Usage:
``.venv/bin/python benchmarks/bench_exact.py [--cases A-wot,...] [--td-points 6] [--hb-case B-wot]
[--doubled-cases B-coast]``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from hbtool.analysis.sweep import SweepOptions, sweep_case  # noqa: E402
from hbtool.analysis.sweep.exact import exact_summary, exact_sweep  # noqa: E402
from hbtool.config import load_vehicle  # noqa: E402
from hbtool.eom.driveline import driveline_model  # noqa: E402
from hbtool.provenance import provenance_line  # noqa: E402
from hbtool.solvers.piecewise.flow import compile_kernel  # noqa: E402
from hbtool.solvers.timedomain import simulate_steady_state  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "exact_sweep.md"
CASES = ("A-wot", "B-wot", "C-wot", "A-coast", "B-coast", "C-coast")
RPM_RANGE = (1000.0, 4000.0)
GRID = 31  # speeds of the 100 r/min grid
#: The issue's targets: wall time [s] per sweep and speed-up over the time domain on the grid.
TARGET_S = {"wot": 5.0, "coast": 15.0}
TARGET_SPEEDUP = 50.0


def kernel_cost() -> dict:
    """Seconds to compile the exact solver's period loop in a fresh environment (a subprocess
    with an empty numba cache) and to load it from the cache in a new process (a second one
    after the first has refreshed the cache if the kernel changed); then loaded here, before the
    sweeps."""
    code = "from hbtool.solvers.piecewise.flow import compile_kernel as c; print(c())"

    def run(env: dict) -> float:
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        return float(out.stdout.split()[-1])

    with tempfile.TemporaryDirectory() as cache:
        fresh = run({**os.environ, "NUMBA_CACHE_DIR": cache})
    run(dict(os.environ))
    load = run(dict(os.environ))
    compile_kernel()
    return {"compile": fresh, "load": load}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--td-points", type=int, default=6)
    ap.add_argument("--hb-case", default="B-wot", help="case of the HB sweep in the same run ('none': skip)")
    ap.add_argument("--doubled-cases", default="B-coast", help="cases swept again with their period-2 branches")
    a = ap.parse_args()
    vehicle = load_vehicle()
    load = [os.getloadavg()[0]]
    compiled = kernel_cost()
    runs = []
    for name in a.cases.split(","):
        clutch, cond = name.split("-")
        t = time.perf_counter()
        ds = exact_sweep(vehicle.case(clutch, cond), *RPM_RANGE)
        wall = time.perf_counter() - t
        s = exact_summary(ds)
        import json

        runs.append({"name": name, "cond": cond, "wall": wall, "summary": s, "periods": int(ds.attrs["periods_propagated"]),
                     "seconds": json.loads(ds.attrs["seconds"])})  # fmt: skip
        print(name, f"{wall:.2f}s", s["status"], s["points"], flush=True)
    doubled = []
    for name in [c for c in a.doubled_cases.split(",") if c]:
        clutch, cond = name.split("-")
        t = time.perf_counter()
        ds = exact_sweep(vehicle.case(clutch, cond), *RPM_RANGE, period_doubling=True)
        s = exact_summary(ds)
        doubled.append({"name": name, "cond": cond, "wall": time.perf_counter() - t, "summary": s,
                        "pd_points": int(ds.sizes.get("pd_point", 0)),
                        "pd_seconds": float(ds.attrs.get("seconds_period_doubled", 0.0))})  # fmt: skip
        print(name, "with period-2 branches", f"{doubled[-1]['wall']:.2f}s", flush=True)
    td = {}
    for r in runs:
        clutch, cond = r["name"].split("-")
        td[r["name"]] = []
        for rpm in np.linspace(*RPM_RANGE, a.td_points):
            m = driveline_model(vehicle.case(clutch, cond).at_rpm(float(rpm)))
            res = simulate_steady_state(m.system, m.firing_omega)
            td[r["name"]].append((float(rpm), res.wall_time_s, res.status, res.periods_simulated))
            print(r["name"], td[r["name"]][-1], flush=True)
    hb = None
    if a.hb_case != "none":
        clutch, cond = a.hb_case.split("-")
        t = time.perf_counter()
        res = sweep_case(vehicle.case(clutch, cond), *RPM_RANGE, SweepOptions())
        hb = {
            "name": a.hb_case,
            "wall": time.perf_counter() - t,
            "points": res.dataset.sizes["point"],
            "status": res.status,
        }
        print(hb, flush=True)
    load.append(os.getloadavg()[0])
    options = {"cases": [r["name"] for r in runs], "rpm": list(RPM_RANGE), "td_points": a.td_points,
               "hb_case": a.hb_case, "doubled_cases": [d["name"] for d in doubled]}  # fmt: skip
    lines = [
        "# Exact piecewise-linear sweeps: all six cases against the time domain",
        "",
        provenance_line(options),
        "",
        f"Generated by `benchmarks/bench_exact.py`, all numbers from one run on this 2-core machine (single-threaded "
        f"BLAS, one process; 1-minute load average {load[0]:.1f} at the start, {load[1]:.1f} at the end). Exact: "
        "`exact_sweep` 1000-4000 r/min with its defaults (the paper's friction sharpness as a ramp, exact contacts, "
        "2048 samples per period), everything included. Time domain: the validator from rest on the paper's laws "
        f"at {a.td_points} speeds per case; its cost on the 100 r/min grid ({GRID} speeds) is their mean times "
        f"{GRID} (scaled). Targets (the sweep-speed issue): <= {TARGET_S['wot']:g} s per WOT sweep, <= "
        f"{TARGET_S['coast']:g} s per coast sweep, >= {TARGET_SPEEDUP:g}x the time domain on the grid.",
        "",
        f"The exact solver's compiled period loop (`hbtool/solvers/piecewise/kernel.py`, numba): "
        f"{compiled['compile']:.1f} s to compile in a fresh environment, once (`make` does it when it creates the "
        f"environment; numba keeps it on disk), and {compiled['load']:.1f} s to load it in a new process; this "
        "process loaded it before the sweeps below, which do not count it.",
        "",
        "| case | status | points | gaps | exact sweep [s] | start / trace / post-processing / events [s] | "
        "periods propagated | ms per period | TD mean per speed [s] | TD on the 100 r/min grid [s] (scaled) | "
        "speed-up | time target | speed-up target |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        s, sec = r["summary"], r["seconds"]
        td_mean = float(np.mean([t[1] for t in td[r["name"]]]))
        grid = GRID * td_mean
        speedup = grid / r["wall"]
        per_period = 1e3 * sec["trace"] / max(r["periods"], 1)
        lines.append(
            f"| {r['name']} | {s['status']} | {s['points']} | {len(s['gaps'])} | {r['wall']:.1f} | "
            f"{sec['start']:.1f} / {sec['trace']:.1f} / {sec['post_processing']:.1f} / {sec['events']:.1f} | "
            f"{r['periods']} | {per_period:.1f} | {td_mean:.1f} | {grid:.0f} | {speedup:.0f}x | "
            f"{'met' if r['wall'] <= TARGET_S[r['cond']] else '**not met**'} | "
            f"{'met' if speedup >= TARGET_SPEEDUP else '**not met**'} |"
        )
    total = sum(r["wall"] for r in runs)
    lines += ["", f"All {len(runs)} exact sweeps: {total:.1f} s in total.", ""]
    if doubled:
        lines += [
            "The same sweeps with their period-2 branches (`exact_sweep(period_doubling=True)`: from every located "
            "period doubling, shooting on the two-period map), in the same run; the speed-up against the same "
            "time-domain grid as above:",
            "",
            "| case | status | T-branch points | period-2 branches (status, points) | period-2 points | "
            "of which the period-2 branches [s] | wall [s] | speed-up | time target |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
    for d in doubled:
        s = d["summary"]
        branches = "; ".join(
            f"from {b['from_rpm']:.1f}: {b['status']}, {b['points']}"
            + (f", rejoins at {b['rejoin_rpm']:.1f}" if b.get("rejoin_rpm") else "")
            for b in s["period_doubled"]
        )
        base = next((r for r in runs if r["name"] == d["name"]), None)
        speed = f"{GRID * np.mean([t[1] for t in td[d['name']]]) / d['wall']:.0f}x" if base else "-"
        lines.append(
            f"| {d['name']} | {s['status']} | {s['points']} | {branches or 'none'} | {d['pd_points']} | "
            f"{d['pd_seconds']:.1f} | {d['wall']:.1f} | {speed} | "
            f"{'met' if d['wall'] <= TARGET_S[d['cond']] else '**not met**'} |"
        )
    if doubled:
        lines.append("")
    if hb is not None:
        ex = next((r for r in runs if r["name"] == hb["name"]), None)
        ratio = f"{hb['wall'] / ex['wall']:.0f}x" if ex else "-"
        lines += [
            f"The HB sweep of {hb['name']} in the same run (`sweep_case`, defaults: H = 128, the sampled monodromy, "
            "the check in H at 4 points):",
            "",
            "| sweep | points | status | wall [s] | exact sweep faster by |",
            "|---|---|---|---|---|",
            f"| HB, {hb['name']} | {hb['points']} | {hb['status']} | {hb['wall']:.1f} | {ratio} |",
            "",
        ]
    lines += ["Time-domain validator at the sampled speeds:", "", "| case | r/min | wall [s] | status | periods |",
              "|---|---|---|---|---|"]  # fmt: skip
    for name, rows in td.items():
        lines += [f"| {name} | {rpm:.0f} | {w:.1f} | {st} | {p} |" for rpm, w, st, p in rows]
    OUT.write_text("\n".join(lines) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
