"""A sweep's range traced as stretches: each from its own start point, concurrently, then joined.

The range is cut at :func:`stretch_edges`; each stretch is traced on its own
(:func:`trace_range`: a cold start at its first speed, tracing back to it when the start
landed further on, then to its end), serially or on a process pool: the same stretches give
the same points either way. :func:`join_stretches` then appends them in order. At every cut
the earlier stretch ends and the later one starts at the same speed; when the two points
are the same orbit (:func:`orbit_distance` at most :data:`JOIN_TOLERANCE`) the later one's
first point is dropped, so that no speed is held twice. When they differ, the later stretch's
cold start found another response than the one the earlier stretch arrived on (coexisting
responses, past a fold): a serial sweep would go on along the earlier one's branch, so the
later stretch is traced again from there (and the next cut is checked against that). A
stretch whose cold start found nothing is traced from the earlier one's end the same way.
"""

from __future__ import annotations

import contextlib
import math
import queue
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hbtool.analysis.sweep.laws import SweepLaws
from hbtool.analysis.sweep.options import LONG_WARMUP_PERIODS, SweepOptions
from hbtool.analysis.sweep.trace import Trace
from hbtool.analysis.sweep.tracer import Tracer, escalation, long_warmup_start
from hbtool.eom.driveline import driveline_model
from hbtool.runtime import limit_worker_threads
from hbtool.solvers.hb.solve import solve_periodic
from hbtool.status import Status

#: Two points at the speed of a cut are the same orbit when their Fourier coefficients differ
#: by at most this, relative, in every coordinate (:func:`orbit_distance`). Converged
#: solutions of one orbit agree to ~1e-6; one on the smoothed impact law and one on the exact
#: law to ~1e-3 (the impact law moves P-P deflections by ~0.1 %); coexisting responses past
#: a fold differ by tens of per cent.
JOIN_TOLERANCE = 1e-2


def stretch_edges(rpm_start: float, rpm_end: float, stretches: int) -> np.ndarray:
    """The speeds [r/min] at which the range is cut, both ends included (equal stretches).

    Examples
    --------
    >>> from hbtool.analysis.sweep.stretches import stretch_edges
    >>> stretch_edges(1000.0, 4000.0, 3).tolist(), stretch_edges(4000.0, 1000.0, 2).tolist()
    ([1000.0, 2000.0, 3000.0, 4000.0], [4000.0, 2500.0, 1000.0])
    """
    return np.linspace(float(rpm_start), float(rpm_end), int(stretches) + 1)


def orbit_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Largest relative distance over the coordinates of two orbits' Fourier coefficients
    (shape (n, 2H+1), the smaller H zero-padded).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.analysis.sweep.stretches import orbit_distance
    >>> a = np.array([[1.0, 2.0, 0.0], [1e-6, 0.0, 1e-6]])
    >>> b = a.copy(); b[1, 0] *= 1.5
    >>> orbit_distance(a, a[:, :1]) > 0.5, round(orbit_distance(a, b), 3)
    (True, 0.277)
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    p = max(a.shape[-1], b.shape[-1])
    a = np.pad(a, ((0, 0), (0, p - a.shape[-1])))
    b = np.pad(b, ((0, 0), (0, p - b.shape[-1])))
    scale = np.maximum(np.linalg.norm(a, axis=-1), np.linalg.norm(b, axis=-1))
    diff = np.linalg.norm(a - b, axis=-1)
    rel = np.where(scale > 0, diff / np.where(scale > 0, scale, 1.0), 0.0)
    return float(rel.max())


@dataclass(frozen=True)
class Start:
    """A converged point to trace a stretch from instead of a cold start."""

    rpm: float
    coefficients: np.ndarray
    harmonics: int


