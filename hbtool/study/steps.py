"""The steps of the main study: each writes its figures and data into the output folder and
returns a few lines for ``report.md`` (:class:`StepResult`).

The vehicle steps (:data:`VEHICLE_STEPS`) take the base vehicle; :func:`step_sweeps` reports
the design study's sweeps that :func:`hbtool.study.run.run_design_study` computed.
"""

from __future__ import annotations

import json
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hbtool.model.vehicle import Vehicle
from hbtool.provenance import provenance
from hbtool.results.timeseries import write_netcdf


@dataclass(frozen=True)
class StepResult:
    """What one study step produced: a report section and the files it wrote.

    Examples
    --------
    >>> from hbtool.study.steps import StepResult
    >>> r = StepResult("Clutch dampers", ("- clutch A: 4 stages",), ("clutch.png",), 0.4)
    >>> r.title, r.files
    ('Clutch dampers', ('clutch.png',))
    """

    title: str
    lines: tuple[str, ...]
    files: tuple[str, ...]
    wall_time_s: float


def step_linear(vehicle: Vehicle, out: Path) -> StepResult:
    """Modes and mobility FRFs of the LTI driveline.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.study.steps import step_linear
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     r = step_linear(load_vehicle(), Path(tmp))
    ...     r.files, sorted(p.name for p in Path(tmp).iterdir())
    (('modes.json', 'frf.png'), ['frf.png', 'modes.json'])
    >>> r.lines[2]
    '| 1 | 7.6 | 7.6 |'
    """
    from hbtool.driveline.linear import driveline_mobility, driveline_modes
    from hbtool.plots.linear import mobility_plot
    from hbtool.plots.style import save_figure

    t0 = time.perf_counter()
    modes = driveline_modes(vehicle.driveline, vehicle.damping)
    (out / "modes.json").write_text(
        json.dumps(
            {
                "natural_frequencies_hz": modes.frequencies_hz.tolist(),
                "damping_ratios": modes.damping_ratios.tolist(),
                "provenance": provenance(),
            },
            indent=2,
        )
    )
    f = np.geomspace(1.0, 1000.0, 2000)
    save_figure(
        mobility_plot(f, driveline_mobility(vehicle.driveline, vehicle.damping, f), modes.frequencies_hz),
        out / "frf.png",
    )
    lines = ["| mode | ours [Hz] | paper [Hz] |", "|---|---|---|"]
    for i, (fo, fp) in enumerate(zip(modes.frequencies_hz, (7.6, 60.6, 273.0, None, None)), start=1):
        lines.append(f"| {i} | {fo:.1f} | {fp if fp else '-'} |")
    return StepResult(
        "Linear model: natural frequencies", tuple(lines), ("modes.json", "frf.png"), time.perf_counter() - t0
    )


def step_clutch(vehicle: Vehicle, out: Path) -> StepResult:
    """Clutch characteristics of every clutch (with the coast stoppers).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.study.steps import step_clutch
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     r = step_clutch(load_vehicle(), Path(tmp))
    >>> r.files, r.lines[0]
    (('clutch.png',), '- clutch A: 4 stages, k = 10.1, 61.8, 595.8, 1838 N m/rad')
    """
    from hbtool.plots.clutch import clutch_curves_plot
    from hbtool.plots.style import save_figure

    t0 = time.perf_counter()
    clutches = [vehicle.case(n, "coast").clutch for n in vehicle.clutches]
    save_figure(clutch_curves_plot(clutches), out / "clutch.png")
    lines = [
        f"- clutch {c.name}: {c.n_stages} stages, k = {', '.join(f'{k:g}' for k in c.stiffness)} N m/rad"
        for c in clutches
    ]
    return StepResult("Clutch dampers", tuple(lines), ("clutch.png",), time.perf_counter() - t0)


