"""The engine-speed sweep by the exact piecewise-linear solver (``hbtool sweep --solver exact``).

The sweep's laws (exact contacts; the clutch with its tanh-smoothed switches interpolated on
knots and its friction switch as a ramp of the same slope, :mod:`hbtool.solvers.piecewise.laws`) are propagated in
closed form between cell-border crossings; the T-periodic orbit is found by shooting with the
exact monodromy matrix and traced in engine speed
(:func:`~hbtool.solvers.piecewise.continue_exact`), started by shooting from the static
equilibrium at the first speed (:func:`start_state`). Every point's P-P deflections and
accelerations and its impact types come from the propagated period on the uniform grid of
``steps`` samples, its stability from the monodromy matrix; band edges (grazing) and stability
changes are located in speed (:func:`~hbtool.solvers.piecewise.events.branch_events`). No truncation in harmonics, so no
check in H is needed; a contact shorter than one grid step would be missed (docs/sweeps.md).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable

import numpy as np
import xarray as xr

from hbtool.analysis.sweep.dataset import with_spot_checks
from hbtool.analysis.sweep.doubled import doubled_variables
from hbtool.analysis.sweep.exact_checks import exact_doubled_checks, exact_spot_checks
from hbtool.analysis.sweep.exact_doubled import trace_exact_doubled
from hbtool.analysis.sweep.laws import sweep_system
from hbtool.analysis.sweep.options import SweepOptions
from hbtool.analysis.sweep.run import check_torque_map_range
from hbtool.analysis.sweep.summary import doubled_summary
from hbtool.driveline.hb import solve_case
from hbtool.driveline.metrics import MESHES, mesh_metrics
from hbtool.driveline.piecewise import KNOT_SETS, SWITCH_OFFSETS, driveline_laws
from hbtool.eom.driveline import driveline_model
from hbtool.exceptions import ModelError
from hbtool.provenance import stamp
from hbtool.results.branch import IMPACT_CODES, IMPACT_FLAG_ATTRS, bands, branch_dataset
from hbtool.solvers.hb.basis import HarmonicBasis
from hbtool.solvers.piecewise import (
    ExactBranch,
    PiecewiseLinearFlow,
    PropagationError,
    continue_exact,
    shoot,
)
from hbtool.solvers.piecewise.events import branch_events, grazing_values
from hbtool.solvers.timedomain.integrate import static_solution

#: Uniform samples (steps) of the propagated period: the output grid and the crossing search.
DEFAULT_STEPS = 2048


#: Warm-up rounds (of ``WARMUP_PERIODS`` periods of the exact flow) before shooting gives up on
#: the static start and the harmonic-balance cold start seeds it.
WARMUP_ROUNDS, WARMUP_PERIODS = 40, 10


def start_state(
    system, flow: PiecewiseLinearFlow, case, opt: SweepOptions, deadline: float = math.inf
) -> tuple[np.ndarray | None, str]:
    """The orbit's state at the first speed: shooting from the static equilibrium, after
    rounds of ``WARMUP_PERIODS`` periods of the exact flow where it does not converge (measured
    on the six paper cases at 1000 r/min: 0.1-0.8 s, all converged within two rounds, on the
    orbit the HB cold start finds); the HB cold start at H = ``opt.harmonics`` as the last
    resort. Returns (state or None, how it was found)."""
    point = from_rest(flow, deadline)
    if point is not None:
        return point.state, "shooting from the static equilibrium (with warm-up periods where needed)"
    sol = solve_case(case, harmonics=int(opt.harmonics)).solution
    if not np.all(np.isfinite(sol.coefficients)):
        return None, f"no shooting start from rest, and HB at H = {opt.harmonics}: {sol.status}"
    basis = HarmonicBasis(sol.harmonics, sol.coefficients.shape[1])
    c = sol.coefficients
    y0 = np.concatenate([basis.synthesize(c)[:, 0], basis.synthesize(basis.derivative(c, sol.omega))[:, 0]])
    return y0, f"HB cold start at H = {opt.harmonics} ({sol.status})"


#: Smallest continuation step [r/min]: below it the segment ends and a bridge restarts beyond.
MIN_STEP = 1e-2
#: Speeds [r/min] beyond the farthest point reached at which a stalled segment is restarted.
BRIDGE_STEPS = (1.0, 5.0, 25.0, 50.0)


def trace_segments(
    flow_at: Callable[[float], PiecewiseLinearFlow],
    y0: np.ndarray,
    rpm_start: float,
    rpm_stop: float,
    deadline: float,
    progress: Callable[[float], None] | None = None,
    max_step: float = 50.0,
) -> tuple[list[ExactBranch], list[list[float]]]:
    """Continuation segments over the range: where one stalls (a cluster of nonsmooth folds,
    as on A-coast near 2052 r/min), shooting restarts ``BRIDGE_STEPS`` beyond the farthest
    speed reached, from the last orbit and failing that from rest (:func:`start_state`'s
    warm-up), and a new segment starts there; every gap is returned."""
    direction = 1.0 if rpm_stop > rpm_start else -1.0
    segments, gaps = [], []
    y, p = y0, rpm_start
    while True:
        remaining = deadline - time.perf_counter()
        if p == rpm_stop:
            pt, msg = shoot(flow_at(p), y, p, deadline=deadline)
            ok = pt is not None
            segments.append(ExactBranch([pt] if ok else [], "complete" if ok else "stalled",
                                        "reached the end of the range" if ok else msg, [], 1))  # fmt: skip
            break
        br = continue_exact(flow_at, y, p, rpm_stop, step=min(5.0, max_step), min_step=MIN_STEP, max_step=max_step,
                            max_wall_time=remaining, progress=progress)  # fmt: skip
        segments.append(br)
        if br.status != "stalled" or not br.points:
            break
        far = max((q.parameter for q in br.points), key=lambda v: v * direction)
        bridged = None
        for d in BRIDGE_STEPS:
            q = far + direction * d
            if (q - rpm_stop) * direction > 0:
                q = rpm_stop
            fl = flow_at(q)
            pt, _ = shoot(fl, br.points[-1].state, q, deadline=deadline)
            if pt is None:
                pt = from_rest(fl, deadline)
            if pt is not None:
                bridged = (q, pt.state)
                break
            if q == rpm_stop:
                break
        if bridged is None:
            break
        gaps.append([float(far), float(bridged[0])])
        p, y = bridged
    return segments, gaps


def from_rest(flow: PiecewiseLinearFlow, deadline: float = math.inf):
    """The orbit by shooting from the static equilibrium, after rounds of ``WARMUP_PERIODS``
    periods of the flow where it does not converge (None when all fail)."""
    y = np.concatenate([static_solution(flow.system, omega=flow.omega), np.zeros(flow.n)])
    for _ in range(WARMUP_ROUNDS):
        try:
            point, _ = shoot(flow, y, max_iterations=6, deadline=deadline)
            if point is not None:
                return point
            for _ in range(WARMUP_PERIODS):
                y = flow.period(y, deadline=deadline).state
        except (PropagationError, ModelError):  # incl. a mode too stiff for the grid
            return None
    return None


def orbit_metrics(system, point) -> dict:
    """:func:`mesh_metrics` of a shooting point's recorded orbit (all its periods)."""
    n = system.n_dof
    orbit = point.orbit
    return mesh_metrics(system, orbit.samples[:-1, :n].T, orbit.accelerations[:-1].T, periods=point.period_multiple)


