"""The start strategy of a periodic solve as an explicit list of stages.

:func:`start_stages` returns the stages that apply to the options; :func:`solve_periodic
<hbtool.solvers.hb.solve.solve_periodic>` runs them in order, each only if the previous
attempt leaves it something to do (:attr:`StartStage.after`):

============== ======================================== ==========================================
stage          what it does                             runs when
============== ======================================== ==========================================
``given``      warm homotopy from the given coefficients first (with ``initial``)
``smoothed``   backlash widths 2 %, 0.4 %, 0 (exact     Newton failed
               backlash only), then the law as given
``stepped``    omega stepped from ``initial_omega`` in  Newton failed (with ``initial_omega``)
               5, then 20 sub-steps
``static``     cold homotopy from the static state      first (``start`` "static" or "auto")
``time``       warm homotopy from a time-domain warm-up first (``start="time"``), or after
               (then the widths if Newton fails)        ``static`` was not accepted (``"auto"``)
============== ======================================== ==========================================

Every converged attempt goes through the guard of the options (``validate``): a converged
orbit the time domain does not confirm is ``spurious``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from hbtool.eom.system import MechanicalSystem
from hbtool.solvers.hb.basis import HarmonicBasis
from hbtool.solvers.hb.check import orbit_check
from hbtool.solvers.hb.guess import static_guess, warmup_guess
from hbtool.solvers.hb.homotopy import (
    WARM_RATE_PATH,
    NewtonStage,
    PathRun,
    homotopy_path,
    problem_args,
    run_path,
    solve_stage,
    width_path,
)
from hbtool.solvers.hb.laws import has_exact_backlash, rate_dependent
from hbtool.solvers.hb.residual import HBProblem
from hbtool.solvers.timedomain import OrbitValidation
from hbtool.status import Status

#: Sub-steps tried in turn by the ``stepped`` stage between ``initial_omega`` and omega.
OMEGA_SUBSTEPS = (5, 20)


@dataclass
class StartContext:
    """What the stages of one solve share: the problem, the options, the Newton records, and
    the last converged coefficients of any stage (the warm-up starts on them)."""

    system: MechanicalSystem
    omega: float
    options: object
    records: list[NewtonStage] = field(default_factory=list)
    good: NDArray[np.float64] | None = None
    deadline: float = math.inf

    def run(self, c0: NDArray, path) -> PathRun:
        """:func:`~hbtool.solvers.hb.homotopy.run_path`, remembering its converged orbit."""
        run = run_path(self.system, self.omega, c0, path, self.options, self.records, self.deadline)
        if run.converged is not None:
            self.good = run.converged
        return run


@dataclass
class Attempt:
    """One stage's outcome: its last run, how it started, and the verdict after the guard."""

    run: PathRun
    how: str
    status: Status
    message: str
    validation: OrbitValidation | None = None

    @property
    def converged(self) -> bool:
        """Newton met its tolerance (whatever the guard said)."""
        return bool(self.run.result.success)

    @property
    def accepted(self) -> bool:
        """Converged and, when validated, confirmed."""
        return self.status.success


def judge(ctx: StartContext, run: PathRun, how: str) -> Attempt:
    """The attempt of a run: Newton's verdict, and the guard's on a converged orbit."""
    r, opt = run.result, ctx.options
    if not (opt.validate and r.success):
        return Attempt(run, how, r.status, r.message)
    chk = orbit_check(
        ctx.system, run.coefficients, ctx.omega, opt.subharmonic, opt.validate_periods, opt.drift_tol, opt.contact_rtol
    )
    if not chk.agree:
        msg = (
            f"residual converged ({r.residual:.2e}) but the {opt.validate_periods}-period "
            "time-domain check disagrees: " + "; ".join(chk.problems)
        )
        return Attempt(run, how, Status.SPURIOUS, msg, chk.validation)
    msg = r.message + f"; period-map drift {chk.drift:.1e}, contact status confirmed"
    return Attempt(run, how, r.status, msg, chk.validation)


