"""Time-domain spot checks of the engine-speed sweeps -> validation/results/sweep_checks.md.

For each case (clutch-condition) the sweep 1000-4000 r/min is computed (or read from
``validation/results/sweeps/<case>.nc`` when the current package source made it),
``--points`` engine speeds spread evenly over the range are taken at the nearest sweep
points, and the time-domain validator is run at each from the static equilibrium (the
independent baseline, cached per speed and per hash of the code that computes it in
``validation/results/cache/``). The table compares impact types and P-P deflections;
a figure per case overlays the time-domain points on the HB curves.

Usage::

    python validation/sweep_checks.py --cases B-wot,A-wot --points 20
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import xarray as xr

from hbtool.analysis.sweep import SweepOptions, sweep_case, sweep_summary
from hbtool.config import load_vehicle
from hbtool.driveline.metrics import window_metrics
from hbtool.eom.driveline import driveline_model
from hbtool.provenance import code_hash, provenance, provenance_line, source_hash
from hbtool.results.branch import IMPACT_NAMES
from hbtool.results.timeseries import write_netcdf
from hbtool.solvers import timedomain as td

HERE = Path(__file__).resolve().parent / "results"
#: |unloaded margin| below which the impact type is at the resolution limit (2e-5 of b/2):
#: the re-solve at 2H moves the unloaded P-P deflection by up to ~1 %, i.e. ~3e-9 m
#: (benchmarks/results/sweep.md), so a margin this small has no reliable sign
GRAZING_M = 1e-9
#: periods of the time-domain runs started on the HB orbit (--method orbit)
ORBIT_PERIODS = 20
SWEEPS = HERE / "sweeps"
CACHE = HERE / "cache"
#: settings of the time-domain runs from rest (recorded in each cached run and checked on reading)
TD_SETTINGS = {"max_periods": 600, "max_period_multiple": 4}
#: the package modules a time-domain run depends on: their hash is part of the cache key, so a
#: change to the solver, the model or the configuration recomputes the cached runs (a change
#: elsewhere, e.g. to HB, does not: these runs are the independent baseline)
# the vehicle's configuration files, not the built-in study's (hbtool/config/study.toml): a
# change of the study's solver or options must not invalidate hours of time-domain runs
TD_CODE = ("solvers/timedomain", "solvers/metrics.py", "eom", "model", "config/default.toml", "config/__init__.py",
           "config/problem.py", "driveline/metrics.py")  # fmt: skip


def _options_record(opt: SweepOptions) -> tuple[dict, dict]:
    """The sweep's options as its dataset stores them (attributes ``options`` and
    ``continuation_options``)."""
    d = asdict(opt)
    return {k: v for k, v in d.items() if k != "continuation"}, d["continuation"]


def load_sweep(
    vehicle, name: str, rpm_range=(1000.0, 4000.0), orbit_points: int = 0, options=None, file_name=None
) -> xr.Dataset:
    """The sweep of ``name`` ("B-wot"), cached as NetCDF (``file_name``, default ``<name>.nc``)
    and recomputed when the package source or the options change (the file's
    ``provenance_source_hash`` is not the current :func:`~hbtool.provenance.source_hash`, or its
    ``options`` are not ``options``); with ``orbit_points``
    its own time-domain spot checks (ORBIT_PERIODS periods from the HB orbit) at that many spread
    speeds and every rattle band's middle; ``options`` (a SweepOptions) replace those."""
    SWEEPS.mkdir(parents=True, exist_ok=True)
    path = SWEEPS / (file_name or f"{name}.nc")
    opt = options or SweepOptions(spot_checks=orbit_points, spot_check_periods=ORBIT_PERIODS)
    if path.exists():
        ds = xr.load_dataset(path, engine="scipy")
        same_options = [json.loads(ds.attrs.get(k, "null")) for k in ("options", "continuation_options")] == [
            json.loads(json.dumps(x, default=str)) for x in _options_record(opt)
        ]
        if ds.attrs.get("provenance_source_hash") == source_hash() and same_options:
            return ds
        print(f"{name}: the cached sweep was not made by the current source and options, recomputing", flush=True)
    clutch, cond = name.split("-")
    res = sweep_case(vehicle.case(clutch, cond), *rpm_range, opt, labels={"clutch": clutch})
    # written with the provenance attributes (sweep_case stamps its options already)
    write_netcdf(res.dataset, path)
    return res.dataset


