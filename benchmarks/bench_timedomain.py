"""Time-domain baseline: integrator choice and wall time to a periodic steady state.

Part 1 (method choice): every integrator on a fixed horizon of ``--horizon`` firing periods
from the static equilibrium, for an impacting (A WOT) and a non-impacting (B WOT) case;
error = max over the horizon of the scaled state difference from a reference run
(odeint, rtol 1e-10), state scaled by [dof_scale, omega dof_scale].

Part 2 (baseline): wall time from the static equilibrium to a periodic steady state with the
default settings of :func:`hbtool.solvers.timedomain.simulate_steady_state`, per case.
This is the number the harmonic-balance solver must beat.

Writes ``benchmarks/results/timedomain.md`` (and ``timedomain.json``). A part not run
(``--skip-methods``, ``--skip-steady``) is kept from the JSON file written before, and the
provenance options of the file say for each part which run made it.

Usage::

    .venv/bin/python benchmarks/bench_timedomain.py [--skip-methods] [--skip-steady]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np

from hbtool.config import load_vehicle
from hbtool.eom.driveline import driveline_model
from hbtool.provenance import provenance, provenance_line
from hbtool.solvers import timedomain as td
from hbtool.solvers.timedomain.integrate import FirstOrderSystem, integrate

OUT = Path(__file__).resolve().parent / "results"
CASES = [("A", "wot"), ("B", "wot"), ("C", "wot"), ("A", "coast"), ("B", "coast"), ("C", "coast")]
METHOD_RUNS = [
    ("odeint", 1e-5),
    ("odeint", 1e-6),
    ("odeint", 1e-7),
    ("LSODA", 1e-6),
    ("BDF", 1e-6),
    ("Radau", 1e-6),
    ("DOP853", 1e-6),
    ("RK45", 1e-6),
]


def horizon_run(system, omega, y0, method, rtol, periods, n_s=256):
    """States on a uniform grid over ``periods`` periods; (states, wall, n_rhs, n_jac, ok)."""
    rhs = FirstOrderSystem(system, omega)
    period = 2 * math.pi / omega
    grid = period / n_s * np.arange(periods * n_s + 1)
    t0 = time.perf_counter()
    ys, ok, _ = integrate(rhs, grid, y0, method, rtol, rtol * td.state_scale(system, omega), period / 4)
    return ys, time.perf_counter() - t0, rhs.n_rhs, rhs.n_jac, ok


def methods(horizon: int) -> list[dict]:
    out = []
    v = load_vehicle()
    for clutch in ("A", "B"):
        model = driveline_model(v.case(clutch, "wot"))
        s, w = model.system, model.firing_omega
        y0 = np.concatenate([td.static_solution(s), np.zeros(s.n_dof)])
        scale = td.state_scale(s, w)
        ref, t_ref, *_ = horizon_run(s, w, y0, "odeint", 1e-10, horizon)
        print(f"{clutch}: reference {t_ref:.1f} s", flush=True)
        for method, rtol in METHOD_RUNS:
            ys, wall, nf, nj, ok = horizon_run(s, w, y0, method, rtol, horizon)
            err = float(np.max(np.abs(ys - ref) / scale)) if ok else math.inf
            out.append(
                {
                    "case": f"{clutch}-wot",
                    "method": method,
                    "rtol": rtol,
                    "wall_s": wall,
                    "wall_per_period_s": wall / horizon,
                    "n_rhs": nf,
                    "n_jac": nj,
                    "error": err,
                    "ok": ok,
                }
            )
            print(f"  {method:7s} rtol={rtol:g}: {wall:6.2f} s, nfev {nf}, error {err:.2e}", flush=True)
    return out


def steady() -> list[dict]:
    out = []
    v = load_vehicle()
    for clutch, cond in CASES:
        model = driveline_model(v.case(clutch, cond))
        res = td.simulate_steady_state(model.system, model.firing_omega)
        out.append(
            {
                "case": f"{clutch}-{cond}",
                "status": res.status,
                "period_multiple": res.period_multiple,
                "periods_to_periodic": res.settings.get("periods_to_periodic"),
                "periods_simulated": res.periods_simulated,
                "wall_time_s": res.wall_time_s,
                "n_rhs": res.n_rhs,
                "n_jac": res.n_jac,
                "us_per_rhs": 1e6 * res.wall_time_s / max(res.n_rhs, 1),
            }
        )
        print(f"{clutch}-{cond}: {res.message} [{res.wall_time_s:.1f} s]", flush=True)
    return out


def steady_from_table4(path: Path) -> list[dict]:
    """The default-settings runs of ``validation/table4.py`` (same solver, same settings),
    so that the two long runs are not repeated on a shared machine."""
    t4 = json.loads(path.read_text())
    out = []
    for r in t4["default"]:
        out.append(
            {
                "case": f"{r['clutch']}-{r['condition']}",
                "status": r["status"],
                "period_multiple": r["period_multiple"],
                "periods_to_periodic": r["periods_to_periodic"],
                "periods_simulated": r["periods_simulated"],
                "wall_time_s": r["wall_time_s"],
                "n_rhs": r["n_rhs"],
                "n_jac": r["n_jac"],
                "us_per_rhs": 1e6 * r["wall_time_s"] / max(r["n_rhs"], 1),
                "source": "table4.json",
            }
        )
    return out


def described(record: dict | None) -> str:
    """A stored provenance record in a few words (the run that made a result)."""
    if not record:
        return "no provenance recorded"
    return f"run of {record['created']}, commit {record['commit']}, source hash {record['source_hash']}"


def kept_part(record: dict | None, part: str) -> dict:
    """The provenance options of ``part`` ("methods", "steady") kept from the file written
    before, whose provenance is ``record``: the options it was made with and the run that made
    it (a part that run kept in turn keeps its older origin)."""
    before = ((record or {}).get("options") or {}).get(part)
    if not isinstance(before, dict):
        return {"kept_from": described(None)}
    return before if "kept_from" in before else {**before, "kept_from": described(record)}


def render(data: dict) -> str:
    lines = [
        "# Time-domain baseline",
        "",
        provenance_line(data["provenance"]["options"]),
        "",
        f"Generated by `benchmarks/bench_timedomain.py` on {data['when']} ({data['machine']}); the "
        "machine is shared with other jobs (load average shown), which can inflate wall times several-fold.",
        "",
    ]
    if data.get("methods"):
        lines += [
            f"## Integrator choice ({data['horizon']} firing periods from the static equilibrium)",
            "",
            f"Measured {data.get('methods_when', data['when'])}.",
            "",
            "Error: max scaled state difference from odeint at rtol 1e-10 over the horizon "
            "(scale dof_scale for q, omega dof_scale for q'); atol = rtol x scale.",
            "",
            "| case | method | rtol | wall [s] | per period [s] | RHS evals | Jacobians | error |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in data["methods"]:
            lines.append(
                f"| {r['case']} | {r['method']} | {r['rtol']:g} | {r['wall_s']:.2f} | "
                f"{r['wall_per_period_s']:.3f} | {r['n_rhs']} | {r['n_jac']} | {r['error']:.1e} |"
            )
    if data.get("steady"):
        lines += [
            "",
            "## Wall time to a periodic steady state (default settings)",
            "",
            f"Defaults: odeint (LSODA, exact Jacobian), rtol = atol = {td.DEFAULT_RTOL:g} (scaled), "
            f"periodicity tolerance {td.DEFAULT_PERIODICITY_TOL:g}, {td.DEFAULT_SAMPLES} samples per "
            "period, start at the static equilibrium; wall time includes the static solution and the "
            f"periodicity tests. Source: {data.get('steady_source', 'this script')}.",
            "",
            "| case | status | period | periods to periodic | periods integrated | wall [s] | RHS evals | us per RHS |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in data["steady"]:
            lines.append(
                f"| {r['case']} | {r['status']} | {r['period_multiple'] or '-'} | "
                f"{r['periods_to_periodic'] or '-'} | {r['periods_simulated']} | {r['wall_time_s']:.1f} | "
                f"{r['n_rhs']} | {r['us_per_rhs']:.0f} |"
            )
        us = [r["us_per_rhs"] for r in data["steady"]]
        lines += [
            "",
            f"One right-hand side costs {min(us):.0f}-{max(us):.0f} us in this run (the us per RHS column; "
            "other jobs on the machine inflate it, see the load above). The element laws are evaluated on "
            "floats there (`hbtool.eom.elements.scalar_law`), not through the array laws of harmonic balance.",
        ]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-methods", action="store_true")
    ap.add_argument("--skip-steady", action="store_true")
    ap.add_argument("--horizon", type=int, default=10, help="periods of the method comparison")
    ap.add_argument(
        "--steady-from",
        metavar="TABLE4_JSON",
        help="take the steady-state timings from validation/results/table4.json instead of rerunning",
    )
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    jpath = OUT / "timedomain.json"
    data = json.loads(jpath.read_text()) if jpath.exists() else {}
    # per part, the options that made it: computed now, or kept from the file written before
    parts = {part: kept_part(data.get("provenance"), part) for part in ("methods", "steady") if part in data}
    data.update(
        {
            "when": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "machine": f"{platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}",
        }
    )
    if not args.skip_methods:
        # the horizon belongs to the method comparison: a run that skips it keeps the one it was made with
        data["horizon"] = args.horizon
        data["methods"] = methods(args.horizon)
        data["methods_when"] = f"{data['when']}, load {os.getloadavg()[0]:.1f}"
        parts["methods"] = {"horizon": args.horizon}
        data["provenance"] = provenance(parts)
        jpath.write_text(json.dumps(data, indent=1))
    if args.steady_from:
        data["steady"] = steady_from_table4(Path(args.steady_from))
        data["steady_source"] = f"the default-settings runs recorded by validation/table4.py ({args.steady_from})"
        t4 = json.loads(Path(args.steady_from).read_text()).get("provenance")
        parts["steady"] = {"source": args.steady_from, "table4": described(t4)}
    elif not args.skip_steady:
        data["steady"] = steady()
        data["steady_source"] = "this script"
        parts["steady"] = {"source": "this script"}
    data["provenance"] = provenance(parts)
    jpath.write_text(json.dumps(data, indent=1))
    (OUT / "timedomain.md").write_text(render(data))
    print(f"wrote {OUT / 'timedomain.md'}")


if __name__ == "__main__":
    main()