def time_guess(ctx: StartContext) -> NDArray[np.float64]:
    """Coefficients of the last period of a time-domain warm-up.

    The warm-up starts on the last converged (possibly smoothed) HB orbit when there is one:
    its mean and slow harmonics are close, so the slow surge transient that dominates a
    warm-up from rest is largely skipped."""
    q0 = v0 = None
    opt = ctx.options
    if ctx.good is not None:
        cg = ctx.good
        bg = HarmonicBasis((cg.shape[1] - 1) // 2, cg.shape[1])
        q0 = bg.synthesize(cg)[:, 0]
        v0 = bg.synthesize(bg.derivative(cg, ctx.omega / opt.subharmonic))[:, 0]
    left = ctx.deadline - time.perf_counter()
    q, _ = warmup_guess(ctx.system, ctx.omega, opt.warmup_periods * opt.subharmonic, q0, v0, max(left, 1e-3))
    if q.shape[1] < 16:  # no period to analyse (the run failed or ran out of time): the static state
        cs = np.zeros((ctx.system.n_dof, 1))
        cs[:, 0] = static_guess(ctx.system, ctx.omega)
        return cs
    hb = min(opt.harmonics, (q.shape[1] - 1) // 2)
    return HarmonicBasis(hb, q.shape[1]).analyze(q)


# ------------------------------------------------------------------ the stages


def _given(ctx: StartContext, c0, initial_omega, previous) -> Attempt:
    return judge(ctx, ctx.run(c0, homotopy_path(ctx.system, ctx.options.harmonics, cold=False)), "given")


def _smoothed(ctx: StartContext, c0, initial_omega, previous) -> Attempt:
    h = ctx.options.harmonics
    path = width_path(h) if has_exact_backlash(ctx.system.elements) else [(h, 1.0, 0.0)]
    return judge(ctx, ctx.run(c0, path), "given")


def _stepped(ctx: StartContext, c0, initial_omega, previous) -> Attempt:
    """Natural-parameter continuation from ``initial_omega``: each sub-step warm-started from
    the last, on the warm rate path."""
    opt, system = ctx.options, ctx.system
    alphas = list(WARM_RATE_PATH) if rate_dependent(system) else [1.0]
    run = previous.run
    for n_sub in OMEGA_SUBSTEPS:
        cs = c0
        for om_k in np.linspace(float(initial_omega), ctx.omega, n_sub + 1)[1:]:
            for alpha in alphas:
                args = problem_args(system, opt, opt.harmonics, alpha, 0.0)
                x0 = HBProblem(**args).reduce(cs)
                label = f"H={opt.harmonics} alpha={alpha:g} omega={om_k:.6g}"
                prob, r = solve_stage(args, x0, float(om_k), opt, ctx.records, label, ctx.deadline)
                if not r.success:
                    break
                cs = prob.expand(r.x, float(om_k))
            run = PathRun(prob, r, cs, cs if r.success else None)
            if not r.success:
                break
        if r.success:
            return judge(ctx, run, f"given (omega stepped in {n_sub})")
        if r.status == Status.TIMEOUT:
            break
    return judge(ctx, run, "given")


def _static(ctx: StartContext, c0, initial_omega, previous) -> Attempt:
    cs = np.zeros((ctx.system.n_dof, 1))
    cs[:, 0] = static_guess(ctx.system, ctx.omega)
    return judge(ctx, ctx.run(cs, homotopy_path(ctx.system, ctx.options.harmonics, cold=True)), "static")


def _time(ctx: StartContext, c0, initial_omega, previous) -> Attempt:
    return judge(ctx, ctx.run(time_guess(ctx), homotopy_path(ctx.system, ctx.options.harmonics, cold=False)), "time")


def _time_after_static(ctx: StartContext, c0, initial_omega, previous) -> Attempt:
    h = ctx.options.harmonics
    run = ctx.run(time_guess(ctx), homotopy_path(ctx.system, h, cold=False))
    if not run.result.success and run.result.status != Status.TIMEOUT and has_exact_backlash(ctx.system.elements):
        run = ctx.run(run.coefficients, width_path(h))
    return judge(ctx, run, "static+time")


@dataclass(frozen=True)
class StartStage:
    """A stage of the start strategy: ``run(ctx, initial, initial_omega, previous)`` returns an
    :class:`Attempt`; ``after(previous)`` says whether it runs after the previous one."""

    name: str
    run: Callable[..., Attempt]
    after: Callable[[Attempt], bool]


def _newton_failed(a: Attempt) -> bool:
    return not a.converged


def _not_accepted(a: Attempt) -> bool:
    return not a.accepted


def start_stages(options, initial: NDArray | None, initial_omega: float | None) -> list[StartStage]:
    """The stages of a solve with these options, in order.

    Examples
    --------
    >>> from hbtool.solvers.hb.solve import HBOptions
    >>> from hbtool.solvers.hb.start import start_stages
    >>> [s.name for s in start_stages(HBOptions(), None, None)]
    ['static', 'time']
    >>> [s.name for s in start_stages(HBOptions(start="time"), None, None)]
    ['time']
    >>> import numpy as np
    >>> [s.name for s in start_stages(HBOptions(), np.zeros((1, 3)), 1.0)]
    ['given', 'smoothed', 'stepped']
    """
    if initial is not None:
        stages = [StartStage("given", _given, _newton_failed), StartStage("smoothed", _smoothed, _newton_failed)]
        if initial_omega is not None and np.isfinite(initial_omega) and initial_omega > 0:
            stages.append(StartStage("stepped", _stepped, _newton_failed))
        return stages
    if options.start == "time":
        return [StartStage("time", _time, _not_accepted)]
    stages = [StartStage("static", _static, _not_accepted)]
    if options.start == "auto":
        stages.append(StartStage("time", _time_after_static, _not_accepted))
    return stages
