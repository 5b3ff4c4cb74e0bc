"""Branch switching at a period doubling: the period-2 branch started from the located
bifurcation along its critical mode, by harmonic balance alone.

At a period doubling of an orbit of period nu T, a Floquet multiplier crosses -1: the
linearisation has a solution of period 2 nu T that changes sign every nu T. In the basis of
twice the period (fundamental omega / 2 nu) the orbit itself has only even harmonics, its
linearisation couples harmonics of equal parity only, and that solution is the null vector
of the odd-harmonic block of the doubled HB Jacobian at the bifurcation: the critical mode
(:func:`critical_mode`, the right singular vector of the smallest singular value of that
block, in the continuation's scaled variables). The new branch leaves the embedded orbit along
it, with no change of the parameter to first order (a pitchfork in the doubled space, whose two
halves are the same orbit shifted by nu T). :func:`switch_period_doubling` takes one
pseudo-arc-length step along the mode from the bifurcation (the parameter free, the step
measured along the mode), so that the corrector finds the period-2 orbit on whichever side of
the bifurcation it exists (super- or subcritical); :func:`continue_period_doubled` continues it
with :func:`hbtool.solvers.hb.continuation.continue_periodic` until the range ends or its odd
harmonics vanish, where it rejoins the orbit of period nu T at a second period doubling. A
period doubling of the new branch is switched at in the same way (nu -> 2 nu: a cascade).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from hbtool.exceptions import ModelError
from hbtool.solvers.continuation import ContinuationOptions
from hbtool.solvers.hb.continuation import FrequencyParameter, HBBranch, continue_periodic
from hbtool.solvers.hb.residual import HBProblem
from hbtool.status import Status

#: Steps along the critical mode tried in turn, in the scaled variables (relative to the
#: orbit's own size there): the first whose corrected point keeps odd harmonics is the start
#: (B-coast at its period doubling near 2927 r/min: 0.02 and more do not converge, 0.01 does).
SWITCH_STEPS = (0.01, 0.003, 0.03, 0.1)

#: A start whose parameter moved by more than this fraction from the given point is not the
#: branch that bifurcates there (the corrector, with the parameter free, found another one).
MAX_SWITCH_SHIFT = 1e-2

#: An orbit of the doubled basis whose odd harmonics are below this fraction of its norm (in
#: the scaled variables) is the orbit of the original period (the new branch rejoined it).
ODD_FLOOR = 1e-5


def embed_doubled(coefficients: NDArray) -> NDArray:
    """Coefficients (n, 2H + 1) of an orbit in the basis of twice its period (n, 4H + 1):
    harmonic k goes to harmonic 2k, the odd harmonics are zero.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.hb.switching import embed_doubled
    >>> embed_doubled(np.array([[1.0, 2.0, 3.0]])).tolist()     # 1 + 2 cos t + 3 sin t
    [[1.0, 0.0, 0.0, 2.0, 3.0]]
    """
    c = np.asarray(coefficients, float)
    h = (c.shape[-1] - 1) // 2
    out = np.zeros((*c.shape[:-1], 4 * h + 1))
    out[..., 0] = c[..., 0]
    k = np.arange(1, h + 1)
    out[..., 4 * k - 1] = c[..., 2 * k - 1]  # a_k -> a_2k
    out[..., 4 * k] = c[..., 2 * k]  # b_k -> b_2k
    return out


def odd_harmonics(problem: HBProblem) -> NDArray[np.bool_]:
    """Mask of the retained unknowns of ``problem`` that belong to odd harmonics of its basis.

    Examples
    --------
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> from hbtool.solvers.hb.switching import odd_harmonics
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> odd_harmonics(HBProblem(osc, harmonics=2)).tolist()     # a0, a1, b1, a2, b2
    [False, True, True, False, False]
    """
    p = problem.basis.n_coef
    k = np.zeros(p, int)
    k[1:] = (np.arange(1, p) + 1) // 2
    return np.tile(k % 2 == 1, problem.n_retained)


def doubled_problem(problem: HBProblem) -> HBProblem:
    """``problem`` in the basis of twice its period (2H harmonics of omega / 2, twice the samples).

    Examples
    --------
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.switching import doubled_problem
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> p2 = doubled_problem(HBProblem(osc, harmonics=3, samples=16))
    >>> p2.harmonics, p2.basis.samples, p2.subharmonic
    (6, 32, 2)
    """
    return replace(problem, harmonics=2 * problem.harmonics, samples=2 * problem.basis.samples,
                   subharmonic=2 * problem.subharmonic)  # fmt: skip


def doubled_parameter(parameter: FrequencyParameter) -> FrequencyParameter:
    """The same frequency parameter on the problem of twice the period (2H harmonics of
    omega / 2 nu, twice the samples)."""
    if not isinstance(parameter, FrequencyParameter):
        raise ModelError("branch switching at a period doubling needs a FrequencyParameter (a frequency sweep)")
    return replace(parameter, problem=doubled_problem(parameter.problem))


def _scaled(parameter: FrequencyParameter, x: NDArray, lam: float):
    """The residual of ``parameter`` in variables scaled like the continuation's."""
    prob = parameter.problem
    xs = prob.scale
    fs = prob.force_scale(x, parameter.omega(lam))

    def fun(u: NDArray, mu: float):
        r, jx, jl = parameter.residual(u * xs, mu)
        return r / fs, jx * xs[None, :] / fs[:, None], jl / fs

    return fun, xs


