"""The sweep driver: :func:`sweep_case` (the stretches traced and joined, post-processing)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from hbtool.analysis.sweep.dataset import SweepResult, SweepRun, finish
from hbtool.analysis.sweep.doubled import trace_doubled
from hbtool.analysis.sweep.options import SweepOptions
from hbtool.analysis.sweep.stretches import trace_stretches
from hbtool.eom.driveline import driveline_model
from hbtool.exceptions import ModelError
from hbtool.status import Status


def sweep_case(
    case,
    rpm_start: float,
    rpm_end: float,
    options: SweepOptions | None = None,
    progress: Callable[[float], None] | None = None,
    initial: np.ndarray | None = None,
    labels: dict[str, Any] | None = None,
    workers: int = 1,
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
    workers : int
        Processes tracing the ``options.stretches`` stretches concurrently (the points do not
        depend on it).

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
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ModelError(f"workers must be an integer >= 1, got {workers!r}")
    if case.torque_map is not None:
        check_torque_map_range(case, float(rpm_start), float(rpm_end))
    model = driveline_model(case.at_rpm(float(rpm_start)))
    factor = model.firing_omega / float(rpm_start)  # firing omega per r/min
    deadline = time.time() + opt.max_wall_time
    joined = trace_stretches(case, float(rpm_start), float(rpm_end), opt, deadline, int(workers), progress, initial)
    doubled, status, message = None, joined.status, joined.message
    skipped: list[float] = []
    if opt.period_doubling and status != Status.INTERRUPTED:
        doubled = []
        try:
            local = time.perf_counter() + (deadline - time.time())
            span = (float(rpm_start), float(rpm_end))
            doubled = trace_doubled(model, opt, factor, joined.trace, span, local, skipped)
        except KeyboardInterrupt:
            status, message = Status.INTERRUPTED, "interrupted while tracing the period-doubled branches"
        if any(d.result.status == Status.INTERRUPTED for d in doubled):
            status, message = Status.INTERRUPTED, "interrupted while tracing the period-doubled branches"
    return finish(
        SweepRun(
            case,
            opt,
            model,
            factor,
            joined.trace,
            status,
            message,
            t0,
            labels,
            int(workers),
            joined.stretches,
            joined.joins,
            doubled,
            skipped,
        )
    )


def _checked_options(options: SweepOptions | None) -> SweepOptions:
    if options is None:
        return SweepOptions()
    if not isinstance(options, SweepOptions):
        raise ModelError(
            f"options must be a SweepOptions, got {type(options).__name__} "
            "(a [sweep] table: SweepOptions.from_table(table))"
        )
    options.require_hb("sweep_case")
    return options


def check_torque_map_range(case, rpm_start: float, rpm_end: float) -> None:
    """A sweep with an engine torque map stays inside its table (beyond it the map holds its end
    values, which no engine does), and has a drag balance at the ends of the range and at every
    table speed between them (a sampled check: a speed in between without one ends the
    continuation there with its status), before any work."""
    table = case.torque_map.rpm
    lo, hi = sorted((rpm_start, rpm_end))
    if lo < table[0] or hi > table[-1]:
        raise ModelError(
            f"the sweep {lo:g}-{hi:g} r/min leaves the engine torque map ({table[0]:g}-{table[-1]:g} r/min): "
            "extend the map's rpm or narrow the range"
        )
    for rpm in [lo, *(r for r in table if lo < r < hi), hi]:
        driveline_model(case.at_rpm(rpm))  # the drag balance and the clutch's static equilibrium
