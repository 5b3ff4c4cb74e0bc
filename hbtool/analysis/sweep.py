"""Engine-speed sweeps of a driveline case: HB continuation, stability, rattle bands.

Method (what every result states in its attributes):

- **Laws.** The contact laws of both meshes are the paper's exact piecewise-linear law
  (``contact_width = 0``, default) or a softplus of the stated width. The clutch friction
  switches tanh(s_C d1') are evaluated at the rate scale ``friction_rate`` (alpha = 0.1:
  switch ten times wider, still far narrower than one AFT sample of d1'): with the raw
  switch the AFT residual is a staircase in the unknowns (sub-sample switching) and the
  corrector crawls. Measured at B-WOT 1800 r/min, H = 128: alpha = 0.1 moves the mesh P-P
  deflections by 0.1 % and the P-P accelerations by 2 %; the spot checks of
  ``validation/sweep_checks.py`` compare with the time domain on the paper's law.
  Contact smoothing is *not* negligible for the unloaded pair: its drag load presses it
  onto the drive flank by only ~1.4e-7 m and at B-WOT 1800 r/min it stays in contact by
  8e-9 m, so a width of 5e-8 m already turns "no impact" into "single-sided". Where a pair
  clearly rattles (it leaves a flank it touches by > 5 % of b/2) that width is harmless and
  the exact law is what stalls the continuation: there the sweep switches to the smoothed
  impact law (``impact_width``) and back to the exact law by a Newton polish before grazing.
- **Continuation.** Pseudo-arc-length in r/min (:func:`hbtool.solvers.hb.continuation.
  continue_periodic`), kinks of the piecewise-smooth branch (contact onset) accepted.
- **Bridging.** Where the step collapses (the exact contact law near grazing, or where
  impacts switch pattern) the sweep does not stop: the next speed a few r/min on is
  solved directly from the last point (:func:`hbtool.solvers.hb.check.solve_periodic`
  with its smoothing homotopy and speed sub-stepping) and a new continuation segment
  starts there. The gap is recorded (``segment`` per point, ``gaps`` attribute); a fold
  inside a gap is not located.
- **Convergence in H.** Every point carries the truncation residual: the solution padded
  to 2H satisfies the 2H equations to this scaled residual. At ``check_points`` points
  spread over the sweep the solution is re-solved at 2H and its P-P deflections and impact
  types compared (``h_check_*`` attributes).
- **Stability.** Hill's method on a perturbation basis of ``stability_harmonics``
  harmonics at the same N samples (the orbit's full derivatives, a truncated perturbation).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
import xarray as xr

from hbtool.driveline.metrics import MESHES, clutch_torque_range, mesh_metrics
from hbtool.eom.driveline import DrivelineModel, driveline_model
from hbtool.eom.elements import Backlash, smoothed_contacts
from hbtool.exceptions import ModelError
from hbtool.results.branch import IMPACT_CODES, IMPACT_FLAG_ATTRS, bands, branch_dataset
from hbtool.solvers.continuation import ContinuationOptions, SpecialPoint
from hbtool.solvers.hb.basis import HarmonicBasis
from hbtool.solvers.hb.continuation import FrequencyParameter, continue_periodic
from hbtool.solvers.hb.floquet import floquet_of
from hbtool.solvers.hb.guess import warmup_guess
from hbtool.solvers.hb.laws import rate_scaled
from hbtool.solvers.hb.post import orbit
from hbtool.solvers.hb.residual import HBProblem
from hbtool.solvers.hb.solve import solve_periodic
from hbtool.solvers.stability import UNIT_CIRCLE_TOL
from hbtool.status import Status

#: An orbit "clearly rattles" (and may use the smoothed impact law) when it leaves a flank it
#: touches by more than this fraction of b/2 (2.5e-6 m on the paper's gears, 50 smoothing
#: widths): drag-loaded contact stays within ~1e-7 m of the flank.
IMPACT_LAW_CLEARANCE = 0.05
#: Time-domain warm-up [periods] of the last-resort cold start of a bridge.
LONG_WARMUP_PERIODS = 200

#: Continuation options of a sweep, in the scaled variables of :func:`continue_periodic`
#: (unknowns / coordinate scales, r/min / start speed); chosen on B-WOT at H = 128.
SWEEP_CONTINUATION = ContinuationOptions(
    ds=0.01,
    ds_min=1e-4,
    ds_max=0.5,
    max_steps=3000,
    newton_tol=1e-7,
    newton_max_iter=15,
    target_iterations=6,
    max_correction=0.5,
)


@dataclass(frozen=True)
class SweepOptions:
    """Options of :func:`sweep_case` (validated at construction).

    Parameters
    ----------
    harmonics : int
        H of the continuation (of the firing frequency).
    samples : int, optional
        AFT samples N (default 32 H: impacting orbits of the unloaded gear need far more
        samples than harmonics, and the Jacobian cost grows only like N log N).
    friction_rate : float
        Rate scale alpha of the clutch friction switches (1: the paper's s_C).
    contact_width : float
        Softplus width of both contact laws relative to the half backlash (0: exact).
    impact_width : float
        Softplus width (relative to b/2) of both contact laws on stretches where a pair
        clearly rattles (0: the exact law there too). Where a continuation segment on the
        exact law stops at an orbit that leaves a flank it touches by more than
        :data:`IMPACT_LAW_CLEARANCE` b/2, the sweep continues on this smoothed law while
        that holds, then returns to the exact law by a Newton polish (:func:`solve_periodic`
        from the smoothed orbit) and records how much the polish changed the P-P
        deflections (``law_switches`` attribute); every point says its law
        (``contact_width`` variable). Band edges (grazing) are always on the exact law.
    stability : bool
        Hill's method at every point, period-doubling / Neimark-Sacker detection.
    stability_harmonics : int
        Harmonics of the Hill perturbation basis.
    bridge_steps : tuple of float
        Speed offsets [r/min] tried in turn when a continuation segment stops early.
    max_segments : int
        Continuation segments at most (bridges + 1).
    check_points : int
        Points re-solved at 2H for the convergence check in H (0: none).
    spot_checks : int
        Time-domain spot checks: the short validator (:func:`hbtool.solvers.hb.check.
        orbit_check`, ``spot_check_periods`` periods on the paper's laws, started on the HB
        orbit) at the middle of every rattle band of either pair and at this many points
        spread over the sweep (0: none).
    spot_check_periods : int
        Periods of each spot check's time-domain run.
    max_wall_time : float
        Budget [s] of the whole sweep (cold start and tracing; the post-processing of the
        points is not cut): beyond it the sweep ends "partial" with every point traced.
    escalate_harmonics : bool
        Where neither a bridge nor a cold start at H converges, try the cold start at 2H
        and trace on at 2H from there (the double-sided rattle of the coast cases near
        1000 r/min: H = 128 spans only 4.3 kHz at the 33 Hz firing frequency there, and its
        orbit fails the time-domain guard, while H = 256 passes it). Every point says its
        H (``harmonics`` variable).
    continuation : ContinuationOptions

    Examples
    --------
    >>> from hbtool.analysis.sweep import SweepOptions
    >>> o = SweepOptions(harmonics=64)
    >>> o.time_samples, o.impact_width, o.friction_rate
    (2048, 0.001, 0.1)
    >>> try:
    ...     SweepOptions(harmonics=0)
    ... except ValueError as exc:
    ...     print(exc)
    harmonics must be an integer >= 1, got 0
    """

    harmonics: int = 128
    samples: int | None = None
    friction_rate: float = 0.1
    contact_width: float = 0.0
    impact_width: float = 1e-3
    stability: bool = True
    stability_harmonics: int = 16
    bridge_steps: tuple[float, ...] = (2.0, 5.0, 10.0, 25.0, 50.0)
    max_segments: int = 200
    check_points: int = 4
    spot_checks: int = 0
    spot_check_periods: int = 3
    max_wall_time: float = math.inf
    escalate_harmonics: bool = True
    continuation: ContinuationOptions = field(default_factory=lambda: SWEEP_CONTINUATION)

    def __post_init__(self) -> None:
        if int(self.harmonics) != self.harmonics or self.harmonics < 1:
            raise ModelError(f"harmonics must be an integer >= 1, got {self.harmonics!r}")
        if self.samples is not None and (int(self.samples) != self.samples or self.samples < 2 * self.harmonics + 1):
            raise ModelError(f"samples must be an integer >= 2 H + 1 = {2 * self.harmonics + 1}, got {self.samples!r}")
        if not (math.isfinite(self.friction_rate) and 0 < self.friction_rate <= 1):
            raise ModelError(f"friction_rate must be in (0, 1], got {self.friction_rate!r}")
        if not (math.isfinite(self.contact_width) and 0 <= self.contact_width < 1):
            raise ModelError(f"contact_width must be in [0, 1) (relative to b/2), got {self.contact_width!r}")
        if not (math.isfinite(self.impact_width) and 0 <= self.impact_width < 1):
            raise ModelError(f"impact_width must be in [0, 1) (relative to b/2), got {self.impact_width!r}")
        if self.stability_harmonics < 1:
            raise ModelError(f"stability_harmonics must be >= 1, got {self.stability_harmonics!r}")
        if not self.bridge_steps or any(not (math.isfinite(s) and s > 0) for s in self.bridge_steps):
            raise ModelError(f"bridge_steps must be positive speeds [r/min], got {self.bridge_steps!r}")
        if self.max_segments < 1 or self.check_points < 0 or self.spot_checks < 0 or self.spot_check_periods < 1:
            raise ModelError("max_segments and spot_check_periods must be >= 1, check_points and spot_checks >= 0")
        if not (isinstance(self.max_wall_time, (int, float)) and self.max_wall_time > 0):
            raise ModelError(f"max_wall_time must be > 0 [s], got {self.max_wall_time!r}")

    @property
    def time_samples(self) -> int:
        """N actually used."""
        return int(self.samples) if self.samples is not None else 32 * int(self.harmonics)


@dataclass(frozen=True, eq=False)
class SweepResult:
    """An engine-speed sweep.

    Attributes
    ----------
    dataset : xarray.Dataset
        Dims ``point`` (sweep order) and ``mesh``; see :func:`sweep_dataset`.
    status : str
        ``"complete"`` (the whole range, possibly with bridged gaps), ``"partial"`` (stopped
        early: see message), ``"interrupted"`` or ``"failed"`` (no point at all).
    message : str
    wall_time_s : float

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
    """

    dataset: xr.Dataset
    status: str
    message: str
    wall_time_s: float

    @property
    def success(self) -> bool:
        """True when the whole range was covered."""
        return self.status == "complete"


def sweep_system(model: DrivelineModel, options: SweepOptions, width: float | None = None):
    """The driveline system with the sweep's laws (friction rate, contact width; ``width``
    [m] overrides the options' contact width, 0 for the exact law).

    Examples
    --------
    >>> from hbtool.analysis.sweep import SweepOptions, sweep_system
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.eom.driveline import driveline_model
    >>> model = driveline_model(load_vehicle().case("B", "wot"))
    >>> [e.law_type for e in sweep_system(model, SweepOptions()).elements[1:]]
    ['exact', 'exact']
    >>> [e.law_type for e in sweep_system(model, SweepOptions(), width=5e-8).elements[1:]]
    ['softplus', 'softplus']
    """
    els = rate_scaled(model.system.elements, options.friction_rate)
    w = options.contact_width * 0.5 * model.case.driveline.mesh.backlash if width is None else width
    if w > 0:
        els = smoothed_contacts(els, w)
    return replace(model.system, elements=tuple(els))


@dataclass(frozen=True, eq=False)
class _Law:
    """One contact law of a sweep: its system, HB problem and continuation parameter."""

    system: Any
    problem: HBProblem
    param: FrequencyParameter
    width: float  # softplus width [m], 0: exact

    @classmethod
    def build(
        cls,
        model: DrivelineModel,
        opt: SweepOptions,
        factor: float,
        width: float | None = None,
        harmonics: int | None = None,
    ) -> _Law:
        sysw = sweep_system(model, opt, width)
        h = int(opt.harmonics) if harmonics is None else int(harmonics)
        prob = HBProblem(sysw, harmonics=h, samples=_samples_at(opt, h))
        w = opt.contact_width * 0.5 * model.case.driveline.mesh.backlash if width is None else width
        return cls(sysw, prob, FrequencyParameter(prob, factor), float(w))


def _samples_at(opt: SweepOptions, harmonics: int) -> int:
    """AFT samples at H: the options' N scaled with H (the same samples per harmonic)."""
    return opt.time_samples * int(harmonics) // int(opt.harmonics)


class _Laws:
    """The sweep's exact and smoothed-impact laws, built once per H."""

    def __init__(self, model: DrivelineModel, opt: SweepOptions, factor: float) -> None:
        self.model, self.opt, self.factor = model, opt, factor
        self._cache: dict[int, tuple[_Law, _Law | None]] = {}

    def at(self, harmonics: int) -> tuple[_Law, _Law | None]:
        h = int(harmonics)
        if h not in self._cache:
            opt, model = self.opt, self.model
            exact = _Law.build(model, opt, self.factor, harmonics=h)
            smooth = None
            if opt.impact_width > 0 and opt.contact_width == 0:
                smooth = _Law.build(
                    model, opt, self.factor, opt.impact_width * 0.5 * model.case.driveline.mesh.backlash, harmonics=h
                )
            self._cache[h] = (exact, smooth)
        return self._cache[h]


def _impacting(problem: HBProblem, x: np.ndarray, clearance: float) -> bool:
    """True when some contact element's orbit touches a flank and also leaves it by more
    than ``clearance`` (relative to the gap): a clear single- or double-sided rattle, from
    the retained unknowns ``x`` in physical units. Drag-loaded contact and near-grazing
    orbits (the cases a smoothed law misclassifies) are not."""
    b = problem.basis
    q = np.asarray(x, float).reshape(problem.n_retained, b.n_coef)
    z = b.synthesize(problem.element_directions @ q)
    for i, e in enumerate(problem.system.elements):
        if not isinstance(e, Backlash):
            continue
        g, c = e.gap, clearance * e.gap
        lo, hi = float(z[i].min()), float(z[i].max())
        if (hi > g and lo < g - c) or (lo < -g and hi > -g + c):
            return True
    return False


def sweep_law_width(model: DrivelineModel, options: SweepOptions, coefficients: np.ndarray) -> float:
    """Softplus width [m] of the contact laws the sweep uses on the orbit ``coefficients``
    (shape (n, 2H + 1)): the impact law's where a pair clearly rattles (leaves a flank it
    touches by more than :data:`IMPACT_LAW_CLEARANCE` b/2), else the options' contact width.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.analysis.sweep import SweepOptions, sweep_law_width
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.eom.driveline import driveline_model
    >>> from hbtool.solvers.hb.guess import static_guess
    >>> model = driveline_model(load_vehicle().case("B", "wot"))
    >>> at_rest = np.zeros((model.system.n_dof, 25))
    >>> at_rest[:, 0] = static_guess(model.system)       # static state: both pairs on a flank, no rattle
    >>> sweep_law_width(model, SweepOptions(harmonics=12), at_rest)
    0.0
    """
    c = np.asarray(coefficients, float)
    exact = _Law.build(model, options, 1.0, harmonics=(c.shape[1] - 1) // 2)
    if (
        options.impact_width > 0
        and options.contact_width == 0
        and _impacting(exact.problem, exact.problem.reduce(c), IMPACT_LAW_CLEARANCE)
    ):
        return options.impact_width * 0.5 * model.case.driveline.mesh.backlash
    return exact.width


def _mesh_metrics(system, coefficients, omega, half_gap, samples):
    o = orbit(system, coefficients, omega, 1, samples)
    met = mesh_metrics(system, o.q, o.qddot, periods=1.0, periodic=True)
    met["clutch_torque"] = clutch_torque_range(system, o)
    return met


def _truncation_residual(problem2: HBProblem, coefficients, omega) -> float:
    c = np.zeros((coefficients.shape[0], problem2.basis.n_coef))
    k = min(c.shape[1], coefficients.shape[1])
    c[:, :k] = coefficients[:, :k]
    x = problem2.reduce(c)
    r, _, _ = problem2.residual(x, omega, jacobian=False)
    return float(np.max(np.abs(r / problem2.force_scale(x, omega))))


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
    opt = options or SweepOptions()
    for name, v in (("rpm_start", rpm_start), ("rpm_end", rpm_end)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ModelError(f"{name} must be a positive engine speed [r/min], got {v!r}")
    if rpm_start == rpm_end:
        raise ModelError(f"the engine-speed range is empty ({rpm_start} to {rpm_end} r/min)")
    if case.torque_map is not None:
        raise ModelError(
            "sweeps with an engine torque map vary the excitation amplitude with speed; "
            "not supported by the frequency continuation yet (use the held torque)"
        )
    model = driveline_model(case.at_rpm(float(rpm_start)))
    h, n = int(opt.harmonics), opt.time_samples
    factor = model.firing_omega / float(rpm_start)  # firing omega per r/min
    laws = _Laws(model, opt, factor)
    sysw = laws.at(h)[0].system
    tol = opt.continuation.newton_tol  # direct solves to the corrector's tolerance

    acc = _Trace()
    status, message = "complete", "reached the end of the range"
    interrupted = False
    try:
        if initial is not None:
            sol = solve_periodic(sysw, factor * rpm_start, harmonics=h, samples=n, initial=initial, tol=tol)
            r0 = float(rpm_start)
        else:
            # cold start at the start speed; failing that at the condition's reference speed
            # and at points across the range, then trace from there towards both ends
            cands = [float(rpm_start)]
            ref = float(case.operating.rpm)
            lo, hi = min(rpm_start, rpm_end), max(rpm_start, rpm_end)
            if lo < ref < hi:
                cands.append(ref)
            cands += [float(x) for x in np.linspace(rpm_start, rpm_end, 6)[1:]]
            tried = []
            for r0 in dict.fromkeys(cands):
                sol = solve_periodic(sysw, factor * r0, harmonics=h, samples=n, validate=True, tol=tol)
                tried.append(f"{r0:.0f} r/min: {sol.status}")
                if sol.success:
                    break
            if not sol.success and time.perf_counter() - t0 < opt.max_wall_time:
                # last resort, as for a bridge: a long time-domain run at the start speed,
                # then HB at H and 2H (the sweep then runs at the H that converged)
                r0 = float(rpm_start)
                sol = _long_warmup_start(laws, opt, factor * r0, h, tol, t0 + opt.max_wall_time)
                tried.append(
                    f"{r0:.0f} r/min after {LONG_WARMUP_PERIODS} time-domain periods at H = "
                    f"{' and '.join(str(x) for x in _escalation(opt, h))}: {sol.status}"
                )
                if sol.success:
                    h = sol.harmonics
        if not sol.success:
            return _finish(
                case,
                opt,
                model,
                _Trace(),
                [],
                "failed",
                "no periodic solution found to start from (" + "; ".join(tried) + ")",
                t0,
                labels=labels,
            )
        if r0 != float(rpm_start):
            back = _Trace()
            st, msg = _trace(
                back,
                laws,
                opt,
                factor,
                r0,
                float(rpm_start),
                sol.coefficients,
                h,
                progress,
                tol,
                t0 + opt.max_wall_time,
            )
            acc.extend_reversed(back)
            if st != "complete":
                status, message = st, msg + " (tracing from the start point back to the range start)"
        if status != "interrupted":
            fwd = _Trace()
            st, msg = _trace(
                fwd, laws, opt, factor, r0, float(rpm_end), sol.coefficients, h, progress, tol, t0 + opt.max_wall_time
            )
            acc.extend(fwd, skip_first=r0 != float(rpm_start))
            if st != "complete":
                status, message = st, msg
        interrupted = status == "interrupted"
    except KeyboardInterrupt:
        interrupted = True
        status, message = "interrupted", "interrupted"
    return _finish(
        case,
        opt,
        model,
        acc,
        acc.segment_msgs,
        status,
        message,
        t0,
        interrupted=interrupted,
        factor=factor,
        labels=labels,
    )


class _Trace:
    """Points of a sweep by continuation segment (in tracing order)."""

    def __init__(self) -> None:
        self.rpm: list[np.ndarray] = []
        self.coef: list[np.ndarray] = []
        self.stable: list[np.ndarray] = []
        self.maxmu: list[np.ndarray] = []
        self.res: list[np.ndarray] = []
        self.arc: list[np.ndarray] = []
        self.specials: list[SpecialPoint] = []
        self.gaps: list[tuple[float, float]] = []
        self.segment_msgs: list[str] = []
        self.width: list[np.ndarray] = []
        self.law_switches: list[dict[str, Any]] = []

    @property
    def n_points(self) -> int:
        return sum(r.size for r in self.rpm)

    def add(self, rpm, coef, stable, maxmu, res, arc, message, width=0.0, arc_origin=None) -> None:
        """Append a segment; its arc lengths are counted from ``arc_origin`` (default its first
        point) on from the last arc length held."""
        off = float(self.arc[-1][-1]) if self.arc else 0.0
        if arc_origin is None:
            arc_origin = arc[0] if len(arc) else 0.0
        self.width.append(np.broadcast_to(np.asarray(width, float), np.shape(rpm)).copy())
        self.rpm.append(np.asarray(rpm, float))
        self.coef.append(np.asarray(coef, float))
        self.stable.append(np.asarray(stable, bool))
        self.maxmu.append(np.asarray(maxmu, float))
        self.res.append(np.asarray(res, float))
        self.arc.append(np.asarray(arc, float) - arc_origin + off)
        self.segment_msgs.append(message)

    def add_branch(self, br, width: float = 0.0) -> None:
        """A branch in the sweep's direction. Its first point is dropped when it repeats the
        speed of the last point held (a segment that starts where the previous one switched
        contact law): that speed is then held once, on the law it was reached with."""
        fl = [f.max_multiplier if f is not None else np.nan for f in br.floquet]
        law = "exact law" if width == 0 else f"contact law smoothed over {width:.2g} m"
        held = [r for r in self.rpm if r.size]
        k = 1 if (held and br.lam.size > 1 and abs(br.lam[0] - held[-1][-1]) <= 1e-9 * abs(br.lam[0])) else 0
        n_before = self.n_points
        self.add(
            br.lam[k:],
            br.coefficients[k:],
            br.stable[k:],
            fl[k:],
            br.result.residual_norm[k:],
            br.result.arclength[k:],
            f"{br.lam[0]:.1f}-{br.lam[-1]:.1f} r/min ({law}): {br.message}",
            width,
            arc_origin=br.result.arclength[0],
        )
        self.specials.extend(replace(p, index=max(p.index + n_before - k, 0)) for p in br.special_points)

    def add_branch_reversed(self, br, width: float = 0.0, skip_first: bool = False) -> None:
        """A branch traced against the sweep's direction (from a bridge's far end back to
        where the previous segment stopped), in the sweep's direction; ``skip_first`` drops
        its (reversed) first point, one the previous segment already holds."""
        fl = np.array([f.max_multiplier if f is not None else np.nan for f in br.floquet])
        law = "exact law" if width == 0 else f"contact law smoothed over {width:.2g} m"
        m, n_before = br.lam.size, self.n_points
        k = 1 if skip_first else 0
        rev = slice(None, None, -1)
        self.add(
            br.lam[rev][k:],
            br.coefficients[rev][k:],
            br.stable[rev][k:],
            fl[rev][k:],
            br.result.residual_norm[rev][k:],
            -br.result.arclength[rev][k:],
            f"{br.lam[-1]:.1f}-{br.lam[0]:.1f} r/min ({law}, traced from the end of the range back to the "
            f"previous segment): {br.message}",
            width,
        )
        self.specials.extend(replace(p, index=n_before + max(m - 2 - p.index - k, 0)) for p in br.special_points)

    def extend(self, other: _Trace, skip_first: bool = False) -> None:
        n_before = self.n_points
        for k in range(len(other.rpm)):
            sl = slice(1, None) if (skip_first and k == 0) else slice(None)
            if other.rpm[k][sl].size:
                self.add(
                    other.rpm[k][sl],
                    other.coef[k][sl],
                    other.stable[k][sl],
                    other.maxmu[k][sl],
                    other.res[k][sl],
                    other.arc[k][sl],
                    other.segment_msgs[k],
                    other.width[k][sl],
                )
        shift = n_before - (1 if skip_first else 0)
        self.specials.extend(replace(p, index=p.index + shift) for p in other.specials)
        self.gaps.extend(other.gaps)
        self.law_switches.extend(other.law_switches)

    def extend_reversed(self, other: _Trace) -> None:
        n, n_before = other.n_points, self.n_points
        for k in reversed(range(len(other.rpm))):
            self.add(
                other.rpm[k][::-1],
                other.coef[k][::-1],
                other.stable[k][::-1],
                other.maxmu[k][::-1],
                other.res[k][::-1],
                -other.arc[k][::-1],
                other.segment_msgs[k],
                other.width[k][::-1],
            )
        self.specials.extend(replace(p, index=n_before + max(n - 2 - p.index, 0)) for p in other.specials)
        self.gaps.extend(other.gaps)
        self.law_switches.extend(other.law_switches)


def _escalation(opt: SweepOptions, harmonics: int) -> tuple[int, ...]:
    """The H tried by the last resort: H, and 2 x the options' H once (never beyond)."""
    h = int(harmonics)
    return (h, 2 * h) if opt.escalate_harmonics and h == int(opt.harmonics) else (h,)


def _long_warmup_start(
    laws: _Laws, opt: SweepOptions, omega: float, harmonics: int, tol: float, deadline: float = math.inf
):
    """Last-resort cold start: HB from the last period of a long time-domain run, at H and
    then (``escalate_harmonics``, once) at 2H, each with the time-domain guard."""
    q, _ = warmup_guess(laws.at(harmonics)[0].system, omega, LONG_WARMUP_PERIODS)
    s = None
    for h in _escalation(opt, harmonics):
        if s is not None and time.perf_counter() >= deadline:
            break
        guess = HarmonicBasis(min(h, (q.shape[1] - 1) // 2), q.shape[1]).analyze(q)
        s = solve_periodic(
            laws.at(h)[0].system, omega, harmonics=h, samples=_samples_at(opt, h), initial=guess, validate=True, tol=tol
        )
        if s.success:
            break
    return s


def _trace(
    acc: _Trace,
    laws: _Laws,
    opt: SweepOptions,
    factor: float,
    rpm0: float,
    rpm_end: float,
    coef0,
    harmonics: int,
    progress,
    tol,
    deadline: float = math.inf,
) -> tuple[str, str]:
    """Continuation segments from rpm0 to rpm_end, bridged where a segment stops early, on
    the smoothed impact law while a pair clearly rattles (see ``impact_width``), at
    ``harmonics`` and at 2H after a cold start needed it (``escalate_harmonics``)."""
    h = int(harmonics)
    exact, smooth = laws.at(h)
    n = _samples_at(opt, h)
    direction = 1.0 if rpm_end > rpm0 else -1.0
    rpm, coef = rpm0, coef0
    law = exact
    cb = None if progress is None else (lambda i, lam: progress(lam))

    def out_of_time() -> tuple[str, str]:
        at = f" at {acc.rpm[-1][-1]:.1f} r/min" if acc.rpm else ""
        return "partial", f"the sweep's wall-time budget of {opt.max_wall_time:g} s was used up{at}"

    def stopped_impacting(i: int, lam: float, x: np.ndarray) -> bool:
        # back to the exact law while the orbit is still clear of grazing: the polish at a
        # grazing point fails like the exact continuation there
        return i > 0 and not _impacting(law.problem, x, IMPACT_LAW_CLEARANCE)

    for _seg in range(opt.max_segments):
        left = deadline - time.perf_counter()
        if left <= 0:
            return out_of_time()
        cont = (
            opt.continuation
            if not math.isfinite(left)
            else replace(opt.continuation, max_wall_time=min(opt.continuation.max_wall_time, left))
        )
        on_smooth = law is smooth and smooth is not None
        br = continue_periodic(
            law.param,
            law.problem.reduce(coef),
            rpm,
            rpm_end,
            cont,
            stability=opt.stability,
            stability_harmonics=opt.stability_harmonics,
            callback=cb,
            state_callback=stopped_impacting if on_smooth else None,
        )
        if br.lam.size:
            acc.add_branch(br, law.width)
        if br.status == Status.INTERRUPTED:
            return "interrupted", f"interrupted at {acc.rpm[-1][-1]:.1f} r/min" if acc.rpm else "interrupted"
        if br.success:
            return "complete", "reached the end of the range"
        if time.perf_counter() >= deadline:
            return out_of_time()
        # the segment stopped early: from the farthest point reached (the branch may have
        # turned back before stopping)
        if br.lam.size:
            idx = int(np.argmax(br.lam * direction))
            last_rpm, last_coef = float(br.lam[idx]), br.coefficients[idx]
        else:
            last_rpm, last_coef = rpm, coef
        if on_smooth and br.status == Status.STOPPED:
            # left the double-sided regime: back to the exact law by a Newton polish
            s = solve_periodic(exact.system, factor * last_rpm, harmonics=h, samples=n, initial=last_coef, tol=tol)
            if s.success:
                acc.law_switches.append(
                    _switch_record(smooth, exact, last_coef, s.coefficients, factor * last_rpm, last_rpm)
                )
                rpm, coef, law = last_rpm, s.coefficients, exact
                continue
            law = exact  # the polish failed: bridge on the exact law
        elif (
            law is exact
            and smooth is not None
            and br.lam.size
            and _impacting(exact.problem, exact.problem.reduce(last_coef), IMPACT_LAW_CLEARANCE)
        ):
            # the exact law stops where a pair clearly rattles: go on with the impact law
            rpm, coef, law = last_rpm, last_coef, smooth
            acc.law_switches.append({"rpm": last_rpm, "to": "smoothed", "width_m": smooth.width})
            continue
        bridged = False
        for step in opt.bridge_steps:
            target = last_rpm + direction * step
            if (target - rpm_end) * direction > 0:
                target = float(rpm_end)
            s = solve_periodic(
                law.system,
                factor * target,
                harmonics=h,
                samples=n,
                initial=last_coef,
                initial_omega=factor * last_rpm,
                tol=tol,
            )
            if s.success:
                acc.gaps.append((min(last_rpm, target), max(last_rpm, target)))
                rpm, coef, bridged = target, s.coefficients, True
                break
        if not bridged:
            # no warm solve: a cold start (homotopy, time-domain fallback, guard) further on
            target = last_rpm + direction * max(opt.bridge_steps)
            if (target - rpm_end) * direction > 0:
                target = float(rpm_end)
            s = solve_periodic(exact.system, factor * target, harmonics=h, samples=n, validate=True, tol=tol)
            if not s.success and time.perf_counter() < deadline:
                # last resort: let the time domain settle first (the double-sided rattle
                # of the coast cases at 1000 r/min is T-periodic after 112-162 periods from
                # rest, beyond the short warm-up of the cold start), then HB at H and 2H
                s = _long_warmup_start(laws, opt, factor * target, h, tol, deadline)
            if s.success:
                if s.harmonics != h:
                    h = s.harmonics
                    exact, smooth = laws.at(h)
                    n = _samples_at(opt, h)
                acc.gaps.append((min(last_rpm, target), max(last_rpm, target)))
                rpm, coef, bridged, law = target, s.coefficients, True, exact
        if not bridged:
            return "partial", (
                f"continuation stopped at {last_rpm:.1f} r/min ({br.message}) and neither a direct "
                f"solve up to {max(opt.bridge_steps):g} r/min further nor a cold start there (also "
                f"after {LONG_WARMUP_PERIODS} time-domain periods, at H = "
                f"{' and '.join(str(x) for x in _escalation(opt, h))}) converged"
            )
        if rpm == float(rpm_end):
            # the bridge landed on the end of the range: trace back from there towards the
            # point where the last segment stopped, so that the gap is covered
            left = deadline - time.perf_counter()
            back = None
            if left > 0:
                cont = (
                    opt.continuation
                    if not math.isfinite(left)
                    else replace(opt.continuation, max_wall_time=min(opt.continuation.max_wall_time, left))
                )
                back = continue_periodic(
                    law.param,
                    law.problem.reduce(coef),
                    rpm,
                    last_rpm,
                    cont,
                    stability=opt.stability,
                    stability_harmonics=opt.stability_harmonics,
                    callback=cb,
                )
            if back is not None and back.lam.size > 1:
                acc.gaps.pop()
                if not back.success:
                    far = float(back.lam[int(np.argmax(np.abs(back.lam - rpm)))])
                    acc.gaps.append((min(last_rpm, far), max(last_rpm, far)))
                # a back-trace that reached the previous segment ends on its last point: not twice
                acc.add_branch_reversed(back, law.width, skip_first=back.success)
                if back.status == Status.INTERRUPTED:
                    return "interrupted", f"interrupted at {rpm:.1f} r/min"
                if time.perf_counter() >= deadline:
                    return out_of_time()
            else:
                fl = floquet_of(law.problem, coef, factor * rpm, opt.stability_harmonics) if opt.stability else None
                acc.add(
                    [rpm],
                    coef[None],
                    [fl.stable if fl is not None else False],
                    [fl.max_multiplier if fl is not None else np.nan],
                    [s.residual],
                    [0.0],
                    f"{rpm:.1f} r/min: direct solve at the end of the range",
                    law.width,
                )
            if progress is not None:
                progress(rpm)
            return "complete", "reached the end of the range"
    return "partial", f"{opt.max_segments} continuation segments used up"


def _switch_record(smooth: _Law, exact: _Law, coef_s, coef_e, omega: float, rpm: float) -> dict[str, Any]:
    """How much the polish from the smoothed to the exact law changed the mesh metrics."""
    n = smooth.problem.basis.samples
    half_gap = next(e.gap for e in exact.system.elements if isinstance(e, Backlash))
    ms = _mesh_metrics(smooth.system, coef_s, omega, half_gap, n)
    me = _mesh_metrics(exact.system, coef_e, omega, half_gap, n)
    rec: dict[str, Any] = {"rpm": rpm, "to": "exact", "width_m": smooth.width}
    for k in MESHES:
        rec[f"{k}_pp_disp_change"] = abs(ms[k]["pp_disp"] / me[k]["pp_disp"] - 1.0)
        rec[f"{k}_impact_same"] = ms[k]["impact"] == me[k]["impact"]
    return rec


def _finish(
    case, opt, model, acc: _Trace, segment_msgs, status, message, t0, interrupted=False, factor=None, labels=None
) -> SweepResult:
    n_pts = acc.n_points
    width = np.concatenate(acc.width) if n_pts else np.zeros(0)
    systems: dict[tuple[float, int], Any] = {}  # (contact width [m], H) -> (system, its 2H problem)
    # per-point H (a segment after an escalated cold start runs at 2H); coefficients padded
    hs = (
        np.concatenate([np.full(c.shape[0], (c.shape[-1] - 1) // 2, np.int32) for c in acc.coef])
        if n_pts
        else np.zeros(0, np.int32)
    )

    def system_at(i: int):
        key = (float(width[i]), int(hs[i]))
        if key not in systems:
            sw = sweep_system(model, opt, key[0])
            systems[key] = (sw, HBProblem(sw, harmonics=2 * key[1], samples=2 * _samples_at(opt, key[1])))
        return systems[key]

    rpm = np.concatenate(acc.rpm) if n_pts else np.zeros(0)
    p_max = max((c.shape[-1] for c in acc.coef), default=2 * opt.harmonics + 1)
    coef = (
        np.concatenate([np.pad(c, ((0, 0), (0, 0), (0, p_max - c.shape[-1]))) for c in acc.coef])
        if n_pts
        else np.zeros((0, model.system.n_dof, p_max))
    )
    segment = (
        np.concatenate([np.full(r.size, i, np.int32) for i, r in enumerate(acc.rpm)])
        if n_pts
        else np.zeros(0, np.int32)
    )
    half_gap = 0.5 * case.driveline.mesh.backlash
    factor = factor if factor is not None else model.firing_omega / case.operating.rpm
    mets = []
    trunc = np.full(n_pts, np.nan)
    try:
        for i in range(n_pts):
            sw, problem2 = system_at(i)
            ci = coef[i][:, : 2 * hs[i] + 1]
            mets.append(_mesh_metrics(sw, ci, factor * rpm[i], half_gap, _samples_at(opt, hs[i])))
            trunc[i] = _truncation_residual(problem2, ci, factor * rpm[i])
    except KeyboardInterrupt:
        interrupted = True
        status, message = "interrupted", message
        n_keep = len(mets)
        rpm, coef, segment, trunc = rpm[:n_keep], coef[:n_keep], segment[:n_keep], trunc[:n_keep]
        width, hs = width[:n_keep], hs[:n_keep]
        n_pts = n_keep
    checks = []
    if n_pts and opt.check_points and not interrupted:
        checks = _check_in_h(lambda i: system_at(i)[0], opt, rpm, coef, mets, factor, half_gap, hs)
    stable = np.concatenate(acc.stable)[:n_pts] if n_pts else np.zeros(0, bool)
    maxmu = np.concatenate(acc.maxmu)[:n_pts] if n_pts else np.zeros(0)
    resid = np.concatenate(acc.res)[:n_pts] if n_pts else np.zeros(0)
    arc = np.concatenate(acc.arc)[:n_pts] if n_pts else np.zeros(0)
    spots = []
    if n_pts and opt.spot_checks and not interrupted:
        spots = _spot_checks(model.system, opt, rpm, coef, mets, factor)
    ds = sweep_dataset(
        case,
        opt,
        rpm,
        arc,
        segment,
        coef,
        mets,
        stable,
        maxmu,
        resid,
        trunc,
        acc.specials,
        acc.gaps,
        checks,
        status,
        message,
        segment_msgs,
        time.perf_counter() - t0,
        labels or {},
        harmonics=hs,
    )
    ds["contact_width"] = (
        ("point",),
        width,
        {"units": "m", "long_name": "softplus width of the contact laws at this point (0: the exact law)"},
    )
    ds.attrs["law_switches"] = json.dumps(acc.law_switches, default=float)
    ds = _with_spot_checks(ds, spots)
    return SweepResult(ds, status, message, time.perf_counter() - t0)


def _spot_indices(rpm: np.ndarray, impact: np.ndarray, spread: int) -> list[int]:
    """Point indices: the middle of every rattle band of either mesh, then the points nearest
    to ``spread`` engine speeds evenly over the sweep's range, without repeats."""
    order = np.argsort(rpm, kind="stable")
    out: list[int] = []
    for j in range(impact.shape[1]):
        for b in bands(rpm[order], impact[order, j]):
            out.append(int(np.argmin(np.abs(rpm - 0.5 * (b["from"] + b["to"])))))
    # spread in engine speed, not in point index: the points crowd where the branch is hard
    for target in np.linspace(rpm.min(), rpm.max(), min(spread, rpm.size)) if spread else ():
        out.append(int(np.argmin(np.abs(rpm - target))))
    return list(dict.fromkeys(out))


def _spot_checks(system, opt, rpm, coef, mets, factor) -> list[dict[str, Any]]:
    """Short time-domain runs on the paper's laws from the HB orbits of a few points."""
    from hbtool.solvers.hb.check import orbit_check

    impact = np.array([[IMPACT_CODES[m[k]["impact"]] for k in MESHES] for m in mets], dtype=np.int8)
    out = []
    for i in _spot_indices(rpm, impact, opt.spot_checks):
        t0 = time.perf_counter()
        chk = orbit_check(system, coef[i], factor * rpm[i], periods=opt.spot_check_periods)
        td = {k: chk.time_domain.get(f"{k}_mesh", {}) for k in MESHES}
        td_codes = [IMPACT_CODES.get(td[k].get("impact"), -1) for k in MESHES]
        out.append(
            {
                "rpm": float(rpm[i]),
                "point": i,
                "agree": chk.agree,
                "drift": chk.drift,
                "impact_agree": td_codes == [int(impact[i, j]) for j in range(len(MESHES))],
                "hb_impact": [int(impact[i, j]) for j in range(len(MESHES))],
                "td_impact": [IMPACT_CODES.get(td[k].get("impact"), -1) for k in MESHES],
                "td_pp_disp": [float(td[k].get("pp_disp", math.nan)) for k in MESHES],
                "problems": "; ".join(chk.problems),
                "periods": opt.spot_check_periods,
                "wall_time_s": time.perf_counter() - t0,
            }
        )
    return out


def _with_spot_checks(ds: xr.Dataset, spots: list[dict[str, Any]]) -> xr.Dataset:
    if not spots:
        return ds
    flags = {
        "flag_values": np.array([-1, 0, 1, 2], np.int8),
        "flag_meanings": "no_result none single-sided double-sided",
    }
    ds = ds.assign(
        {
            "check_rpm": (
                ("check",),
                [c["rpm"] for c in spots],
                {"units": "r/min", "long_name": "spot-check engine speed"},
            ),
            "check_point": (
                ("check",),
                np.array([c["point"] for c in spots], np.int32),
                {"units": "1", "long_name": "sweep point of the spot check"},
            ),
            "check_agree": (
                ("check",),
                np.array([c["agree"] for c in spots], np.int8),
                {"units": "1", "long_name": "time domain agrees (drift, impact types, P-P deflections)"},
            ),
            "check_impact_agree": (
                ("check",),
                np.array([c["impact_agree"] for c in spots], np.int8),
                {"units": "1", "long_name": "time domain has the same impact types on both pairs"},
            ),
            "check_drift": (
                ("check",),
                [c["drift"] for c in spots],
                {"units": "1", "long_name": "scaled period-map drift of the time-domain run"},
            ),
            "check_hb_impact": (
                ("check", "mesh"),
                np.array([c["hb_impact"] for c in spots], np.int8),
                {"units": "1", "long_name": "impact type, HB", **flags},
            ),
            "check_td_impact": (
                ("check", "mesh"),
                np.array([c["td_impact"] for c in spots], np.int8),
                {"units": "1", "long_name": "impact type, time domain", **flags},
            ),
            "check_td_pp_disp": (
                ("check", "mesh"),
                np.array([c["td_pp_disp"] for c in spots]),
                {"units": "m", "long_name": "peak-to-peak mesh deflection, time domain"},
            ),
            "check_problems": (
                ("check",),
                np.array([c["problems"] for c in spots], dtype=str),
                {"units": "1", "long_name": "what the time domain disagrees on"},
            ),
        }
    )
    ds.attrs["spot_checks_agree"] = f"{sum(c['agree'] for c in spots)} of {len(spots)}"
    ds.attrs["spot_checks_impact_agree"] = f"{sum(c['impact_agree'] for c in spots)} of {len(spots)}"
    ds.attrs["spot_check_method"] = (
        f"time-domain validator (paper's laws) started on the HB orbit, {spots[0]['periods']} periods"
    )
    return ds


def _check_in_h(system_at, opt, rpm, coef, mets, factor, half_gap, hs=None) -> list[dict[str, Any]]:
    """Re-solve a few points at twice their H; compare P-P deflections and impact types."""
    n_pts = rpm.size
    idx = np.unique(np.linspace(0, n_pts - 1, min(opt.check_points, n_pts)).round().astype(int))
    out = []
    for i in idx:
        h_i = int(hs[i]) if hs is not None else int(opt.harmonics)
        h2, n2 = 2 * h_i, 2 * _samples_at(opt, h_i)
        om = factor * rpm[i]
        sysw = system_at(i)
        s = solve_periodic(sysw, om, harmonics=h2, samples=n2, initial=coef[i], tol=opt.continuation.newton_tol)
        rec: dict[str, Any] = {"rpm": float(rpm[i]), "harmonics": h2, "converged": bool(s.success)}
        if s.success:
            m2 = _mesh_metrics(sysw, s.coefficients, om, half_gap, n2)
            for k in MESHES:
                rec[f"{k}_pp_disp_change"] = abs(mets[i][k]["pp_disp"] / m2[k]["pp_disp"] - 1.0)
                rec[f"{k}_impact_same"] = mets[i][k]["impact"] == m2[k]["impact"]
        out.append(rec)
    return out


def sweep_dataset(
    case,
    opt,
    rpm,
    arc,
    segment,
    coef,
    mets,
    stable,
    maxmu,
    resid,
    trunc,
    specials,
    gaps,
    checks,
    status,
    message,
    segment_msgs,
    wall,
    labels,
    harmonics=None,
) -> xr.Dataset:
    """The sweep as a Dataset (dims ``point``, ``mesh``); called by :func:`sweep_case`.

    Examples
    --------
    >>> from hbtool.analysis.sweep import SweepOptions, sweep_case
    >>> from hbtool.config import load_vehicle
    >>> ds = sweep_case(load_vehicle().case("B", "wot"), 1800.0, 1850.0,
    ...                 SweepOptions(harmonics=12, stability=False, check_points=0)).dataset
    >>> ds["pp_disp"].attrs["units"], ds["impact"].attrs["flag_meanings"], ds.attrs["status"]
    ('m', 'none single-sided double-sided', 'complete')
    """
    n_pts = rpm.size

    def per_mesh(key):
        return np.array([[m[k][key] for k in MESHES] for m in mets], dtype=float).reshape(n_pts, len(MESHES))

    impact = np.array([[IMPACT_CODES[m[k]["impact"]] for k in MESHES] for m in mets], dtype=np.int8)
    impact = impact.reshape(n_pts, len(MESHES))
    ct = np.array([m["clutch_torque"] for m in mets], dtype=float).reshape(n_pts, 2)
    variables = {
        "pp_disp": (
            ("point", "mesh"),
            per_mesh("pp_disp"),
            {"units": "m", "long_name": "peak-to-peak mesh deflection"},
        ),
        "pp_accel": (
            ("point", "mesh"),
            per_mesh("pp_accel"),
            {"units": "m s-2", "long_name": "peak-to-peak mesh acceleration (equation of motion on the orbit)"},
        ),
        "min_disp": (("point", "mesh"), per_mesh("min_disp"), {"units": "m", "long_name": "minimum mesh deflection"}),
        "max_disp": (("point", "mesh"), per_mesh("max_disp"), {"units": "m", "long_name": "maximum mesh deflection"}),
        "impact": (("point", "mesh"), impact, {"units": "1", "long_name": "impact type", **IMPACT_FLAG_ATTRS}),
        "impacts_per_period": (
            ("point", "mesh"),
            per_mesh("impacts_per_period"),
            {"units": "1", "long_name": "impacts per firing period"},
        ),
        "clutch_torque_min": (("point",), ct[:, 0], {"units": "N m", "long_name": "minimum clutch torque"}),
        "clutch_torque_max": (("point",), ct[:, 1], {"units": "N m", "long_name": "maximum clutch torque"}),
        "converged": (("point",), np.ones(n_pts, bool), {"units": "1", "long_name": "Newton converged"}),
        "stable": (("point",), stable, {"units": "1", "long_name": "stable (Hill's method)"}),
        "max_multiplier": (("point",), maxmu, {"units": "1", "long_name": "largest Floquet multiplier modulus"}),
        "residual": (("point",), resid, {"units": "1", "long_name": "scaled HB residual max-norm"}),
        "truncation_residual": (
            ("point",),
            trunc,
            {"units": "1", "long_name": "scaled residual of the solution padded to 2H in the 2H equations"},
        ),
        "segment": (("point",), segment.astype(np.int32), {"units": "1", "long_name": "continuation segment"}),
        "harmonics": (
            ("point",),
            np.full(n_pts, opt.harmonics, np.int32) if harmonics is None else np.asarray(harmonics, np.int32),
            {"units": "1", "long_name": "harmonics H"},
        ),
    }
    sp = [{"kind": p.kind, "value": p.lam, "lo": p.bracket[0], "hi": p.bracket[1], "index": p.index} for p in specials]
    opts = {k: v for k, v in asdict(opt).items() if k != "continuation"}
    attrs = {
        "status": status,
        "message": message,
        "success": status == "complete",
        **labels,
        "condition": case.operating.condition,
        "harmonics": opt.harmonics,
        "time_samples": opt.time_samples,
        "friction_rate": opt.friction_rate,
        "contact_width_rel": opt.contact_width,
        "laws": (
            f"clutch friction switches at rate scale {opt.friction_rate:g}; contact laws "
            + ("exact" if opt.contact_width == 0 else f"softplus of width {opt.contact_width:g} b/2")
            + (
                f" (softplus of width {opt.impact_width:g} b/2 where a pair clearly rattles)"
                if opt.contact_width == 0 and opt.impact_width > 0
                else ""
            )
        ),
        "stability_method": f"hill (perturbation basis of {opt.stability_harmonics} harmonics)"
        if opt.stability
        else "none",
        "gaps_rpm": [list(g) for g in gaps],
        "segments": segment_msgs,
        "h_checks": checks,
        "options": opts,
        "continuation_options": asdict(opt.continuation),
        "wall_time_s": wall,
    }
    if checks:
        ok = [c for c in checks if c["converged"]]
        attrs["h_check_max_pp_disp_change"] = max(
            [max(c["engaged_pp_disp_change"], c["unloaded_pp_disp_change"]) for c in ok], default=math.nan
        )
        attrs["h_check_impacts_same"] = all(c["engaged_impact_same"] and c["unloaded_impact_same"] for c in ok) and len(
            ok
        ) == len(checks)
    attrs["case"] = repr(case)
    return branch_dataset(
        "rpm",
        rpm,
        "r/min",
        "engine speed",
        arc,
        variables,
        sp,
        coords={"mesh": ("mesh", list(MESHES), {"units": "1", "long_name": "gear pair"})},
        attrs=attrs,
    )


def rattle_bands(ds: xr.Dataset) -> dict[str, list[dict[str, Any]]]:
    """Engine-speed bands with impacts, per mesh: ``{"unloaded": [{"rpm_from", "rpm_to", "impact"}], ...}``.

    Examples
    --------
    >>> import numpy as np, xarray as xr
    >>> from hbtool.analysis.sweep import rattle_bands
    >>> ds = xr.Dataset({"impact": (("point", "mesh"), np.array([[0, 0], [0, 1], [0, 1], [0, 0]], np.int8))},
    ...                 coords={"rpm": ("point", [1000.0, 1100.0, 1200.0, 1300.0])})
    >>> rattle_bands(ds)
    {'engaged': [], 'unloaded': [{'rpm_from': 1100.0, 'rpm_to': 1200.0, 'impact': 'single-sided'}]}
    """
    out = {}
    order = np.argsort(ds["rpm"].values, kind="stable") if ds.sizes.get("point", 0) else np.zeros(0, int)
    for j, k in enumerate(MESHES):
        codes = ds["impact"].values[order, j] if order.size else []
        b = bands(ds["rpm"].values[order] if order.size else [], codes)
        out[k] = [{"rpm_from": x["from"], "rpm_to": x["to"], "impact": x["impact"]} for x in b]
    return out


#: Stable stretches between two unstable ones whose largest multiplier stays within this
#: distance of the unit circle are merged with them into one marginal band: on B-coast's
#: double-sided stretch (1690-2270 r/min) |mu| wanders around 1 +- 0.01 and Hill's method
#: and the monodromy matrix differ by 2e-3 there, so each crossing alone means little.
MARGINAL_MULTIPLIER = 0.01


def unstable_bands(ds: xr.Dataset, margin: float = MARGINAL_MULTIPLIER) -> list[dict[str, Any]]:
    """Engine-speed bands where the T-periodic response is unstable, in increasing r/min.

    Stretches of unstable points are taken along the branch (point order), so that past a
    fold the coexisting solutions are not mixed, and neither a stretch nor a merge runs
    across a break of the branch (a bridged gap, or points without a converged multiplier).
    Each band: ``rpm_from``/``rpm_to`` (the
    speed range of its unstable points), the largest multiplier modulus of those, the number
    of separate unstable stretches merged into it, and
    ``marginal``: True when its largest multiplier is within ``margin`` of 1, or when it
    merges stretches separated only by points with |mu| >= 1 - margin. Empty when the
    sweep computed no stability.

    Examples
    --------
    >>> import numpy as np, xarray as xr
    >>> from hbtool.analysis.sweep import unstable_bands
    >>> mu = [0.5, 1.2, 1.3, 0.6, 1.004, 0.998, 1.006, 0.7]
    >>> ds = xr.Dataset({"max_multiplier": ("point", mu), "stable": ("point", np.array(mu) < 1.0),
    ...                  "converged": ("point", np.ones(8, bool))},
    ...                 coords={"rpm": ("point", 1000.0 + 100.0 * np.arange(8))})
    >>> [(b["rpm_from"], b["rpm_to"], b["stretches"], b["marginal"]) for b in unstable_bands(ds)]
    [(1100.0, 1200.0, 1, False), (1400.0, 1600.0, 2, True)]
    """
    if not ds.sizes.get("point", 0) or "max_multiplier" not in ds:
        return []
    mu_all = np.asarray(ds["max_multiplier"].values, float)
    ok = np.isfinite(mu_all)
    if "converged" in ds:
        ok &= np.asarray(ds["converged"].values, bool)
    if not ok.any():
        return []
    rpm_all = np.asarray(ds["rpm"].values, float)
    unstable_all = ~np.asarray(ds["stable"].values, bool) if "stable" in ds else mu_all > 1.0 + UNIT_CIRCLE_TOL
    # along the branch (point order), not sorted by speed: past a fold the branch runs back
    # over speeds it already covered, and sorting would interleave coexisting solutions.
    # Between two kept points the branch is broken where points were dropped (not converged,
    # no multiplier) or a bridged gap lies between them: no run or merge crosses a break.
    idx = np.flatnonzero(ok)
    rpm, mu, unstable = rpm_all[idx], mu_all[idx], unstable_all[idx]
    broken = np.diff(idx) > 1
    for lo, hi in _json_attr(ds.attrs.get("gaps_rpm", "[]")):
        a, b = np.minimum(rpm[:-1], rpm[1:]), np.maximum(rpm[:-1], rpm[1:])
        broken |= (a <= lo + 1e-9) & (b >= hi - 1e-9)
    # runs of unstable points: [start, stop) index pairs, split at breaks
    runs: list[tuple[int, int]] = []
    for i in np.flatnonzero(unstable):
        if runs and runs[-1][1] == i and not broken[i - 1]:
            runs[-1] = (runs[-1][0], i + 1)
        else:
            runs.append((i, i + 1))
    merged: list[list[int]] = []
    for a, b in runs:
        if merged and not broken[merged[-1][1] - 1 : a].any() and np.all(mu[merged[-1][1] : a] >= 1.0 - margin):
            merged[-1][1] = b
            merged[-1][2] += 1
        else:
            merged.append([a, b, 1])
    out = []
    for a, b, k in merged:
        top = float(mu[a:b][unstable[a:b]].max())
        out.append(
            {
                "rpm_from": float(rpm[a:b].min()),
                "rpm_to": float(rpm[a:b].max()),
                "max_multiplier": top,
                "stretches": int(k),
                "marginal": bool(k > 1 or top <= 1.0 + margin),
            }
        )
    return sorted(out, key=lambda band: band["rpm_from"])


def sweep_summary(ds: xr.Dataset) -> dict[str, Any]:
    """The JSON summary of a sweep (keys of ``hbtool sweep --json``).

    Examples
    --------
    >>> from hbtool.analysis.sweep import SweepOptions, sweep_case, sweep_summary
    >>> from hbtool.config import load_vehicle
    >>> ds = sweep_case(load_vehicle().case("B", "wot"), 1800.0, 1850.0,
    ...                 SweepOptions(harmonics=12, stability=False, check_points=0)).dataset
    >>> s = sweep_summary(ds)
    >>> s["status"], s["rpm_min"], round(s["rpm_max"], 6), s["converged_fraction"], s["rattle"], s["bifurcations"]
    ('complete', 1800.0, 1850.0, 1.0, {'engaged': [], 'unloaded': []}, [])
    """
    rpm = ds["rpm"].values
    n = int(rpm.size)
    kinds = {"fold", "period-doubling", "neimark-sacker", "branch-point"}
    bif = []
    if "special" in ds.dims:
        for k, v in zip(ds["special_kind"].values, ds["special_value"].values):
            if str(k) in kinds:
                bif.append({"type": str(k), "rpm": float(v)})
    return {
        "points": n,
        "rpm_min": float(rpm.min()) if n else None,
        "rpm_max": float(rpm.max()) if n else None,
        "converged_fraction": float(np.mean(ds["converged"].values)) if n else 0.0,
        "status": str(ds.attrs.get("status", "")),
        "message": str(ds.attrs.get("message", "")),
        "bifurcations": bif,
        "rattle": rattle_bands(ds),
        "unstable": unstable_bands(ds),
        "gaps": [list(g) for g in _json_attr(ds.attrs.get("gaps_rpm", "[]"))],
        "harmonics": int(ds.attrs.get("harmonics", 0)),
        # every H the points used (more than one after an escalation to 2H)
        "harmonics_used": sorted({int(v) for v in ds["harmonics"].values}) if "harmonics" in ds else [],
        "laws": str(ds.attrs.get("laws", "")),
        "spot_checks": [
            {"rpm": float(r), "agree": bool(a), "impact_agree": bool(ia), "problems": str(pr)}
            for r, a, ia, pr in zip(
                ds["check_rpm"].values,
                ds["check_agree"].values,
                ds["check_impact_agree"].values if "check_impact_agree" in ds else ds["check_agree"].values,
                ds["check_problems"].values,
            )
        ]
        if "check_rpm" in ds
        else [],
        "wall_time_s": float(ds.attrs.get("wall_time_s", math.nan)),
    }


def _json_attr(v):
    if isinstance(v, str):
        try:
            return json.loads(v) if v else []
        except ValueError:
            return []
    return v