@dataclass(frozen=True)
class StretchTrace:
    """One stretch as traced.

    Attributes
    ----------
    span : (float, float)
        Its first and last speed [r/min], in the sweep's direction.
    trace : Trace
    status : Status
    message : str
    seconds : float
        Wall time of its tracing [s].
    started : str
        How its first point was found.
    """

    span: tuple[float, float]
    trace: Trace
    status: Status
    message: str
    seconds: float
    started: str = ""


def trace_range(
    case,
    span: tuple[float, float],
    opt: SweepOptions,
    deadline: float,
    progress: Callable[[float], None] | None = None,
    initial: np.ndarray | Start | None = None,
) -> StretchTrace:
    """Trace ``span`` (first, last speed [r/min]) from a start point: ``initial`` (a
    :class:`Start`, or coefficients near the first speed) or a cold start.

    ``deadline`` is a ``time.time()`` value (one clock for every process). Never raises on
    numerical failure; Ctrl-C ends it with status ``"interrupted"`` and its points.
    """
    t0 = time.perf_counter()
    rpm_start, rpm_end = float(span[0]), float(span[1])
    model = driveline_model(case.at_rpm(rpm_start))
    factor = model.firing_omega / rpm_start
    laws = SweepLaws(model, opt, factor)
    local_deadline = time.perf_counter() + (deadline - time.time())
    trace = Trace()
    try:
        if isinstance(initial, Start):
            sol, r0, tried = initial, initial.rpm, [f"{initial.rpm:.1f} r/min: the previous stretch's last point"]
        else:
            sol, r0, tried = _start(laws, opt, case, (rpm_start, rpm_end), initial, local_deadline)
            if not sol.success:
                msg = "no periodic solution found to start from (" + "; ".join(tried) + ")"
                return StretchTrace((rpm_start, rpm_end), trace, Status.FAILED, msg, time.perf_counter() - t0)
        status, message = _trace_both_ways(trace, laws, opt, (sol, r0), (rpm_start, rpm_end), progress, local_deadline)
    except KeyboardInterrupt:
        status, message = Status.INTERRUPTED, "interrupted"
    return StretchTrace((rpm_start, rpm_end), trace, status, message, time.perf_counter() - t0, "; ".join(tried))


def _start(laws: SweepLaws, opt: SweepOptions, case, span: tuple[float, float], initial, deadline: float):
    """The first converged point: warm from ``initial`` at the start speed, else cold starts at
    the start speed, the condition's reference speed and points across the range (guarded by
    the time domain), else -- as for a bridge -- a long time-domain run at the start speed, then
    HB at H and 2H (the sweep then runs at the H that converged). Returns (solution, speed,
    what was tried)."""
    rpm_start, rpm_end = span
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
    if status != Status.INTERRUPTED and r0 != rpm_end:  # a start at the range end: the back-trace covered it
        fwd = Tracer(laws, opt, rpm_end, deadline, progress)
        fwd.start(r0, sol.coefficients, sol.harmonics)
        st, msg = fwd.run()
        trace.extend(fwd.trace, skip_first=r0 != rpm_start)
        if st != Status.COMPLETE:
            status, message = st, msg
    return status, message


# ---------------------------------------------------------------------- joining


@dataclass
class Joined:
    """The stretches appended into one trace, and what happened at the cuts.

    Attributes
    ----------
    trace : Trace
    status : Status
        Complete when every stretch is; else the first failure's (interrupted first).
    message : str
    joins : list of dict
        Per cut: ``rpm``, ``distance`` (:func:`orbit_distance` of the two points there, NaN
        when one is missing) and ``action`` (``"same orbit"``, ``"traced again"`` -- the later
        stretch started on another response or found none --, or ``"not joined"`` -- the
        earlier stretch stopped before the cut).
    stretches : list of dict
        Per stretch: ``rpm_from``, ``rpm_to``, ``status``, ``seconds``, ``points``.
    """

    trace: Trace = field(default_factory=Trace)
    status: Status = Status.COMPLETE
    message: str = "reached the end of the range"
    joins: list[dict[str, Any]] = field(default_factory=list)
    stretches: list[dict[str, Any]] = field(default_factory=list)