def critical_mode(parameter2: FrequencyParameter, x2: NDArray, lam: float) -> tuple[NDArray, float]:
    """The critical mode of a period doubling: the unit right singular vector (scaled variables)
    of the smallest singular value of the odd-harmonic block of the doubled Jacobian at the
    embedded orbit ``x2`` (retained unknowns of the doubled problem), and that singular value
    (zero at the bifurcation itself)."""
    fun, _ = _scaled(parameter2, x2, lam)
    _, jx, _ = fun(x2 / parameter2.problem.scale, lam)
    odd = odd_harmonics(parameter2.problem)
    _, sv, vt = np.linalg.svd(jx[np.ix_(odd, odd)])
    mode = np.zeros(x2.size)
    mode[odd] = vt[-1]
    return mode, float(sv[-1])


@dataclass(frozen=True, eq=False)
class DoubledStart:
    """The first point of a period-doubled branch.

    Attributes
    ----------
    status : Status
        ``converged``, or ``failed`` when no step along the mode gave an orbit of the new period.
    message : str
    parameter : FrequencyParameter
        On the doubled problem.
    x : ndarray
        Retained unknowns (physical units) of the new orbit.
    lam : float
    mode : ndarray
        The critical mode (scaled variables of the doubled problem).
    singular_value : float
        Smallest singular value of the odd block at the orbit switched from.
    odd_fraction : float
        Norm of the new orbit's odd harmonics over its norm (scaled variables).
    """

    status: Status
    message: str
    parameter: FrequencyParameter
    x: NDArray
    lam: float
    mode: NDArray
    singular_value: float
    odd_fraction: float

    @property
    def success(self) -> bool:
        """The new orbit was found."""
        return self.status == Status.CONVERGED


def odd_fraction(problem2: HBProblem, x2: NDArray) -> float:
    """Norm of the odd harmonics of ``x2`` over its norm (in the problem's unknown scales)."""
    u = np.asarray(x2, float) / problem2.scale
    return float(np.linalg.norm(u[odd_harmonics(problem2)]) / max(np.linalg.norm(u), 1e-300))


def switch_period_doubling(
    parameter: FrequencyParameter,
    x: NDArray,
    lam: float,
    steps: tuple[float, ...] = SWITCH_STEPS,
    tol: float = 1e-8,
    max_iter: int = 15,
) -> DoubledStart:
    """Start the period-doubled branch at a located period doubling.

    Parameters
    ----------
    parameter : FrequencyParameter
        Of the branch that doubles (any subharmonic order nu).
    x : ndarray
        Its retained unknowns (physical units) at the bifurcation (e.g. a located
        ``period-doubling`` special point of :func:`continue_periodic`).
    lam : float
        The bifurcation's parameter value.
    steps : tuple of float
        Steps along the critical mode, relative to the orbit's norm in scaled variables.
    tol, max_iter : float, int
        Newton tolerance (max |scaled residual|) and iterations of the corrector.

    Returns
    -------
    DoubledStart
        Never raises on a numerical outcome.
    """
    par2 = doubled_parameter(parameter)
    p2 = par2.problem
    om = parameter.omega(lam)
    x2 = p2.reduce(embed_doubled(parameter.problem.expand(np.asarray(x, float), om)))
    mode, sv = critical_mode(par2, x2, lam)
    fun, xs = _scaled(par2, x2, lam)
    u0 = x2 / xs
    size = max(float(np.linalg.norm(u0)), 1e-300)
    tried = []
    for step in steps:
        ds = step * size
        u, mu = u0 + ds * mode, float(lam)
        ok = False
        for _ in range(max_iter):
            r, jx, jl = fun(u, mu)
            res = np.append(r, mode @ (u - u0) - ds)
            if np.all(np.isfinite(res)) and np.max(np.abs(res)) < tol:
                ok = True
                break
            jac = np.block([[jx, jl[:, None]], [mode[None, :], np.zeros((1, 1))]])
            try:
                d = np.linalg.solve(jac, -res)
            except np.linalg.LinAlgError:
                break
            if not np.all(np.isfinite(d)):
                break
            u, mu = u + d[:-1], mu + float(d[-1])
        frac = odd_fraction(p2, u * xs) if ok else math.nan
        tried.append(f"step {step:g}: " + (f"odd fraction {frac:.2g} at {mu:.6g}" if ok else "no convergence"))
        if ok and frac > ODD_FLOOR and abs(mu - lam) > MAX_SWITCH_SHIFT * abs(lam):
            tried[-1] += " (too far from the given point: it is not a period doubling)"
        elif ok and frac > ODD_FLOOR:
            return DoubledStart(Status.CONVERGED, "; ".join(tried), par2, u * xs, mu, mode, sv, frac)
    return DoubledStart(
        Status.FAILED, "no orbit of the doubled period: " + "; ".join(tried), par2, x2, lam, mode, sv, 0.0
    )