def cached_td(stem: str, case, settings: dict, fields: dict, start=None) -> dict:
    """The time-domain steady state of ``case`` (a DrivelineCase at its speed) from rest, or from
    ``start`` (``{"q": [...], "qdot": [...]}``), cached as JSON ``<stem>_<hash>`` in CACHE, the
    hash that of the code in TD_CODE; a cached run made with other ``settings`` or another start
    is recomputed. ``fields`` (what the stem encodes: the case, the speed, a parameter value)
    head the record and its provenance. The record has the period multiple, the window's
    ``metrics`` and ``impact`` per pair, and ``state``: the state at the start of the last window
    (a whole number of periods in), from which a run at a neighbouring speed can start."""
    CACHE.mkdir(parents=True, exist_ok=True)
    path = CACHE / f"{stem}_{code_hash(*TD_CODE)}.json"
    if path.exists():
        out = json.loads(path.read_text())
        # the file name does not hold the settings: they are checked against the record
        options = (out.get("provenance") or {}).get("options") or {}
        if all(options.get(k) == v for k, v in settings.items()) and options.get("start") == start:
            return out
    model = driveline_model(case)
    init = {} if start is None else {"q0": np.asarray(start["q"], float), "qdot0": np.asarray(start["qdot"], float)}
    res = td.simulate_steady_state(model.system, model.firing_omega, **settings, **init)
    met = window_metrics(model.system, res)
    out = {
        **fields,
        "status": str(res.status),
        "message": res.message,
        "period_multiple": res.period_multiple,
        "periodic": bool(res.periodic),
        "periods_simulated": res.periods_simulated,
        "wall_time_s": res.wall_time_s,
        "metrics": met,
        "impact": {k: met.get(k, {}).get("impact", "") for k in ("engaged", "unloaded")},
        "state": {"q": res.q[:, 0].tolist(), "qdot": res.qdot[:, 0].tolist()} if res.q.shape[1] else None,
        "provenance": provenance({**fields, **settings, "start": start}),
    }
    path.write_text(json.dumps(out, indent=1, default=float))
    return out


def td_point(vehicle, name: str, rpm: float, settings=None, prefix: str = "td_sweep", start=None) -> dict:
    """:func:`cached_td` of case ``name`` ("B-wot") at ``rpm`` (file ``<prefix>_<case>_<rpm>``;
    settings default TD_SETTINGS; a run from another ``start`` needs its own ``prefix``)."""
    clutch, cond = name.split("-")
    case = vehicle.case(clutch, cond).at_rpm(rpm)
    settings = TD_SETTINGS if settings is None else settings
    return cached_td(f"{prefix}_{name}_{rpm:.2f}", case, settings, {"case": name, "rpm": rpm}, start)


def grazing_distance(ds: xr.Dataset, i: int) -> float:
    """Distance [m] of the unloaded pair's extreme deflections to the nearest flank threshold
    (+-b/2): small when a contact (either flank) is about to start or end."""
    g = 0.5 * 1e-4
    lo, hi = float(ds["min_disp"].values[i, 1]), float(ds["max_disp"].values[i, 1])
    return min(abs(lo - g), abs(lo + g), abs(hi - g), abs(hi + g))