def _first_point(tr: Trace) -> tuple[float, np.ndarray] | None:
    held = [s for s in tr.segments if len(s)]
    return (float(held[0].rpm[0]), held[0].coefficients[0]) if held else None


def _last_point(tr: Trace) -> tuple[float, np.ndarray, int] | None:
    held = [s for s in tr.segments if len(s)]
    if not held:
        return None
    c = held[-1].coefficients[-1]
    return float(held[-1].rpm[-1]), c, (c.shape[-1] - 1) // 2


def _at(rpm: float, target: float) -> bool:
    return abs(rpm - target) <= 1e-9 * abs(target)


def join_stretches(
    parts: Sequence[StretchTrace], retrace: Callable[[tuple[float, float], Start], StretchTrace]
) -> Joined:
    """Append traced stretches in order; ``retrace(span, start)`` traces a stretch again from
    the previous one's last point where the two disagree at their cut (see the module)."""
    out = Joined()
    interrupted = any(p.status == Status.INTERRUPTED for p in parts)
    prev: StretchTrace | None = None
    for part in parts:
        if prev is not None:
            cut = float(part.span[0])
            end, first = _last_point(prev.trace), _first_point(part.trace)
            rec: dict[str, Any] = {"rpm": cut, "distance": math.nan, "action": "not joined"}
            ended = prev.status == Status.COMPLETE and end is not None and _at(end[0], cut)
            ended = ended and not interrupted  # after Ctrl-C: no new tracing
            if ended:
                same = first is not None and _at(first[0], cut)
                if same:
                    rec["distance"] = orbit_distance(end[1], first[1])
                    same = rec["distance"] <= JOIN_TOLERANCE
                if same:
                    rec["action"] = "same orbit"
                else:
                    rec["action"] = "traced again"
                    part = retrace(part.span, Start(end[0], end[1], end[2]))
            out.joins.append(rec)
        skip = bool(out.joins) and out.joins[-1]["action"] in ("same orbit", "traced again")
        out.trace.extend(part.trace, skip_first=skip and out.trace.n_points > 0)
        out.stretches.append(
            {
                "rpm_from": float(part.span[0]),
                "rpm_to": float(part.span[1]),
                "status": str(part.status),
                "seconds": float(part.seconds),
                "points": int(part.trace.n_points),
            }
        )
        first_interrupt = part.status == Status.INTERRUPTED and out.status != Status.INTERRUPTED
        if part.status != Status.COMPLETE and (out.status == Status.COMPLETE or first_interrupt):
            out.status = part.status
            out.message = f"{part.message} (stretch {part.span[0]:.0f}-{part.span[1]:.0f} r/min)"
        prev = part
    if len(parts) == 1:
        out.message = parts[0].message if parts[0].status != Status.COMPLETE else out.message
    return out


# ---------------------------------------------------------------------- running


class _Covered:
    """``progress(rpm)`` of the whole range from the speeds each stretch reached: the range
    start plus the speed span covered so far by all stretches together."""

    def __init__(self, spans: Sequence[tuple[float, float]], progress: Callable[[float], None] | None) -> None:
        self.spans, self.progress = spans, progress
        self.reached = [0.0] * len(spans)

    def __call__(self, k: int, rpm: float) -> None:
        lo, hi = self.spans[k]
        self.reached[k] = max(self.reached[k], min(abs(rpm - lo), abs(hi - lo)))
        if self.progress is not None:
            first, last = self.spans[0][0], self.spans[-1][1]
            self.progress(first + math.copysign(sum(self.reached), last - first))


def _report(q, k: int) -> Callable[[float], None]:
    def put(rpm: float) -> None:
        # a progress report that fails (the queue's manager process gone) must not cost the
        # stretch its points
        try:
            q.put((k, float(rpm)))
        except Exception:  # noqa: BLE001
            pass

    return put


