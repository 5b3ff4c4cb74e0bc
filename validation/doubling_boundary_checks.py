"""A period-doubling boundary continued in two parameters against brute force and the time domain
-> validation/results/doubling_boundary_checks.md (and .json).

B-coast's T-periodic orbit doubles its period near 2930 r/min (docs/sweeps.md). Its
period-doubling curve over engine speed x the modal damping ratio ``damping.ratio`` 0.05-0.08:

1. ``rattle_boundaries(..., stability=True)``: the start sweep at 0.05 over 2850-3100 r/min,
   its located doubling continued to 0.08 (the doubled problem's odd-harmonic block singular),
   solved exactly at the grid values.
2. Brute force: a sweep with stability at each grid value, its located doubling (the sampled
   monodromy's multiplier through -1).
3. The time domain from rest (paper's laws, up to 2400 periods, period multiple up to 4) 20 r/min
   below and above the curve at each value: period 1 expected below, 2 above (cached per point
   by the hash of the time-domain code).

Usage: ``python validation/doubling_boundary_checks.py [--workers 2]``
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from pathlib import Path  # noqa: E402

from hbtool.analysis.boundary import rattle_boundaries  # noqa: E402
from hbtool.analysis.sweep import SweepOptions, sweep_case  # noqa: E402
from hbtool.config import vehicle_builder  # noqa: E402
from hbtool.driveline.metrics import window_metrics  # noqa: E402
from hbtool.eom.driveline import driveline_model  # noqa: E402
from hbtool.provenance import code_hash, provenance, provenance_line  # noqa: E402
from hbtool.runtime import limit_worker_threads  # noqa: E402
from hbtool.solvers import timedomain as td  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sweep_checks import CACHE, TD_CODE  # noqa: E402

HERE = Path(__file__).resolve().parent / "results"
KEY, VALUES, RPM = "damping.ratio", (0.05, 0.08), (2850.0, 3100.0)
GRID = (0.05, 0.06, 0.07, 0.08)
#: B-coast's period-2 orbit takes ~1000 periods from rest at 3000 r/min (attractor_checks.py)
TD_SETTINGS = {"max_periods": 2400, "max_period_multiple": 4}
OFFSET = 20.0  # r/min either side of the curve for the time domain
_VEHICLE_AT = vehicle_builder(KEY)


def case_at(value: float):
    return _VEHICLE_AT(value).case("B", "coast", RPM[0])


def sweep_options() -> SweepOptions:
    return SweepOptions(check_points=0, spot_checks=0)


def td_point(value: float, rpm: float) -> dict:
    """The time domain from rest at (value, rpm), cached by the hash of the time-domain code."""
    CACHE.mkdir(parents=True, exist_ok=True)
    path = CACHE / f"td_doubling_{value:.3f}_{rpm:.2f}_{code_hash(*TD_CODE)}.json"
    if path.exists():
        return json.loads(path.read_text())
    model = driveline_model(case_at(value).at_rpm(rpm))
    t0 = time.perf_counter()
    res = td.simulate_steady_state(model.system, model.firing_omega, **TD_SETTINGS)
    met = window_metrics(model.system, res)
    out = {
        "value": value,
        "rpm": rpm,
        "status": str(res.status),
        "period_multiple": res.period_multiple,
        "periods": res.periods_simulated,
        "impact": {k: met.get(k, {}).get("impact", "") for k in ("engaged", "unloaded")},
        "wall_time_s": time.perf_counter() - t0,
        "provenance": provenance({"value": value, "rpm": rpm, **TD_SETTINGS}),
    }
    path.write_text(json.dumps(out, indent=1, default=float))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    t0 = time.perf_counter()
    res = rattle_boundaries(case_at, KEY, VALUES, RPM, sweep_options(), at_values=GRID, stability=True)
    t_curve = time.perf_counter() - t0
    curves = [c for c in res["curves"] if c["kind"] == "period-doubling"]
    if len(curves) != 1:
        raise SystemExit(f"expected one period-doubling curve, got {[c['kind'] for c in res['curves']]}")
    (curve,) = curves
    at = {round(x["value"], 9): x for x in curve["at_values"]}
    sweeps, t_sweeps = {}, []
    for v in GRID:
        t1 = time.perf_counter()
        ds = sweep_case(case_at(v), *RPM, sweep_options()).dataset
        t_sweeps.append(time.perf_counter() - t1)
        sweeps[v] = [float(x) for k, x in zip(ds["special_kind"].values, ds["special_value"].values)
                     if str(k) == "period-doubling"]  # fmt: skip
    jobs = [(v, side, at[round(v, 9)]["rpm"] + (OFFSET if side == "above" else -OFFSET))
            for v in GRID if round(v, 9) in at for side in ("below", "above")]  # fmt: skip
    with ProcessPoolExecutor(max_workers=a.workers, initializer=limit_worker_threads) as pool:
        tds = list(pool.map(td_point, [j[0] for j in jobs], [j[2] for j in jobs]))
    verdict = {(v, side): t for (v, side, _), t in zip(jobs, tds)}
    options = {"key": KEY, "values": list(VALUES), "rpm": list(RPM), "grid": list(GRID), **TD_SETTINGS}
    lines = [
        f"# A period-doubling boundary continued in two parameters: B-coast, {KEY}",
        "",
        provenance_line(options),
        "",
        "Generated by `validation/doubling_boundary_checks.py`. Curve: `rattle_boundaries` with stability (H = 128, "
        f"the sweep's laws), the start sweep at {KEY} = {VALUES[0]:g} over {RPM[0]:g}-{RPM[1]:g} r/min, its located "
        f"period doubling continued to {VALUES[1]:g} (the doubled problem's odd-harmonic block singular) and solved "
        f"exactly at each grid value; {len(curve['points'])} points, {curve['status']}, {t_curve:.1f} s with the "
        "start sweep. Brute force: a sweep with stability at each value, its located doubling (the sampled "
        f"monodromy's multiplier through -1; {sum(t_sweeps):.1f} s for the {len(GRID)} sweeps). Time domain: "
        f"`simulate_steady_state` from rest on the paper's laws, up to {TD_SETTINGS['max_periods']} periods, "
        f"{OFFSET:g} r/min below and above the curve; expected period multiple 1 below, 2 above.",
        "",
        f"| damping ratio | curve [r/min] | sweep's doubling [r/min] | curve - sweep [r/min] | "
        f"TD -{OFFSET:g} r/min: period multiple (status) | TD +{OFFSET:g} r/min: period multiple (status) |",
        "|---|---|---|---|---|---|",
    ]
    agree, n_td, diffs = 0, 0, []
    for v in GRID:
        x = at.get(round(v, 9))
        if x is None:
            lines.append(f"| {v:.3f} | not reached | - | - | - | - |")
            continue
        near = min(sweeps[v], key=lambda e: abs(e - x["rpm"]), default=None)
        diff = x["rpm"] - near if near is not None else float("nan")
        if near is not None:
            diffs.append(diff)
        cells = []
        for side, want in (("below", 1), ("above", 2)):
            t = verdict[(v, side)]
            n_td += 1
            agree += int(t["status"] == "periodic" and t["period_multiple"] == want)
            cells.append(f"{t['period_multiple']} ({t['status']})")
        lines.append(f"| {v:.3f} | {x['rpm']:.2f} | " + (f"{near:.2f} | {diff:+.2f}" if near is not None else "none | -")
                     + f" | {cells[0]} | {cells[1]} |")  # fmt: skip
    lines += [
        "",
        f"The curve lies {min(diffs):+.2f} to {max(diffs):+.2f} r/min from the sweeps' located doublings; the time "
        f"domain shows the expected period multiple at {agree} of {n_td} speeds.",
        "",
    ]
    (HERE / "doubling_boundary_checks.md").write_text("\n".join(lines))
    (HERE / "doubling_boundary_checks.json").write_text(json.dumps(
        {"provenance": provenance(options), "result": res, "sweep_doublings": {str(k): v for k, v in sweeps.items()},
         "time_domain": [verdict[(v, s)] for v, s, _ in jobs], "td_agree": agree, "td_checked": n_td},
        indent=1, default=float))  # fmt: skip
    print("\n".join(lines))


if __name__ == "__main__":
    main()
