"""The tracer of a sweep: continuation segments from one speed towards the end of the range, and
the restart policies that keep it going where a segment stops.

:class:`Tracer` runs a continuation segment from its cursor; when one stops early it asks the
restart policies in turn (:data:`RESTART_POLICIES`), each a small function
``policy(tracer, branch, stop) -> Restart | None`` that either says where and how to go on or
passes:

1. :func:`back_to_exact_law` -- a segment on the smoothed impact law that left the rattling
   regime: a Newton polish onto the exact law there;
2. :func:`to_impact_law` -- the exact law stopped where a pair clearly rattles: go on from
   there on the smoothed impact law;
3. :func:`raise_harmonics` -- where H is chosen per stretch and is below the options' H: the
   stop re-solved at 2H, traced on at 2H;
4. :func:`bridge` -- direct warm solves a few r/min further (``bridge_steps``);
5. :func:`escalate_in_place` -- the stop re-solved at 2H from its own orbit, and traced on at
   2H (``escalate_harmonics``, once);
6. :func:`cold_restart` -- a cold start further on, then a long time-domain warm-up at H and
   2H (the sweep then runs at the H that converged).

After a bridge that landed on the end of the range, :func:`back_trace` traces back towards the
point where the segment stopped, so that the gap is covered.

Where H is chosen per stretch (``SweepOptions.harmonics_min``), :meth:`Tracer.choose_harmonics`
runs at the start and every ``harmonics_span`` r/min: a segment ends there, and the cursor
moves to the lowest H of the ladder whose outputs agree with the current H's (or up while the
next level changes them).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hbtool.analysis.sweep.laws import SweepLaw, SweepLaws, contact_pattern, impacting, samples_at
from hbtool.analysis.sweep.options import IMPACT_LAW_CLEARANCE, LONG_WARMUP_PERIODS, SweepOptions
from hbtool.analysis.sweep.trace import Segment, Trace
from hbtool.driveline.metrics import MESHES, orbit_mesh_metrics
from hbtool.solvers.hb.basis import HarmonicBasis
from hbtool.solvers.hb.continuation import HBBranch, continue_periodic
from hbtool.solvers.hb.convergence import output_changes
from hbtool.solvers.hb.events import contact_events
from hbtool.solvers.hb.floquet import floquet_of
from hbtool.solvers.hb.guess import warmup_guess
from hbtool.solvers.hb.solve import HBSolution, solve_periodic
from hbtool.status import Status

#: Speed span [r/min] traced at 2H after an escalation in place before H is tried again.
ESCALATED_SPAN = 25.0


@dataclass(frozen=True)
class Restart:
    """Where and how the tracer goes on after a segment stopped.

    Attributes
    ----------
    rpm : float
        Speed of the next segment's first point [r/min].
    coefficients : ndarray, shape (n, 2H+1)
    law : SweepLaw
    gap : (float, float) or None
        The speed range bridged by a direct solve (no points inside).
    residual : float
        Scaled residual of the restart's solve.
    """

    rpm: float
    coefficients: np.ndarray
    law: SweepLaw
    gap: tuple[float, float] | None = None
    residual: float = 0.0


@dataclass(frozen=True)
class Span:
    """Where the tracer went below the options' H: the cursor then, and the trace's lengths, so
    that the span can be traced again at more harmonics (:meth:`Tracer.retrace_span`)."""

    rpm: float
    coefficients: np.ndarray
    law: SweepLaw
    n_segments: int
    n_specials: int
    n_gaps: int
    n_switches: int

    @classmethod
    def at(cls, rpm: float, coefficients: np.ndarray, law: SweepLaw, trace: Trace) -> Span:
        """A span starting at the cursor, with the trace as it is."""
        t = trace
        return cls(rpm, coefficients, law, len(t.segments), len(t.specials), len(t.gaps), len(t.law_switches))


@dataclass(frozen=True)
class Stop:
    """Where a segment stopped: the farthest point it reached (a branch may turn back)."""

    rpm: float
    coefficients: np.ndarray


def escalation(opt: SweepOptions, harmonics: int) -> tuple[int, ...]:
    """The H tried by the last resort: H, and 2 x the options' H once (never beyond).

    Examples
    --------
    >>> from hbtool.analysis.sweep.options import SweepOptions
    >>> from hbtool.analysis.sweep.tracer import escalation
    >>> escalation(SweepOptions(harmonics=64), 64), escalation(SweepOptions(harmonics=64), 128)
    ((64, 128), (128,))
    """
    h = int(harmonics)
    return (h, 2 * h) if opt.escalate_harmonics and h == int(opt.harmonics) else (h,)


def resized(coefficients: np.ndarray, harmonics: int) -> np.ndarray:
    """Coefficients (n, P) truncated or zero-padded to (n, 2H + 1).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.analysis.sweep.tracer import resized
    >>> resized(np.ones((2, 5)), 1).shape, resized(np.ones((2, 5)), 3)[0].tolist()
    ((2, 3), [1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0])
    """
    p, c = 2 * int(harmonics) + 1, np.asarray(coefficients, float)
    return c[:, :p] if p <= c.shape[1] else np.pad(c, ((0, 0), (0, p - c.shape[1])))


def carried_step(br: HBBranch, opt: SweepOptions) -> float | None:
    """The first step of a segment that goes on where ``br`` ended by design (a check of H, the
    end of an escalated span): the largest of its last three steps (the last one is cut to land
    on the target), within ``[ds, ds_max]``, so that the new segment does not restart from the
    smallest step."""
    arc = np.asarray(br.result.arclength, float)
    if arc.size < 3:
        return None
    last = float(np.max(np.diff(arc)[-3:]))
    cont = opt.continuation
    return min(max(last, cont.ds), cont.ds_max)


def long_warmup_start(
    laws: SweepLaws, opt: SweepOptions, omega: float, harmonics: int, tol: float, deadline: float = math.inf
) -> HBSolution:
    """Last-resort cold start: HB from the last period of a long time-domain run, at H and
    then (``escalate_harmonics``, once) at 2H, each with the time-domain guard."""
    q, _ = warmup_guess(laws.at(harmonics)[0].system, omega, LONG_WARMUP_PERIODS)
    s = None
    for h in escalation(opt, harmonics):
        if s is not None and time.perf_counter() >= deadline:
            break
        guess = HarmonicBasis(min(h, (q.shape[1] - 1) // 2), q.shape[1]).analyze(q)
        s = solve_periodic(
            laws.at(h)[0].system, omega, harmonics=h, samples=samples_at(opt, h), initial=guess, validate=True, tol=tol
        )
        if s.success:
            break
    return s


class Tracer:
    """Continuation segments from ``rpm0`` towards ``rpm_end``, restarted by the policies.

    Parameters
    ----------
    laws : SweepLaws
    opt : SweepOptions
    rpm_end : float
        The end of the range [r/min].
    deadline : float
        ``time.perf_counter()`` value at which the sweep's budget ends.
    progress : callable or None
        ``progress(rpm)`` after every accepted point.
    """

    def __init__(self, laws: SweepLaws, opt: SweepOptions, rpm_end: float, deadline: float, progress=None) -> None:
        self.laws, self.opt, self.rpm_end, self.deadline = laws, opt, float(rpm_end), deadline
        self.factor = laws.factor
        self.tol = opt.continuation.newton_tol  # direct solves to the corrector's tolerance
        self.progress = progress
        self.trace = Trace()
        self.until: float | None = None  # after an escalation in place: where to try H again
        self.next_check: float | None = None  # H chosen per stretch: where to check it next
        self.carry_ds: float | None = None  # first step of the next segment, when it goes on smoothly
        self.unguarded = False  # the next segment passes a contact-pattern change below the top H
        self.span: Span | None = None  # below the top H: where the span traced at this H started

    # ------------------------------------------------------------------ state
    def start(self, rpm0: float, coefficients: np.ndarray, harmonics: int) -> None:
        """Put the cursor at a converged point on the exact law at H."""
        self.rpm, self.coef = float(rpm0), coefficients
        self.set_harmonics(harmonics)
        self.base_h = self.h
        self.law = self.exact
        self.direction = 1.0 if self.rpm_end > self.rpm else -1.0
        self.next_check = self.rpm if self.opt.adapts_harmonics else None

    def set_harmonics(self, harmonics: int) -> None:
        """Trace on at H (the H a segment is traced at; ``base_h`` is the H it returns to after
        an escalation in place)."""
        self.h = int(harmonics)
        self.exact, self.smooth = self.laws.at(self.h)
        self.n = samples_at(self.opt, self.h)

    @property
    def on_smooth(self) -> bool:
        """The cursor is on the smoothed impact law."""
        return self.smooth is not None and self.law is self.smooth

    def left(self) -> float:
        """Seconds left of the budget."""
        return self.deadline - time.perf_counter()

    def clipped(self, target: float) -> float:
        """``target`` not beyond the end of the range."""
        return float(self.rpm_end) if (target - self.rpm_end) * self.direction > 0 else float(target)

    def solve(self, system, rpm: float, what: str, **kw: Any) -> HBSolution:
        """A direct HB solve at ``rpm`` at the tracer's H and N; a failure is recorded as ``what``."""
        s = solve_periodic(system, self.factor * rpm, harmonics=self.h, samples=self.n, tol=self.tol, **kw)
        if not s.success:
            self.trace.failed.append({"rpm": float(rpm), "what": what, "status": str(s.status)})
        return s

    def solve_at(self, law: SweepLaw, harmonics: int, rpm: float, coefficients: np.ndarray) -> HBSolution:
        """A direct HB solve on ``law`` at another H than the tracer's, from ``coefficients``
        truncated or zero-padded to it (the tracer's state is not changed)."""
        om, n = self.factor * rpm, samples_at(self.opt, harmonics)
        # within the sweep's budget: a solve past it ends with status timeout, as a segment does
        budget = {"max_wall_time": max(self.left(), 1e-3)} if math.isfinite(self.left()) else {}
        return solve_periodic(
            law.system,
            om,
            harmonics=harmonics,
            samples=n,
            initial=resized(coefficients, harmonics),
            tol=self.tol,
            **budget,
        )

    # ------------------------------------------------------------------ segments
    def continuation(self, rpm_to: float, state_callback=None) -> HBBranch:
        """A continuation segment from the cursor to ``rpm_to`` on the cursor's law."""
        left = self.left()
        cont = self.opt.continuation
        if math.isfinite(left):
            cont = replace(cont, max_wall_time=min(cont.max_wall_time, left))
        if self.carry_ds is not None:
            cont = replace(cont, ds=self.carry_ds)
            self.carry_ds = None
        cb = None if self.progress is None else (lambda i, lam: self.progress(lam))
        return continue_periodic(
            self.law.param,
            self.law.problem.reduce(self.coef),
            self.rpm,
            rpm_to,
            cont,
            stability=self.opt.stability,
            stability_harmonics=self.opt.stability_harmonics,
            callback=cb,
            stability_method=self.opt.stability_method,
            events=contact_events(self.law.problem) if self.opt.locate_events else None,
            stability_samples=self.opt.stability_samples_at(self.law.problem.harmonics),
            state_callback=state_callback,
        )

    def segment(self) -> HBBranch:
        """The next segment towards the end of the range, recorded in the trace.

        Below the options' H (H chosen per stretch) a segment also stops where the contact
        pattern of a pair changes; only its points before the change are kept, and
        :meth:`pattern_changed` goes on from the last of them at the options' H, so that band
        edges are located there."""
        law = self.segment_law = self.law
        guard = (
            self.opt.adapts_harmonics
            and self.h == self.base_h
            and self.h < int(self.opt.harmonics)
            and not self.unguarded
        )
        self.unguarded = False
        self.changed_at = None
        start_pattern = contact_pattern(law.problem, law.problem.reduce(self.coef)) if guard else None

        def stop(i: int, lam: float, x: np.ndarray) -> bool:
            # back to the exact law while the orbit is still clear of grazing: the polish at a
            # grazing point fails like the exact continuation there
            if self.on_smooth and i > 0 and not impacting(law.problem, x, IMPACT_LAW_CLEARANCE):
                return True
            if guard and i > 0 and contact_pattern(law.problem, x) != start_pattern:
                self.changed_at = i
                return True
            return False

        target = self.target = self.segment_target()
        br = self.continuation(target, stop if (self.on_smooth or guard) else None)
        if br.lam.size:
            label = "exact law" if law.width == 0 else f"contact law smoothed over {law.width:.2g} m"
            msg = f"{br.lam[0]:.1f}-{br.lam[-1]:.1f} r/min ({label}): {br.message}"
            if self.changed_at is not None:
                keep = [contact_pattern(law.problem, law.problem.reduce(c)) == start_pattern for c in br.coefficients]
                m = int(np.argmin(keep)) if not all(keep) else len(keep)
                self.changed_at = max(m, 1)
                # the last point before the change is re-solved at the top H (pattern_changed) and
                # held at that H: at finer samples than its own it may already touch
                last = float(br.lam[self.changed_at - 1])
                msg = f"{br.lam[0]:.1f}-{last:.1f} r/min ({label}, H = {self.h}): the contact pattern changes ahead"
                seg = Segment.from_branch(br, law.width, msg).head(self.changed_at - 1)
                if len(seg) > 1 or (len(seg) == 1 and self.trace.last_rpm != float(seg.rpm[0])):
                    self.trace.add(seg, skip_repeat=True)
            else:
                self.trace.add_branch(br, law.width, msg)
        return br

    def pattern_changed(self, br: HBBranch) -> None:
        """A segment below the options' H stopped where a contact pattern changes: from its last
        point before the change, on at the options' H (a direct solve from the zero-padded
        orbit). Where the outputs there differ from the lower H's by more than the tolerance,
        the span since the last check is traced again at the options' H (:meth:`retrace_span`);
        the next check of H is a span further on."""
        k = int(self.changed_at) - 1
        rpm, coef, law_low = float(br.lam[k]), br.coefficients[k], self.law
        h_top = int(self.opt.harmonics)
        self.rpm, self.coef = rpm, coef
        law = self.law_like(h_top)
        s = self.solve_at(law, h_top, rpm, coef)
        rec = {"rpm": rpm, "from": self.h, "reason": "the contact pattern changes ahead"}
        self.next_check = rpm + self.direction * self.opt.harmonics_span
        if not s.success:
            # hold the point at the low H and pass the change without the guard (else the same
            # segment would stop at the same change again); the next check of H decides
            rec["levels"] = [{"harmonics": h_top, "converged": False}]
            self.trace.failed.append({"rpm": rpm, "what": f"re-solve at H = {h_top}", "status": str(s.status)})
            point = Segment.from_branch(br, law_low.width, f"{rpm:.1f} r/min (H = {self.h})").head(k + 1).sliced(k)
            if self.trace.last_rpm != rpm:
                self.trace.add(point)
            self.unguarded = True
        else:
            # the low H's orbit here is the last one before its own grazing, so on finer samples
            # it may already touch: the impact types are compared by the contact pattern at each
            # H's own samples (the top H not yet past a grazing the low H has not reached)
            agree, change = output_changes(
                self.level_outputs(law_low, coef, impact=False),
                self.level_outputs(law, s.coefficients, impact=False),
                self.opt.harmonics_rtol,
            )
            same = contact_pattern(law.problem, law.problem.reduce(s.coefficients)) == contact_pattern(
                law_low.problem, law_low.problem.reduce(coef)
            )
            agree, change = agree and same, change if same else math.inf
            rec["levels"] = [{"harmonics": h_top, "converged": True, "change": change}]
            if agree or not self.retrace_span(h_top, rec):
                self.trace.law_switches.append({"rpm": rpm, "to": f"H = {h_top}", "width_m": law.width})
                self.set_harmonics(h_top)
                self.base_h, self.law, self.coef, self.span = h_top, law, s.coefficients, None
        rec["to"] = self.h
        self.trace.harmonics_checks.append(rec)

    def retrace_span(self, harmonics: int, rec: dict[str, Any]) -> bool:
        """The check at the end of a span traced below the options' H found that H too few
        there: drop everything the span added to the trace (points, special points, gaps, law
        switches; the failed attempts stay listed) and trace it again at ``harmonics`` from its
        start (a direct solve from its start orbit, on its start's law). Returns whether it was."""
        sp, tr = self.span, self.trace
        if sp is None:
            return False
        exact, smooth = self.laws.at(harmonics)
        law = smooth if (sp.law.width > 0 and smooth is not None) else exact
        s = self.solve_at(law, harmonics, sp.rpm, sp.coefficients)
        if not s.success:
            return False
        del tr.segments[sp.n_segments :]
        del tr.specials[sp.n_specials :]
        del tr.gaps[sp.n_gaps :]
        del tr.law_switches[sp.n_switches :]
        tr.law_switches.append({"rpm": sp.rpm, "to": f"H = {harmonics}", "width_m": law.width})
        rec["retraced_from"] = sp.rpm
        self.set_harmonics(harmonics)
        self.base_h, self.law, self.rpm, self.coef, self.span = harmonics, law, sp.rpm, s.coefficients, None
        self.until = None
        if harmonics < int(self.opt.harmonics):  # still below the top: the span again, at this H
            self.span = replace(sp, coefficients=s.coefficients, law=law, n_switches=len(tr.law_switches))
        return True

    def segment_target(self) -> float:
        """Where the next segment ends: the end of the range, of an escalated span, or the next
        check of H, whichever comes first."""
        ahead = [x for x in (self.until, self.next_check) if x is not None and (x - self.rpm) * self.direction > 0]
        return self.clipped(min(ahead, key=lambda x: x * self.direction)) if ahead else self.rpm_end

    def law_like(self, harmonics: int) -> SweepLaw:
        """The law of the cursor's kind (exact or smoothed) at H."""
        exact, smooth = self.laws.at(harmonics)
        return smooth if (self.on_smooth and smooth is not None) else exact

    def level_outputs(self, law: SweepLaw, coefficients: np.ndarray, impact: bool = True) -> dict[str, Any]:
        """The outputs compared between levels of H at the cursor: ``harmonics_outputs`` and
        (``impact``) the impact type of both pairs, on the options' N samples (the same for
        every level)."""
        met = orbit_mesh_metrics(law.system, coefficients, self.factor * self.rpm, samples=self.opt.time_samples)
        keep = (*self.opt.harmonics_outputs, *(("impact",) if impact else ()))
        return {k: {q: met[k][q] for q in keep} for k in met}

    def choose_harmonics(self) -> None:
        """At the cursor: down the ladder while H/2 gives the outputs within ``harmonics_rtol``
        of the current H's, else up while 2H changes them by more than that (direct solves from
        the truncated or zero-padded orbit; a level that does not converge going up is passed
        over). Recorded in ``harmonics_checks`` (and a change of
        H in ``law_switches``)."""
        opt, ladder = self.opt, self.opt.harmonics_ladder()
        h0, rec = self.h, {"rpm": self.rpm, "from": self.h, "levels": []}
        ref = self.level_outputs(self.law, self.coef)

        def level(h: int):
            law = self.law_like(h)
            return law, self.solve_at(law, h, self.rpm, self.coef)

        def move(h: int, law: SweepLaw, coef: np.ndarray) -> None:
            self.set_harmonics(h)
            self.base_h, self.law, self.coef = h, law, coef

        # below the top H only where neither pair impacts: on B-WOT's single-sided stretch, H = 64
        # accepted within 0.6 % at 1397 r/min drifted to 6.6 % off the top H 47 r/min further on
        impacts = any(v["impact"] != "none" for v in ref.values())
        if impacts:
            rec["impacting"] = True
            ladder = tuple(h for h in ladder if h <= self.h or h == int(opt.harmonics))  # up: straight to the top
        lower = [h for h in ladder if h < self.h] if not impacts else []
        went_down = False
        for h in reversed(lower):
            law, s = level(h)
            if not s.success:
                rec["levels"].append({"harmonics": h, "converged": False})
                break
            agree, change = output_changes(self.level_outputs(law, s.coefficients), ref, opt.harmonics_rtol)
            rec["levels"].append({"harmonics": h, "converged": True, "change": change})
            if not agree:
                break
            move(h, law, s.coefficients)
            went_down = True
        retrace, differs = None, False
        if not went_down:
            for h in [h for h in ladder if h > self.h]:
                law, s = level(h)
                if not s.success:  # not from this orbit: the level above may still converge
                    rec["levels"].append({"harmonics": h, "converged": False})
                    continue
                out = self.level_outputs(law, s.coefficients)
                agree, change = output_changes(ref, out, opt.harmonics_rtol)
                rec["levels"].append({"harmonics": h, "converged": True, "change": change})
                if agree and not impacts:
                    break
                retrace, differs = h, not agree  # impacting below the top: up even where it agrees
                ref = out
                held = (law, s.coefficients)
        rpm_check = self.rpm
        if retrace is not None and not (differs and self.retrace_span(retrace, rec)):
            move(retrace, *held)
        rec["to"] = self.h
        self.trace.harmonics_checks.append(rec)
        if self.h != h0 and "retraced_from" not in rec:
            self.trace.law_switches.append({"rpm": self.rpm, "to": f"H = {self.h}", "width_m": self.law.width})
        if self.h < int(opt.harmonics) and "retraced_from" not in rec:
            tr = self.trace
            self.span = Span.at(self.rpm, self.coef, self.law, tr)
        elif "retraced_from" not in rec:
            self.span = None
        self.next_check = rpm_check + self.direction * opt.harmonics_span

    def check_due(self) -> bool:
        """H is chosen per stretch, the cursor is at or past the next check and not escalated."""
        nxt = self.next_check
        return nxt is not None and (nxt - self.rpm) * self.direction <= 0 and self.h == self.base_h

    def back_to_harmonics(self, br: HBBranch) -> None:
        """At the end of an escalated span: back to the H before it by a direct solve from the
        truncated orbit, else another :data:`ESCALATED_SPAN` at 2H."""
        rpm, coef = float(br.lam[-1]), br.coefficients[-1]
        h0, h2 = self.base_h, self.h
        smooth = self.on_smooth
        self.set_harmonics(h0)
        law = self.smooth if (smooth and self.smooth is not None) else self.exact
        s = self.solve(law.system, rpm, f"back to H = {h0}", initial=coef[:, : 2 * h0 + 1])
        if s.success:
            self.trace.law_switches.append({"rpm": rpm, "to": f"H = {h0}", "width_m": law.width})
            self.rpm, self.coef, self.law, self.until = rpm, s.coefficients, law, None
            return
        self.set_harmonics(h2)
        self.law = self.smooth if (smooth and self.smooth is not None) else self.exact
        self.rpm, self.coef = rpm, coef
        self.until = rpm + self.direction * ESCALATED_SPAN

    def stop_of(self, br: HBBranch) -> Stop:
        """The farthest point the segment reached (the cursor when it has none)."""
        if not br.lam.size:
            return Stop(self.rpm, self.coef)
        idx = int(np.argmax(br.lam * self.direction))
        return Stop(float(br.lam[idx]), br.coefficients[idx])

    def out_of_time(self) -> tuple[Status, str]:
        """The timeout outcome, with the last speed held."""
        last = self.trace.last_rpm
        at = f" at {last:.1f} r/min" if last is not None else ""
        return Status.TIMEOUT, f"the sweep's wall-time budget of {self.opt.max_wall_time:g} s was used up{at}"

    # ------------------------------------------------------------------ the loop
    def run(self) -> tuple[Status, str]:
        """Trace to the end of the range; returns (status, message) (every point is kept)."""
        for _ in range(self.opt.max_segments):
            if self.left() <= 0:
                return self.out_of_time()
            if self.check_due():  # at the start, and after a restart that landed past the check
                self.choose_harmonics()
            br = self.segment()
            if br.status == Status.INTERRUPTED:
                last = self.trace.last_rpm
                return Status.INTERRUPTED, f"interrupted at {last:.1f} r/min" if last is not None else "interrupted"
            if self.changed_at is not None:
                self.pattern_changed(br)
                continue
            if br.success:
                if self.target == self.rpm_end:
                    return Status.COMPLETE, "reached the end of the range"
                self.carry_ds = carried_step(br, self.opt)
                if self.until is not None and self.target == self.clipped(self.until):
                    self.back_to_harmonics(br)
                else:
                    self.rpm, self.coef = float(br.lam[-1]), br.coefficients[-1]
                continue
            if self.left() <= 0:
                return self.out_of_time()
            stop = self.stop_of(br)
            restart = next((r for policy in RESTART_POLICIES if (r := policy(self, br, stop)) is not None), None)
            if restart is None:
                return Status.PARTIAL, (
                    f"continuation stopped at {stop.rpm:.1f} r/min ({br.message}) and neither a direct "
                    f"solve up to {max(self.opt.bridge_steps):g} r/min further nor a cold start there (also "
                    f"after {LONG_WARMUP_PERIODS} time-domain periods, at H = "
                    f"{' and '.join(str(x) for x in escalation(self.opt, self.h))}) converged"
                )
            if restart.gap is not None:
                self.trace.gaps.append(restart.gap)
            self.rpm, self.coef, self.law = restart.rpm, restart.coefficients, restart.law
            if restart.gap is not None and restart.rpm == self.rpm_end:
                return back_trace(self, stop, restart)
        return Status.PARTIAL, f"{self.opt.max_segments} continuation segments used up"


