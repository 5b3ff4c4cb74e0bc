"""Rattle boundaries continued in two parameters against brute force and the time domain ->
validation/results/boundary_checks.md, benchmarks/results/boundary.md.

Clutch C under WOT, engine speed 1800-3400 r/min x the last-stage stiffness
``clutch.C.stiffness[3]`` 400-900 N m/rad (the issue's example):

1. ``rattle_boundaries``: the start sweep at 400 and every located band edge of the unloaded
   pair continued to 900 (timed).
2. Brute force: the uniform grid of stiffness values that a map needs so that its band edges,
   joined linearly between values, stay within ``--resolution`` r/min (5) of the continued
   curves; one sweep per value with the same options as the start sweep (timed, one run, the
   same machine load): the speed ratio. At each grid value, the sweep's located band edges
   against the curves solved exactly there (``at_values``).
3. The time domain from rest (up to 600 periods, paper's laws) 20 r/min below and above every
   curve at every grid value: the unloaded pair's impact types against those the curve
   separates (cached per speed and value by the hash of the time-domain code).

Usage::

    python validation/boundary_checks.py [--resolution 5] [--workers 2] [--no-benchmark | --benchmark-only]
    # the load map (validation/results/boundary_checks_load.md): six loads, no benchmark
    python validation/boundary_checks.py --key condition.wot.load --values 1:0.95 --units 1 --name load \
        --tag _load --grid 6
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from hbtool.analysis.boundary import rattle_boundaries  # noqa: E402
from hbtool.analysis.sweep import SweepOptions, sweep_case  # noqa: E402
from hbtool.analysis.sweep.laws import SweepLaws, samples_at  # noqa: E402
from hbtool.config import vehicle_builder  # noqa: E402
from hbtool.driveline.metrics import orbit_mesh_metrics  # noqa: E402
from hbtool.eom.driveline import driveline_model  # noqa: E402
from hbtool.provenance import provenance, provenance_line  # noqa: E402
from hbtool.runtime import limit_worker_threads  # noqa: E402
from hbtool.solvers.hb.solve import solve_periodic  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sweep_checks import cached_td  # noqa: E402

HERE = Path(__file__).resolve().parent / "results"
BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "boundary.md"
KEY = "clutch.C.stiffness[3]"
VALUES = (400.0, 900.0)
RPM = (1800.0, 3400.0)
UNITS = "N m/rad"
NAME = "stiffness"
#: suffix of the output files and time-domain cache entries ("" for the default stiffness study)
TAG = ""
TD_SETTINGS = {"max_periods": 600, "max_period_multiple": 4}
OFFSET = 20.0  # r/min either side of a curve for the time domain


_BUILDERS: dict = {}


def case_at(value: float):
    if KEY not in _BUILDERS:
        _BUILDERS[KEY] = vehicle_builder(KEY)
    return _BUILDERS[KEY](value).case("C", "wot", RPM[0])


def sweep_options() -> SweepOptions:
    """What rattle_boundaries runs its start sweep with: the brute-force map's sweeps match it."""
    return SweepOptions(stability=False, check_points=0, spot_checks=0)


def grid_needed(curves: list[dict], resolution: float) -> int:
    """Fewest uniformly spaced values over VALUES whose curve speeds, joined linearly, stay
    within ``resolution`` r/min of every curve (evaluated on a cubic through its traced points)."""
    from scipy.interpolate import CubicSpline

    dense = []
    for c in curves:
        v = np.array([p["value"] for p in c["points"]])
        r = np.array([p["rpm"] for p in c["points"]])
        order = np.argsort(v)
        v, r = v[order], r[order]
        keep = np.concatenate([[True], np.diff(v) > 0])
        dense.append(CubicSpline(v[keep], r[keep]))
    for n in range(4, 200):
        nodes = np.linspace(*VALUES, n)
        ok = True
        for f in dense:
            # the grid values where the map sees this edge (the curve may leave the speed range)
            inside = nodes[(nodes >= f.x[0]) & (nodes <= f.x[-1])]
            if inside.size < 2:
                ok = False
                break
            fine = np.linspace(inside[0], inside[-1], 2001)
            ok &= bool(np.max(np.abs(np.interp(fine, inside, f(inside)) - f(fine))) <= resolution)
        if ok:
            return n
    return 200


def td_point(value: float, rpm: float) -> dict:
    """The time domain from rest at (value, rpm) (:func:`sweep_checks.cached_td`)."""
    return cached_td(
        f"td_boundary_{TAG}{value:.2f}_{rpm:.2f}", case_at(value).at_rpm(rpm), TD_SETTINGS, {"value": value, "rpm": rpm}
    )


