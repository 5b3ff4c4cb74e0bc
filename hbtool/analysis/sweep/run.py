"""The sweep driver: :func:`sweep_case` (cold start, tracing both ways, post-processing)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from hbtool.analysis.sweep.dataset import SweepResult, SweepRun, finish
from hbtool.analysis.sweep.laws import SweepLaws
from hbtool.analysis.sweep.options import LONG_WARMUP_PERIODS, SweepOptions
from hbtool.analysis.sweep.trace import Trace
from hbtool.analysis.sweep.tracer import Tracer, escalation, long_warmup_start
from hbtool.eom.driveline import driveline_model
from hbtool.exceptions import ModelError
from hbtool.solvers.hb.solve import solve_periodic
from hbtool.status import Status


def sweep_case(
    case,
    rpm_start: float,
    rpm_end: float,
    options: SweepOptions | None = None,
    progress: Callable[[float], None] | None = None,
    initial: np.ndarray | None = None,
    labels: dict[str, Any] | None = None,
) -> SweepResult:
    """Trace the periodic response of ``case`` over engine speed.

    Parameters
    ----------
    case : DrivelineCase
        Its torque and drags are held over the sweep (or follow its torque map).
    rpm_start, rpm_end : float
        Engine-speed range [r/min], > 0; either order.
    options : SweepOptions, optional
    progress : callable, optional
        ``progress(rpm)`` after every accepted point.
    initial : ndarray, shape (5, P), optional
        Fourier coefficients of a solution near ``rpm_start`` (default: cold start).
    labels : dict, optional
        Extra dataset attributes (e.g. ``{"clutch": "A", "condition": "wot"}``).

    Returns
    -------
    SweepResult
        Never raises on numerical failure; Ctrl-C ends the sweep with status
        ``"interrupted"`` and every point computed so far.

    Examples
    --------
    A short sweep of clutch B at WOT (H = 12 only, to keep the example fast; the default
    H = 128 is what the impact types need):

    >>> from hbtool.analysis.sweep import SweepOptions, rattle_bands, sweep_case, sweep_summary
    >>> from hbtool.config import load_vehicle
    >>> res = sweep_case(load_vehicle().case("B", "wot"), 1800.0, 1850.0,
    ...                  SweepOptions(harmonics=12, stability=False, check_points=0))
    >>> res.status, res.success, res.dataset.sizes["point"] > 2, res.dataset["impact"].dims
    ('complete', True, True, ('point', 'mesh'))
    >>> res.dataset["rpm"].attrs["units"], round(float(res.dataset["rpm"].max()), 6)
    ('r/min', 1850.0)
    """
    t0 = time.perf_counter()
    opt = _checked_options(options)
    for name, v in (("rpm_start", rpm_start), ("rpm_end", rpm_end)):
        if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ModelError(f"{name} must be a positive engine speed [r/min], got {v!r}")
    if rpm_start == rpm_end:
        raise ModelError(f"the engine-speed range is empty ({rpm_start} to {rpm_end} r/min)")
    if case.torque_map is not None:
        raise ModelError(
            "sweeps with an engine torque map vary the excitation amplitude with speed; "
            "not supported by the frequency continuation yet (use the held torque)"
        )
    model = driveline_model(case.at_rpm(float(rpm_start)))
    factor = model.firing_omega / float(rpm_start)  # firing omega per r/min
    laws = SweepLaws(model, opt, factor)
    deadline = t0 + opt.max_wall_time
    trace = Trace()
    try:
        sol, r0, tried = _start(laws, opt, case, float(rpm_start), float(rpm_end), initial, deadline)
        if not sol.success:
            msg = "no periodic solution found to start from (" + "; ".join(tried) + ")"
            return finish(SweepRun(case, opt, model, factor, Trace(), Status.FAILED, msg, t0, labels))
        status, message = _trace_both_ways(
            trace, laws, opt, (sol, r0), (float(rpm_start), float(rpm_end)), progress, deadline
        )
    except KeyboardInterrupt:
        status, message = Status.INTERRUPTED, "interrupted"
    return finish(SweepRun(case, opt, model, factor, trace, status, message, t0, labels))


def _checked_options(options: SweepOptions | None) -> SweepOptions:
    if options is None:
        return SweepOptions()
    if not isinstance(options, SweepOptions):
        raise ModelError(
            f"options must be a SweepOptions, got {type(options).__name__} "
            "(a [sweep] table: SweepOptions.from_table(table))"
        )
    return options


def _start(laws: SweepLaws, opt: SweepOptions, case, rpm_start: float, rpm_end: float, initial, deadline: float):
    """The first converged point: warm from ``initial`` at the start speed, else cold starts at
    the start speed, the condition's reference speed and points across the range (guarded by
    the time domain), else -- as for a bridge -- a long time-domain run at the start speed, then
    HB at H and 2H (the sweep then runs at the H that converged). Returns (solution, speed,
    what was tried)."""
    h, n = int(opt.harmonics), opt.time_samples
    sysw, factor, tol = laws.at(h)[0].system, laws.factor, opt.continuation.newton_tol
    if initial is not None:
        sol = solve_periodic(sysw, factor * rpm_start, harmonics=h, samples=n, initial=initial, tol=tol)
        return sol, rpm_start, [f"{rpm_start:.0f} r/min from the given coefficients: {sol.status}"]
    cands = [rpm_start]
    ref = float(case.operating.rpm)
    if min(rpm_start, rpm_end) < ref < max(rpm_start, rpm_end):
        cands.append(ref)
    cands += [float(x) for x in np.linspace(rpm_start, rpm_end, 6)[1:]]
    tried = []
    for r0 in dict.fromkeys(cands):
        sol = solve_periodic(sysw, factor * r0, harmonics=h, samples=n, validate=True, tol=tol)
        tried.append(f"{r0:.0f} r/min: {sol.status}")
        if sol.success:
            return sol, r0, tried
    if time.perf_counter() < deadline:
        sol = long_warmup_start(laws, opt, factor * rpm_start, h, tol, deadline)
        tried.append(
            f"{rpm_start:.0f} r/min after {LONG_WARMUP_PERIODS} time-domain periods at H = "
            f"{' and '.join(str(x) for x in escalation(opt, h))}: {sol.status}"
        )
    return sol, rpm_start, tried


def _trace_both_ways(trace: Trace, laws, opt, start, span: tuple[float, float], progress, deadline: float):
    """From the start point ``start`` (solution, speed) back to the range start (when it is not
    there), then to the end of the range ``span`` (start, end) [r/min]."""
    sol, r0 = start
    rpm_start, rpm_end = span
    status, message = Status.COMPLETE, "reached the end of the range"
    if r0 != rpm_start:
        back = Tracer(laws, opt, rpm_start, deadline, progress)
        back.start(r0, sol.coefficients, sol.harmonics)
        st, msg = back.run()
        trace.extend(back.trace, reverse=True)
        if st != Status.COMPLETE:
            status, message = st, msg + " (tracing from the start point back to the range start)"
    if status != Status.INTERRUPTED:
        fwd = Tracer(laws, opt, rpm_end, deadline, progress)
        fwd.start(r0, sol.coefficients, sol.harmonics)
        st, msg = fwd.run()
        trace.extend(fwd.trace, skip_first=r0 != rpm_start)
        if st != Status.COMPLETE:
            status, message = st, msg
    return status, message