def _outward(start: DoubledStart) -> float:
    """d lam of the branch's tangent at the start, oriented away from the bifurcation (its
    component along the critical mode positive): the side of the range to continue towards."""
    fun, xs = _scaled(start.parameter, start.x, start.lam)
    _, jx, jl = fun(start.x / xs, start.lam)
    n = jx.shape[0]
    jac = np.block([[jx, jl[:, None]], [start.mode[None, :], np.zeros((1, 1))]])
    rhs = np.zeros(n + 1)
    rhs[-1] = 1.0
    try:
        t = np.linalg.solve(jac, rhs)
    except np.linalg.LinAlgError:
        return 1.0
    return float(t[-1]) if np.isfinite(t[-1]) else 1.0


@dataclass(frozen=True, eq=False)
class DoubledBranch:
    """A period-doubled branch traced from its bifurcation.

    Attributes
    ----------
    start : DoubledStart
    branch : HBBranch or None
        The continuation from the start (None when the switch failed); its ``subharmonic``
        is twice the original's.
    inward : HBBranch or None
        From the start back towards the bifurcation, until it passes through the orbit it
        doubled from there (the stretch the first step jumped over); first point the start.
    rejoin : (float, float) or None
        The parameter values of the two points between which the branch passed through the
        orbit it doubled from (its odd harmonics changed sign: a second period doubling of that
        orbit; see :attr:`rejoin_lam`); the branch's last point is then the same orbit as one
        before it, shifted by the original period.
    """

    start: DoubledStart
    branch: HBBranch | None
    rejoin: tuple[float, float] | None
    inward: HBBranch | None = None

    @property
    def rejoin_lam(self) -> float | None:
        """Where it rejoins: the branch passes through the orbit it doubled from at an extreme of
        lam, so the fold the continuation located between the two points of ``rejoin`` (their
        midpoint when none was located)."""
        if self.rejoin is None or self.branch is None:
            return None
        n = self.branch.lam.size
        folds = [p.lam for p in self.branch.special_points if p.kind == "fold" and p.index >= n - 2]
        return float(folds[-1]) if folds else 0.5 * (self.rejoin[0] + self.rejoin[1])

    @property
    def status(self) -> Status:
        """The start's failure, ``stopped`` at a rejoin, else the continuation's status."""
        if self.branch is None:
            return self.start.status if not self.start.success else Status.FAILED
        if self.inward is not None and self.inward.status == Status.INTERRUPTED:
            return Status.INTERRUPTED
        return self.branch.status

    @property
    def message(self) -> str:
        """What the branch did."""
        if self.branch is None:
            return self.start.message
        if self.rejoin is not None:
            return f"rejoined the orbit it doubled from at {self.rejoin_lam:.6g}"
        return self.branch.message