def hb_margin(result, rpm: float, friction_rate: float | None = None) -> dict:
    """The HB orbit of a brute-force sweep at ``rpm`` (solved there on the sweep's exact law from
    its nearest point): the unloaded pair's impact type and its margin, the distance [m] of its
    extreme deflections to the nearer flank edge (small: the impact type is at the resolution
    limit, ``sweep_checks.GRAZING_M``). ``friction_rate`` 1: on the paper's clutch friction
    law (the time domain's) instead of the sweep's rate-scaled one."""
    pts = result.trace.concatenated()
    i = int(np.argmin(np.abs(pts["rpm"] - rpm)))
    model = driveline_model(case_at(float(result.dataset.attrs["value"])).at_rpm(RPM[0]))
    factor = model.firing_omega / RPM[0]
    opt = sweep_options()
    if friction_rate is not None:
        opt = replace(opt, friction_rate=friction_rate)
    law = SweepLaws(model, opt, factor).at(int(pts["harmonics"][i]))[0]
    sol = solve_periodic(law.system, factor * rpm, harmonics=int(pts["harmonics"][i]),
                         samples=samples_at(opt, int(pts["harmonics"][i])), initial=pts["coefficients"][i])  # fmt: skip
    if not sol.success:
        return {"impact": "not converged", "margin_m": float("nan"), "half_gap_m": float("nan")}
    met = orbit_mesh_metrics(law.system, sol.coefficients, factor * rpm)["unloaded"]
    g = 0.5 * model.case.driveline.mesh.backlash
    lo, hi = met["min_disp"], met["max_disp"]
    margin = float(min(abs(lo - g), abs(lo + g), abs(hi - g), abs(hi + g)))
    return {"impact": met["impact"], "margin_m": margin, "half_gap_m": g}


def main() -> None:
    global KEY, VALUES, RPM, UNITS, TAG, NAME
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=float, default=5.0, help="r/min")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--no-benchmark",
        action="store_true",
        help="leave benchmarks/results/boundary.md as it is (its timings need a quiet machine)",
    )
    ap.add_argument(
        "--benchmark-only",
        action="store_true",
        help="time the boundaries and the map only (no time-domain checks, no validation table)",
    )
    ap.add_argument("--key", default=KEY, help="config key varied (default the last-stage stiffness)")
    ap.add_argument("--values", default=f"{VALUES[0]:g}:{VALUES[1]:g}", metavar="FROM:TO")
    ap.add_argument("--rpm", default=f"{RPM[0]:g}:{RPM[1]:g}", metavar="LO:HI")
    ap.add_argument("--units", default=UNITS)
    ap.add_argument("--name", default=NAME, help="the parameter's name in the table header")
    ap.add_argument("--tag", default=TAG, help="suffix of the output files (e.g. _load)")
    ap.add_argument(
        "--grid",
        type=int,
        default=0,
        help="brute-force sweeps at this many uniformly spaced values instead of the grid that resolves the "
        "curves to --resolution (validation only: implies --no-benchmark)",
    )
    a = ap.parse_args()
    if a.grid:
        if a.grid < 2 or a.benchmark_only:
            ap.error("--grid needs at least 2 values and no --benchmark-only")
        a.no_benchmark = True
    KEY, UNITS, TAG, NAME = a.key, a.units, a.tag, a.name
    VALUES = tuple(float(x) for x in a.values.split(":"))
    RPM = tuple(float(x) for x in a.rpm.split(":"))
    load = [os.getloadavg()[0]]
    # 1. the boundaries (a first run traces the curves; the grid needs them)
    t0 = time.perf_counter()
    first = rattle_boundaries(case_at, KEY, VALUES, RPM, sweep_options())
    t_boundary = time.perf_counter() - t0
    unloaded = [c for c in first["curves"] if c["pair"] == "unloaded" and c["points"]]
    n = a.grid or grid_needed(unloaded, a.resolution)
    grid = [float(v) for v in np.linspace(*VALUES, n)]
    # the same curves solved exactly at the grid values (untimed: the brute force's grid is the check)
    res = rattle_boundaries(case_at, KEY, VALUES, RPM, sweep_options(), at_values=tuple(grid))
    # 2. brute force: one sweep per grid value (timed)
    edges, t_sweeps, sweeps = {}, [], {}
    for v in grid:
        t1 = time.perf_counter()
        sweeps[v] = sweep_case(case_at(v), *RPM, sweep_options(), labels={"value": v})
        t_sweeps.append(time.perf_counter() - t1)
        ds = sweeps[v].dataset
        edges[v] = [
            float(val)
            for kind, val in zip(ds["special_kind"].values, ds["special_value"].values)
            if str(kind).startswith("graze:unloaded_mesh:")
        ]
    # the boundaries again, started from the map's own first sweep (what `hbtool boundary
    # --from-sweep` does with a sweep the user has): the curves alone (timed)
    t2 = time.perf_counter()
    again = rattle_boundaries(case_at, KEY, VALUES, RPM, sweep_options(), start_sweep=sweeps[grid[0]].dataset)
    t_curves = time.perf_counter() - t2
    same = [c["points"] for c in again["curves"]] == [c["points"] for c in first["curves"]]
    t_one = max(c["wall_time_s"] for c in again["curves"] if c["pair"] == "unloaded")
    load.append(os.getloadavg()[0])
    options = {"key": KEY, "values": list(VALUES), "rpm": list(RPM), "resolution": a.resolution, "grid": n}
    if a.benchmark_only:
        write_benchmark(first, t_boundary, (t_curves, same, t_one), grid, t_sweeps, n, a.resolution, load, options)
        return
    # 3. the time domain on either side of every curve at every grid value
    jobs = [(v, k, side, at["rpm"] + (OFFSET if side == "above" else -OFFSET))
            for k, c in enumerate(res["curves"]) if c["pair"] == "unloaded"
            for at in c["at_values"] for v in [at["value"]] for side in ("below", "above")]  # fmt: skip
    with ProcessPoolExecutor(max_workers=a.workers, initializer=limit_worker_threads) as pool:
        tds = list(pool.map(td_point, [j[0] for j in jobs], [j[3] for j in jobs]))
    verdicts = {(v, k, side): t for (v, k, side, _), t in zip(jobs, tds)}
    for v, k, side, r in jobs:  # the HB orbit at the same speed, its margin to the flanks
        paper = hb_margin(sweeps[v], r, friction_rate=1.0)
        verdicts[(v, k, side)] = {**verdicts[(v, k, side)], "hb": {**hb_margin(sweeps[v], r), "paper": paper}}
    options = {"key": KEY, "values": list(VALUES), "rpm": list(RPM), "resolution": a.resolution, "grid": n,
               **TD_SETTINGS}  # fmt: skip
    write_validation(res, grid, edges, verdicts, options)
    if not a.no_benchmark:
        write_benchmark(first, t_boundary, (t_curves, same, t_one), grid, t_sweeps, n, a.resolution, load, options)
    figure(res, edges)


