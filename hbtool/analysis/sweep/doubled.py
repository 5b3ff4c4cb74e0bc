"""The period-doubled branches of a sweep: traced from every period doubling located on the
T-periodic branch (:func:`hbtool.solvers.hb.switching.continue_cascade`: at a period doubling
of a doubled branch the branch of twice its period, up to :data:`MAX_PERIOD_MULTIPLE`),
post-processed like the sweep's own points, and stored beside them (``SweepOptions.period_doubling``).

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
from hbtool.solvers.hb.switching import DoubledBranch, continue_cascade
from hbtool.status import Status

#: The longest period of a cascade traced (in excitation periods): at H = 128 the period-4
#: branch has 512 harmonics of omega / 4 (a dense Jacobian of 6150 unknowns); a further
#: doubling is located and reported, not switched at.
MAX_PERIOD_MULTIPLE = 4

#: A period doubling within this speed [r/min] of where an earlier doubled branch rejoined
#: the T-branch is that branch's other end: it is not traced twice.
SAME_DOUBLING_RPM = 2.0


@dataclass(frozen=True, eq=False)
class DoubledTrace:
    """One period-doubled branch of a sweep.

    Attributes
    ----------
    from_rpm : float
        The period doubling it was switched at [r/min] (on the T-branch, or on the branch
        ``parent`` in a cascade).
    harmonics : int
        H of the branch it doubled from, in harmonics of that branch's fundamental (the
        doubled branch has 2H harmonics of half that frequency).
    width : float
        Softplus width of the contact laws [m] (0: exact).
    result : DoubledBranch
    seconds : float
    parent : int
        The branch it doubled from: 0 the T-branch, k the sweep's k-th doubled branch.
    """

    from_rpm: float
    harmonics: int
    width: float
    result: DoubledBranch
    seconds: float
    parent: int = 0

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
        return {
            "from_rpm": self.from_rpm,
            "from_branch": self.parent,
            "period_multiple": int(self.result.start.parameter.problem.subharmonic),
            "harmonics": 2 * self.harmonics,
            "status": str(self.result.status),
            "message": self.result.message,
            "start_rpm": float(self.result.start.lam),
            "rejoin_rpm": self.result.rejoin_lam,
            "points": len(self.points()),
            "seconds": self.seconds,
        }


def trace_doubled(
    model,
    opt: SweepOptions,
    factor: float,
    trace: Trace,
    rpm_range: tuple[float, float],
    deadline: float,
    skipped: list[float] | None = None,
):
    """Every period-doubled branch of a traced sweep, in the order of the doublings along it.

    ``deadline`` is a ``time.perf_counter()`` value; a branch that runs out of it ends with
    status ``timeout`` and its points, and no further branch is started: the doublings left
    are listed in ``skipped`` (their speeds [r/min]; pass a list to have them)."""
    pts = trace.concatenated()
    if not pts:
        return []
    if skipped is None:
        skipped = []
    laws = SweepLaws(model, opt, factor)
    lo, hi = min(rpm_range), max(rpm_range)
    out: list[DoubledTrace] = []
    for p in trace.specials:
        if p.kind != "period-doubling" or p.x is None:
            continue
        if any(
            d.parent == 0 and d.result.rejoin_lam is not None and abs(d.result.rejoin_lam - p.lam) < SAME_DOUBLING_RPM
            for d in out
        ):
            continue
        left = deadline - time.perf_counter()
        if left <= 0 or (out and out[-1].result.status == Status.TIMEOUT):
            skipped.append(float(p.lam))
            continue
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

        def level(p2, top=top):
            # per level of the cascade: the samples of the stability method and the events of
            # the problem of that period (2T, 4T, ...)
            nu = int(p2.problem.subharmonic)
            return {
                "stability_samples": nu * opt.stability_samples_at(top),
                "events": contact_events(p2.problem) if opt.locate_events else None,
            }

        cascade = continue_cascade(
            law.param,
            x,
            float(p.lam),
            (lo, hi),
            cont,
            max_period_multiple=MAX_PERIOD_MULTIPLE,
            level_options=level,
            stability=opt.stability,
            stability_method=opt.stability_method,
            stability_harmonics=opt.stability_harmonics,
        )
        first = len(out)
        for c in cascade:
            parent = 0 if c.parent < 0 else first + c.parent + 1
            h_from = top * max(c.period_multiple // 2, 1)  # H of the branch it doubled from
            out.append(
                DoubledTrace(float(c.from_lam), h_from, float(law.width), c.doubled, _seconds(c.doubled), parent)
            )
        if any(c.doubled.status == Status.INTERRUPTED for c in cascade):  # Ctrl-C: no further branch
            break
    return out


def _seconds(d: DoubledBranch) -> float:
    """Wall time [s] of a doubled branch's continuations (outward and inward)."""
    return float(sum(br.result.wall_time_s for br in (d.branch, d.inward) if br is not None))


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