# ---------------------------------------------------------------------- restart policies


def back_to_exact_law(t: Tracer, br: HBBranch, stop: Stop) -> Restart | None:
    """On the impact law, the segment left the double-sided regime (the callback stopped it):
    back to the exact law by a Newton polish, recording how much the metrics moved. A failed
    polish puts the cursor on the exact law and passes (the next policies bridge on it)."""
    if not (t.smooth is not None and t.segment_law is t.smooth and br.status == Status.STOPPED):
        return None
    s = t.solve(t.exact.system, stop.rpm, "polish onto the exact law", initial=stop.coefficients)
    if not s.success:
        t.law = t.exact
        return None
    t.trace.law_switches.append(switch_record(t.smooth, t.exact, stop.coefficients, s.coefficients, t.factor, stop.rpm))
    return Restart(stop.rpm, s.coefficients, t.exact, residual=s.residual)


def to_impact_law(t: Tracer, br: HBBranch, stop: Stop) -> Restart | None:
    """The exact law stopped where a pair clearly rattles: go on with the smoothed impact law."""
    if not (t.segment_law is t.exact and t.smooth is not None and br.lam.size):
        return None
    if not impacting(t.exact.problem, t.exact.problem.reduce(stop.coefficients), IMPACT_LAW_CLEARANCE):
        return None
    t.trace.law_switches.append({"rpm": stop.rpm, "to": "smoothed", "width_m": t.smooth.width})
    return Restart(stop.rpm, stop.coefficients, t.smooth)