def _unit() -> str:
    """`` UNITS`` after a value, nothing for a dimensionless one."""
    return "" if UNITS == "1" else f" {UNITS}"


def write_validation(res, grid, edges, verdicts, options) -> None:
    lines = [
        f"# Rattle boundaries continued in two parameters: clutch C, WOT, {NAME} ({KEY})",
        "",
        provenance_line(options),
        "",
        "Generated by `validation/boundary_checks.py`. Boundaries: `rattle_boundaries` (H = 128, exact laws, "
        f"clutch friction at the sweep's rate scale), the start sweep at {KEY} = {VALUES[0]:g}{_unit()} over "
        f"{RPM[0]:g}-{RPM[1]:g} r/min, each located band edge of the unloaded pair continued to {VALUES[1]:g}; "
        f"the curve solved exactly at each value of the brute-force grid ({len(grid)} uniformly spaced values, "
        "`at_values`). Brute force: one sweep "
        "per grid value with the same options, its located band edges (`locate_events`). Time domain: "
        f"`simulate_steady_state` from rest on the paper's laws, up to {TD_SETTINGS['max_periods']} periods, "
        f"{OFFSET:g} r/min below and above the curve; expected: the impact types the curve separates at the "
        "start sweep.",
        "",
        f"| {NAME} [{UNITS}] | curve (kind, start) | continued [r/min] | sweep edge [r/min] | difference [r/min] | "
        f"TD -{OFFSET:g} r/min: expected / got | TD +{OFFSET:g} r/min: expected / got |",
        "|---|---|---|---|---|---|---|",
    ]
    worst, td_ok, td_n, differ = 0.0, 0, 0, []
    for k, c in enumerate(res["curves"]):
        if c["pair"] != "unloaded":
            continue
        for at in c["at_values"]:
            v = at["value"]
            near = min(edges.get(v, []), key=lambda e: abs(e - at["rpm"]), default=None)
            diff = abs(near - at["rpm"]) if near is not None else float("nan")
            worst = max(worst, diff) if near is not None else worst
            cells = []
            for side in ("below", "above"):
                t = verdicts[(v, k, side)]
                got = t["impact"]["unloaded"] + ("" if t["status"] == "periodic" else f" ({t['status']})")
                td_n += 1
                td_ok += int(t["impact"]["unloaded"] == c[side])
                note = ""
                if t["impact"]["unloaded"] != c[side]:
                    hb = t["hb"]
                    note = (
                        f" **differs** (HB there: {hb['impact']}, {hb['margin_m']:.1e} m from a flank edge; on the "
                        f"paper's friction law {hb['paper']['impact']}, {hb['paper']['margin_m']:.1e} m)"
                    )
                    differ.append((v, t["rpm"], hb))
                cells.append(f"{c[side]} / {got}{note}")
            lines.append(
                f"| {v:.6g} | {c['kind']} from {c['start_rpm']:.1f} | {at['rpm']:.2f} | "
                + (f"{near:.2f} | {diff:.3f}" if near is not None else "none | -")
                + f" | {cells[0]} | {cells[1]} |"
            )
    lines += [
        "",
        f"Largest difference between a continued curve and the brute-force sweep's band edge: {worst:.3f} r/min "
        f"over {len(grid)} {NAME} values; the time domain shows the expected impact type at {td_ok} of {td_n} "
        "speeds."
        + "".join(
            f" At {NAME} {v:g}{_unit()}, {r:.1f} r/min the HB orbit ({hb['impact']}) is {hb['margin_m']:.1e} m from a flank "
            f"edge ({hb['margin_m'] / hb['half_gap_m']:.1e} of b/2) on the sweep's clutch friction, "
            f"{hb['paper']['margin_m']:.1e} m on the paper's (the time domain's)"
            + (
                ": the friction's rate scaling moves the margin by a large part of itself, so the impact type there "
                "has no reliable sign (past the end of the band the pair stays on its flank by nanometres for tens "
                "of r/min)."
                if abs(hb["margin_m"] - hb["paper"]["margin_m"]) >= 0.3 * hb["margin_m"]
                else "; not explained."
            )
            for v, r, hb in differ
        ),
        "",
        "Curves: "
        + "; ".join(
            f"{c['kind']} of the {c['pair']} pair from {c['start_rpm']:.1f} r/min: {len(c['points'])} points, "
            f"{c['status']} ({c['message']})"
            for c in res["curves"]
        )  # fmt: skip
        + ".",
        "",
    ]
    (HERE / f"boundary_checks{TAG}.md").write_text("\n".join(lines))
    (HERE / f"boundary_checks{TAG}.json").write_text(
        json.dumps({"provenance": provenance(options), "result": res, "edges": {str(k): v for k, v in edges.items()},
                    "largest_difference_rpm": worst, "td_agree": td_ok, "td_checked": td_n}, indent=1, default=float)
    )  # fmt: skip