def continue_period_doubled(
    parameter: FrequencyParameter,
    x: NDArray,
    lam: float,
    lam_bounds: tuple[float, float],
    options: ContinuationOptions | None = None,
    **continuation: object,
) -> DoubledBranch:
    """Switch at a period doubling (:func:`switch_period_doubling`) and continue the new branch
    from there, within ``lam_bounds``, until it leaves them or passes through the orbit it
    doubled from (a rejoin: its odd harmonics change sign from one point to the next).

    ``continuation`` goes to :func:`continue_periodic` (``stability``, ``stability_method``,
    ``events``, ...).

    Examples
    --------
    The Duffing oscillator with a static load q'' + 0.05 q' + q + q^3 = 0.5 + 2 cos(omega t)
    doubles its period between omega = 1.307 and 1.416: from the first doubling the period-2
    branch is traced (through its own folds) until it rejoins at the second.

    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.continuation import FrequencyParameter, continue_periodic
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> from hbtool.solvers.hb.solve import solve_periodic
    >>> from hbtool.solvers.hb.switching import continue_period_doubled
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.05]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 1.0),),
    ...                            excitation=HarmonicExcitation([0.5], [[2.0]], [[0.0]]))
    >>> par = FrequencyParameter(HBProblem(duffing, harmonics=15))
    >>> t = continue_periodic(par, par.problem.reduce(solve_periodic(duffing, 1.2, harmonics=15).coefficients),
    ...                       1.2, 1.5, stability_method="sampled-monodromy")
    >>> pd = [p for p in t.special_points if p.kind == "period-doubling"]
    >>> [round(float(p.lam), 3) for p in pd]
    [1.307, 1.416]
    >>> doubled = continue_period_doubled(par, pd[0].x, pd[0].lam, (1.2, 1.5), stability_method="sampled-monodromy")
    >>> doubled.start.success, doubled.branch.subharmonic, str(doubled.status)
    (True, 2, 'stopped')
    >>> bool(abs(doubled.rejoin_lam - pd[1].lam) < 1e-3)     # at the second period doubling
    True
    """
    start = switch_period_doubling(parameter, x, lam)
    if not start.success:
        return DoubledBranch(start, None, None)
    p2 = start.parameter.problem
    lo, hi = min(lam_bounds), max(lam_bounds)
    if not lo <= start.lam <= hi:
        return DoubledBranch(start, None, None)
    end = hi if _outward(start) > 0 else lo
    odd = odd_harmonics(p2)
    seen: dict[str, object] = {"prev": None, "lam": None, "rejoin": None}

    def rejoined(i: int, mu: float, xx: NDArray) -> bool:
        part = (np.asarray(xx, float) / p2.scale)[odd]
        prev = seen["prev"]
        seen["prev"], lam_prev, seen["lam"] = part, seen["lam"], mu
        if prev is not None and float(part @ prev) < 0:
            seen["rejoin"] = (min(lam_prev, mu), max(lam_prev, mu))
            return True
        return False

    # the new branch may fold back past the bifurcation: the whole range bounds it, not its start
    opt = replace(options or ContinuationOptions(), lam_bounds=(lo, hi))
    br = continue_periodic(start.parameter, start.x, start.lam, end, opt, state_callback=rejoined, **continuation)
    rejoin = seen["rejoin"]
    # back from the start to the bifurcation: the stretch the switching step jumped over
    inward = None
    back_end = lo if end == hi else hi
    if start.lam != back_end and br.status != Status.INTERRUPTED:
        seen.update(prev=None, lam=None, rejoin=None)
        # steps below the start's distance from the orbit it doubled from (its odd part), so
        # that the continuation does not jump across that orbit to the shifted copy
        odd_norm = float(np.linalg.norm((start.x / p2.scale)[odd]))
        small = min(opt.ds_max, max(opt.ds_min, 0.25 * odd_norm))
        # what is left of the wall-time budget after the outward run, not the whole budget again
        left = max(opt.max_wall_time - float(br.result.wall_time_s), 1e-3)
        inward = continue_periodic(
            start.parameter,
            start.x,
            start.lam,
            back_end,
            replace(opt, ds=min(opt.ds, small), ds_max=small, max_wall_time=left),
            state_callback=rejoined,
            **continuation,
        )
    return DoubledBranch(start, br, rejoin, inward)


#: A period doubling within this fraction of the parameter from where a sibling branch
#: rejoined their parent is that branch's other end: it is not switched at twice.
SAME_DOUBLING_REL = 1e-3