def raise_harmonics(t: Tracer, br: HBBranch, stop: Stop) -> Restart | None:
    """H chosen per stretch and below the options' H: re-solve the stop at 2H from its own
    orbit (zero-padded) and trace on at 2H (until the next check of H), before any bridge: a
    segment that stops at a low H usually stops because the orbit ahead needs more."""
    if not (t.opt.adapts_harmonics and t.h == t.base_h and t.h < int(t.opt.harmonics)):
        return None
    restart = _at_more_harmonics(t, stop, 2 * t.h)
    if restart is not None:
        t.base_h = t.h
    return restart


def _at_more_harmonics(t: Tracer, stop: Stop, h2: int) -> Restart | None:
    """The stop re-solved at ``h2`` from its own orbit (zero-padded) on the cursor's kind of law;
    on success the tracer goes on at ``h2`` (recorded in ``law_switches``), else it stays."""
    law2 = t.law_like(h2)
    h_before = t.h
    t.set_harmonics(h2)
    s = t.solve(law2.system, stop.rpm, f"re-solve at H = {h2}", initial=resized(stop.coefficients, h2))
    if not s.success:
        t.set_harmonics(h_before)
        return None
    t.trace.law_switches.append({"rpm": stop.rpm, "to": f"H = {h2}", "width_m": law2.width})
    return Restart(stop.rpm, s.coefficients, law2, residual=s.residual)