def step_criterion(vehicle: Vehicle, out: Path) -> StepResult:
    """The five linear rattle-criterion studies (clutch A, WOT 1800 r/min, undamped, first
    harmonic): ``criterion_<parameter>.png`` and ``.nc`` per study."""
    from hbtool.driveline.criterion import criterion_studies
    from hbtool.plots.criterion import criterion_figure
    from hbtool.plots.style import save_figure

    t0 = time.perf_counter()
    studies = criterion_studies(vehicle)
    clutch_k = studies[0].summary["clutch_stiffness"]
    lines = [
        "Linear 5DOF criterion (clutch A, WOT 1800 r/min, effective clutch stiffness "
        f"{clutch_k:g} N m/rad, undamped, first harmonic):",
        "",
        "| parameter | boundaries | rattle |",
        "|---|---|---|",
    ]
    files: list[str] = []
    for st in studies:
        sm = st.summary
        png, nc = f"criterion_{st.parameter}.png", f"criterion_{st.parameter}.nc"
        save_figure(criterion_figure(st.dataset, list(st.time_histories), reference=st.reference), out / png)
        write_netcdf(st.dataset, out / nc)
        bands = ", ".join(f"{b['from']:.4g}-{b['to']:.4g}" for b in sm["rattle"]) or "none"
        lines.append(f"| {st.parameter} | {', '.join(f'{b:.4g}' for b in sm['boundaries']) or 'none'} | {bands} |")
        files += [png, nc]
    return StepResult("Linear rattle criterion", tuple(lines), tuple(files), time.perf_counter() - t0)


def step_table4_hb(vehicle: Vehicle, out: Path) -> StepResult:
    """The paper's six Table-4 cases by harmonic balance (cold start, H = 128, orbit checked by a
    short time-domain run), side by side with the paper."""
    from hbtool.driveline.hb import solve_case
    from hbtool.model.reference import TABLE4

    t0 = time.perf_counter()
    lines = [
        "Harmonic balance (exact backlash, the paper's clutch law, H = 128, cold start, orbit checked by a "
        "3-period time-domain run); P-P relative accelerations [m/s^2] and the unloaded pair's impact type. "
        "`validation/results/table4.md` has the time-domain reproduction and the reasons for the differences.",
        "",
        "| case | engaged ours / paper | unloaded ours / paper | unloaded impact ours / paper | HB status | wall [s] |",
        "|---|---|---|---|---|---|",
    ]
    rows = []
    for (clutch, condition), (pe, pu, pimp) in TABLE4.items():
        if clutch not in vehicle.clutches:
            continue
        res = solve_case(vehicle.case(clutch, condition), harmonics=128, validate=True)
        m = res.metrics
        if m:
            e, u = m["engaged"], m["unloaded"]
            row = (
                f"| {clutch} {condition} | {e['pp_accel']:.4g} / {pe} | {u['pp_accel']:.4g} / {pu} | "
                f"{u['impact']} / {pimp}{'' if u['impact'] == pimp else ' (differs)'} | "
            )
        else:
            row = f"| {clutch} {condition} | - / {pe} | - / {pu} | - / {pimp} | "
        rows.append(
            {
                "case": f"{clutch}-{condition}",
                "status": res.solution.status,
                "metrics": {k: {kk: vv for kk, vv in v.items()} for k, v in m.items()},
            }
        )
        lines.append(row + f"{res.solution.status} | {res.wall_time_s:.1f} |")
    record = {"provenance": provenance({"harmonics": 128, "validate": True}), "cases": rows}
    (out / "table4_hb.json").write_text(json.dumps(record, indent=2, default=str))
    return StepResult("Table 4 by harmonic balance", tuple(lines), ("table4_hb.json",), time.perf_counter() - t0)


VEHICLE_STEPS: dict[str, Callable[[Vehicle, Path], StepResult]] = {
    "linear": step_linear,
    "clutch": step_clutch,
    "criterion": step_criterion,
    "table4": step_table4_hb,
}


