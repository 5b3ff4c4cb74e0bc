"""B-coast's period-2 orbit at 3000 r/min by the exact solver against the tight time domain ->
validation/results/exact_period2.md.

This is the orbit the HB issue ended on: its unloaded pair separates from the drive flank by
nanometres once per two periods, so its P-P acceleration (the impact) hinges on nanometres of
the orbit. The time domain with default tolerances is 26 % low and HB needs H = 1536 to come
within 10 % (``validation/results/hb_vs_td.md``).

* Time domain: the run from rest (``attractor_checks.td_from_rest``: period 2 after about 1000
  periods) continued with rtol 1e-10 and periodicity tolerance 1e-6 (the tight reference,
  cached as ``td_tight``; its wall time is the run's own, from the run from rest's end state).
* Exact: the T-orbit at 3000 r/min by shooting from rest; the period-2 orbit next to it
  (:func:`hbtool.solvers.piecewise.doubled_orbit`); the warm step: the period-2 orbit found the
  same way at 2990 r/min, then shot at 3000 r/min from its state, timed. That step is repeated
  with the clutch's switches on several knot sets (``SWITCH_OFFSETS``, denser and wider ones up
  to ``FINE_SWITCH_OFFSETS`` and beyond), since the orbit hinges on the tanh tails of the law.
* The period-2 branch of the exact sweep 2900-3900 r/min (``exact_sweep(period_doubling=True)``,
  default knots) against the time domain from rest at every 100 r/min (the attractor tables'
  cached runs, and their continuation to the tolerance 1e-6 where it exists): where the run is
  period 2, a stable exact period-2 orbit with its impact types must be there (P-P deflections
  and accelerations compared); where it is not periodic, no exact orbit may be stable; where it
  is T-periodic, a stable exact T-orbit.

Usage: ``.venv/bin/python validation/exact_period2.py``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from hbtool.analysis.sweep.exact import DEFAULT_STEPS, exact_sweep, from_rest, orbit_metrics
from hbtool.analysis.sweep.laws import sweep_system
from hbtool.analysis.sweep.options import SweepOptions
from hbtool.config import load_vehicle
from hbtool.driveline.metrics import MESHES
from hbtool.driveline.piecewise import FINE_SWITCH_OFFSETS, SWITCH_OFFSETS, driveline_laws
from hbtool.eom.driveline import driveline_model
from hbtool.provenance import provenance_line
from hbtool.solvers.piecewise import PiecewiseLinearFlow, doubled_orbit, shoot

sys.path.insert(0, str(Path(__file__).resolve().parent))
import attractor_checks  # noqa: E402
import sweep_checks  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "exact_period2.md"
CASE, RPM, NEIGHBOUR = "B-coast", 3000.0, 2990.0
TIGHT = {"max_periods": 2400, "max_period_multiple": 4, "rtol": 1e-10, "periodicity_tol": 1e-6}
#: knot sets (name, offsets in 1/s_C): the default, denser, wider
KNOTS = (
    ("default: 13 within 3.5", SWITCH_OFFSETS),
    ("33 within 3.5", tuple(np.linspace(-3.5, 3.5, 33))),
    ("37 within 4.5", tuple(np.linspace(-4.5, 4.5, 37))),
    ("45 within 5.5", tuple(np.linspace(-5.5, 5.5, 45))),
    ("fine: 89 within 5.5", FINE_SWITCH_OFFSETS),
    ("105 within 6.5", tuple(np.linspace(-6.5, 6.5, 105))),
)


def warm_step(system, factor: float, offsets) -> dict:
    """The period-2 orbit at NEIGHBOUR (from its T-orbit), then the timed step to RPM."""
    laws = driveline_laws(system, switch_offsets=offsets)
    base = PiecewiseLinearFlow(system, factor * NEIGHBOUR, steps=DEFAULT_STEPS, laws=laws)
    t0 = time.perf_counter()
    t_orbit = from_rest(base)
    p2, how = doubled_orbit(base, t_orbit) if t_orbit is not None else (None, "no T-orbit from rest")
    cold = time.perf_counter() - t0
    if p2 is None:
        return {"status": how, "cold": cold}
    t0 = time.perf_counter()
    flow = base.at(factor * RPM)
    pt, msg = shoot(flow, p2.state, RPM, period_multiple=2)
    warm = time.perf_counter() - t0
    if pt is None:
        return {"status": msg, "cold": cold, "warm": warm}
    one = flow.period(pt.state).state
    return {
        "status": "converged",
        "how": how,
        "cold": cold,
        "warm": warm,
        "iterations": pt.iterations,
        "closure": pt.closure,
        "t_closure": float(np.max(np.abs(one - pt.state) / flow.state_scale)),
        "mu": pt.max_multiplier,
        "metrics": orbit_metrics(system, pt),
    }


BRANCH_RANGE = (2900.0, 3900.0)


def branch_orbits(ds, system, factor: float, rpm: float, prefix: str) -> list[dict]:
    """The sweep's orbits at ``rpm`` on the T-branch (``prefix`` "") or the period-2 branch
    ("pd_"): shooting at the speed from every pair of consecutive points around it."""
    r, states = ds[f"{prefix}rpm"].values, ds[f"{prefix}state"].values
    mult = 2 if prefix else 1
    flow = PiecewiseLinearFlow(system, factor * rpm, steps=DEFAULT_STEPS, laws=driveline_laws(system))
    out = []
    for i in range(r.size - 1):
        if not (min(r[i], r[i + 1]) <= rpm <= max(r[i], r[i + 1])) or r[i] == r[i + 1]:
            continue
        w = (rpm - r[i]) / (r[i + 1] - r[i])
        pt, _ = shoot(flow, (1 - w) * states[i] + w * states[i + 1], rpm, period_multiple=mult)
        if pt is not None and not any(np.max(np.abs(pt.state - o["state"]) / flow.state_scale) < 1e-6 for o in out):
            out.append({"state": pt.state, "multiple": mult, "stable": pt.stable, "mu": pt.max_multiplier,
                        "metrics": orbit_metrics(system, pt)})  # fmt: skip
    return out


def branch_rows(vehicle, case, system, factor: float) -> tuple[list[dict], dict]:
    ds = exact_sweep(case, *BRANCH_RANGE, period_doubling=True)
    rows = []
    for rpm in np.arange(BRANCH_RANGE[0], BRANCH_RANGE[1] + 1.0, 100.0):
        td = attractor_checks.td_from_rest(CASE, float(rpm))
        cont = attractor_checks.td_confirmed(CASE, float(rpm), td) if td["periodic"] and td.get("state") else None
        if cont is not None and cont["periodic"]:
            td = {**cont, "continued": True}
        orbits = branch_orbits(ds, system, factor, float(rpm), "") + branch_orbits(
            ds, system, factor, float(rpm), "pd_"
        )
        stable = [o for o in orbits if o["stable"]]
        row = {"rpm": float(rpm), "td": td, "orbits": orbits}
        if td["periodic"]:
            match = [o for o in stable if o["multiple"] == td["period_multiple"]
                     and all(o["metrics"][k]["impact"] == td["metrics"][k]["impact"] for k in MESHES)]  # fmt: skip
            row["agree"] = bool(match)
            if match:
                row["diff"] = {k: {q: match[0]["metrics"][k][q] / td["metrics"][k][q] - 1 for q in ("pp_disp", "pp_accel")}
                               for k in MESHES}  # fmt: skip
        else:
            row["agree"] = not stable
        rows.append(row)
    return rows, {"records": ds.attrs["period_doubled_branches"], "wall": float(ds.attrs["wall_time_s"])}


def branch_lines(rows: list[dict], info: dict) -> list[str]:
    lines = [
        "",
        f"## The period-2 branch against the time domain, {BRANCH_RANGE[0]:.0f}-{BRANCH_RANGE[1]:.0f} r/min",
        "",
        f"The exact sweep with its period-2 branches (default knots, {info['wall']:.1f} s; branch records: "
        f"`{info['records']}`) against the time domain from rest (continued to 1e-6 where the attractor tables did). "
        "Differences: of the agreeing stable orbit against the run, P-P deflection / P-P acceleration.",
        "",
        "| r/min | exact orbits (period, stability, max abs(mu), unloaded impact) | time domain | agree | "
        "engaged difference | unloaded difference |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        td = r["td"]
        ex = "; ".join(f"{o['multiple']}T, {'stable' if o['stable'] else 'unstable'}, {o['mu']:.3f}, "
                       f"{o['metrics']['unloaded']['impact']}" for o in r["orbits"]) or "none"  # fmt: skip
        td_text = (f"period {td['period_multiple']}, {td['metrics']['unloaded']['impact']}"
                   + (" (continued)" if td.get("continued") else "") if td["periodic"] else "not periodic")  # fmt: skip
        d = r.get("diff")
        cells = [f"{100 * d[k]['pp_disp']:+.2f} % / {100 * d[k]['pp_accel']:+.2f} %" for k in MESHES] if d else ["", ""]
        lines.append(
            f"| {r['rpm']:.0f} | {ex} | {td_text} | {'yes' if r['agree'] else '**no**'} | {cells[0]} | {cells[1]} |"
        )
    agree = sum(r["agree"] for r in rows)
    lines += ["", f"Agree at {agree} of {len(rows)} speeds."]
    return lines


def pct(a: float, b: float) -> str:
    return f"{100.0 * (a / b - 1.0):+.2f} %"


def main() -> None:
    vehicle = load_vehicle()
    clutch, cond = CASE.split("-")
    case = vehicle.case(clutch, cond)
    model = driveline_model(case.at_rpm(RPM))
    system = sweep_system(model, SweepOptions())
    factor = model.firing_omega / RPM
    rest = attractor_checks.td_from_rest(CASE, RPM)
    tight = sweep_checks.td_point(vehicle, CASE, RPM, TIGHT, "td_tight", start=rest["state"])
    ref = tight["metrics"]
    rows = []
    for name, offsets in KNOTS:
        r = warm_step(system, factor, offsets)
        rows.append((name, r))
        print(name, r.get("status"), r.get("warm"), (r.get("metrics") or {}).get("unloaded", {}).get("pp_accel"))
    lines = [
        f"# {CASE}'s period-2 orbit at {RPM:.0f} r/min: the exact solver against the tight time domain",
        "",
        provenance_line(
            {
                "case": CASE,
                "rpm": RPM,
                "neighbour_rpm": NEIGHBOUR,
                "steps": DEFAULT_STEPS,
                "tight": TIGHT,
                "knots": [[n, len(o), float(max(o))] for n, o in KNOTS],
            }
        ),  # fmt: skip
        "",
        "Generated by `validation/exact_period2.py` (module docstring: what is compared). Warm step: the "
        f"period-2 orbit at {NEIGHBOUR:.0f} r/min shot at {RPM:.0f} r/min (P^2(y) = y, exact monodromy), "
        "everything included. Percentages: exact against the tight time domain.",
        "",
        "## The time domain",
        "",
        "| run | status | periods | wall [s] | engaged P-P disp [m] | unloaded P-P disp [m] | "
        "engaged P-P accel [m/s^2] | unloaded P-P accel [m/s^2] | unloaded min deflection [m] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for label, d in (("from rest (default tolerances)", rest), ("tight (rtol 1e-10, periodicity 1e-6)", tight)):
        m = d["metrics"]
        lines.append(
            f"| {label} | {d['message']} | {d['periods_simulated']} | {d['wall_time_s']:.1f} | "
            f"{m['engaged']['pp_disp']:.4e} | {m['unloaded']['pp_disp']:.4e} | {m['engaged']['pp_accel']:.3f} | "
            f"{m['unloaded']['pp_accel']:.3f} | {m['unloaded']['min_disp']:.6e} |"
        )
    lines += [
        "",
        "## The exact period-2 orbit, by knot set of the clutch's switches",
        "",
        "| knots (in 1/s_C) | status | iterations | closure | one-period closure | max abs(mu) | "
        "engaged P-P disp | unloaded P-P disp | engaged P-P accel | unloaded P-P accel | "
        "unloaded min deflection [m] | warm step [s] | tight TD / warm step | cold start at "
        f"{NEIGHBOUR:.0f} r/min [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in rows:
        if r["status"] != "converged":
            lines.append(f"| {name} | {r['status']} |" + " |" * 12)
            continue
        m = r["metrics"]
        cells = [pct(m[k][v], ref[k][v]) for v in ("pp_disp",) for k in MESHES]
        cells += [f"{m[k]['pp_accel']:.3f} ({pct(m[k]['pp_accel'], ref[k]['pp_accel'])})" for k in MESHES]
        lines.append(
            f"| {name} | converged | {r['iterations']} | {r['closure']:.1e} | {r['t_closure']:.1e} | {r['mu']:.4f} | "
            + " | ".join(cells)
            + f" | {m['unloaded']['min_disp']:.6e} | {r['warm']:.2f} | {tight['wall_time_s'] / r['warm']:.0f}x | "
            f"{r['cold']:.2f} |"
        )
    b_rows, b_info = branch_rows(vehicle, case, system, factor)
    fine = dict(rows)["fine: 89 within 5.5"]
    default = dict(rows)["default: 13 within 3.5"]
    lines += [
        "",
        "## Reading",
        "",
        f"- The orbit is period 2: one period leaves it {fine.get('t_closure', float('nan')):.1e} (scaled) from "
        "its start, the tight time domain settles on period 2 too, and its largest multiplier is inside the unit circle.",
        f"- With the fine knots the unloaded P-P acceleration is "
        f"{pct(fine['metrics']['unloaded']['pp_accel'], ref['unloaded']['pp_accel'])} from the tight time domain; "
        f"with the 13 default knots {pct(default['metrics']['unloaded']['pp_accel'], ref['unloaded']['pp_accel'])}. "
        "The default knots stop at 3.5/s_C, where tanh is 2e-3 short of its limit: a 2e-3 fraction of a hysteresis "
        "step is enough to move this impact.",
        f"- The warm step with the fine knots took {fine['warm']:.2f} s, {tight['wall_time_s'] / fine['warm']:.0f}x "
        f"less than the tight time domain ({tight['wall_time_s']:.0f} s from the run from rest's end state, which "
        f"itself took {rest['wall_time_s']:.0f} s).",
    ]
    lines += branch_lines(b_rows, b_info)
    OUT.write_text("\n".join(lines) + "\n")
    print(OUT)


if __name__ == "__main__":
    main()