def bridge(t: Tracer, br: HBBranch, stop: Stop) -> Restart | None:
    """Direct solves ``bridge_steps`` r/min further, warm from the stop (with speed sub-steps)."""
    for step in t.opt.bridge_steps:
        target = t.clipped(stop.rpm + t.direction * step)
        s = t.solve(t.law.system, target, "bridge", initial=stop.coefficients, initial_omega=t.factor * stop.rpm)
        if s.success:
            gap = (min(stop.rpm, target), max(stop.rpm, target))
            return Restart(target, s.coefficients, t.law, gap, s.residual)
    return None


def escalate_in_place(t: Tracer, br: HBBranch, stop: Stop) -> Restart | None:
    """Neither bridge converged at H: re-solve the stop at 2H from its own orbit (zero-padded)
    and trace on at 2H from there, without a gap (``escalate_harmonics``, once). Where H is too
    few for the orbit ahead (the double-sided rattle of the coast cases near 1000 r/min: H =
    128 spans 4.3 kHz there) this replaces the cold start and the long time-domain warm-up of
    :func:`cold_restart` by a warm Newton solve at 2H."""
    hs = escalation(t.opt, t.h)
    if len(hs) < 2:
        return None
    restart = _at_more_harmonics(t, stop, hs[1])
    if restart is None:
        return None
    t.until = stop.rpm + t.direction * ESCALATED_SPAN
    return restart


