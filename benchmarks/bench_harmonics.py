"""Benchmark: H chosen per stretch (``SweepOptions.harmonics_min``) against one uniform H.

For each case of ``--cases`` (CASE:LO:HI), in one run on this machine: the sweep at a uniform
H = ``--harmonics`` and the same sweep with H chosen per stretch between ``--harmonics-min`` and
it (P-P deflections and impact types within 1 % of the next level, checked every 100 r/min),
both with the defaults otherwise (serial, stability at every point, 4 checks at 2H). Reported:
wall times and points, the share of the range each H covered, the rattle-band edges of both,
and, at every point of the adaptive sweep below the top H, how far its P-P deflections and
accelerations are from a direct solve at the top H at the same speed (untimed).

Writes ``benchmarks/results/harmonics.md``. Usage:
``.venv/bin/python benchmarks/bench_harmonics.py [--cases B-wot:1000:4000,C-coast:1600:4000]
[--harmonics 128] [--harmonics-min 16]``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from hbtool.analysis.sweep import SweepOptions, sweep_case, sweep_summary  # noqa: E402
from hbtool.analysis.sweep.laws import SweepLaws, samples_at  # noqa: E402
from hbtool.analysis.sweep.stretches import trace_range  # noqa: E402
from hbtool.analysis.sweep.tracer import resized  # noqa: E402
from hbtool.config import load_vehicle  # noqa: E402
from hbtool.driveline.metrics import MESHES, orbit_mesh_metrics  # noqa: E402
from hbtool.eom.driveline import driveline_model  # noqa: E402
from hbtool.provenance import provenance_line  # noqa: E402
from hbtool.solvers.hb.solve import solve_periodic  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "harmonics.md"


def run(case, lo: float, hi: float, opt: SweepOptions) -> dict:
    """One sweep, timed."""
    t0 = time.perf_counter()
    res = sweep_case(case, lo, hi, opt)
    wall = time.perf_counter() - t0
    return {"wall": wall, "ds": res.dataset, "summary": sweep_summary(res.dataset)}


def speed_share(ds) -> dict[int, float]:
    """Fraction of the swept speed range covered at each H (each interval at its end's H)."""
    rpm, h = ds["rpm"].values, ds["harmonics"].values
    span = np.abs(np.diff(rpm))
    total = max(float(span.sum()), 1e-300)
    return {int(x): float(span[h[1:] == x].sum()) / total for x in np.unique(h)}


def deviations(case, lo: float, hi: float, opt: SweepOptions) -> dict:
    """At every point the adaptive sweep holds below the top H: the point re-solved directly at
    the top H from its own orbit (zero-padded), and the largest relative change of the P-P
    deflections and accelerations per pair, and whether the impact types are the same. The
    points are traced again (untimed; the same points as the timed sweep) to have their orbits."""
    st = trace_range(case, (lo, hi), opt, time.time() + 3600.0)
    pts = st.trace.concatenated()
    model = driveline_model(case.at_rpm(lo))
    factor = model.firing_omega / lo
    laws = SweepLaws(model, opt, factor)
    top = int(opt.harmonics)
    out = {f"{m} {q}": 0.0 for m in MESHES for q in ("pp_disp", "pp_accel")}
    out.update(points=0, failed=0, impacts_same=True)
    for i in np.flatnonzero(pts["harmonics"] < top):
        h, rpm, width = int(pts["harmonics"][i]), float(pts["rpm"][i]), float(pts["width"][i])
        exact, smooth = laws.at(top)
        law = smooth if (width > 0 and smooth is not None) else exact
        coef = pts["coefficients"][i][:, : 2 * h + 1]
        s = solve_periodic(
            law.system, factor * rpm, harmonics=top, samples=samples_at(opt, top), initial=resized(coef, top), tol=1e-7
        )
        out["points"] += 1
        if not s.success:
            out["failed"] += 1
            continue
        low_law = laws.at(h)[1] if (width > 0 and laws.at(h)[1] is not None) else laws.at(h)[0]
        a = orbit_mesh_metrics(low_law.system, coef, factor * rpm, samples=opt.time_samples)
        b = orbit_mesh_metrics(law.system, s.coefficients, factor * rpm, samples=opt.time_samples)
        for m in MESHES:
            for q in ("pp_disp", "pp_accel"):
                out[f"{m} {q}"] = max(out[f"{m} {q}"], abs(a[m][q] / b[m][q] - 1))
            out["impacts_same"] = out["impacts_same"] and a[m]["impact"] == b[m]["impact"]
    return out


def bands(summary: dict) -> str:
    """The unloaded pair's rattle bands, to 0.1 r/min."""
    b = summary["rattle"]["unloaded"]
    return ", ".join(f"{x['rpm_from']:.1f}-{x['rpm_to']:.1f} {x['impact']}" for x in b) or "none"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="B-wot:1000:4000,C-coast:1600:4000")
    ap.add_argument("--harmonics", type=int, default=128)
    ap.add_argument("--harmonics-min", type=int, default=16)
    a = ap.parse_args()
    v = load_vehicle()
    load = [os.getloadavg()[0]]
    rows = []
    for spec in a.cases.split(","):
        name, lo, hi = spec.split(":")
        clutch, cond = name.split("-")
        case = v.case(clutch, cond)
        uni = run(case, float(lo), float(hi), SweepOptions(harmonics=a.harmonics))
        adaptive = SweepOptions(harmonics=a.harmonics, harmonics_min=a.harmonics_min)
        ada = run(case, float(lo), float(hi), adaptive)
        rows.append({"case": spec, "uniform": uni, "adaptive": ada, "options": adaptive, "range": (case, lo, hi)})
        print(spec, uni["wall"], ada["wall"], flush=True)
    load.append(os.getloadavg()[0])
    options = {"cases": a.cases, "harmonics": a.harmonics, "harmonics_min": a.harmonics_min}
    lines = [
        f"# H chosen per stretch against a uniform H = {a.harmonics}",
        "",
        provenance_line(options),
        "",
        "Generated by `benchmarks/bench_harmonics.py`, all numbers from one run on this 2-core machine "
        f"(single-threaded BLAS, serial sweeps; 1-minute load average {load[0]:.1f} at the start, {load[1]:.1f} "
        f"at the end). Adaptive: `SweepOptions(harmonics={a.harmonics}, harmonics_min={a.harmonics_min})`, "
        "P-P deflections and impact types of both pairs within 1 % of the next level, checked every 100 r/min "
        "and where a contact pattern changes (band edges located at the top H); defaults otherwise.",
        "",
        "| case | sweep | points | status | sweep wall [s] | ratio to uniform | share of the range per H | "
        "checks of H | unloaded rattle bands |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        for label in ("uniform", "adaptive"):
            x = r[label]
            share = ", ".join(f"{h}: {100 * f:.0f} %" for h, f in speed_share(x["ds"]).items())
            lines.append(
                f"| {r['case']} | {label} | {x['summary']['points']} | {x['summary']['status']} | {x['wall']:.1f} | "
                f"{x['wall'] / r['uniform']['wall']:.2f} | {share} | {len(x['summary']['harmonics_checks'])} | "
                f"{bands(x['summary'])} |"
            )
    lines += [
        "",
        f"The adaptive sweep's points below H = {a.harmonics}, each re-solved directly at H = {a.harmonics} from "
        "its own orbit (untimed; the points traced again): largest relative change of the P-P values, and "
        "whether the impact types are the same:",
        "",
        "| case | points below the top H | re-solves failed | "
        + " | ".join(f"{m} {q}" for m in MESHES for q in ("pp_disp", "pp_accel"))
        + " | impact types same |",
        "|---|---|---|" + "---|" * (2 * len(MESHES) + 1),
    ]
    for r in rows:
        case, lo, hi = r["range"]
        dev = deviations(case, float(lo), float(hi), r["options"])
        cells = " | ".join(f"{100 * dev[f'{m} {q}']:.2f} %" for m in MESHES for q in ("pp_disp", "pp_accel"))
        lines.append(f"| {r['case']} | {dev['points']} | {dev['failed']} | {cells} | {dev['impacts_same']} |")
        print(lines[-1], flush=True)
    OUT.write_text("\n".join(lines) + "\n")
    print(OUT.read_text())


if __name__ == "__main__":
    main()