def step_sweeps(study, design, out: Path) -> StepResult:
    """The engine-speed sweeps of every case of the study: one NetCDF and one figure per case
    (besides the design study's combined files), report lines per case.

    Parameters
    ----------
    study : Study
    design : DesignStudyResult
        The sweeps, computed (or read from the cache) by :func:`hbtool.study.run.run_design_study`.
    out : Path

    Examples
    --------
    >>> import tempfile
    >>> from hbtool.study.run import run_design_study
    >>> from hbtool.study.spec import parse_study
    >>> tiny = parse_study({"study": {"conditions": ["wot"], "rpm": [1800.0, 1850.0], "rpm_points": 6,
    ...                               "steps": ["linear", "sweeps"]},
    ...                     "sweep": {"harmonics": 12, "stability": False, "check_points": 0},
    ...                     "variant": [{"name": "B", "clutch": "B"}]})
    >>> from pathlib import Path
    >>> from hbtool.study.steps import step_sweeps
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     r = step_sweeps(tiny, run_design_study(tiny, tmp, workers=1), Path(tmp))
    >>> [f for f in r.files if f.startswith("sweep_")], r.lines[4].split(" | ")[:2]
    (['sweep_B-wot.nc', 'sweep_B-wot.png'], ['| B/wot', 'complete'])
    """
    from hbtool.analysis.sweep import sweep_summary
    from hbtool.plots.style import save_figure
    from hbtool.plots.sweep import sweep_plot

    t0 = time.perf_counter()
    res = design
    files = list(res.files)
    opt = study.sweep_options()
    lines = [
        _sweeps_header(study.rpm, opt),
        "",
        "| case | status | points | unloaded pair rattles [r/min] | engaged pair rattles [r/min] | "
        "bifurcations [r/min] | unstable [r/min] | spot checks: impact types / whole orbit agree | "
        "at the paper's speed: ours / paper | wall [s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    notes = []
    for case, r in zip(study.cases, res.results):
        tag = re.sub(r"[^A-Za-z0-9_.-]+", "_", f"{case.variant}-{case.condition}")
        if not r.ok:
            lines.append(f"| {case.name} | failed | 0 | - | - | - | - | - | - | - |")
            notes.append(f"- {case.name}: {r.error}")
            continue
        ds = r.dataset
        write_netcdf(ds, out / f"sweep_{tag}.nc")
        files.append(f"sweep_{tag}.nc")
        if ds.sizes.get("point", 0):
            save_figure(sweep_plot(ds), out / f"sweep_{tag}.png")
            files.append(f"sweep_{tag}.png")
        sm = sweep_summary(ds)
        lines.append(_sweep_row(case, ds, sm))
        if sm["status"] != "complete":
            notes.append(f"- {case.name}: {sm['message']}")
        for c in sm["spot_checks"]:
            if not c["agree"]:
                notes.append(f"- {case.name} at {c['rpm']:.0f} r/min, time domain: {c['problems']}")
    if notes:
        lines += ["", "Notes:", *notes]
    lines += ["", "Design ranking: [ranking.md](ranking.md); comparison figure: comparison.png."]
    # the step's time includes the sweeps themselves (run by run_design_study before it)
    wall = float(getattr(design, "wall_time_s", 0.0)) + time.perf_counter() - t0
    return StepResult("Engine-speed sweeps", tuple(lines), tuple(files), wall)


def _sweeps_header(rpm: tuple[float, float], opt) -> str:
    """The report's paragraph on how the sweeps were made (either solver)."""
    span = f"{rpm[0]:g}-{rpm[1]:g} r/min"
    if opt.solver == "exact":
        knots = "89 knots within 5.5/s_C" if opt.knots == "fine" else "13 knots within 3.5/s_C"
        method = (
            f'Exact piecewise-linear shooting in engine speed, {span} (docs/sweeps.md, "The exact solver"): '
            f"exact contact laws, the clutch's tanh switches interpolated on {knots}, its friction switch a "
            f"ramp at rate scale {opt.friction_rate:g} (1: the paper's), each period propagated in closed form; "
            "stability from the exact monodromy matrix"
            + (", rattle-band edges, folds and stability changes located (events)" if opt.locate_events else "")
        )
        start, laws = "exact", "the paper's tanh switches, the sweep their piecewise-linear form"
        ends = "status stalled, timeout or interrupted"
    else:
        method = (
            f"HB continuation in engine speed, {span}, H = {opt.harmonics} "
            f"(N = {opt.time_samples}), exact contact laws"
            + (
                f" (smoothed over {opt.impact_width:g} b/2 where a pair clearly rattles, docs/sweeps.md)"
                if opt.impact_width > 0 and opt.contact_width == 0
                else ""
            )
            + f", clutch friction switches at rate scale {opt.friction_rate:g}"
            + (
                (
                    ", stability by the sampled monodromy (Hill's method at the check points)"
                    if opt.stability_method == "sampled-monodromy"
                    else ", stability by Hill's method"
                )
                if opt.stability
                else ", no stability"
            )
            + (", rattle-band edges located (grazing events)" if opt.locate_events else "")
        )
        start, laws = "HB", "the paper's clutch friction, the sweep its rate-scaled form"
        ends = "status partial or timeout"
    return (
        method
        + "; rattle bands from the attractor map: the stable responses at each speed"
        + (", with the period-2 branches switched to at period doublings" if opt.period_doubling else "")
        + " (an unstable orbit's impacts are not rattle; where no response is stable the band says so)"
        + f"; time-domain spot checks: {opt.spot_check_periods} periods on the paper's laws "
        f"started on the {start} orbit, at the middle of every rattle band and at "
        f"{opt.spot_checks} points spread over the sweep; the whole orbit agrees when, besides the impact "
        "types, the period-map drift is below 0.05 and the P-P deflections are within 5 % (the time "
        f"domain runs {laws}). A sweep that stops early keeps its points ({ends}, the reason in the message)."
    )


def _sweep_row(case, ds, sm: dict) -> str:
    """The report row of one sweep (its summary ``sm``)."""
    from hbtool.analysis.sweep.attractors import UNKNOWN, attractor_codes
    from hbtool.analysis.sweep.summary import rattle_text
    from hbtool.model.reference import TABLE4
    from hbtool.results.branch import IMPACT_NAMES

    def fmt(bands):
        if len(bands) > 6:  # e.g. a Neimark-Sacker stretch: stable and unknown bands alternate
            head = ", ".join(rattle_text(b, unit="") for b in bands[:3])
            rest = bands[3:]
            return f"{head}, and {len(rest)} more bands in {rest[0]['rpm_from']:.0f}-{rest[-1]['rpm_to']:.0f}"
        return ", ".join(rattle_text(b, unit="") for b in bands) or "none"

    bif = ", ".join(_grouped(sm["bifurcations"])) or "none"
    ub = sm["unstable"]
    unstable = (
        f"{len(ub)} bands in {min(b['rpm_from'] for b in ub):.0f}-{max(b['rpm_to'] for b in ub):.0f}"
        if len(ub) > 4
        else ", ".join(f"{b['rpm_from']:.0f}-{b['rpm_to']:.0f}{' (marginal)' if b['marginal'] else ''}" for b in ub)
        or "none"
    )
    spots = sm["spot_checks"]
    agree = (
        f"{sum(c['impact_agree'] for c in spots)} / {sum(c['agree'] for c in spots)} of {len(spots)}" if spots else "-"
    )
    paper = "-"
    ref = TABLE4.get((case.clutch, case.condition))
    if ref is not None and sm["points"]:
        rpm_ref = 1800.0 if case.condition == "wot" else 3000.0
        code = int(attractor_codes(ds, np.array([rpm_ref]))[0][0, list(ds["mesh"].values).index("unloaded")])
        ours = "no stable response" if code == UNKNOWN else IMPACT_NAMES.get(code, "not reached")
        paper = f"{ours} / {ref[2]} ({rpm_ref:.0f} r/min, unloaded pair)"
    return (
        f"| {case.name} | {sm['status']} | {sm['points']} | {fmt(sm['rattle']['unloaded'])} | "
        f"{fmt(sm['rattle']['engaged'])} | {bif} | {unstable} | {agree} | {paper} | {sm['wall_time_s']:.0f} |"
    )


def _grouped(bifurcations: list[dict], within: float = 50.0) -> list[str]:
    """Bifurcations of one type closer than ``within`` r/min to the previous one, as one entry:
    "neimark-sacker 1997" or "neimark-sacker x16 in 1882-1997" (the multiplier count outside
    the unit circle changing back and forth while a multiplier pair hovers at |mu| = 1)."""
    out: list[list] = []
    for b in sorted(bifurcations, key=lambda b: (b["type"], b["rpm"])):
        if out and out[-1][0] == b["type"] and b["rpm"] - out[-1][2] <= within:
            out[-1][2] = b["rpm"]
            out[-1][3] += 1
        else:
            out.append([b["type"], b["rpm"], b["rpm"], 1])
    return [
        f"{t} {lo:.0f}" if n == 1 else f"{t} x{n} in {lo:.0f}-{hi:.0f}"
        for t, lo, hi, n in sorted(out, key=lambda g: g[1])
    ]
