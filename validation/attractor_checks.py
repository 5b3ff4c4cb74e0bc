"""What the vehicle does, against what the sweep's branches say -> validation/results/attractor_checks.md.

For a case and speed range, the sweep with its period-doubled branches
(``SweepOptions(period_doubling=True)``; cached in ``validation/results/sweeps/`` per source
hash) gives at each checked speed every response it traced there: the T-periodic branch and
the branches of twice the period, each stable or not, with the impact type of both pairs. The
time-domain validator from rest (``simulate_steady_state``, up to ``TD_SETTINGS`` periods,
period multiples up to 4; cached per speed in ``validation/results/cache/`` by the hash of the
time-domain code) says what the vehicle settles on: its period multiple and impact types. A
speed agrees when the time domain's (period multiple, unloaded impact type) is that of a stable
HB response there; where no traced response is stable the band is non-periodic for HB (torus,
chaos, or a branch not traced) and the time domain's verdict is the answer.

Usage::

    python validation/attractor_checks.py --case B-coast --rpm 2800:3800 --step 100 --workers 2
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import xarray as xr

from hbtool.analysis.sweep import SweepOptions, sweep_case, sweep_summary
from hbtool.analysis.sweep.attractors import responses_at
from hbtool.config import load_vehicle
from hbtool.driveline.metrics import MESHES, window_metrics
from hbtool.eom.driveline import driveline_model
from hbtool.provenance import code_hash, provenance, provenance_line, source_hash
from hbtool.results.timeseries import write_netcdf
from hbtool.runtime import limit_worker_threads
from hbtool.solvers import timedomain as td

HERE = Path(__file__).resolve().parent / "results"
SWEEPS, CACHE = HERE / "sweeps", HERE / "cache"
#: the time domain from rest: B-coast's period-2 orbit is reached after ~1000 periods at 3000 r/min
TD_SETTINGS = {"max_periods": 2400, "max_period_multiple": 4}
#: the modules a time-domain run depends on (the cache key), as in sweep_checks.py
TD_CODE = ("solvers/timedomain", "solvers/metrics.py", "eom", "model", "config", "driveline/metrics.py")


def load_sweep(vehicle, name: str, rpm_range: tuple[float, float]) -> xr.Dataset:
    """The sweep of ``name`` over ``rpm_range`` with its period-doubled branches, cached per source hash."""
    SWEEPS.mkdir(parents=True, exist_ok=True)
    path = SWEEPS / f"{name}_period_doubling_{rpm_range[0]:.0f}_{rpm_range[1]:.0f}.nc"
    if path.exists():
        ds = xr.load_dataset(path, engine="scipy")
        if ds.attrs.get("provenance_source_hash") == source_hash():
            return ds
    clutch, cond = name.split("-")
    opt = SweepOptions(period_doubling=True, check_points=0, spot_checks=1)
    res = sweep_case(vehicle.case(clutch, cond), *rpm_range, opt, labels={"clutch": clutch})
    write_netcdf(res.dataset, path)
    return res.dataset


def td_from_rest(name: str, rpm: float) -> dict:
    """The time domain from rest at ``rpm`` (cached JSON keyed by case, speed and TD code)."""
    CACHE.mkdir(parents=True, exist_ok=True)
    path = CACHE / f"td_attractor_{name}_{rpm:.2f}_{code_hash(*TD_CODE)}.json"
    if path.exists():
        out = json.loads(path.read_text())
        options = (out.get("provenance") or {}).get("options") or {}
        if all(options.get(k) == v for k, v in TD_SETTINGS.items()):
            return out
    clutch, cond = name.split("-")
    model = driveline_model(load_vehicle().case(clutch, cond).at_rpm(rpm))
    res = td.simulate_steady_state(model.system, model.firing_omega, **TD_SETTINGS)
    out = {
        "rpm": rpm,
        "status": str(res.status),
        "period_multiple": res.period_multiple,
        "periods_simulated": res.periods_simulated,
        "wall_time_s": res.wall_time_s,
        "metrics": window_metrics(model.system, res),
        "provenance": provenance({"case": name, "rpm": rpm, **TD_SETTINGS}),
    }
    path.write_text(json.dumps(out, indent=1, default=float))
    return out


def row(ds: xr.Dataset, t: dict) -> dict:
    """One speed: the HB responses, the time domain's verdict, and whether they agree."""
    rpm = t["rpm"]
    hb = responses_at(ds, rpm)
    stable = [r for r in hb if r["stable"]]
    td_imp = [t["metrics"].get(m, {}).get("impact", "?") for m in MESHES]
    nu = t["period_multiple"]
    if stable:
        agree = any(r["period_multiple"] == nu and r["impact"]["unloaded"] == td_imp[1] for r in stable)
        verdict = ", ".join(f"{r['source']}: {r['impact']['unloaded']}" for r in stable)
    else:
        agree, verdict = None, "none stable (non-periodic for HB)"
    return {"rpm": rpm, "hb": hb, "verdict": verdict, "td_impact": td_imp, "td": t, "agree": agree}


