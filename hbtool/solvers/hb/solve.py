"""High-level periodic solve: initial guess, nonsmooth homotopy, spurious-solution guard.

Strategy of :func:`solve_periodic` (every stage's cost is included in ``wall_time_s`` and
every Newton stage is recorded in ``HBSolution.stages``):

1. Initial guess: given coefficients (warm start, any H: truncated or zero-padded), else the
   static equilibrium with zero harmonics (``start="static"``), else a time-domain warm-up
   whose last period is Fourier-analysed (``start="time"``). ``start="auto"`` tries the
   static guess and falls back to the warm-up when Newton fails from it or the guard
   rejects the result; the warm-up then starts on the last converged (smoothed) orbit of
   the homotopy, whose mean and slow harmonics are already right.
2. Homotopy (:func:`homotopy_path`) ending at the laws as given: rate scaling of the
   friction switches (:class:`RateScaled`), tanh smoothing of exact backlash laws with
   shrinking widths, a doubling ladder in H; failed stages are retried after intermediate
   ones (step rejection and recovery). The final stage is always the system's own laws.
3. Newton (:func:`~hbtool.solvers.hb.newton.newton`) on the scaled residual with the exact
   Jacobian (``jacobian="auto"`` alternates with the sampling-resolved one when a stage fails).
4. Guard (``validate=True``): ``validate_periods`` periods integrated in the time domain
   from the HB state at t = 0 (:func:`hbtool.solvers.timedomain.validate_orbit`); the
   solution is accepted only if the period-map drift is below ``drift_tol`` and every
   backlash element has the same impact type and a P-P deflection within
   ``contact_rtol`` in both; otherwise ``status="spurious"``, ``success=False``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hbtool.eom.elements import Backlash, NonlinearElement
from hbtool.eom.system import MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.solvers.hb.basis import HarmonicBasis
from hbtool.solvers.hb.guess import static_guess, warmup_guess
from hbtool.solvers.hb.newton import NewtonResult, newton
from hbtool.solvers.hb.post import Orbit, orbit
from hbtool.solvers.hb.residual import HBProblem

START_MODES = ("auto", "static", "time")
JACOBIAN_MODES = ("auto", "exact", "resolved")


@dataclass(frozen=True, eq=False)
class HBSolution:
    """A harmonic-balance solution with its convergence record.

    Attributes
    ----------
    success : bool
        Converged, and (when validated) confirmed by the time-domain check.
    status : str
        ``"converged"``, ``"spurious"`` (converged residual, orbit not confirmed), or the
        Newton status of the last stage (``"stalled"``, ``"max_iterations"``, ...).
    message : str
    omega : float
        Excitation angular frequency [rad/s].
    harmonics, samples, subharmonic : int
        H, N and nu.
    coefficients : ndarray, shape (n, 2H+1)
        Fourier coefficients of every coordinate (units of ``system.dof_units``).
    residual : float
        Final max scaled residual (dimensionless).
    iterations, jacobians : int
        Newton iterations and Jacobian factorisations summed over the stages.
    condensed : bool
    start : str
        How the initial guess was made (``"given"``, ``"static"``, ``"time"``).
    laws : str
        Which laws the returned solution satisfies (exact, or a stated smoothing).
    stages : tuple of dict
        One record per Newton stage (label, status, iterations, residual, time).
    validation : object or None
        The :class:`hbtool.solvers.timedomain.OrbitValidation` when ``validate``.
    wall_time_s : float
        Everything included (guess, warm-up, all stages, validation).
    system : MechanicalSystem

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.solve import solve_periodic
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 0.5),),
    ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
    >>> sol = solve_periodic(duffing, 0.8, harmonics=5)
    >>> sol.success, sol.status, sol.start, sol.laws, sol.coefficients.shape
    (True, 'converged', 'static', 'laws as given (exact)', (1, 11))
    >>> q0, qdot0 = sol.state()
    >>> round(float(q0[0]), 4), round(float(qdot0[0]), 4), sol.orbit(64).q.shape
    (0.4454, 0.0678, (1, 64))
    """

    success: bool
    status: str
    message: str
    omega: float
    harmonics: int
    samples: int
    subharmonic: int
    coefficients: NDArray[np.float64]
    residual: float
    iterations: int
    jacobians: int
    condensed: bool
    start: str
    laws: str
    stages: tuple[dict[str, Any], ...]
    validation: Any
    wall_time_s: float
    system: MechanicalSystem = field(repr=False)

    def orbit(self, samples: int | None = None) -> Orbit:
        """Time histories over one response period (see :func:`~hbtool.solvers.hb.post.orbit`)."""
        return orbit(self.system, self.coefficients, self.omega, self.subharmonic, samples)

    def floquet(self, harmonics: int | None = 16):
        """Stability of the orbit by Hill's method on a perturbation basis of ``harmonics``
        harmonics (None: all H); see :func:`hbtool.solvers.hb.floquet.floquet_of`.

        Returns
        -------
        FloquetResult
            ``stable`` False means the periodic solution exists but is not the steady
            response: a time-domain run leaves it.

        Examples
        --------
        >>> from hbtool.eom.elements import CubicSpring
        >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
        >>> from hbtool.solvers.hb.solve import solve_periodic
        >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
        ...                            elements=(CubicSpring([1.0], 0.5),),
        ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
        >>> fl = solve_periodic(duffing, 0.8, harmonics=5).floquet()
        >>> fl.method, fl.stable, round(fl.max_multiplier, 3)
        ('hill', True, 0.675)
        """
        from hbtool.solvers.hb.floquet import floquet_of

        problem = HBProblem(self.system, harmonics=self.harmonics, samples=self.samples, subharmonic=self.subharmonic)
        return floquet_of(problem, self.coefficients, self.omega, harmonics)

    def state(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(q, q') at t = 0 [coordinate units, per s]."""
        b = HarmonicBasis(self.harmonics, 2 * self.harmonics + 1)
        c = self.coefficients
        om = self.omega / self.subharmonic
        return b.synthesize(c)[:, 0], b.synthesize(b.derivative(c, om))[:, 0]