def write_benchmark(res, t_boundary, t_curves, grid, t_sweeps, n, resolution, load, options) -> None:
    brute = float(sum(t_sweeps))
    t_curves, same, t_one = t_curves
    curves = [c for c in res["curves"] if c["pair"] == "unloaded"]
    lines = [
        "# Rattle boundary by continuation against the brute-force map",
        "",
        provenance_line(options),
        "",
        f"Generated by `validation/boundary_checks.py`, one run, serial, load average {load[0]:.1f} at the start and "
        f"{load[-1]:.1f} after the sweeps. Clutch C, WOT, {RPM[0]:g}-{RPM[1]:g} r/min x {KEY} "
        f"{VALUES[0]:g}-{VALUES[1]:g}, H = 128. The brute-force map resolves the curves to {resolution:g} r/min "
        f"when it has {n} uniformly spaced values (its edges joined linearly between values, against the "
        "continued curves); it was run, one sweep per value with the start sweep's options.",
        "",
        "| method | runs | wall [s] |",
        "|---|---|---|",
        f"| continuation (start sweep + {len(curves)} curves) | 1 sweep, {len(curves)} curves | {t_boundary:.1f} |",
        f"| continuation from a stored sweep (`--from-sweep`: the curves alone) | {len(curves)} curves | "
        f"{t_curves:.1f} |",
        f"| one curve from a stored sweep (the slower of the {len(curves)}) | 1 curve | {t_one:.1f} |",
        f"| brute-force map | {len(grid)} sweeps | {brute:.1f} |",
        "",
        f"Speed-up: {brute / t_boundary:.1f}x (start sweep {res['sweep']['wall_time_s']:.1f} s of the continuation's "
        f"{t_boundary:.1f} s; sweeps of the map {min(t_sweeps):.1f}-{max(t_sweeps):.1f} s each); from a stored "
        f"sweep {brute / t_curves:.1f}x (its curves "
        + ("the same points as the continuation's own" if same else "**not the same** as the continuation's own")
        + f"); one curve {brute / t_one:.1f}x.",
        "",
    ]
    BENCH.write_text("\n".join(lines))


def figure(res, edges) -> None:
    from hbtool.plots.boundary import boundary_plot
    from hbtool.plots.style import save_figure

    ax = boundary_plot(res)
    for v, es in edges.items():
        ax.plot(es, [v] * len(es), "kx", ms=5, label=None)
    ax.plot([], [], "kx", label="brute-force sweep's band edges")
    ax.legend(fontsize=8)
    save_figure(ax.figure, HERE / f"boundary_C-wot{TAG}.png")


if __name__ == "__main__":
    main()