def cold_restart(t: Tracer, br: HBBranch, stop: Stop) -> Restart | None:
    """A cold start (homotopy, time-domain fallback, guard) the largest bridge step further on;
    failing that, let the time domain settle first (the double-sided rattle of the coast cases
    at 1000 r/min is T-periodic after 112-162 periods from rest, beyond the short warm-up of
    the cold start), then HB at H and 2H."""
    target = t.clipped(stop.rpm + t.direction * max(t.opt.bridge_steps))
    s = t.solve(t.exact.system, target, "cold start", validate=True)
    if not s.success and t.left() > 0:
        s = long_warmup_start(t.laws, t.opt, t.factor * target, t.h, t.tol, t.deadline)
        if not s.success:
            t.trace.failed.append({"rpm": target, "what": "long warm-up start", "status": str(s.status)})
    if not s.success:
        return None
    if s.harmonics != t.h:
        t.set_harmonics(s.harmonics)
    t.base_h = t.h
    return Restart(target, s.coefficients, t.exact, (min(stop.rpm, target), max(stop.rpm, target)), s.residual)


#: The restart policies, asked in this order when a segment stops early.
RESTART_POLICIES: tuple[Callable[[Tracer, HBBranch, Stop], Restart | None], ...] = (
    back_to_exact_law,
    to_impact_law,
    raise_harmonics,
    bridge,
    escalate_in_place,
    cold_restart,
)