def orbit_rows(ds: xr.Dataset) -> list[dict]:
    """Rows from the sweep's own spot checks (time domain started on the HB orbit)."""
    rows = []
    for c in range(ds.sizes["check"]):
        i = int(ds["check_point"].values[c])
        hb = {
            k: {"impact": IMPACT_NAMES[int(ds["impact"].values[i, j])], "pp_disp": float(ds["pp_disp"].values[i, j])}
            for j, k in enumerate(("engaged", "unloaded"))
        }
        td_imp = [int(x) for x in ds["check_td_impact"].values[c]]
        met = {
            k: {"impact": IMPACT_NAMES.get(td_imp[j], "?"), "pp_disp": float(ds["check_td_pp_disp"].values[c, j])}
            for j, k in enumerate(("engaged", "unloaded"))
        }
        drift = float(ds["check_drift"].values[c])
        same = all(hb[k]["impact"] == met[k]["impact"] for k in hb)
        stable = bool(ds["stable"].values[i])
        margin = float(ds["min_disp"].values[i, 1] - 0.5 * 1e-4)
        unstable = "" if stable else " (HB unstable)"
        if same and bool(ds["check_agree"].values[c]):
            verdict = "agree" + unstable
        elif same:
            verdict = f"same impacts, {ds['check_problems'].values[c]}{unstable}"
        elif grazing_distance(ds, i) < GRAZING_M:
            verdict = "grazing"
        elif not stable:
            verdict = "HB unstable"
        else:
            verdict = "**disagree**"
        td = {
            "metrics": met,
            "status": f"from the HB orbit, drift {drift:.1e}",
            "period_multiple": 1,
            "periodic": True,
            "wall_time_s": math.nan,
        }
        rows.append(
            {
                "rpm": float(ds["rpm"].values[i]),
                "hb": hb,
                "td": td,
                "stable": stable,
                "verdict": verdict,
                "unloaded_margin": margin,
                "grazing": grazing_distance(ds, i),
                "segment": int(ds["segment"].values[i]),
            }
        )
    rows.sort(key=lambda r: r["rpm"])
    return rows


def check_case(vehicle, name: str, points: int, method: str = "rest") -> dict:
    ds = load_sweep(vehicle, name, orbit_points=points if method == "orbit" else 0)
    if "check_rpm" in ds:
        return {
            "name": name,
            "summary": sweep_summary(ds),
            "rows": orbit_rows(ds),
            "dataset": ds,
            "method": f"orbit ({ORBIT_PERIODS} periods from the HB orbit)",
        }
    rpm = ds["rpm"].values
    targets = np.linspace(rpm.min(), rpm.max(), points)
    rows = []
    used: set[int] = set()
    for t in targets:
        # the nearest sweep point not taken yet (where the sweep's steps are long, two targets
        # could otherwise land on one point)
        order = np.argsort(np.abs(rpm - t), kind="stable")
        i = int(next(k for k in order if int(k) not in used))
        used.add(i)
        r = float(rpm[i])
        tdr = td_point(vehicle, name, r)
        hb = {
            k: {"impact": IMPACT_NAMES[int(ds["impact"].values[i, j])], "pp_disp": float(ds["pp_disp"].values[i, j])}
            for j, k in enumerate(("engaged", "unloaded"))
        }
        m = tdr["metrics"]
        same = bool(m) and all(hb[k]["impact"] == m[k]["impact"] for k in hb)
        stable = bool(ds["stable"].values[i])
        # where the HB orbit is unstable or the time domain is not T-periodic, agreement of the
        # impact type is not expected; the row says which
        margin = float(ds["min_disp"].values[i, 1] - 0.5 * 1e-4)
        if same:
            verdict = "agree"
        elif grazing_distance(ds, i) < GRAZING_M:
            verdict = "grazing"
        elif not stable:
            verdict = "HB unstable"
        elif not tdr["periodic"] or (tdr["period_multiple"] or 1) > 1:
            verdict = "TD not T-periodic"
        else:
            verdict = "**disagree**"
        rows.append(
            {
                "rpm": r,
                "hb": hb,
                "td": tdr,
                "stable": stable,
                "verdict": verdict,
                "unloaded_margin": margin,
                "grazing": grazing_distance(ds, i),
                "segment": int(ds["segment"].values[i]),
            }
        )
    return {
        "name": name,
        "summary": sweep_summary(ds),
        "rows": rows,
        "dataset": ds,
        "method": "rest (simulate_steady_state from the static equilibrium)",
    }


