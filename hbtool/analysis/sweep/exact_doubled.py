"""The period-doubled branches of an exact sweep (``exact_sweep(period_doubling=True)``).

At every period doubling located on the traced T-branch the period-2 orbit is found next to the
T-orbit on the unstable side (:func:`hbtool.solvers.piecewise.doubled_orbit`) and traced by the
same continuation on the two-period map, outward to the range's end (it stops where it rejoins
the T-branch at the next doubling, or stalls) and inward to the doubling. A doubling whose
unstable side an earlier doubled branch already covers (the far end of the same branch) is not
traced again. A doubling of a doubled branch (period 4) is not followed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from hbtool.solvers.piecewise import PiecewiseLinearFlow, ShootingPoint, continue_exact, doubled_orbit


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
        ``start_rpm``, ``rejoin_rpm``, ``points``, ``seconds``) and its points in speed order
        along the branch (inward part reversed, then outward); a doubling not traced has a record
        whose status says why and no points.
    """
    lo, hi = min(rpm_range), max(rpm_range)
    records, branches = [], []
    for e in (e for e in events if e["kind"] == "period-doubling"):
        t0 = time.perf_counter()
        pair = points[e["index"]], points[e["index"] + 1]
        unstable = [p for p in pair if p.multipliers[0].real < -1.0 and abs(p.multipliers[0].imag) < 1e-9]
        rec = {"from_rpm": float(e["value"]), "from_branch": 0, "period_multiple": 2, "start_rpm": None,
               "rejoin_rpm": None, "points": 0}  # fmt: skip
        covered = [k + 1 for k, b in enumerate(branches) if b and _spans(b, [p.parameter for p in unstable])]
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
        away = 1.0 if u.parameter > e["value"] else -1.0
        end = hi if away > 0 else lo
        parts, messages, status = [], [how], "complete"
        for stop in (end, float(e["value"])):
            if stop == u.parameter:
                continue
            br = continue_exact(flow_at, start.state, u.parameter, stop, step=min(5.0, max_step), max_step=max_step,
                                min_step=1e-2, max_wall_time=max(deadline - time.perf_counter(), 0.0),
                                period_multiple=2)  # fmt: skip
            parts.append(br.points)
            messages.append(f"{'outward' if stop == end else 'inward'}: {br.status} ({br.message})")
            if stop == end and br.status != "complete":
                status = br.status
        outward, inward = parts[0] if parts else [start], parts[1][1:] if len(parts) > 1 else []
        scale = flow_at(u.parameter).state_scale
        outward, rejoin = _until_rejoined(outward, scale)
        inward, _ = _until_rejoined(inward, scale)
        pts = inward[::-1] + outward
        records.append({**rec, "status": status, "message": "; ".join(messages), "start_rpm": float(u.parameter),
                        "rejoin_rpm": rejoin, "points": len(pts), "seconds": time.perf_counter() - t0})  # fmt: skip
        branches.append(pts)
    return records, branches


def _spans(branch: list[ShootingPoint], speeds: list[float]) -> bool:
    r = [p.parameter for p in branch]
    return any(min(r) <= s <= max(r) for s in speeds)


#: One-period closure (scaled) below which a point of a doubled branch is a T-orbit again.
REJOIN_TOL = 1e-6


def _until_rejoined(part: list[ShootingPoint], scale: np.ndarray) -> tuple[list[ShootingPoint], float | None]:
    """The part up to its first point that one period closes (``REJOIN_TOL``): there the doubled
    branch has merged back into the T-branch (a doubling), and a continuation past it would
    trace the T-orbit as a two-period one. Returns (the points kept, that speed or None)."""
    for i, p in enumerate(part):
        steps = (p.orbit.samples.shape[0] - 1) // 2
        if np.max(np.abs(p.orbit.samples[steps] - p.orbit.samples[0]) / scale) < REJOIN_TOL:
            return part[: i + 1], float(p.parameter)
    return part, None
