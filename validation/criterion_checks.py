"""Cross-check of the linear rattle criterion against the nonlinear solvers (issue 6 item 5).

For each boundary of the five criterion studies of the base case (clutch A, WOT, 1800 r/min,
effective clutch stiffness 1838 N m/rad), the nonlinear driveline is solved at a point on
each side (about 10 % from the boundary) by the time-domain validator (to a periodic steady
state) and by harmonic balance (cold start, H = 128, checked by a short time-domain run), and
the impact type of the unloaded pair is compared with the criterion's prediction.

How each study parameter is applied to the nonlinear model:

- ``rpm``: the engine speed (torque harmonics held, as in the criterion);
- ``clutch_stiffness``: the stiffness of clutch A's stage 4 (the stage the mean torque sits
  in), the other stages kept;
- ``drag_ratio``: the unloaded-gear drag T_Du alone, times the multiple;
- ``unloaded_inertia_ratio`` / ``flywheel_inertia_ratio``: that inertia times the multiple
  (the modal damping matrix is rebuilt for the changed driveline).

Writes ``validation/results/criterion_checks.md`` after every point. Run:
``.venv/bin/python validation/criterion_checks.py`` (about 30-60 minutes on two cores).
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hbtool.config import load_vehicle  # noqa: E402
from hbtool.driveline.criterion import STUDY_RANGES, criterion_inputs, criterion_study
from hbtool.driveline.hb import solve_case  # noqa: E402
from hbtool.eom.driveline import driveline_model  # noqa: E402
from hbtool.provenance import provenance_line  # noqa: E402
from hbtool.solvers.criterion.evaluation import evaluate_criterion, with_parameter  # noqa: E402
from hbtool.solvers.metrics import contact_metrics
from hbtool.solvers.timedomain import simulate_steady_state  # noqa: E402

OUT = ROOT / "validation" / "results" / "criterion_checks.md"
#: grid points of each criterion study, and the study values checked: this much from each boundary
POINTS = 801
OFFSETS = (0.9, 1.1)
#: harmonics of the HB solves
HARMONICS = 128


def nonlinear_case(base, parameter: str, value: float):
    """The driveline case with one criterion-study parameter applied (module docstring)."""
    if parameter == "rpm":
        return base.at_rpm(value)
    if parameter == "clutch_stiffness":
        k = list(base.clutch.stiffness)
        k[-1] = value
        return replace(base, clutch=replace(base.clutch, stiffness=tuple(k)))
    if parameter == "drag_ratio":
        return replace(base, drags=replace(base.drags, unloaded_gear=value * base.drags.unloaded_gear))
    dl = base.driveline
    field = {"unloaded_inertia_ratio": "unloaded_gear", "flywheel_inertia_ratio": "flywheel"}[parameter]
    inertia = replace(dl.inertia, **{field: value * getattr(dl.inertia, field)})
    return replace(base, driveline=replace(dl, inertia=inertia))


def summary(rows: list[str]) -> list[str]:
    """Agreement counts of a finished table (criterion vs TD, criterion vs HB, TD vs HB)."""
    cells = [[c.strip() for c in r.strip("|").split("|")] for r in rows]
    agree_td = sum(c[7].split("/")[0].strip() == "yes" for c in cells)
    agree_hb = sum(c[7].split("/")[1].strip() == "yes" for c in cells)
    hb_ok = [c for c in cells if not c[6].startswith("failed")]
    td_hb = sum(c[5].split(" ")[0] == c[6].split(" ")[0] for c in hb_ok)
    return [
        "",
        "## Findings",
        "",
        f"- The criterion's prediction agrees with the time domain at {agree_td} of {len(cells)} points and with "
        f"HB at {agree_hb} of {len(cells)}.",
        f"- Time domain and HB give the same unloaded-pair impact type at {td_hb} of the {len(hb_ok)} points "
        f"where HB converged.",
        "- Disagreements (study value: criterion / time domain): "
        + "; ".join(f"{c[0]} {c[2]}: {c[4]} / {c[5]}" for c in cells if c[7].split("/")[0].strip() != "yes")
        + ".",
        "- The criterion is the paper's: undamped, first harmonic, one linear clutch stiffness; the nonlinear "
        "model is damped (5 % modal), carries five torque harmonics, the staged clutch with friction and the "
        "engaged-mesh flexibility. Near 1800 r/min the firing frequency sits on the 60.6 Hz clutch mode, where "
        "the undamped response is most sensitive: with 5 % damping the criterion's drag boundary moves from "
        "35.2 to 7.1 and its flywheel boundary from 15.6 to 6.8 (docs/criterion.md, section 5), on the side of "
        "the nonlinear results. The criterion is reported as is, not tuned.",
        "",
    ]


def main() -> None:
    vehicle = load_vehicle()
    base = vehicle.case("A", "wot", 1800.0)
    inputs = criterion_inputs(base)
    rows = []
    options = {
        "case": "A-wot-1800",
        "studies": {k: list(v) for k, v in STUDY_RANGES.items()},
        "points": POINTS,
        "offsets": list(OFFSETS),
        "harmonics": HARMONICS,
    }
    header = [
        "# Linear criterion against the nonlinear solvers",
        "",
        provenance_line(options),
        "",
        "Generated by `validation/criterion_checks.py`. Base case: clutch A, WOT, 1800 r/min; criterion undamped, "
        "first harmonic, effective clutch stiffness 1838 N m/rad (the paper's form). Nonlinear model: the full "
        "6DOF driveline with the multi-staged clutch, exact backlash, 5 % modal damping, all torque harmonics. "
        "A point agrees when the criterion's rattle / no-rattle equals impact / no impact of the unloaded pair.",
        "",
        "| study | boundary | value | criterion margin [um] | criterion | time domain (unloaded) | HB (unloaded) | "
        "agree TD / HB | TD wall [s] | HB wall [s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for parameter, (lo, hi) in STUDY_RANGES.items():
        ds = criterion_study(base, parameter, lo, hi, points=POINTS)
        for boundary in np.asarray(ds.attrs["boundaries"], dtype=float).ravel():
            for value in (f * boundary for f in OFFSETS):
                res = evaluate_criterion(with_parameter(inputs, parameter, np.array([value])))
                margin = float(res.margin.ravel()[0])
                predicted = "rattle" if margin <= 0 else "no rattle"
                case = nonlinear_case(base, parameter, value)
                system = driveline_model(case).system
                omega = case.operating.firing_omega
                td = simulate_steady_state(system, omega)
                td_m = contact_metrics(system, td.q, td.qddot, periods=float(td.window_periods), periodic=td.periodic)
                td_imp = td_m["unloaded_mesh"]["impact"] + ("" if td.periodic else " (not periodic)")
                hb = solve_case(case, harmonics=HARMONICS, validate=True)
                hb_imp = hb.metrics["unloaded"]["impact"] if hb.metrics else "failed"
                ok_td = (td_m["unloaded_mesh"]["impact"] != "none") == (predicted == "rattle")
                ok_hb = bool(hb.metrics) and ((hb.metrics["unloaded"]["impact"] != "none") == (predicted == "rattle"))
                rows.append(
                    f"| {parameter} | {boundary:.4g} | {value:.4g} | {margin * 1e6:+.3f} | {predicted} | "
                    f"{td_imp} | {hb_imp} ({hb.solution.status}) | {'yes' if ok_td else 'NO'} / "
                    f"{'yes' if ok_hb else 'NO'} | {td.wall_time_s:.0f} | {hb.wall_time_s:.0f} |"
                )
                OUT.write_text("\n".join(header + rows + summary(rows)) + "\n")
                print(rows[-1], flush=True)


if __name__ == "__main__":
    t0 = time.perf_counter()
    main()
    print(f"done in {time.perf_counter() - t0:.0f} s")