def _per_mesh(mets: list[dict], key: str) -> np.ndarray:
    """Metric ``key`` of every point and pair, shape (points, meshes); impact types as codes."""
    if key == "impact":
        return np.array([[IMPACT_CODES[m[k]["impact"]] for k in MESHES] for m in mets], np.int8).reshape(
            -1, len(MESHES)
        )
    return np.array([[m[k][key] for k in MESHES] for m in mets], float).reshape(-1, len(MESHES))


def _variables(branch_points, mets: list[dict], segment: np.ndarray, n: int) -> dict:
    """The dataset's variables (name -> (dims, data, attrs))."""
    npts = len(branch_points)

    def per_mesh(key: str) -> np.ndarray:
        return _per_mesh(mets, key)

    return {
        "pp_disp": (("point", "mesh"), per_mesh("pp_disp"),
                    {"units": "m", "long_name": "peak-to-peak mesh deflection"}),
        "pp_accel": (("point", "mesh"), per_mesh("pp_accel"),
                     {"units": "m s-2", "long_name": "peak-to-peak mesh deflection acceleration"}),
        "min_disp": (("point", "mesh"), per_mesh("min_disp"), {"units": "m", "long_name": "minimum mesh deflection"}),
        "max_disp": (("point", "mesh"), per_mesh("max_disp"), {"units": "m", "long_name": "maximum mesh deflection"}),
        "impact": (("point", "mesh"), per_mesh("impact"),
                   {"units": "1", "long_name": "impact type", **IMPACT_FLAG_ATTRS}),
        "impacts_per_period": (("point", "mesh"), per_mesh("impacts_per_period"),
                               {"units": "1", "long_name": "flank impacts per excitation period"}),
        "stable": (("point",), np.array([p.stable for p in branch_points], bool),
                   {"units": "1", "long_name": "stable (monodromy matrix)"}),
        "max_multiplier": (("point",), np.array([p.max_multiplier for p in branch_points], float),
                           {"units": "1", "long_name": "largest Floquet multiplier modulus"}),
        "closure": (("point",), np.array([p.closure for p in branch_points], float),
                    {"units": "1", "long_name": "scaled shooting closure max |P(y) - y| / scale"}),
        "iterations": (("point",), np.array([p.iterations for p in branch_points], np.int32),
                       {"units": "1", "long_name": "shooting Newton iterations"}),
        "segment": (("point",), segment, {"units": "1", "long_name": "continuation segment (bridged gaps between)"}),
        "state": (("point", "state"), np.array([p.state for p in branch_points], float).reshape(npts, 2 * n),
                  {"units": "rad (coordinates), rad s-1 (rates)",
                   "long_name": "orbit state [q, qdot] at excitation phase 0 (relative coordinates)"}),
    }  # fmt: skip


