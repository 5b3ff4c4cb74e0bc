"""The period-doubled branches of a sweep: traced from every period doubling located on the
T-periodic branch (:func:`hbtool.solvers.hb.switching.continue_period_doubled`), post-processed
like the sweep's own points, and stored beside them (``SweepOptions.period_doubling``).

Where the T-periodic response is unstable by period doubling the vehicle does not follow it:
the time domain settles on the orbit of twice the period that bifurcates there (B-coast near
2930-3650 r/min). This module gives the sweep that orbit by harmonic balance alone, with its
stability (Floquet multipliers over the doubled period) and its located grazings, so that the
rattle the vehicle shows there can be read off it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hbtool.analysis.sweep.laws import SweepLaws
from hbtool.analysis.sweep.options import SweepOptions
from hbtool.analysis.sweep.trace import Trace
from hbtool.solvers.hb.events import contact_events
from hbtool.solvers.hb.switching import DoubledBranch, continue_period_doubled, doubled_parameter
from hbtool.status import Status

#: A period doubling within this speed [r/min] of where an earlier doubled branch rejoined
#: the T-branch is that branch's other end: it is not traced twice.
SAME_DOUBLING_RPM = 2.0


@dataclass(frozen=True, eq=False)
class DoubledTrace:
    """One period-doubled branch of a sweep.

    Attributes
    ----------
    from_rpm : float
        The period doubling on the T-branch it was switched at [r/min].
    harmonics : int
        H of the T-branch there (the doubled branch has 2H harmonics of omega / 2).
    width : float
        Softplus width of the contact laws [m] (0: exact).
    result : DoubledBranch
    seconds : float
    """

    from_rpm: float
    harmonics: int
    width: float
    result: DoubledBranch
    seconds: float

    def points(self) -> list[tuple[Any, int]]:
        """(branch, index) of its points in order along it: from the bifurcation (the inward
        continuation reversed, without the start) through the start to the outward end."""
        r = self.result
        out = []
        if r.inward is not None:
            out += [(r.inward, j) for j in range(r.inward.lam.size - 1, 0, -1)]
        if r.branch is not None:
            out += [(r.branch, j) for j in range(r.branch.lam.size)]
        return out

    def record(self) -> dict[str, Any]:
        """What the dataset attribute ``period_doubled_branches`` says about it."""
        br = self.result.branch
        return {
            "from_rpm": self.from_rpm,
            "period_multiple": int(br.subharmonic) if br is not None else 2,
            "harmonics": 2 * self.harmonics,
            "status": str(self.result.status),
            "message": self.result.message,
            "start_rpm": float(self.result.start.lam),
            "rejoin_rpm": self.result.rejoin_lam,
            "points": len(self.points()),
            "seconds": self.seconds,
        }


def trace_doubled(
    model, opt: SweepOptions, factor: float, trace: Trace, rpm_range: tuple[float, float], deadline: float
):
    """Every period-doubled branch of a traced sweep, in the order of the doublings along it.

    ``deadline`` is a ``time.perf_counter()`` value; a branch that runs out of it ends with
    status ``timeout`` and its points, and no further branch is started."""
    pts = trace.concatenated()
    if not pts:
        return []
    laws = SweepLaws(model, opt, factor)
    lo, hi = min(rpm_range), max(rpm_range)
    out: list[DoubledTrace] = []
    for p in trace.specials:
        if p.kind != "period-doubling" or p.x is None:
            continue
        if any(d.result.rejoin_lam is not None and abs(d.result.rejoin_lam - p.lam) < SAME_DOUBLING_RPM for d in out):
            continue
        left = deadline - time.perf_counter()
        if left <= 0:
            break
        i = min(max(int(p.index), 0), int(pts["rpm"].size) - 1)
        h, width = int(pts["harmonics"][i]), float(pts["width"][i])
        # at the options' H even where the T-branch was traced at fewer (harmonics_min): the
        # doubled branch runs into rattle, which needs it (the switch's corrector solves from
        # the truncated or zero-padded orbit)
        top = max(h, int(opt.harmonics))
        exact, smooth = laws.at(top)
        law = smooth if (width > 0 and smooth is not None) else exact
        x = p.x
        if top != h:
            low = laws.at(h)[1] if (width > 0 and laws.at(h)[1] is not None) else laws.at(h)[0]
            x = law.problem.reduce(low.problem.expand(p.x, factor * float(p.lam)))
        cont = opt.continuation
        if math.isfinite(left):
            cont = replace(cont, max_wall_time=min(cont.max_wall_time, left))
        p2 = doubled_parameter(law.param).problem
        t0 = time.perf_counter()
        res = continue_period_doubled(
            law.param,
            x,
            float(p.lam),
            (lo, hi),
            cont,
            stability=opt.stability,
            stability_method=opt.stability_method,
            stability_harmonics=opt.stability_harmonics,
            stability_samples=2 * opt.stability_samples_at(top),
            events=contact_events(p2) if opt.locate_events else None,
        )
        out.append(DoubledTrace(float(p.lam), top, float(law.width), res, time.perf_counter() - t0))
        if res.status == Status.INTERRUPTED:  # Ctrl-C inside a continuation: no further branch
            break
    return out


def doubled_variables(points: dict[str, np.ndarray]) -> dict[str, tuple]:
    """The ``pd_*`` variables of the sweep dataset (dim ``pd_point``)."""
    pm = ("pd_point", "mesh")
    return {
        "pd_rpm": (
            ("pd_point",),
            points["rpm"],
            {"units": "r/min", "long_name": "engine speed (period-doubled branches)"},
        ),
        "pd_branch": (
            ("pd_point",),
            points["branch"].astype(np.int32),
            {"units": "1", "long_name": "period-doubled branch (1, 2, ...: period_doubled_branches)"},
        ),
        "pd_period_multiple": (
            ("pd_point",),
            points["period_multiple"].astype(np.int32),
            {"units": "1", "long_name": "response period in excitation periods"},
        ),
        "pd_harmonics": (
            ("pd_point",),
            points["harmonics"].astype(np.int32),
            {"units": "1", "long_name": "harmonics of omega / period_multiple"},
        ),
        "pd_stable": (
            ("pd_point",),
            points["stable"].astype(np.int8),
            {"units": "1", "long_name": "stable (Floquet over the response period)"},
        ),
        "pd_max_multiplier": (
            ("pd_point",),
            points["max_multiplier"],
            {"units": "1", "long_name": "largest Floquet multiplier modulus"},
        ),
        "pd_pp_disp": (
            pm,
            points["pp_disp"],
            {"units": "m", "long_name": "peak-to-peak mesh deflection (period-doubled branches)"},
        ),
        "pd_pp_accel": (
            pm,
            points["pp_accel"],
            {"units": "m s-2", "long_name": "peak-to-peak mesh acceleration (period-doubled branches)"},
        ),
        "pd_impact": (
            pm,
            points["impact"],
            {
                "units": "1",
                "long_name": "impact type (period-doubled branches)",
                "flag_values": np.array([0, 1, 2], dtype=np.int8),
                "flag_meanings": "none single-sided double-sided",
            },
        ),
    }