@dataclass(frozen=True, eq=False)
class RateScaled:
    """An element evaluated at a scaled rate: f(z, alpha z') (a friction-regularisation homotopy).

    For laws in which the rate enters only through switches tanh(s z') (the clutch
    hysteresis, tanh friction) this is the same law with switch sharpness alpha s, while the
    displacement dependence (stage transitions, stiffness) is untouched. alpha = 1 is the law
    itself.

    Parameters
    ----------
    element : NonlinearElement
    alpha : float
        Rate scale, > 0.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import TanhFriction
    >>> from hbtool.solvers.hb.solve import RateScaled
    >>> friction = TanhFriction(direction=[1.0], force=2.0, eps=0.01)
    >>> wide = RateScaled(friction, alpha=0.1)        # the switch is 10 times wider
    >>> wide.name, wide.uses_velocity, wide.degree
    ('tanh_friction', True, None)
    >>> f, _, dfdzdot = wide.law(np.zeros(1), np.array([0.01]))
    >>> round(float(f[0]), 6), round(float(2.0 * np.tanh(0.1)), 6), round(float(dfdzdot[0]), 4)
    (0.199336, 0.199336, 19.8013)
    """

    element: NonlinearElement
    alpha: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.alpha) and self.alpha > 0):
            raise ModelError(f"rate scale alpha must be > 0, got {self.alpha!r}")

    @property
    def name(self) -> str:
        """Name of the wrapped element."""
        return self.element.name

    @property
    def direction(self) -> NDArray[np.float64]:
        """Direction w of the wrapped element, shape (n,)."""
        return self.element.direction

    @property
    def degree(self) -> int | None:
        """Polynomial degree of the wrapped law (None: nonsmooth)."""
        return self.element.degree

    @property
    def uses_velocity(self) -> bool:
        """Whether the wrapped law depends on z'."""
        return self.element.uses_velocity

    def law(self, z: ArrayLike, zdot: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
        """f(z, alpha z'), df/dz and alpha df/dz' at the samples."""
        f, gz, gv = self.element.law(z, self.alpha * np.asarray(zdot, dtype=float))
        return f, gz, self.alpha * gv


def rate_scaled(elements: Sequence[NonlinearElement], alpha: float) -> tuple[NonlinearElement, ...]:
    """Every rate-dependent element wrapped in :class:`RateScaled` (others unchanged).

    Examples
    --------
    >>> from hbtool.eom.elements import CubicSpring, TanhFriction
    >>> from hbtool.solvers.hb.solve import rate_scaled
    >>> elements = (TanhFriction([1.0], force=2.0, eps=0.01), CubicSpring([1.0], 0.5))
    >>> [type(e).__name__ for e in rate_scaled(elements, 0.1)]
    ['RateScaled', 'CubicSpring']
    >>> rate_scaled(elements, 1.0) == elements
    True
    """
    if alpha == 1.0:
        return tuple(elements)
    return tuple(RateScaled(e, alpha) if e.uses_velocity else e for e in elements)


def smoothed_backlash(elements: Sequence[NonlinearElement], width: float) -> tuple[NonlinearElement, ...]:
    """Elements with every exact backlash replaced by the tanh law of sharpness 1/width.

    ``width`` is in the unit of the element coordinate (m for a mesh); the tanh law then
    differs from the exact one by at most about 0.28 k width.

    Examples
    --------
    >>> from hbtool.eom.elements import Backlash, CubicSpring
    >>> from hbtool.solvers.hb.solve import smoothed_backlash
    >>> mesh, spring = Backlash([1.0], stiffness=10.0, gap=1.0), CubicSpring([1.0], 0.5)
    >>> smooth = smoothed_backlash((mesh, spring), width=0.01)
    >>> smooth[0].law_type, smooth[0].sharpness, smooth[0].gap, smooth[1] is spring
    ('tanh', 100.0, 1.0, True)
    """
    out = []
    for e in elements:
        if isinstance(e, Backlash) and e.law_type == "exact":
            e = Backlash(e.direction, e.stiffness, e.gap, "tanh", 1.0 / width, name=e.name)
        out.append(e)
    return tuple(out)


def _stage(label: str, r: NewtonResult) -> dict[str, Any]:
    out = {
        "stage": label,
        "status": r.status,
        "iterations": r.iterations,
        "jacobians": r.jacobians,
        "residual": r.residual,
        "wall_time_s": r.wall_time_s,
    }
    if r.linear_iterations:
        out["gmres_iterations"] = r.linear_iterations
    return out


#: Unknowns from which ``linear_solver="auto"`` takes Newton's steps by matrix-free GMRES
#: instead of dense LU (:mod:`hbtool.solvers.hb.krylov`).
KRYLOV_MIN_UNKNOWNS = 7000
LINEAR_SOLVERS = ("auto", "direct", "krylov")


def _newton_auto(
    problem_args: dict,
    x0,
    omega,
    jacobian: str,
    tol: float,
    max_iter: int,
    stages: list,
    label: str,
    linear_solver: str = "direct",
):
    """Newton on one homotopy stage with the Jacobian policy; returns (problem, NewtonResult).

    The residual scale is taken at the stage's starting point, so every stage reports its
    residual relative to forces of the orbit it starts from.
    """
    modes = {"exact": ["exact"], "resolved": ["resolved"], "auto": ["exact", "resolved"]}[jacobian]
    if linear_solver == "auto":
        big = HBProblem(**problem_args).n_unknowns >= KRYLOV_MIN_UNKNOWNS
        linear_solver = "krylov" if big else "direct"
    if linear_solver == "krylov":
        label += " krylov"
    x = x0
    best = None
    prob = None
    for mode in modes:
        prob = HBProblem(**problem_args, jacobian=mode, linear_solver=linear_solver)
        fs = prob.force_scale(x, omega)
        r = newton(
            lambda v, j, prob=prob: prob.residual(v, omega, j)[:2], x, prob.scale, fs, tol=tol, max_iter=max_iter
        )
        stages.append(_stage(f"{label}/{mode}", r))
        if best is None or r.residual < best[1].residual:
            best = (prob, r)
        if r.success:
            return prob, r
        x = r.x if np.all(np.isfinite(r.x)) else x
    return best


#: Rate scales of the cold-start friction homotopy on the coarse level.
COLD_RATE_PATH = (1e-3, 1e-2, 1e-1)
#: Rate scales of the final stages at the target H (alpha = 1 is the law as given).
WARM_RATE_PATH = (0.3, 1.0)
#: Backlash smoothing widths of the homotopy, relative to each backlash half-gap.
COLD_WIDTH_PATH = (0.1, 0.02, 0.004)
#: Intermediate homotopy stages inserted after failures, per homotopy run.
MAX_REFINEMENTS = 6
#: Harmonics of the coarse level on which the cold-start homotopy runs.
COARSE_HARMONICS = 32


def _rate_dependent(system: MechanicalSystem) -> bool:
    return any(e.uses_velocity and e.degree is None for e in system.elements)


def _has_exact_backlash(elements) -> bool:
    return any(isinstance(e, Backlash) and e.law_type == "exact" for e in elements)


def _stage_elements(system: MechanicalSystem, alpha: float, width_rel: float) -> tuple:
    els = rate_scaled(system.elements, alpha)
    if width_rel > 0:
        out = []
        for e in els:
            base = e.element if isinstance(e, RateScaled) else e
            if isinstance(base, Backlash) and base.law_type == "exact":
                w = width_rel * (base.gap if base.gap > 0 else 1.0)
                e = Backlash(base.direction, base.stiffness, base.gap, "tanh", 1.0 / w, name=base.name)
            out.append(e)
        els = tuple(out)
    return els


def homotopy_path(system: MechanicalSystem, harmonics: int, cold: bool) -> list[tuple[int, float, float]]:
    """Stages (H, alpha, relative backlash width) ending at the laws as given at H.

    Cold: on a coarse level H0 = min(H, 32) the friction switches are first solved with
    rate scale alpha = 1e-3 (switches 1000x wider) and the backlash smoothed over 10 % of
    its half-gap; alpha is raised to 0.1, the backlash width cut to 2 %, 0.4 % and 0 (exact),
    H is doubled up to the target at alpha = 0.1, and finally alpha goes 0.3 -> 1 at H.
    Warm: alpha 0.3 -> 1 at H (measured on the driveline: 18 Newton iterations instead of
    44 for alpha = 1 directly, because the alpha = 1 Jacobian is nearly blind to the
    sub-sample friction switches). Stages that do not apply are skipped; the last stage is
    always the laws as given.

    Examples
    --------
    >>> from hbtool.eom.elements import Backlash, CubicSpring, TanhFriction
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.solve import homotopy_path
    >>> def oscillator(*elements):
    ...     return MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[4.0]], elements=elements,
    ...                             excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> homotopy_path(oscillator(CubicSpring([1.0], 0.5)), 64, cold=True)     # smooth laws: one stage
    [(64, 1.0, 0.0)]
    >>> rattle = oscillator(TanhFriction([1.0], 2.0, 0.01), Backlash([1.0], 10.0, 0.5))
    >>> homotopy_path(rattle, 64, cold=False)
    [(64, 0.3, 0.0), (64, 1.0, 0.0)]
    >>> homotopy_path(rattle, 64, cold=True)
    [(32, 0.001, 0.1), (32, 0.01, 0.1), (32, 0.1, 0.1), (32, 0.1, 0.02), (32, 0.1, 0.004), (32, 0.1, 0.0),
     (64, 0.1, 0.0), (64, 0.3, 0.0), (64, 1.0, 0.0)]
    """
    rate = any(e.uses_velocity and e.degree is None for e in system.elements)
    bl = _has_exact_backlash(system.elements)
    finish = [(harmonics, a, 0.0) for a in WARM_RATE_PATH] if rate else [(harmonics, 1.0, 0.0)]
    if not cold or not (rate or bl):
        return finish
    h0 = min(harmonics, COARSE_HARMONICS)
    a_mid = COLD_RATE_PATH[-1] if rate else 1.0
    w0 = COLD_WIDTH_PATH[0] if bl else 0.0
    path = [(h0, a, w0) for a in (COLD_RATE_PATH if rate else (1.0,))]
    path += [(h0, a_mid, w) for w in (COLD_WIDTH_PATH[1:] if bl else ())]
    path.append((h0, a_mid, 0.0))
    h = h0
    while h < harmonics:
        # doubling ladder: each level starts close, so the expensive top level needs few iterations
        h = min(2 * h, harmonics)
        path.append((h, a_mid, 0.0))
    return path + finish


def solve_periodic(
    system: MechanicalSystem,
    omega: float,
    *,
    harmonics: int = 64,
    samples: int | None = None,
    subharmonic: int = 1,
    initial: ArrayLike | None = None,
    initial_omega: float | None = None,
    start: str = "auto",
    warmup_periods: int = 10,
    condense: bool | str = "auto",
    jacobian: str = "exact",
    linear_solver: str = "auto",
    tol: float = 1e-9,
    max_iter: int = 80,
    validate: bool = False,
    validate_periods: int = 3,
    drift_tol: float = 5e-2,
    contact_rtol: float = 0.05,
) -> HBSolution:
    """Periodic steady state of ``system`` at excitation frequency ``omega`` by HB.

    Parameters
    ----------
    system : MechanicalSystem
    omega : float
        Excitation angular frequency [rad/s], > 0.
    harmonics : int
        H >= 1 (of omega / nu).
    samples : int, optional
        AFT samples N at H (default: the sampling rule of :mod:`hbtool.solvers.hb.basis`);
        coarse homotopy levels use their own default.
    subharmonic : int
        nu >= 1.
    initial : array_like, shape (n, P'), optional
        Fourier coefficients of a nearby solution (warm start; any number of harmonics).
    initial_omega : float, optional
        Excitation frequency [rad/s] of ``initial``. When given and the direct warm solve
        fails, omega is stepped from it in 5, then 20 equal sub-steps, each warm-started from
        the previous one (natural-parameter continuation; measured on A-WOT: a 1 % speed
        step fails directly at H = 128 and 256, five 0.2 % steps succeed).
    start : {"auto", "static", "time"}
        Cold-start guess when ``initial`` is not given: ``"static"`` runs the homotopy of
        :func:`homotopy_path` from the static equilibrium, ``"time"`` a time-domain
        warm-up of ``warmup_periods`` periods, ``"auto"`` the first and then the second if
        the first fails or (with ``validate``) is not confirmed.
    warmup_periods : int
        Length of the time-domain warm-up [excitation periods]. Started on the coarse
        homotopy orbit, 4, 10 and 30 periods all led HB at H = 256 to the same double-sided
        orbit of A-WOT as the last period of a 600-period run from the static state (and
        10 periods on A-coast); the default keeps a margin.
    condense : {"auto", True, False}
    jacobian : {"exact", "resolved", "auto"}
        Newton Jacobian (the residual is always the law as given); ``"auto"`` alternates
        exact / resolved when a stage stalls.
    linear_solver : {"auto", "direct", "krylov"}
        Newton steps by dense LU or by matrix-free preconditioned GMRES
        (:mod:`hbtool.solvers.hb.krylov`); ``"auto"``: GMRES from
        :data:`KRYLOV_MIN_UNKNOWNS` retained unknowns on (the dense Jacobian of H = 1536 on the
        driveline alone would be 680 MB).
    tol : float
        Max scaled residual for convergence.
    max_iter : int
        Newton iterations per stage.
    validate : bool
        Short time-domain check of the orbit (the spurious-solution guard).
    validate_periods : int
    drift_tol : float
        Largest accepted scaled period-map drift (state after each period against the HB
        state at t = 0) of the validated orbit. Measured on correct driveline orbits:
        1e-4 to 3e-3 without impacts and on A-WOT, 1.9e-2 on A-coast (decaying over the
        periods: the truncation error of H = 256 relaxing); a wrong branch is caught by the
        contact checks below rather than by this number.
    contact_rtol : float
        Largest accepted relative difference of the P-P deflection of every backlash
        element between the HB orbit and the time-domain check (impact types must agree).

    Returns
    -------
    HBSolution
        Never raises on numerical failure; bad input raises ModelError.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.solve import solve_periodic
    >>> # hardening Duffing q'' + 0.1 q' + q + 0.5 q^3 = 0.2 cos(0.8 t)
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 0.5),),
    ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
    >>> sol = solve_periodic(duffing, 0.8, harmonics=5)
    >>> sol.success, sol.status, sol.residual < 1e-9
    (True, 'converged', True)
    >>> round(float(np.hypot(*sol.coefficients[0, 1:3])), 4)    # first-harmonic amplitude
    0.4506
    >>> warm = solve_periodic(duffing, 0.81, harmonics=7, initial=sol.coefficients, validate=True)
    >>> warm.success, warm.start, type(warm.validation).__name__
    (True, 'given', 'OrbitValidation')
    """
    t0 = time.perf_counter()
    if not (np.isfinite(omega) and omega > 0):
        raise ModelError(f"omega must be a positive angular frequency [rad/s], got {omega!r}")
    if start not in START_MODES:
        raise ModelError(f"start must be one of {START_MODES}, got {start!r}")
    if jacobian not in JACOBIAN_MODES:
        raise ModelError(f"jacobian must be one of {JACOBIAN_MODES}, got {jacobian!r}")
    if linear_solver not in LINEAR_SOLVERS:
        raise ModelError(f"linear_solver must be one of {LINEAR_SOLVERS}, got {linear_solver!r}")
    args = dict(system=system, subharmonic=subharmonic, condense=condense)
    HBProblem(harmonics=harmonics, samples=samples, **args)  # validates H, N, nu before any work
    stages: list[dict[str, Any]] = []
    good: dict[str, NDArray] = {}

    def run(c0: NDArray, path) -> tuple[HBProblem, NewtonResult, NDArray]:
        # a failed stage is retried after an intermediate one (geometric mean of the
        # homotopy parameters, or a fifth of the last width when the target is the
        # exact law), at most MAX_REFINEMENTS times per call: step rejection and recovery
        c = c0
        prob = r = None
        todo = list(path)
        prev = None
        refinements = 0
        while todo:
            h, alpha, w = todo[0]
            pa = dict(
                args,
                harmonics=h,
                samples=samples if h == harmonics else None,
                elements=_stage_elements(system, alpha, w),
            )
            label = f"H={h} alpha={alpha:g} width={w:g}"
            x0 = HBProblem(**pa).reduce(c)
            prob, r = _newton_auto(pa, x0, omega, jacobian, tol, max_iter, stages, label, linear_solver)
            if r.success or prev is None or refinements >= MAX_REFINEMENTS or prev[0] != h:
                todo.pop(0)
                if np.all(np.isfinite(r.x)) and (r.success or not todo):
                    c = prob.expand(r.x, omega)
                if r.success:
                    prev = (h, alpha, w)
                    good["c"] = c
                    continue
                # a stage that failed beyond recovery leaves no good start for the next one
                break
            refinements += 1
            _, a0, w0 = prev
            am = float(np.sqrt(a0 * alpha))
            wm = float(np.sqrt(w0 * w)) if w > 0 else w0 / 5.0
            todo.insert(0, (h, am, wm))
        return prob, r, c

    def check(prob, r, c):
        if not (validate and r.success):
            return None, r.success, r.status, r.message
        chk = orbit_check(system, c, omega, subharmonic, validate_periods, drift_tol, contact_rtol)
        if not chk.agree:
            return (
                chk.validation,
                False,
                "spurious",
                (
                    f"residual converged ({r.residual:.2e}) but the {validate_periods}-period "
                    "time-domain check disagrees: " + "; ".join(chk.problems)
                ),
            )
        return (
            chk.validation,
            True,
            r.status,
            r.message + (f"; period-map drift {chk.drift:.1e}, contact status confirmed"),
        )

    def time_guess() -> NDArray:
        # start the warm-up on the last converged (possibly smoothed) HB orbit when there
        # is one: its mean and slow harmonics are close, so the slow surge transient that
        # dominates a warm-up from rest is largely skipped
        q0 = v0 = None
        if "c" in good:
            cg = good["c"]
            bg = HarmonicBasis((cg.shape[1] - 1) // 2, cg.shape[1])
            q0 = bg.synthesize(cg)[:, 0]
            v0 = bg.synthesize(bg.derivative(cg, omega / subharmonic))[:, 0]
        q, _ = warmup_guess(system, omega, warmup_periods * subharmonic, q0=q0, qdot0=v0)
        hb = min(harmonics, (q.shape[1] - 1) // 2)
        return HarmonicBasis(hb, q.shape[1]).analyze(q)

    if initial is not None:
        how = "given"
        c0 = np.asarray(initial, dtype=float)
        if c0.ndim != 2 or c0.shape[0] != system.n_dof:
            raise ModelError(f"initial must have shape ({system.n_dof}, P), got {c0.shape}")
        prob, r, c = run(c0, homotopy_path(system, harmonics, cold=False))
        if not r.success:
            widths = [(harmonics, 1.0, w) for w in COLD_WIDTH_PATH[1:]] if _has_exact_backlash(system.elements) else []
            prob, r, c = run(c0, widths + [(harmonics, 1.0, 0.0)])
        if not r.success and initial_omega is not None and np.isfinite(initial_omega) and initial_omega > 0:
            for n_sub in (5, 20):
                cs = c0
                for om_k in np.linspace(float(initial_omega), float(omega), n_sub + 1)[1:]:
                    pa = dict(args, harmonics=harmonics, samples=samples)
                    for alpha in [a for a in WARM_RATE_PATH] if _rate_dependent(system) else [1.0]:
                        pa["elements"] = _stage_elements(system, alpha, 0.0)
                        x0 = HBProblem(**pa).reduce(cs)
                        prob, r = _newton_auto(
                            pa,
                            x0,
                            float(om_k),
                            jacobian,
                            tol,
                            max_iter,
                            stages,
                            f"H={harmonics} alpha={alpha:g} omega={om_k:.6g}",
                            linear_solver,
                        )
                        if not r.success:
                            break
                        cs = prob.expand(r.x, float(om_k))
                    if not r.success:
                        break
                if r.success:
                    c = cs
                    how = f"given (omega stepped in {n_sub})"
                    break
    elif start == "time":
        how = "time"
        prob, r, c = run(time_guess(), homotopy_path(system, harmonics, cold=False))
    else:
        how = "static"
        c0 = np.zeros((system.n_dof, 1))
        c0[:, 0] = static_guess(system)
        prob, r, c = run(c0, homotopy_path(system, harmonics, cold=True))
    validation, success, status, message = check(prob, r, c)
    if not success and initial is None and start == "auto":
        how = "static+time"
        prob, r, c = run(time_guess(), homotopy_path(system, harmonics, cold=False))
        if not r.success and _has_exact_backlash(system.elements):
            prob, r, c = run(c, [(harmonics, 1.0, w) for w in COLD_WIDTH_PATH[1:]] + [(harmonics, 1.0, 0.0)])
        validation, success, status, message = check(prob, r, c)
    laws = "laws as given (exact)"
    return HBSolution(
        success=bool(success),
        status=status,
        message=message,
        omega=float(omega),
        harmonics=prob.harmonics,
        samples=prob.samples,
        subharmonic=prob.subharmonic,
        coefficients=prob.expand(r.x, omega),
        residual=r.residual,
        iterations=sum(s["iterations"] for s in stages),
        jacobians=sum(s["jacobians"] for s in stages),
        condensed=prob.condensed,
        start=how,
        laws=laws,
        stages=tuple(stages),
        validation=validation,
        wall_time_s=time.perf_counter() - t0,
        system=system,
    )


#: Growth of the period-doubling perturbation aimed at by :func:`solve_period_doubled`'s
#: time-domain run (from the HB truncation error, ~1e-3, to the size of the new orbit).
PD_GROWTH = 1e4
#: Time-domain periods after the growth, for the transient to settle near the new orbit.
PD_SETTLE_PERIODS = 30


def doubling_multiplier(fl) -> float:
    """Largest |mu| among the Floquet multipliers with negative real part (0 if none): above 1,
    the orbit loses stability by period doubling.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.hb.solve import doubling_multiplier
    >>> from hbtool.solvers.stability import FloquetResult
    >>> mu = np.array([-1.17 + 0j, 0.86 + 0.47j, 0.86 - 0.47j])
    >>> doubling_multiplier(FloquetResult(np.zeros(3, complex), mu, 1.17, False, "hill"))
    1.17
    """
    neg = fl.multipliers[np.real(fl.multipliers) < 0]
    return float(np.max(np.abs(neg))) if neg.size else 0.0


def solve_period_doubled(
    base: HBSolution,
    *,
    harmonics: int | None = None,
    warmup_periods: int | None = None,
    max_multiplier: float | None = None,
    validate: bool = True,
    **options: Any,
) -> HBSolution:
    """The period-2 orbit next to a T-periodic HB orbit that is unstable by period doubling.

    A multiplier mu < -1 means the time domain leaves the orbit with alternating periods, so
    the steady response (if periodic) repeats after 2T. Strategy: integrate the model from
    the unstable orbit until the perturbation has grown by :data:`PD_GROWTH` (ln(PD_GROWTH)
    / ln|mu| periods) plus :data:`PD_SETTLE_PERIODS`, take the last two periods as the guess,
    and solve HB in the subharmonic basis (nu = 2) with the time-domain guard. Measured on
    B-coast at 3000 r/min (mu = -1.166): 90 periods and H = 256 of omega/2 give the period-2
    orbit the 1008-period time-domain run from rest settles on (P-P deflections +0.2 % and
    +1.3 %, single-sided impacts every second period).

    Parameters
    ----------
    base : HBSolution
        The T-periodic orbit (subharmonic 1).
    harmonics : int, optional
        H of omega/2 (default 2 base.harmonics: the same resolution in time).
    warmup_periods : int, optional
        Time-domain periods (default from ``max_multiplier``).
    max_multiplier : float, optional
        |mu| of the doubling multiplier (default: Hill's method on 16 harmonics).
    validate : bool
        The time-domain guard on the period-2 orbit (3 response periods).
    **options
        Passed to :func:`solve_periodic`.

    Returns
    -------
    HBSolution
        With ``subharmonic = 2``; ``start`` says how it was reached. Failure is a status.

    Examples
    --------
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.exceptions import ModelError
    >>> from hbtool.solvers.hb.solve import solve_period_doubled, solve_periodic
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 0.5),),
    ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
    >>> try:                                         # a stable orbit has nothing to double
    ...     solve_period_doubled(solve_periodic(duffing, 0.8, harmonics=5))
    ... except ModelError as exc:
    ...     print(exc)
    the base orbit is not unstable by period doubling (|mu| = 0.675)

    B-coast at 3000 r/min is the driveline case (``tests/test_hb_solve.py``).
    """
    if base.subharmonic != 1:
        raise ModelError(f"the base orbit must be T-periodic (subharmonic 1), got {base.subharmonic}")
    if max_multiplier is None:
        max_multiplier = doubling_multiplier(base.floquet(16))
    if not max_multiplier > 1.0:
        raise ModelError(f"the base orbit is not unstable by period doubling (|mu| = {max_multiplier:.3g})")
    t0 = time.perf_counter()
    n_td = (
        warmup_periods
        if warmup_periods is not None
        else int(math.ceil(math.log(PD_GROWTH) / math.log(max_multiplier))) + PD_SETTLE_PERIODS
    )
    n_td += n_td % 2
    h = int(harmonics) if harmonics is not None else 2 * base.harmonics
    from hbtool.solvers.timedomain import simulate_steady_state

    q0, v0 = base.state()
    spp = 1024
    # one chunk: no periodicity test on the way, the window is the last two periods
    res = simulate_steady_state(
        base.system,
        base.omega,
        q0=q0,
        qdot0=v0,
        max_periods=n_td,
        max_period_multiple=2,
        samples_per_period=spp,
        chunk_periods=n_td,
    )
    if not res.success or res.q.shape[1] < 2 * spp:
        return replace(
            base,
            success=False,
            status="failed",
            message=f"time-domain run failed: {res.message}",
            wall_time_s=time.perf_counter() - t0,
        )
    q2 = res.q[:, -2 * spp :]
    guess = HarmonicBasis(min(h, spp - 1), 2 * spp).analyze(q2)
    sol = solve_periodic(
        base.system, base.omega, harmonics=h, subharmonic=2, initial=guess, validate=validate, **options
    )
    return replace(
        sol,
        start=f"period-2 from {n_td} time-domain periods off the unstable T-orbit",
        wall_time_s=time.perf_counter() - t0,
    )


@dataclass(frozen=True)
class OrbitCheck:
    """A short time-domain run started on an HB orbit (:func:`orbit_check`).

    Attributes
    ----------
    agree : bool
        Period-map drift below the tolerance, and every contact element with the same impact
        type and a P-P deflection within the tolerance in both solvers.
    drift : float
        Largest scaled period-map drift (state after each period against the start).
    hb, time_domain : dict
        Contact metrics (:func:`hbtool.results.metrics.mesh_metrics`) per element name.
    problems : tuple of str
        What disagrees (empty when ``agree``).
    validation : OrbitValidation

    Examples
    --------
    >>> from hbtool.eom.elements import Backlash
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.solve import orbit_check, solve_periodic
    >>> # a mean force keeps the mass on one flank of the backlash (no impacts)
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[4.0]],
    ...                        elements=(Backlash([1.0], stiffness=10.0, gap=0.5),),
    ...                        excitation=HarmonicExcitation([10.0], [[1.0]], [[0.0]]))
    >>> chk = orbit_check(osc, solve_periodic(osc, 1.0, harmonics=5).coefficients, 1.0)
    >>> chk.agree, chk.drift < 1e-4, chk.problems, chk.hb["backlash"]["impact"], chk.time_domain["backlash"]["impact"]
    (True, True, (), 'none', 'none')
    """

    agree: bool
    drift: float
    hb: dict
    time_domain: dict
    problems: tuple[str, ...]
    validation: Any = field(repr=False)


def orbit_check(
    system: MechanicalSystem,
    coefficients: ArrayLike,
    omega: float,
    subharmonic: int = 1,
    periods: int = 3,
    drift_tol: float = 5e-2,
    contact_rtol: float = 0.05,
) -> OrbitCheck:
    """Integrate ``periods`` periods from the HB state at t = 0 and compare with the HB orbit.

    The period-map drift is the test of the orbit: the in-period drift of an impacting orbit
    is dominated by the velocity jumps of impacts shifted by a tiny timing error and says
    little about the orbit itself. Contact elements (those with a ``gap``) must also agree
    on the impact type and, within ``contact_rtol``, the P-P deflection.

    Parameters
    ----------
    system : MechanicalSystem
    coefficients : array_like, shape (n, 2H+1)
        Fourier coefficients of every coordinate (fundamental omega / subharmonic).
    omega : float
        Excitation angular frequency [rad/s].
    subharmonic : int
    periods : int
        Excitation periods integrated per response period.
    drift_tol, contact_rtol : float

    Returns
    -------
    OrbitCheck

    Examples
    --------
    >>> from hbtool.eom.elements import Backlash
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.solve import orbit_check, solve_periodic
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[4.0]],
    ...                        elements=(Backlash([1.0], stiffness=10.0, gap=0.5),),
    ...                        excitation=HarmonicExcitation([10.0], [[1.0]], [[0.0]]))
    >>> c = solve_periodic(osc, 1.0, harmonics=5).coefficients
    >>> orbit_check(osc, c, 1.0).agree
    True
    >>> bad = orbit_check(osc, 2.0 * c, 1.0)          # not an orbit: caught by the drift and the deflection
    >>> bad.agree, bad.problems
    (False, ('period-map drift 1.75e+00 > 5.0e-02', 'backlash: P-P deflection 3.077e-01 (HB) vs 6.284e-01'))
    """
    from hbtool.solvers.metrics import mesh_metrics
    from hbtool.solvers.timedomain import validate_orbit

    c = np.asarray(coefficients, dtype=float)
    h = (c.shape[1] - 1) // 2
    b = HarmonicBasis(h, 2 * h + 1)
    om = omega / subharmonic
    q0 = b.synthesize(c)[:, 0]
    v0 = b.synthesize(b.derivative(c, om))[:, 0]
    val = validate_orbit(system, omega, q0, v0, periods=periods * subharmonic, period_multiple=subharmonic)
    end = float(np.max(val.endpoint_drift)) if np.size(val.endpoint_drift) else float("inf")
    bad = [] if np.isfinite(end) and end <= drift_tol else [f"period-map drift {end:.2e} > {drift_tol:.1e}"]
    orb = orbit(system, c, omega, subharmonic)
    hb, td = {}, {}
    for e in system.elements:
        tdm = val.contact_metrics.get(e.name)
        if tdm is None:
            continue
        d = np.asarray(e.direction)
        hbm = mesh_metrics(d @ orb.q, d @ orb.qddot, float(getattr(e, "gap", 0.0)), periods=float(subharmonic))
        hb[e.name], td[e.name] = hbm, tdm
        if hbm["impact"] != tdm["impact"]:
            bad.append(f"{e.name}: impact {hbm['impact']} (HB) vs {tdm['impact']} (time domain)")
        elif abs(hbm["pp_disp"] - tdm["pp_disp"]) > contact_rtol * max(tdm["pp_disp"], 1e-300):
            bad.append(f"{e.name}: P-P deflection {hbm['pp_disp']:.3e} (HB) vs {tdm['pp_disp']:.3e}")
    return OrbitCheck(not bad, end, hb, td, tuple(bad), val)