@dataclass(frozen=True, eq=False)
class CascadeBranch:
    """One branch of a period-doubling cascade (:func:`continue_cascade`).

    Attributes
    ----------
    parent : int
        Index, in the cascade's list, of the branch it doubled from; -1 for the orbit the
        cascade started on.
    from_lam : float
        The period doubling it was switched at.
    doubled : DoubledBranch
    """

    parent: int
    from_lam: float
    doubled: DoubledBranch

    @property
    def period_multiple(self) -> int:
        """Its period in periods of the excitation (2, 4, ...)."""
        return int(self.doubled.start.parameter.problem.subharmonic)


def _doublings(d: DoubledBranch) -> list:
    """The period doublings located on a doubled branch (outward and inward), by parameter."""
    pts = []
    for br in (d.branch, d.inward):
        if br is not None:
            pts += [p for p in br.special_points if p.kind == "period-doubling" and p.x is not None]
    return pts


def continue_cascade(
    parameter: FrequencyParameter,
    x: NDArray,
    lam: float,
    lam_bounds: tuple[float, float],
    options: ContinuationOptions | None = None,
    max_period_multiple: int = 4,
    level_options=None,
    **continuation: object,
) -> list[CascadeBranch]:
    """From a period doubling of an orbit, the doubled branch (:func:`continue_period_doubled`)
    and, at every period doubling located on it, the branch of twice its period, and so on up
    to ``max_period_multiple`` times the excitation period (a cascade: nu = 2, 4, ...).

    The wall-time budget of ``options`` is shared: each branch gets what is left of it.
    ``level_options(parameter2)``, when given, returns extra keyword arguments for the
    continuation of the branch whose doubled parameter is ``parameter2`` (sample counts of
    the stability method, events of its problem), on top of ``continuation``.

    Returns
    -------
    list of CascadeBranch
        In the order traced (parents before their children).

    Examples
    --------
    The twin-well Duffing oscillator q'' + 0.15 q' - q + q^3 = 0.3 cos(omega t): below
    omega = 1.372 its in-well orbit doubles, below 1.335 the period-2 orbit doubles again
    (period 4; the time domain from rest shows period 2 at 1.34 and period 4 at 1.332).

    >>> import numpy as np
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.continuation import FrequencyParameter, continue_periodic
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> from hbtool.solvers.hb.solve import solve_periodic
    >>> from hbtool.solvers.hb.switching import continue_cascade
    >>> well = MechanicalSystem(mass=[[1.0]], damping=[[0.15]], stiffness=[[-1.0]],
    ...                         elements=(CubicSpring([1.0], 1.0),),
    ...                         excitation=HarmonicExcitation([0.0], [[0.3]], [[0.0]]))
    >>> start = np.zeros((1, 41)); start[0, 0] = 1.0                 # in the right-hand well
    >>> sol = solve_periodic(well, 1.45, harmonics=20, initial=start)
    >>> par = FrequencyParameter(HBProblem(well, harmonics=20))
    >>> t = continue_periodic(par, par.problem.reduce(sol.coefficients), 1.45, 1.32,
    ...                       stability_method="sampled-monodromy")
    >>> (pd,) = [p for p in t.special_points if p.kind == "period-doubling"]
    >>> cascade = continue_cascade(par, pd.x, pd.lam, (1.32, 1.45), stability_method="sampled-monodromy")
    >>> [(c.parent, c.period_multiple, round(c.from_lam, 3)) for c in cascade]
    [(-1, 2, 1.372), (0, 4, 1.335)]
    """
    opt = options or ContinuationOptions()
    t_end = time.perf_counter() + opt.max_wall_time if math.isfinite(opt.max_wall_time) else math.inf
    out: list[CascadeBranch] = []
    queue = [(-1, parameter, np.asarray(x, float), float(lam))]
    while queue:
        parent, par, xx, at = queue.pop(0)
        if any(
            c.parent == parent
            and c.doubled.rejoin_lam is not None
            and abs(c.doubled.rejoin_lam - at) <= SAME_DOUBLING_REL * abs(at)
            for c in out
        ):
            continue
        left = t_end - time.perf_counter()
        if left <= 0:
            break
        kw = dict(continuation)
        if level_options is not None:
            kw.update(level_options(doubled_parameter(par)))
        run_opt = replace(opt, max_wall_time=left) if math.isfinite(left) else opt
        d = continue_period_doubled(par, xx, at, lam_bounds, run_opt, **kw)
        out.append(CascadeBranch(parent, at, d))
        if d.status == Status.INTERRUPTED:
            break
        if d.branch is not None and 2 * int(d.branch.subharmonic) <= max_period_multiple:
            me = len(out) - 1
            queue += [(me, d.start.parameter, p.x, float(p.lam)) for p in _doublings(d)]
    return out