def figure(res: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hbtool.plots.sweep import sweep_plot

    fig = sweep_plot(res["dataset"])
    ax = fig.axes[0]
    for k, mk in (("engaged", "s"), ("unloaded", "o")):
        x = [r["rpm"] for r in res["rows"] if r["td"]["metrics"]]
        y = [r["td"]["metrics"][k]["pp_disp"] for r in res["rows"] if r["td"]["metrics"]]
        ax.plot(x, y, mk, mfc="none", color="k", label=f"time domain, {k}")
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles))  # one entry per label (bifurcation markers repeat it)
    ax.legend(unique.values(), unique.keys(), fontsize=7)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_report(results: list[dict], options: dict) -> None:
    """Write sweep_checks.md; ``options``: the settings of this run (its provenance line)."""
    lines = [
        "# Engine-speed sweeps: time-domain spot checks",
        "",
        provenance_line(options),
        "",
        "Generated by `validation/sweep_checks.py`. Sweep: `hbtool.analysis.sweep.sweep_case` with the default "
        "`SweepOptions` (H = 128, N = 4096, exact contact laws, clutch friction switches at rate scale 0.1, "
        "Hill stability on 16 harmonics). Time domain: `simulate_steady_state` from the static equilibrium "
        f"(LSODA, up to {TD_SETTINGS['max_periods']} periods, period multiples 1-{TD_SETTINGS['max_period_multiple']}), "
        "the paper's laws exactly. "
        "Unloaded margin: smallest unloaded-mesh deflection minus b/2 on the HB orbit (negative: the "
        "drive flank separates). The sweeps are cached in `validation/results/sweeps/` and recomputed when "
        "the package source changes (a file whose `provenance_source_hash` attribute is not the current "
        "source hash; delete a file to recompute it anyway); the time-domain runs from rest are cached per "
        "speed in `validation/results/cache/`, keyed by the hash of the code that computes them (time-domain "
        "solver, equations of motion, model, configuration, metrics). The speeds are the sweep points "
        "nearest to evenly spread targets, each used once. "
        f"Verdict *grazing*: the impact types differ and an extreme of the HB orbit's unloaded-pair "
        f"deflection is within {GRAZING_M:g} m of a flank threshold (+-b/2), i.e. at grazing, where "
        "neither solver resolves the type. *same impacts, ...*: the impact types agree, another part of "
        "the orbit check does not (named).",
        "",
        "Two time-domain methods: *rest*, the validator `simulate_steady_state` from the static equilibrium "
        "(hundreds of periods, the independent check), and *orbit*, the sweep's own spot checks "
        f"(`SweepOptions.spot_checks`) run for {ORBIT_PERIODS} periods on the paper's laws from the HB "
        "orbit (`orbit_check`: period-map drift <= 0.05, same impact types, P-P deflections within 5 %), "
        "at evenly spread speeds and the middle of every rattle band; used where the validator from rest "
        "costs hours (rattling cases need up to 600 periods per speed).",
        "",
        "| case | method | sweep points | sweep status | bridged gaps | wall [s] | impact types agree | whole check "
        "agrees | grazing | HB unstable / TD not T-periodic | disagree |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for res in results:
        s = res["summary"]
        v = [r["verdict"] for r in res["rows"]]
        same = sum(x.startswith("agree") or x.startswith("same impacts") for x in v)
        lines.append(
            f"| {res['name']} | {res['method'].split()[0]} | {s['points']} | {s['status']} | {len(s['gaps'])} | "
            f"{s['wall_time_s']:.0f} | {same} of {len(v)} | {sum(x.startswith('agree') for x in v)} | {v.count('grazing')} | "
            f"{v.count('HB unstable') + v.count('TD not T-periodic')} | {v.count('**disagree**')} |"
        )
    lines.append("")
    for res in results:
        s = res["summary"]
        n_agree = sum(r["verdict"].startswith("agree") or r["verdict"].startswith("same impacts") for r in res["rows"])
        lines += [
            f"## {res['name']}",
            "",
            f"Time-domain method: {res['method']}. Sweep laws (as computed and "
            f"cached, by the code of that time): {s['laws']}.",
            "",
            f"Sweep: {s['points']} points, status {s['status']} ({s['message']}), {len(s['gaps'])} bridged gaps, "
            f"{s['wall_time_s']:.0f} s. Rattle bands: unloaded {s['rattle']['unloaded'] or 'none'}; engaged "
            f"{s['rattle']['engaged'] or 'none'}. Bifurcations: {s['bifurcations'] or 'none'}.",
            "",
            f"Impact types agree at **{n_agree} of {len(res['rows'])}** speeds.",
            "",
            f"![{res['name']}](sweep_{res['name']}.png)",
            "",
            "| r/min | HB unloaded / engaged | TD unloaded / engaged | TD status | HB stable | "
            "unloaded P-P disp HB / TD [m] | engaged P-P disp HB / TD [m] | unloaded margin [m] | grazing distance [m] | "
            "verdict |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in res["rows"]:
            m = r["td"]["metrics"]
            tdi = f"{m['unloaded']['impact']} / {m['engaged']['impact']}" if m else "-"
            pu = f"{r['hb']['unloaded']['pp_disp']:.3e} / {m['unloaded']['pp_disp']:.3e}" if m else "-"
            pe = f"{r['hb']['engaged']['pp_disp']:.3e} / {m['engaged']['pp_disp']:.3e}" if m else "-"
            lines.append(
                f"| {r['rpm']:.1f} | {r['hb']['unloaded']['impact']} / {r['hb']['engaged']['impact']} | {tdi} | "
                f"{r['td']['status']} (x{r['td']['period_multiple']}) | {'yes' if r['stable'] else 'no'} | "
                f"{pu} | {pe} | {r['unloaded_margin']:.2e} | {r['grazing']:.2e} | {r['verdict']} |"
            )
        tdw = [r["td"]["wall_time_s"] for r in res["rows"] if np.isfinite(r["td"]["wall_time_s"])]
        if tdw:
            lines += [
                "",
                f"Time-domain cost at these speeds: mean {np.mean(tdw):.1f} s per speed "
                f"(min {np.min(tdw):.1f}, max {np.max(tdw):.1f}).",
                "",
            ]
        else:
            lines += [""]
    (HERE / "sweep_checks.md").write_text("\n".join(lines) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="B-wot,A-wot,C-wot,A-coast,B-coast,C-coast")
    ap.add_argument("--points", type=int, default=20)
    ap.add_argument(
        "--method",
        choices=("rest", "orbit"),
        default="rest",
        help="time domain for sweeps computed now: from rest (validator) or from the HB orbit",
    )
    a = ap.parse_args()
    vehicle = load_vehicle()
    results = []
    names = a.cases.split(",")
    methods = {n: a.method for n in names}
    # cases computed before (cached sweep) stay in the report (recomputed if the source changed
    # since, with the time-domain method they were made with: their own spot checks or not)
    for p in sorted(SWEEPS.glob("*.nc")):
        if p.stem not in methods:
            names.append(p.stem)
            with xr.open_dataset(p, engine="scipy") as old:
                methods[p.stem] = "orbit" if "check_rpm" in old else "rest"
    # the settings that make the numbers (the sweeps' own options are in their NetCDF files)
    options = {
        "cases": names,
        "points": a.points,
        "method": methods,
        "orbit_periods": ORBIT_PERIODS,
        "td": TD_SETTINGS,
    }
    for name in names:
        t0 = time.perf_counter()
        res = check_case(vehicle, name, a.points, methods[name])
        figure(res, HERE / f"sweep_{name}.png")
        results.append(res)
        print(f"{name}: done in {time.perf_counter() - t0:.0f} s", flush=True)
        write_report(results, options)


if __name__ == "__main__":
    main()
