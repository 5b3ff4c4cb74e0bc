"""The period-doubled branches of an exact sweep (``exact_sweep(period_doubling=True)``).

At every period doubling located on the traced T-branch the period-2 orbit is found next to the
T-orbit on the unstable side (:func:`hbtool.solvers.piecewise.doubled_orbit`) and traced by the
same continuation on the two-period map: outward to the range's end, stopped where one period
closes the orbit again (it has rejoined the T-branch, at the next doubling; the last stretch is
then traced from the last period-2 orbit to that doubling's vertex), and inward to the
doubling, stopped where the speed turns back (the vertex of the doubling's parabola: beyond it
lie the same orbits one period on). A T-orbit the corrector lands on farther than
``REJOIN_NEAR`` from every located doubling is taken for a jump onto the T-branch (the step is
halved). A doubling at which an earlier branch rejoined is that branch's far end and is not
traced again. A doubling of a doubled branch (period 4) is not followed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from hbtool.solvers.piecewise import PiecewiseLinearFlow, ShootingPoint, continue_exact, doubled_orbit
from hbtool.solvers.piecewise.shooting import REAL, SEPARATION


def trace_exact_doubled(
    flow_at: Callable[[float], PiecewiseLinearFlow],
    points: list[ShootingPoint],
    events: list[dict],
    rpm_range: tuple[float, float],
    deadline: float = math.inf,
    max_step: float = 50.0,
) -> tuple[list[dict], list[list[ShootingPoint]]]:
    """The doubled branches from the located period doublings ``events`` of the T-branch ``points``.

    Returns
    -------
    (records, branches)
        Per doubling, a record (``from_rpm``, ``period_multiple``, ``status``, ``message``,
        ``start_rpm``, ``rejoin_rpm``, ``points``, ``periods`` (one-period propagations of its
        shooting and continuations), ``seconds``) and its points in speed order
        along the branch (inward part reversed, then outward); a doubling not traced has a record
        whose status says why and no points.
    """
    lo, hi = min(rpm_range), max(rpm_range)
    records, branches = [], []
    doublings = [float(e["value"]) for e in events if e["kind"] == "period-doubling"]
    for e in (e for e in events if e["kind"] == "period-doubling"):
        t0 = time.perf_counter()
        pair = points[e["index"]], points[e["index"] + 1]
        unstable = [p for p in pair if _past_doubling(p)]
        rec = {"from_rpm": float(e["value"]), "from_branch": 0, "period_multiple": 2, "start_rpm": None,
               "rejoin_rpm": None, "points": 0, "periods": 0}  # fmt: skip
        # the far end of a branch already traced: it rejoined the T-branch at this doubling
        covered = [k + 1 for k, r in enumerate(records) if r["rejoin_rpm"] == e["value"]]
        if not unstable or covered or time.perf_counter() > deadline:
            why = ("no orbit past the doubling with a multiplier below -1" if not unstable
                   else f"covered by doubled branch {covered[0]}" if covered else "time budget exceeded")  # fmt: skip
            records.append({**rec, "status": "not traced", "message": why, "seconds": 0.0})
            branches.append([])
            continue
        u = unstable[0]
        start, how = doubled_orbit(flow_at(u.parameter), u, deadline=deadline)
        if start is None:
            records.append({**rec, "status": "failed", "message": how, "seconds": time.perf_counter() - t0})
            branches.append([])
            continue
        pts, traced = _trace_branch(flow_at, start, float(e["value"]), doublings, (lo, hi), deadline, max_step)
        records.append({**rec, **traced, "message": "; ".join([how, traced["message"]]),
                        "start_rpm": float(u.parameter), "points": len(pts),
                        "periods": traced["periods"] + 2 * (start.iterations + 1),
                        "seconds": time.perf_counter() - t0})  # fmt: skip
        branches.append(pts)
    return records, branches


def _trace_branch(flow_at, start: ShootingPoint, born: float, doublings: list[float], rpm_range, deadline: float,
                  max_step: float) -> tuple[list[ShootingPoint], dict]:  # fmt: skip
    """The period-2 branch through ``start`` (module docstring): its points in speed order and
    (``status``, ``message``, ``rejoin_rpm``, ``periods``)."""
    away = 1.0 if start.parameter > born else -1.0
    scale = flow_at(start.parameter).state_scale

    def rejoined(pts: list[ShootingPoint]) -> bool:
        return _one_period_closure(pts[-1], scale) <= SEPARATION

    def on_branch(p: ShootingPoint) -> bool:
        # a T-orbit (a root of P^2 too) is the end of the branch only next to a doubling;
        # elsewhere the corrector jumped onto the T-branch
        return min(abs(p.parameter - v) for v in doublings) <= REJOIN_NEAR or not rejoined([p])

    def turned(sign: float):  # moving against ``sign``: past a doubling's vertex, on its other half
        return lambda pts: rejoined(pts) or (len(pts) > 1 and (pts[-1].parameter - pts[-2].parameter) * sign < 0)

    # (name, start, stop, stop condition): outward to the range's end, inward to the doubling
    todo = [
        ("outward", start, max(rpm_range) if away > 0 else min(rpm_range), rejoined),
        ("inward", start, born, turned(-away)),
    ]
    parts, messages, status, periods, rejoin = {}, [], "complete", 0, None
    while todo:
        side, first, stop, until = todo.pop(0)
        if stop == first.parameter:
            parts[side] = [first]
            continue
        br = continue_exact(flow_at, first.state, first.parameter, stop, step=min(5.0, max_step), max_step=max_step,
                            min_step=1e-2, max_wall_time=max(deadline - time.perf_counter(), 0.0),
                            period_multiple=2, stop_when=until, accept=on_branch)  # fmt: skip
        pts, periods = br.points, periods + br.periods
        messages.append(f"{side}: {br.status} ({br.message})")
        if br.status == "stopped" and len(pts) > 1:
            if side == "outward" and rejoined(pts) and len(pts) > 2:
                # merged back at the next doubling: trace the last stretch to that doubling's
                # vertex as the inward part, from the last period-2 orbit
                rejoin = min(doublings, key=lambda v, p=pts[-1].parameter: abs(v - p))
                todo.append(("far end", pts[-2], rejoin, turned(away)))
            pts = pts[:-1]  # a T-orbit, or past a vertex: the first half's orbits one period on
        parts[side] = pts
        if side == "outward" and br.status not in ("complete", "stopped"):
            status = br.status
    pts = parts["inward"][1:][::-1] + parts["outward"] + parts.get("far end", [None])[1:]
    return pts, {"status": status, "message": "; ".join(messages), "rejoin_rpm": rejoin, "periods": periods}


def _past_doubling(p: ShootingPoint) -> bool:
    mu = p.multipliers[0]
    return mu.real < -1.0 and abs(mu.imag) <= REAL * abs(mu)


#: Largest distance [r/min] of a T-orbit traced on a doubled branch from a located doubling for
#: it to be the branch's merge into the T-branch (the first point past the merge lies within a
#: step of it; farther, the corrector jumped and the step is halved).
REJOIN_NEAR = 25.0


def _one_period_closure(point: ShootingPoint, scale: np.ndarray) -> float:
    """max |P(y) - y| / scale of a two-period orbit, from its recorded samples (at the end of
    its first period): at most ``SEPARATION`` it has merged back into the T-branch, and a
    continuation past it would trace the T-orbit as a two-period one."""
    steps = (point.orbit.samples.shape[0] - 1) // 2
    return float(np.max(np.abs(point.orbit.samples[steps] - point.orbit.samples[0]) / scale))