def back_trace(t: Tracer, stop: Stop, restart: Restart) -> tuple[Status, str]:
    """The bridge landed on the end of the range: trace back from there towards the point where
    the segment stopped, so that the gap is covered (a single direct point when that fails)."""
    back = t.continuation(stop.rpm) if t.left() > 0 else None
    law = t.law
    if back is not None and back.lam.size > 1:
        t.trace.gaps.pop()
        if not back.success:
            far = float(back.lam[int(np.argmax(np.abs(back.lam - t.rpm)))])
            t.trace.gaps.append((min(stop.rpm, far), max(stop.rpm, far)))
        label = "exact law" if law.width == 0 else f"contact law smoothed over {law.width:.2g} m"
        msg = (
            f"{back.lam[-1]:.1f}-{back.lam[0]:.1f} r/min ({label}, traced from the end of the range back to the "
            f"previous segment): {back.message}"
        )
        # a back-trace that reached the previous segment ends on its last point: not twice
        t.trace.add_branch(back, law.width, msg, reverse=True, skip_first=back.success)
        if back.status == Status.INTERRUPTED:
            return Status.INTERRUPTED, f"interrupted at {t.rpm:.1f} r/min"
        if t.left() <= 0:
            return t.out_of_time()
    else:
        fl = (
            floquet_of(
                law.problem,
                t.coef,
                t.factor * t.rpm,
                t.opt.stability_harmonics,
                t.opt.stability_method,
                t.opt.stability_samples_at(law.problem.harmonics),
            )
            if t.opt.stability
            else None
        )
        t.trace.add(
            Segment.of(
                [t.rpm],
                t.coef[None],
                [fl.stable if fl is not None else False],
                [fl.max_multiplier if fl is not None else np.nan],
                [restart.residual],
                [0.0],
                law.width,
                f"{t.rpm:.1f} r/min: direct solve at the end of the range",
            )
        )
    if t.progress is not None:
        t.progress(t.rpm)
    return Status.COMPLETE, "reached the end of the range"


def switch_record(smooth: SweepLaw, exact: SweepLaw, coef_s, coef_e, factor: float, rpm: float) -> dict[str, Any]:
    """How much the polish from the smoothed to the exact law changed the mesh metrics."""
    n = smooth.problem.basis.samples
    ms = orbit_mesh_metrics(smooth.system, coef_s, factor * rpm, samples=n)
    me = orbit_mesh_metrics(exact.system, coef_e, factor * rpm, samples=n)
    rec: dict[str, Any] = {"rpm": rpm, "to": "exact", "width_m": smooth.width}
    for k in MESHES:
        rec[f"{k}_pp_disp_change"] = abs(ms[k]["pp_disp"] / me[k]["pp_disp"] - 1.0)
        rec[f"{k}_impact_same"] = ms[k]["impact"] == me[k]["impact"]
    return rec
