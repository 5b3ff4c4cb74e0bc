"""The exact piecewise-linear sweep against the time domain and the stored HB sweeps ->
validation/results/exact_checks.md (and validation/results/sweeps/exact_<case>.nc).

For each of the six cases the exact sweep 1000-4000 r/min (:func:`hbtool.analysis.sweep.exact.exact_sweep`,
defaults: the paper's friction sharpness, 2048 samples per period) is traced and stored. At every
100 r/min speed its T-periodic orbits there (every pair of consecutive branch points around the
speed, solved at the speed by shooting: more than one where responses coexist past folds) are
set beside

* the time domain from rest on the paper's laws (``attractor_checks.td_from_rest``, cached:
  the same runs as the attractor tables, and where those tables continued a periodic run to the
  tolerance 1e-6, ``attractor_checks.td_confirmed``, that verdict): where it is periodic with period T, a stable
  exact orbit must have its impact types, and the P-P deflections and accelerations are compared
  with it; where the run is not T-periodic, no exact T-orbit may be stable;
* the stored HB sweep (``validation/results/sweeps/<case>.nc``, H = 128, the T-branch): the impact
  types of its nearest point within 5 r/min, and the P-P deflections there;

and HB on exactly the exact solver's laws at B-WOT 1300 r/min at H = 128, 256, 512 is set beside
the exact orbit (:func:`hb_limit`).

Usage: ``.venv/bin/python validation/exact_checks.py [--cases A-wot,...]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import xarray as xr

from hbtool.analysis.sweep.exact import DEFAULT_STEPS, exact_summary, exact_sweep, from_rest
from hbtool.analysis.sweep.laws import sweep_system
from hbtool.analysis.sweep.options import SweepOptions
from hbtool.config import load_vehicle
from hbtool.driveline.hb import solve_case
from hbtool.driveline.metrics import MESHES, mesh_metrics, orbit_mesh_metrics
from hbtool.driveline.piecewise import SWITCH_OFFSETS, driveline_laws
from hbtool.eom.driveline import driveline_model
from hbtool.provenance import code_hash, provenance_line
from hbtool.results.branch import IMPACT_NAMES
from hbtool.solvers.hb.basis import HarmonicBasis
from hbtool.solvers.hb.solve import solve_periodic
from hbtool.solvers.piecewise import PiecewiseLinearFlow, as_piecewise_linear, shoot

sys.path.insert(0, str(Path(__file__).resolve().parent))
import attractor_checks  # noqa: E402
import sweep_checks  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
CASES = ("A-wot", "B-wot", "C-wot", "A-coast", "B-coast", "C-coast")
SPEEDS = np.arange(1000.0, 4000.0 + 1.0, 100.0)
#: Largest distance [r/min] of the stored HB sweep's nearest point to a checked speed.
HB_NEAR = 5.0


def orbits_at(ds: xr.Dataset, system, factor: float, rpm: float) -> list[dict]:
    """The exact sweep's orbits at ``rpm``: shooting at the speed from every pair of
    consecutive branch points (of one segment) around it."""
    r, seg = ds["rpm"].values, ds["segment"].values
    states = ds["state"].values
    out = []
    for i in range(r.size - 1):
        if seg[i] != seg[i + 1] or not (min(r[i], r[i + 1]) <= rpm <= max(r[i], r[i + 1])) or r[i] == r[i + 1]:
            continue
        w = (rpm - r[i]) / (r[i + 1] - r[i])
        flow = PiecewiseLinearFlow(system, factor * rpm, steps=DEFAULT_STEPS, laws=driveline_laws(system))
        pt, msg = shoot(flow, (1 - w) * states[i] + w * states[i + 1], rpm)
        if pt is None:
            out.append({"ok": False, "message": msg})
            continue
        if any(np.max(np.abs(pt.state - o["state"]) / flow.state_scale) < 1e-6 for o in out if o["ok"]):
            continue  # the same orbit from both sides of a branch point
        res = flow.period(pt.state, record=True)
        n = system.n_dof
        met = mesh_metrics(system, res.samples[:-1, :n].T, res.accelerations[:-1].T)
        out.append({"ok": True, "state": pt.state, "stable": pt.stable, "mu": pt.max_multiplier, "metrics": met})
    return out


def check_case(name: str) -> tuple[list[dict], dict, xr.Dataset]:
    clutch, cond = name.split("-")
    vehicle = load_vehicle()
    case = vehicle.case(clutch, cond)
    ds = exact_sweep(case, 1000.0, 4000.0)
    model = driveline_model(case.at_rpm(1000.0))
    system = sweep_system(model, SweepOptions(friction_rate=float(ds.attrs["friction_rate"])))
    factor = model.firing_omega / 1000.0
    hb = xr.open_dataset(RESULTS / "sweeps" / f"{name}.nc")
    rows = []
    for rpm in SPEEDS:
        td = attractor_checks.td_from_rest(name, float(rpm))
        # a run continued to the tolerance 1e-6 (the attractor tables' confirmations) decides
        stem = f"td_confirm_{name}_{float(rpm):.2f}_{code_hash(*sweep_checks.TD_CODE)}.json"
        if td["periodic"] and td.get("state") and (sweep_checks.CACHE / stem).exists():
            cont = attractor_checks.td_confirmed(name, float(rpm), td)
            if cont["periodic"]:
                td = {**cont, "continued": True}
        orbits = [o for o in orbits_at(ds, system, factor, float(rpm)) if o["ok"]]
        stable = [o for o in orbits if o["stable"]]
        row = {"rpm": float(rpm), "td": td, "orbits": orbits, "stable": stable}
        td_t = td["periodic"] and td["period_multiple"] == 1
        if td_t:
            match = [o for o in stable if all(o["metrics"][k]["impact"] == td["metrics"][k]["impact"] for k in MESHES)]
            row["agree"] = bool(match)
            best = match[0] if match else (stable[0] if stable else None)
            if best is not None:
                row["diff"] = {
                    k: {q: best["metrics"][k][q] / td["metrics"][k][q] - 1 for q in ("pp_disp", "pp_accel")}
                    for k in MESHES
                }
        else:
            row["agree"] = not stable
        i = int(np.argmin(np.abs(hb["rpm"].values - rpm)))
        if abs(hb["rpm"].values[i] - rpm) <= HB_NEAR and orbits:
            hb_imp = {k: IMPACT_NAMES[int(hb["impact"].values[i, j])] for j, k in enumerate(MESHES)}
            same = [o for o in orbits if all(o["metrics"][k]["impact"] == hb_imp[k] for k in MESHES)]
            row["hb"] = {"rpm": float(hb["rpm"].values[i]), "impact": hb_imp, "same": bool(same)}
            if same:
                row["hb"]["pp_change"] = max(
                    abs(same[0]["metrics"][k]["pp_disp"] / float(hb["pp_disp"].values[i, j]) - 1)
                    for j, k in enumerate(MESHES)
                )
        rows.append(row)
    return rows, exact_summary(ds), ds


#: The convergence study of HB towards the exact orbit on the same laws.
LIMIT_CASE, LIMIT_RPM, LIMIT_LEVELS = "B-wot", 1300.0, (128, 256, 512)


def hb_limit() -> list[str]:
    """HB on exactly the exact solver's laws (``as_piecewise_linear``) at increasing H, beside the
    exact orbit at 2048 and 8192 samples per period: the exact solver is HB's limit."""
    clutch, cond = LIMIT_CASE.split("-")
    case = load_vehicle().case(clutch, cond, LIMIT_RPM)
    model = driveline_model(case)
    system = sweep_system(model, SweepOptions(friction_rate=1.0))
    omega = model.firing_omega
    rows = []
    seed = solve_case(case, harmonics=LIMIT_LEVELS[0]).solution.coefficients
    basis0 = HarmonicBasis(LIMIT_LEVELS[0], seed.shape[1])
    y0 = np.concatenate([basis0.synthesize(seed)[:, 0], basis0.synthesize(basis0.derivative(seed, omega))[:, 0]])
    w = np.asarray(system.directions, float)
    for steps in (2048, 8192):
        flow = PiecewiseLinearFlow(system, omega, steps=steps, laws=driveline_laws(system))
        pt, msg = shoot(flow, y0)
        res = flow.period(pt.state, record=True)
        z, a = res.samples[:, : system.n_dof] @ w.T, res.accelerations @ w.T
        rows.append((f"exact, {steps} samples per period", msg, z, a))
    init = seed
    pwl = as_piecewise_linear(system, driveline_laws(system))
    for h in LIMIT_LEVELS:
        sol = solve_periodic(pwl, omega, initial=init, harmonics=h, samples=32 * h)
        basis = HarmonicBasis(h, sol.coefficients.shape[1])
        q = basis.synthesize(sol.coefficients)
        qa = basis.synthesize(basis.derivative(basis.derivative(sol.coefficients, omega), omega))
        rows.append((f"HB, H = {h} (N = {32 * h})", sol.status, q.T @ w.T, qa.T @ w.T))
        if sol.status == "converged":
            init = sol.coefficients
    ref = rows[1]
    lines = [
        "",
        f"## HB on the same laws converges to the exact orbit ({LIMIT_CASE}, {LIMIT_RPM:.0f} r/min)",
        "",
        "HB (`solve_periodic`, AFT) on exactly the exact solver's laws (`as_piecewise_linear`: the same cells, "
        "so the only difference is the truncation in H and the sampling), warm-started level by level; the "
        "exact orbit at 2048 samples per period (the sweep's) and 8192 (the reference of the differences).",
        "",
        "| solution | status | engaged P-P deflection [um] | unloaded P-P deflection [um] | unloaded min deflection [um] "
        "| engaged P-P acceleration [m/s^2] | unloaded P-P acceleration [m/s^2] | largest difference to the reference |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, status, z, a in rows:
        vals = [np.ptp(z[:, 1]), np.ptp(z[:, 2]), z[:, 2].min(), np.ptp(a[:, 1]), np.ptp(a[:, 2])]
        refs = [
            np.ptp(ref[2][:, 1]),
            np.ptp(ref[2][:, 2]),
            ref[2][:, 2].min(),
            np.ptp(ref[3][:, 1]),
            np.ptp(ref[3][:, 2]),
        ]
        diff = max(abs(v / r - 1) for v, r in zip(vals, refs))
        lines.append(
            f"| {label} | {status} | {1e6 * vals[0]:.4f} | {1e6 * vals[1]:.4f} | {1e6 * vals[2]:.4f} | {vals[3]:.1f} | "
            f"{vals[4]:.1f} | {100 * diff:.2f} % |"
        )
    return lines


#: Where the coast orbits dwell in the clutch's switch smoothing: the knot study's speeds.
KNOT_CASES = (("B-coast", 2800.0), ("A-coast", 4000.0))
KNOT_SETS = {
    "sharp switches": (),
    "7 knots (1/s_C apart)": tuple(float(x) for x in np.arange(-3.0, 3.5, 1.0)),
    "13 knots (the default)": SWITCH_OFFSETS,
    "33 knots (0.25/s_C apart)": tuple(0.25 * np.arange(-16, 17)),
}


def knot_study() -> list[str]:
    """The orbit at KNOT_CASES with the clutch switches sharp or interpolated on knots, beside HB
    on the paper's laws (H = 128, 256) and the time domain from rest."""
    lines = [
        "",
        "## Knots around the clutch's smoothed switches",
        "",
        "Where a coast orbit dwells within a few 1/s_C of a clutch switch (at B-coast 2800 r/min the clutch "
        "deflection runs -0.2425 to -0.2183 rad, across the switch at -0.24 rad), the paper's tanh smoothing "
        "matters and the exact solver's law interpolates it on knots (`SWITCH_OFFSETS`). Unloaded pair, P-P "
        "deflection [um] and P-P acceleration [m/s^2]; the exact orbits by shooting at the speed from rest.",
        "",
        "| solution | " + " | ".join(f"{n} {r:.0f} r/min" for n, r in KNOT_CASES) + " |",
        "|---|" + "---|" * len(KNOT_CASES),
    ]
    cells: dict[str, list[str]] = {}
    for name, rpm in KNOT_CASES:
        clutch, cond = name.split("-")
        case = load_vehicle().case(clutch, cond, rpm)
        model = driveline_model(case)
        system = sweep_system(model, SweepOptions(friction_rate=1.0))
        n = system.n_dof
        for label, offsets in KNOT_SETS.items():
            laws = driveline_laws(system, switch_offsets=offsets)
            flow = PiecewiseLinearFlow(system, model.firing_omega, steps=DEFAULT_STEPS, laws=laws)
            pt = from_rest(flow)
            if pt is None:
                cells.setdefault(f"exact, {label}", []).append("no orbit")
                continue
            res = flow.period(pt.state, record=True)
            met = mesh_metrics(system, res.samples[:-1, :n].T, res.accelerations[:-1].T)["unloaded"]
            cells.setdefault(f"exact, {label}", []).append(f"{1e6 * met['pp_disp']:.4f} / {met['pp_accel']:.1f}")
        for h in (128, 256):
            sol = solve_case(case, harmonics=h).solution
            met = orbit_mesh_metrics(sol.system, sol.coefficients, sol.omega)["unloaded"]
            cells.setdefault(f"HB on the paper's laws, H = {h}", []).append(
                f"{1e6 * met['pp_disp']:.4f} / {met['pp_accel']:.1f} ({sol.status})"
            )
        td = attractor_checks.td_from_rest(name, rpm)
        met = td["metrics"]["unloaded"]
        cells.setdefault("time domain from rest (paper's laws)", []).append(
            f"{1e6 * met['pp_disp']:.4f} / {met['pp_accel']:.1f} ({td['period_multiple']} x T)"
        )
    lines += [f"| {k} | " + " | ".join(v) + " |" for k, v in cells.items()]
    return lines


def fmt_row(r: dict) -> str:
    td = r["td"]
    td_text = (
        f"{td['period_multiple']} x T, {td['metrics']['unloaded']['impact']}" if td["periodic"] else "not periodic"
    )
    ex = (
        "; ".join(
            f"{'stable' if o['stable'] else 'unstable'} ({o['mu']:.3f}), {o['metrics']['unloaded']['impact']}"
            for o in r["orbits"]
        )
        or "none"
    )
    diff = r.get("diff")
    d_text = (
        " / ".join(f"{100 * diff[k]['pp_disp']:+.2f} % / {100 * diff[k]['pp_accel']:+.2f} %" for k in MESHES)
        if diff else ""
    )  # fmt: skip
    hb = r.get("hb")
    hb_text = (
        f"{hb['impact']['unloaded']} at {hb['rpm']:.1f} ({'same' if hb['same'] else 'differs'}"
        + (f", P-P {100 * hb['pp_change']:.2f} %" if "pp_change" in hb else "") + ")"
        if hb else "no point within 5 r/min"
    )  # fmt: skip
    return f"| {r['rpm']:.0f} | {ex} | {td_text} | {'yes' if r['agree'] else '**no**'} | {d_text} | {hb_text} |"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES))
    a = ap.parse_args()
    names = a.cases.split(",")
    lines = [
        "# The exact piecewise-linear sweep against the time domain from rest and the stored HB sweeps",
        "",
        provenance_line(
            {
                "cases": names,
                "rpm": [1000.0, 4000.0],
                "speeds_step": 100.0,
                "steps": DEFAULT_STEPS,
                "friction_rate": 1.0,
                "td": attractor_checks.TD_SETTINGS,
                "hb_near_rpm": HB_NEAR,
            }
        ),  # fmt: skip
        "",
        "Generated by `validation/exact_checks.py` (module docstring: what is compared). Exact: "
        "`exact_sweep` 1000-4000 r/min, the paper's friction sharpness as a ramp, exact contacts, 2048 samples "
        "per period; its orbits at each speed with their largest Floquet multiplier and unloaded impact type. "
        "Time domain: from rest on the paper's laws (the attractor tables' runs). Agree: where the run from "
        "rest is T-periodic, a stable exact orbit has both its impact types; where it is not, no exact T-orbit "
        "is stable. Differences: of the agreeing stable orbit against the run, P-P deflection / P-P "
        "acceleration, engaged then unloaded pair. HB: the stored sweep's nearest point (H = 128) and whether "
        "an exact orbit at the speed has its impact types, with the largest P-P deflection difference.",
        "",
        "| case | status | points | wall [s] | gaps | agree with the time domain | "
        "max P-P deflection difference | max P-P acceleration difference | impact types as the stored HB sweep |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    details = []
    for name in names:
        rows, summary, ds = check_case(name)
        (RESULTS / "sweeps").mkdir(exist_ok=True)
        ds.to_netcdf(RESULTS / "sweeps" / f"exact_{name}.nc")
        diffs = [r["diff"] for r in rows if r.get("diff") and r["agree"]]
        dmax = max((abs(d[k]["pp_disp"]) for d in diffs for k in MESHES), default=float("nan"))
        amax = max((abs(d[k]["pp_accel"]) for d in diffs for k in MESHES), default=float("nan"))
        hb_rows = [r for r in rows if r.get("hb")]
        lines.append(
            f"| {name} | {summary['status']} | {summary['points']} | {summary['wall_time_s']:.1f} | "
            f"{len(summary['gaps'])} | {sum(r['agree'] for r in rows)}/{len(rows)} | {100 * dmax:.2f} % | "
            f"{100 * amax:.2f} % | {sum(r['hb']['same'] for r in hb_rows)}/{len(hb_rows)} |"
        )
        bands = "; ".join(
            f"{mesh}: " + (", ".join(f"{b['rpm_from']:.1f}-{b['rpm_to']:.1f} {b['impact']}" for b in bl) or "none")
            for mesh, bl in summary["rattle"].items()
        )
        bif = ", ".join(f"{b['type']} {b['rpm']:.1f}" for b in summary["bifurcations"]) or "none"
        details += [
            "",
            f"## {name}",
            "",
            f"Exact sweep: {summary['status']}, {summary['points']} points, {summary['wall_time_s']:.1f} s; rattle "
            f"bands (edges located) {bands}; stability changes and folds: {bif}; gaps: "
            f"{', '.join(f'{g[0]:.1f}-{g[1]:.1f}' for g in summary['gaps']) or 'none'}.",
            "",
            "| r/min | exact orbits (stability, unloaded impact) | time domain from rest (unloaded) | agree | "
            "P-P disp / accel difference (engaged / unloaded) | stored HB sweep (unloaded) |",
            "|---|---|---|---|---|---|",
            *[fmt_row(r) for r in rows],
        ]
        print(lines[-1], flush=True)
    details += hb_limit()
    details += knot_study()
    (RESULTS / "exact_checks.md").write_text("\n".join(lines + details) + "\n")
    print(f"wrote {RESULTS / 'exact_checks.md'}")


if __name__ == "__main__":
    main()