#: A pool worker is tracing a stretch (Ctrl-C interrupts it then; an idle worker ignores it).
_BUSY = False


def _interrupt_when_busy(signum, frame) -> None:
    if _BUSY:
        raise KeyboardInterrupt


def _worker_init() -> None:
    """A pool worker: one BLAS thread, and Ctrl-C (SIGINT to the process group) ends the
    stretch it traces as interrupted but leaves an idle worker alone (an idle worker that
    raised it printed a traceback while the pool shut down)."""
    import signal

    limit_worker_threads()
    signal.signal(signal.SIGINT, _interrupt_when_busy)


def _trace_task(case, span, opt, deadline, initial, k, q) -> StretchTrace:
    global _BUSY
    limit_worker_threads()
    _BUSY = True
    try:
        return trace_range(case, span, opt, deadline, None if q is None else _report(q, k), initial)
    finally:
        _BUSY = False


def trace_stretches(
    case,
    rpm_start: float,
    rpm_end: float,
    opt: SweepOptions,
    deadline: float,
    workers: int = 1,
    progress: Callable[[float], None] | None = None,
    initial: np.ndarray | None = None,
) -> Joined:
    """Trace ``opt.stretches`` stretches of the range (on ``workers`` processes) and join them.

    ``deadline`` is a ``time.time()`` value. The points do not depend on ``workers``.
    """
    edges = stretch_edges(rpm_start, rpm_end, opt.stretches)
    spans = [(float(a), float(b)) for a, b in zip(edges[:-1], edges[1:])]
    covered = _Covered(spans, progress)
    inits = [initial] + [None] * (len(spans) - 1)

    def retrace(span: tuple[float, float], start: Start) -> StretchTrace:
        k = spans.index(span)
        covered.reached[k] = 0.0
        return trace_range(case, span, opt, deadline, lambda r: covered(k, r), start)

    if workers <= 1 or len(spans) == 1:
        parts = []
        for k, s in enumerate(spans):
            parts.append(trace_range(case, s, opt, deadline, lambda r, k=k: covered(k, r), inits[k]))
            if parts[-1].status == Status.INTERRUPTED:
                break
        return join_stretches(parts, retrace)
    parts = _run_pool(case, spans, opt, deadline, inits, min(int(workers), len(spans)), covered)
    return join_stretches(parts, retrace)


def _run_pool(case, spans, opt, deadline, inits, workers: int, covered: _Covered) -> list[StretchTrace]:
    """The stretches on a process pool; progress relayed through a queue. On Ctrl-C the
    workers (same process group) end their stretches as interrupted, and what they traced is
    collected."""
    import multiprocessing

    with contextlib.ExitStack() as stack:
        q = None
        if covered.progress is not None:
            q = stack.enter_context(multiprocessing.Manager()).Queue()
        pool = stack.enter_context(ProcessPoolExecutor(max_workers=workers, initializer=_worker_init))
        futs: dict[Future, int] = {
            pool.submit(_trace_task, case, s, opt, deadline, inits[k], k, q): k for k, s in enumerate(spans)
        }
        done: dict[int, StretchTrace] = {}
        pending = set(futs)
        try:
            while pending:
                finished, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                _drain(q, covered)
                for f in finished:
                    done[futs[f]] = f.result()
        except KeyboardInterrupt:
            for f in (f for f in futs if futs[f] not in done):
                try:
                    done[futs[f]] = f.result(timeout=60)
                except Exception:  # noqa: BLE001 - a stretch that did not come back is reported as such
                    pass
        _drain(q, covered)
    return [
        done.get(k, StretchTrace(s, Trace(), Status.INTERRUPTED, "interrupted before it returned", 0.0))
        for k, s in enumerate(spans)
    ]


def _drain(q, covered: _Covered) -> None:
    if q is None:
        return
    while True:
        try:
            k, rpm = q.get_nowait()
        except (queue.Empty, EOFError, OSError):
            return
        covered(k, rpm)