def _post_process(flow_at, system, segments: list[ExactBranch], search: bool, deadline: float):
    """Metrics of every point (one recorded period each) and the events located between them
    within each segment (a bridged gap is not searched). Returns (metrics, events, the time
    the metrics were done, the message of a Ctrl-C or "")."""
    mets, grazing, events = [], [], []
    n = system.n_dof
    t_post = time.perf_counter()
    try:
        for p in (q for b in segments for q in b.points):
            mets.append(orbit_metrics(system, p))
            grazing.append(grazing_values(system, p.orbit.samples[:, :n]))
        t_post = time.perf_counter()
        first = 0
        for b in segments:
            pts, k = b.points, len(b.points)
            steps_dir = np.sign(np.diff([q.parameter for q in pts]))
            turning = frozenset(int(i) + 1 for i in np.nonzero(steps_dir[1:] * steps_dir[:-1] < 0)[0])
            if search and time.perf_counter() < deadline:
                for e in branch_events(flow_at, pts, grazing[first : first + k], turning=turning):
                    events.append({**e, "index": e["index"] + first})
            first += k
    except KeyboardInterrupt:
        return mets, [], t_post, "interrupted (Ctrl-C) in the post-processing: metrics of the points done"
    return mets, events, t_post, ""


def _check_inputs(friction_rate, rpm_start, rpm_stop, spot_checks, spot_check_periods) -> None:
    """:func:`exact_sweep`'s arguments, checked before any work."""
    if isinstance(friction_rate, bool) or not (isinstance(friction_rate, int | float) and 0 < friction_rate <= 1):
        raise ModelError(f"friction_rate must be in (0, 1] (1: the paper's s_C), got {friction_rate!r}")
    for name, r in (("rpm_start", rpm_start), ("rpm_stop", rpm_stop)):
        if not (isinstance(r, int | float) and math.isfinite(r) and r > 0):
            raise ModelError(f"{name} must be a finite engine speed > 0 r/min, got {r!r}")
    if rpm_start == rpm_stop:
        raise ModelError(f"the engine-speed range is empty ({rpm_start} to {rpm_stop} r/min)")
    for name, v, least in (("spot_checks", spot_checks, 0), ("spot_check_periods", spot_check_periods, 1)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < least:
            raise ModelError(f"{name} must be an integer >= {least}, got {v!r}")


def _law_attrs(switch_offsets, steps: int, friction_rate: float) -> dict:
    """The dataset attributes that say which laws and grid the sweep ran."""
    clutch = "clutch switches sharp (no knots)"
    if len(switch_offsets):
        clutch = (f"clutch switches tanh-smoothed as in the paper, interpolated on {len(switch_offsets)} knots "
                  f"within {max(switch_offsets):g}/s_C")  # fmt: skip
    return {"solver": "exact piecewise-linear shooting", "steps": int(steps), "friction_rate": friction_rate,
            "laws": f"contacts exact; {clutch}; friction switch a ramp of slope {friction_rate:g} s_C"}  # fmt: skip


def with_brackets(system, points: list, mets: list[dict], segment: np.ndarray, events: list[dict]):
    """The branch ``points`` with the orbits at both ends of every event's bracket (``ends``)
    inserted between the two points it lies between, their metrics and segments, and the events
    with ``index`` the point before each in the new list (``ends`` dropped).

    Returns
    -------
    (points, metrics, segment, events)
    """
    extra: dict[int, list] = {}
    for e in events:
        i = e["index"]
        for q in e.get("ends", ()):
            if q is not points[i] and q is not points[i + 1] and all(q is not r for r in extra.get(i, [])):
                extra.setdefault(i, []).append(q)
    out_pts, out_mets, out_seg = [], [], []
    for i, p in enumerate(points):
        out_pts.append(p)
        out_mets.append(mets[i])
        out_seg.append(segment[i])
        for q in sorted(extra.get(i, []), key=lambda q, p=p: abs(q.parameter - p.parameter)):
            out_pts.append(q)
            out_mets.append(orbit_metrics(system, q))
            out_seg.append(segment[i])
    where = {id(p): k for k, p in enumerate(out_pts)}
    located = []
    for e in events:
        # the interval of the new list between the event's two points that holds its value
        first, last = where[id(points[e["index"]])], where[id(points[e["index"] + 1])]
        r = [out_pts[j].parameter for j in range(first, last + 1)]
        inside = [j for j in range(len(r) - 1) if min(r[j], r[j + 1]) <= e["value"] <= max(r[j], r[j + 1])]
        index = first + (inside[-1] if inside else 0)
        located.append({**{k: v for k, v in e.items() if k != "ends"}, "index": index})
    return out_pts, out_mets, np.asarray(out_seg, np.int32), located


def _spot_checks(points, impact: np.ndarray, checks: tuple) -> tuple[list[dict], str]:
    """The T-branch's spot checks (``checks``: the time domain's laws, the sweep's, the firing
    omega per r/min, the spread count, the periods, the deadline) and the message of a Ctrl-C
    (or ""; those done are kept)."""
    td_system, system, factor, spread, periods, deadline = checks
    out: list[dict] = []
    try:
        for rec in exact_spot_checks(td_system, system, factor, points, impact, spread, periods, deadline):
            out.append(rec)
    except KeyboardInterrupt:
        return out, f"interrupted (Ctrl-C) in the spot checks: {len(out)} done"
    return out, ""


def _doubled(flow_at, system, points, events, rpm_range, deadline: float, max_step: float, searched: bool,
             checks: tuple):  # fmt: skip
    """The ``pd_*`` variables of the period-doubled branches, the dataset attributes (their
    records, the time they took, with ``checks`` spread > 0 their spot checks) and the message
    of a Ctrl-C (or ""): none are traced where the events were not searched (a timeout, an
    interruption)."""
    if not searched:
        return {}, {"period_doubled_branches": [], "period_doubled_skipped": "the events were not searched"}, ""
    t0 = time.perf_counter()
    try:
        records, branches = trace_exact_doubled(flow_at, points, events, rpm_range, deadline, max_step)
    except KeyboardInterrupt:  # the T-branch is kept
        return {}, {"period_doubled_branches": []}, "interrupted (Ctrl-C) while tracing the period-2 branches"
    attrs = {"period_doubled_branches": records, "seconds_period_doubled": time.perf_counter() - t0}
    pts = [(k, p) for k, b in enumerate(branches, start=1) for p in b]
    n = system.n_dof
    mets = [orbit_metrics(system, p) for _, p in pts]
    npd = len(pts)
    data = {
        "rpm": np.array([p.parameter for _, p in pts], float),
        "branch": np.array([k for k, _ in pts], np.int32),
        "period_multiple": np.array([p.period_multiple for _, p in pts], np.int32),
        "harmonics": np.zeros(npd, np.int32),
        "stable": np.array([p.stable for _, p in pts], bool),
        "max_multiplier": np.array([p.max_multiplier for _, p in pts], float),
        **{key: _per_mesh(mets, key) for key in ("pp_disp", "pp_accel", "impact")},
    }
    td_system, _, factor, spread, periods, _ = checks
    stop = ""
    if spread:
        spots: list[dict] = []
        try:
            for rec in exact_doubled_checks(td_system, system, factor, [p for _, p in pts], data["branch"],
                                            data["impact"], periods, deadline):  # fmt: skip
                spots.append(rec)
        except KeyboardInterrupt:
            stop = f"interrupted (Ctrl-C) in the period-2 spot checks: {len(spots)} done"
        attrs["period_doubled_checks"] = json.dumps(spots, default=float)
    variables = doubled_variables(data)
    del variables["pd_harmonics"]  # no truncation in harmonics
    states = np.array([p.state for _, p in pts], float).reshape(npd, 2 * n)
    variables["pd_state"] = (("pd_point", "state"), states, {
        "units": "rad (coordinates), rad s-1 (rates)",
        "long_name": "orbit state [q, qdot] at excitation phase 0 (period-doubled branches)"})  # fmt: skip
    return variables, attrs, stop


def exact_sweep(
    case,
    rpm_start: float,
    rpm_stop: float,
    *,
    friction_rate: float = 1.0,
    steps: int = DEFAULT_STEPS,
    max_step: float = 50.0,
    locate_events: bool = True,
    max_wall_time: float = math.inf,
    progress: Callable[[float], None] | None = None,
    switch_offsets: tuple[float, ...] = SWITCH_OFFSETS,
    period_doubling: bool = False,
    spot_checks: int = 0,
    spot_check_periods: int = 3,
) -> xr.Dataset:
    """Trace the T-periodic response of a driveline case over engine speed, exactly.

    Parameters
    ----------
    case : DrivelineCase
        Clutch and condition (``load_vehicle().case("B", "wot")``).
    rpm_start, rpm_stop : float
        Engine-speed range [r/min].
    friction_rate : float
        Rate scale of the clutch friction switch (1: the paper's s_C; the ramp's slope is
        friction_rate s_C). Unlike HB, the exact solver needs no wider switch (measured at
        B-WOT 1300 r/min: at 1 its P-P deflections and accelerations are within 0.3 % of the
        time-domain validator on the paper's laws, at 0.1 within 2.7 %).
    steps : int
        Samples per period (module docstring).
    max_step : float
        Largest continuation step [r/min] (the band edges are located whatever the step).
    locate_events : bool
        Locate the grazings and stability changes between points (off: band edges at points).
    max_wall_time : float
        Budget [s]; past it the dataset holds the points traced (status ``timeout``).
    progress : callable, optional
        Called with each new point's speed [r/min].
    switch_offsets : tuple of float
        Knots of the clutch's switches in units of 1/s_C (:data:`hbtool.driveline.piecewise.SWITCH_OFFSETS`;
        ``FINE_SWITCH_OFFSETS`` where a pair separates by nanometres, docs/sweeps.md).
    period_doubling : bool
        Trace the period-2 branch from every located period doubling
        (:mod:`hbtool.analysis.sweep.exact_doubled`; the ``pd_*`` variables, dim ``pd_point``,
        and the attribute ``period_doubled_branches``, as the HB sweep's).
    spot_checks : int
        Time-domain spot checks (:mod:`hbtool.analysis.sweep.exact_checks`: the paper's laws
        for ``spot_check_periods`` periods from the exact orbit) at the middle of every rattle
        band of either pair, at this many points spread over the sweep and, with
        ``period_doubling``, at the middle of every rattle band of every period-2 branch
        (0: none; the ``check_*`` variables and ``period_doubled_checks``, as the HB sweep's).
    spot_check_periods : int

    Returns
    -------
    xarray.Dataset
        Dims ``point`` and ``mesh``; variables ``pp_disp``, ``pp_accel``, ``min_disp``,
        ``max_disp``, ``impact``, ``impacts_per_period``, ``stable``, ``max_multiplier``,
        ``closure``, ``iterations``, ``segment``; special points (located grazings, stability
        changes, folds); attributes ``status``, ``message``, ``solver``, ``wall_time_s``,
        ``seconds`` (start, trace, post-processing, events), ``gaps_rpm``, ``folds_rpm``,
        ``periods_propagated`` and the provenance.

    Examples
    --------
    >>> from hbtool.analysis.sweep.exact import exact_sweep
    >>> from hbtool.config import load_vehicle
    >>> ds = exact_sweep(load_vehicle().case("B", "wot"), 3000.0, 3200.0)
    >>> ds.attrs["status"], int(ds["impact"].max()), bool(ds["stable"].all())
    ('complete', 0, True)
    """
    t0 = time.perf_counter()
    _check_inputs(friction_rate, rpm_start, rpm_stop, spot_checks, spot_check_periods)
    if period_doubling and not locate_events:
        raise ModelError("period_doubling needs locate_events: the branches start at the located doublings")
    opt = SweepOptions(friction_rate=float(friction_rate))
    if case.torque_map is not None:
        check_torque_map_range(case, float(rpm_start), float(rpm_stop))
    first = case.at_rpm(float(rpm_start))
    model = driveline_model(first)
    system = sweep_system(model, opt)
    laws = driveline_laws(system, switch_offsets=switch_offsets)
    factor = model.firing_omega / float(rpm_start)  # firing omega per r/min

    base = PiecewiseLinearFlow(system, factor * float(rpm_start), steps=steps, laws=laws)

    def flow_at(rpm: float) -> PiecewiseLinearFlow:
        return base.at(factor * rpm)

    deadline = t0 + max_wall_time
    segments: list[ExactBranch] = []
    gaps: list[list[float]] = []
    status, message, periods, seed = "interrupted", "interrupted (Ctrl-C)", 0, "not started"
    t_start = t0
    try:
        y0, seed = start_state(system, flow_at(float(rpm_start)), first, opt, deadline)
        t_start = time.perf_counter()
        if y0 is None:
            status, message = "failed", f"no start at {rpm_start} r/min: {seed}"
        else:
            segments, gaps = trace_segments(
                flow_at, y0, float(rpm_start), float(rpm_stop), deadline, progress, max_step
            )
            status, message = segments[-1].status, segments[-1].message
            periods = sum(b.periods for b in segments)
    except KeyboardInterrupt:  # the points traced are kept (the segments so far)
        pass
    if status in ("stalled", "failed") and time.perf_counter() > deadline:
        status, message = "timeout", f"time budget of {max_wall_time:.0f} s exceeded ({message})"
    attrs = {**_law_attrs(switch_offsets, steps, opt.friction_rate), "seed": seed}
    attrs["folds_rpm"] = [float(f) for b in segments for f in b.folds]
    attrs["gaps_rpm"] = gaps
    branch_points = [p for b in segments for p in b.points]
    segment = np.concatenate(
        [np.full(len(b.points), k, np.int32) for k, b in enumerate(segments)] or [np.zeros(0, np.int32)]
    )
    t_trace = time.perf_counter()
    search = locate_events and status not in ("interrupted", "timeout")
    mets, events, t_post, stop = _post_process(flow_at, system, segments, search, deadline)
    if stop:
        status, message = "interrupted", stop
        branch_points, segment = branch_points[: len(mets)], segment[: len(mets)]
    # the dataset's points: the branch with the orbits at both ends of every located bracket,
    # so that what reads points (the attractor map, the report's bands) has its edges located
    points, mets, segment, located = with_brackets(system, branch_points, mets, segment, events)
    rpm = np.array([p.parameter for p in points], float)
    variables = _variables(points, mets, segment, system.n_dof)
    attrs["seconds"] = {"start": t_start - t0, "trace": t_trace - t_start, "post_processing": t_post - t_trace,
                        "events": time.perf_counter() - t_post}  # fmt: skip
    checks = (model.system, system, factor, int(spot_checks), int(spot_check_periods), deadline)
    t_checks = time.perf_counter()
    spots: list[dict] = []
    if spot_checks and not stop:
        spots, stop = _spot_checks(points, variables["impact"][1], checks)
        if stop:
            status, message = "interrupted", stop
    attrs["seconds"]["spot_checks"] = time.perf_counter() - t_checks
    pd_vars = {}
    if period_doubling and not stop:
        pd_vars, pd_attrs, stop = _doubled(flow_at, system, branch_points, events, (float(rpm_start), float(rpm_stop)),
                                           deadline, max_step, search, checks)  # fmt: skip
        attrs.update(pd_attrs)
        periods += sum(r["periods"] for r in pd_attrs["period_doubled_branches"])
        if stop:
            status, message = "interrupted", stop
    wall = time.perf_counter() - t0
    attrs.update({"status": status, "message": message, "periods_propagated": int(periods), "wall_time_s": wall,
                  "case": case.label})  # fmt: skip
    attrs["events"] = [{k: e[k] for k in ("kind", "value", "lo", "hi", "message") if k in e} for e in located]
    ds = branch_dataset("rpm", rpm, "r/min", "engine speed", np.arange(rpm.size, dtype=float), variables,
                        special_points=located,
                        coords={"mesh": ("mesh", list(MESHES), {"long_name": "gear pair", "units": "1"})},
                        attrs=attrs)  # fmt: skip
    ds = ds.assign({k: xr.Variable(dims, data, va) for k, (dims, data, va) in pd_vars.items()})
    ds = with_spot_checks(ds, spots, solver="exact")
    return stamp(ds, {"rpm": [float(rpm_start), float(rpm_stop)], "steps": int(steps),
                      "friction_rate": opt.friction_rate, "max_step": float(max_step),
                      "switch_offsets": [float(o) for o in switch_offsets],
                      "period_doubling": bool(period_doubling), "spot_checks": int(spot_checks),
                      "spot_check_periods": int(spot_check_periods)})  # fmt: skip


def exact_case_sweep(
    case,
    rpm_start: float,
    rpm_stop: float,
    options: SweepOptions,
    labels: dict | None = None,
    progress: Callable[[float], None] | None = None,
) -> xr.Dataset:
    """:func:`exact_sweep` with the options of a ``[sweep]`` table of ``solver = "exact"`` (a
    study's sweeps, :func:`hbtool.study.tasks.sweep_task`), ``labels`` added to its attributes.

    Examples
    --------
    >>> from hbtool.analysis.sweep.exact import exact_case_sweep
    >>> from hbtool.analysis.sweep.options import SweepOptions
    >>> from hbtool.config import load_vehicle
    >>> opt = SweepOptions(solver="exact", spot_checks=1)
    >>> ds = exact_case_sweep(load_vehicle().case("B", "wot"), 3000.0, 3200.0, opt, {"clutch": "B"})
    >>> ds.attrs["clutch"], ds.attrs["friction_rate"], ds.attrs["spot_checks_agree"]
    ('B', 1.0, '1 of 1')
    """
    if not isinstance(options, SweepOptions) or options.solver != "exact":
        raise ModelError("exact_case_sweep needs a SweepOptions with solver = 'exact'")
    offsets = KNOT_SETS[options.knots]
    ds = exact_sweep(case, rpm_start, rpm_stop, friction_rate=float(options.friction_rate),
                     locate_events=options.locate_events, max_wall_time=options.max_wall_time, progress=progress,
                     switch_offsets=offsets, period_doubling=options.period_doubling,
                     spot_checks=options.spot_checks, spot_check_periods=options.spot_check_periods)  # fmt: skip
    ds.attrs.update({"harmonics": "none (exact)", "knots": options.knots, **(labels or {})})
    return ds


def exact_summary(ds: xr.Dataset) -> dict:
    """The JSON summary of an exact sweep (``hbtool sweep --solver exact --json``).

    Keys: ``solver``, ``status``, ``message``, ``points``, ``rpm_min``, ``rpm_max``,
    ``wall_time_s``; ``rattle`` (per mesh, the traced branch's impact bands with their edges at
    the located grazings, ``edge_located`` saying which are), ``unstable`` (speed ranges of
    unstable points), ``bifurcations`` (located stability changes and folds), ``gaps`` (bridged
    speed ranges), ``seed`` and ``period_doubled`` (with ``period_doubling``: per doubled branch
    its record, rattle bands and stable ranges, :func:`hbtool.analysis.sweep.summary.doubled_summary`).

    Examples
    --------
    >>> from hbtool.analysis.sweep.exact import exact_summary, exact_sweep
    >>> from hbtool.config import load_vehicle
    >>> s = exact_summary(exact_sweep(load_vehicle().case("B", "wot"), 1150.0, 1250.0))
    >>> s["status"], [round(b["rpm_from"], 1) for b in s["rattle"]["unloaded"]], s["rattle"]["unloaded"][0]["impact"]
    ('complete', [1195.9], 'single-sided')
    """
    rpm = ds["rpm"].values
    n = int(rpm.size)
    kinds = [str(k) for k in ds["special_kind"].values]
    values = [float(v) for v in ds["special_value"].values]
    order = np.argsort(rpm, kind="stable")
    rattle = {}
    for j, mesh in enumerate(MESHES):
        edges = sorted(v for k, v in zip(kinds, values) if k.startswith(f"graze:{mesh}_mesh:"))
        rattle[mesh] = _located_bands(rpm[order], ds["impact"].values[order, j], edges)
    changes = sorted(v for k, v in zip(kinds, values) if not k.startswith("graze:"))
    unstable_codes = (~ds["stable"].values[order].astype(bool)).astype(int)
    unstable = [
        {k: v for k, v in b.items() if k != "impact"} for b in _located_bands(rpm[order], unstable_codes, changes)
    ]
    bif = [{"type": k, "rpm": v} for k, v in zip(kinds, values) if not k.startswith("graze:")]
    return {
        "solver": str(ds.attrs.get("solver", "")),
        "status": str(ds.attrs.get("status", "")),
        "message": str(ds.attrs.get("message", "")),
        "points": n,
        "rpm_min": float(rpm.min()) if n else None,
        "rpm_max": float(rpm.max()) if n else None,
        "wall_time_s": float(ds.attrs.get("wall_time_s", math.nan)),
        "rattle": rattle,
        "unstable": unstable,
        "bifurcations": bif,
        "gaps": [list(g) for g in _attr_list(ds.attrs.get("gaps_rpm", []))],
        "seed": str(ds.attrs.get("seed", "")),
        "period_doubled": doubled_summary(ds),
    }


def _located_bands(rpm: np.ndarray, codes: np.ndarray, edges: list[float]) -> list[dict]:
    """Bands of non-zero ``codes`` over sorted speeds, each end moved to the located event
    between it and its neighbour point where there is one (``rpm_from_located``, ...)."""
    n = rpm.size
    out = []
    for b in bands(rpm, codes):
        band = {"rpm_from": float(b["from"]), "rpm_to": float(b["to"]), "impact": b["impact"]}
        for key, side in (("rpm_from", -1), ("rpm_to", 1)):
            i = int(np.searchsorted(rpm, band[key]))
            nb = float(rpm[min(max(i + side, 0), n - 1)])
            lo, hi = sorted((nb, band[key]))
            inside = [e for e in edges if lo <= e <= hi]
            band[f"{key}_located"] = bool(inside) and nb != band[key]
            if band[f"{key}_located"]:
                band[key] = float(inside[0] if side < 0 else inside[-1])
        out.append(band)
    return out


def _attr_list(v) -> list:
    """A list attribute (NetCDF-safe attributes may hold it as JSON text)."""
    import json

    return json.loads(v) if isinstance(v, str) else list(v)