def write_report(name: str, rpm_range, ds: xr.Dataset, rows: list[dict], options: dict) -> Path:
    s = sweep_summary(ds)
    lines = [
        f"# {name}: attractors against the time domain from rest",
        "",
        provenance_line(options),
        "",
        "Generated by `validation/attractor_checks.py`. HB: the sweep "
        f"{rpm_range[0]:.0f}-{rpm_range[1]:.0f} r/min with its period-doubled branches "
        "(`SweepOptions(period_doubling=True)`, H = 128, the doubled branches at 256 harmonics of omega/2), "
        "stable or not at each speed (every branch crossing the speed). Time domain: `simulate_steady_state` "
        f"from the static equilibrium, up to {TD_SETTINGS['max_periods']} periods, period multiples up to "
        f"{TD_SETTINGS['max_period_multiple']}. Agree: the time domain's period multiple and unloaded impact "
        "type are those of a stable HB response at that speed.",
        "",
        f"Sweep: status {s['status']}; bifurcations of the T-branch: "
        + (", ".join(f"{b['type']} at {b['rpm']:.1f}" for b in s["bifurcations"]) or "none")
        + ".",
        "",
    ]
    for b in s["period_doubled"]:
        lines.append(
            f"Period-doubled branch {b['branch']}: from the period doubling at {b['from_rpm']:.1f} r/min, "
            f"{b['points']} points, {b['status']} ({b['message']}); unloaded rattle "
            + (
                ", ".join(f"{x['rpm_from']:.1f}-{x['rpm_to']:.1f} {x['impact']}" for x in b["rattle"]["unloaded"])
                or "none"
            )
            + "; stable "
            + (", ".join(f"{x['rpm_from']:.1f}-{x['rpm_to']:.1f}" for x in b["stable"]) or "nowhere")
            + "; spot checks: "
            + (
                ", ".join(
                    f"{c['rpm']:.0f} r/min {'agree' if c['agree'] and c['impact_agree'] else 'differ'}"
                    for c in b["spot_checks"]
                )
                or "none"
            )
            + "."
        )
    lines += [
        "",
        "| r/min | HB responses (source: stable?, unloaded impact) | HB attractor(s) | TD period multiple | "
        "TD unloaded impact | TD periods | agree |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        hb = "; ".join(
            f"{x['source']}: {'stable' if x['stable'] else 'unstable'}, {x['impact']['unloaded']}" for x in r["hb"]
        )
        t = r["td"]
        nu = t["period_multiple"] if t["period_multiple"] is not None else f"not periodic ({t['status']})"
        agree = {True: "yes", False: "**no**", None: "(TD decides)"}[r["agree"]]
        lines.append(
            f"| {r['rpm']:.0f} | {hb} | {r['verdict']} | {nu} | {r['td_impact'][1]} | {t['periods_simulated']} | {agree} |"
        )
    n_yes = sum(r["agree"] is True for r in rows)
    n_no = sum(r["agree"] is False for r in rows)
    n_none = sum(r["agree"] is None for r in rows)
    lines += ["", f"Agree at {n_yes} of {len(rows)} speeds; differ at {n_no}; no stable HB response at {n_none}.", ""]
    out = HERE / f"attractor_checks_{name}.md"
    out.write_text("\n".join(lines) + "\n")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="B-coast")
    ap.add_argument("--rpm", default="2800:3800", metavar="LO:HI")
    ap.add_argument("--step", type=float, default=100.0)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    lo, hi = (float(x) for x in a.rpm.split(":"))
    speeds = [float(x) for x in np.arange(lo, hi + 1e-9, a.step)]
    with ProcessPoolExecutor(max_workers=a.workers, initializer=limit_worker_threads) as pool:
        futures = [pool.submit(td_from_rest, a.case, r) for r in speeds]
        ds = load_sweep(load_vehicle(), a.case, (lo, hi))
        tds = [f.result() for f in futures]
    rows = [row(ds, t) for t in tds]
    options = {"case": a.case, "rpm": [lo, hi], "step": a.step, **TD_SETTINGS}
    print(write_report(a.case, (lo, hi), ds, rows, options).read_text())


if __name__ == "__main__":
    main()
