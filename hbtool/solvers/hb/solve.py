"""High-level periodic solve: initial guess, nonsmooth homotopy, spurious-solution guard.

Strategy of :func:`solve_periodic` (every stage's cost is included in ``wall_time_s`` and
every Newton run is recorded in ``HBSolution.stages``):

1. Start stages (:mod:`hbtool.solvers.hb.start`, an explicit list chosen from the options):
   given coefficients (warm start, any H: truncated or zero-padded), else the static
   equilibrium with zero harmonics (``start="static"``), else a time-domain warm-up whose
   last period is Fourier-analysed (``start="time"``). ``start="auto"`` tries the static
   guess and falls back to the warm-up when Newton fails from it or the guard rejects the
   result; the warm-up then starts on the last converged (smoothed) orbit of the homotopy,
   whose mean and slow harmonics are already right.
2. Homotopy (:mod:`hbtool.solvers.hb.homotopy`) ending at the laws as given: rate scaling of
   the friction switches, tanh smoothing of exact backlash laws with shrinking widths, a
   doubling ladder in H; failed stages are retried after intermediate ones (step rejection
   and recovery). The final stage is always the system's own laws.
3. Newton (:func:`~hbtool.solvers.hb.newton.newton`) on the scaled residual with the exact
   Jacobian (``jacobian="auto"`` alternates with the sampling-resolved one when a stage fails).
4. Guard (``validate=True``, :func:`hbtool.solvers.hb.check.orbit_check`):
   ``validate_periods`` periods integrated in the time domain from the HB state at t = 0;
   the solution is accepted only if the period-map drift is below ``drift_tol`` and every
   backlash element has the same impact type and a P-P deflection within ``contact_rtol``
   in both; otherwise ``status="spurious"``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hbtool.eom.system import MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.solvers.hb.basis import HarmonicBasis
from hbtool.solvers.hb.floquet import floquet_of
from hbtool.solvers.hb.homotopy import NewtonStage, problem_args
from hbtool.solvers.hb.post import Orbit, orbit
from hbtool.solvers.hb.residual import HBProblem
from hbtool.solvers.hb.start import Attempt, StartContext, start_stages
from hbtool.solvers.stability import FloquetResult
from hbtool.status import Status

START_MODES = ("auto", "static", "time")
JACOBIAN_MODES = ("auto", "exact", "resolved")
LINEAR_SOLVERS = ("auto", "direct", "krylov")


def _positive_int(name: str, value: Any, minimum: int = 1) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ModelError(f"{name} must be an integer >= {minimum}, got {value!r}")


def _positive(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
        raise ModelError(f"{name} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True)
class HBOptions:
    """Options of :func:`solve_periodic` (validated at construction).

    Parameters
    ----------
    harmonics : int
        H >= 1 (of omega / nu).
    samples : int, optional
        AFT samples N at H (default: the sampling rule of :mod:`hbtool.solvers.hb.basis`);
        coarse homotopy levels use their own default.
    subharmonic : int
        nu >= 1.
    start : {"auto", "static", "time"}
        Cold-start guess when no initial coefficients are given: ``"static"`` runs the
        homotopy from the static equilibrium, ``"time"`` a time-domain warm-up of
        ``warmup_periods`` periods, ``"auto"`` the first and then the second if the first
        fails or (with ``validate``) is not confirmed.
    warmup_periods : int
        Length of the time-domain warm-up [excitation periods]. Started on the coarse
        homotopy orbit, 4, 10 and 30 periods all led HB at H = 256 to the same double-sided
        orbit of A-WOT as the last period of a 600-period run from the static state (and
        10 periods on A-coast); the default keeps a margin.
    condense : {"auto", True, False}
        Exact condensation onto the coordinates touched by nonlinear elements.
    jacobian : {"exact", "resolved", "auto"}
        Newton Jacobian (the residual is always the law as given); ``"auto"`` alternates
        exact / resolved when a stage stalls.
    linear_solver : {"auto", "direct", "krylov"}
        Newton steps by dense LU or by matrix-free preconditioned GMRES
        (:mod:`hbtool.solvers.hb.krylov`); ``"auto"``: GMRES from
        :data:`~hbtool.solvers.hb.homotopy.KRYLOV_MIN_UNKNOWNS` retained unknowns on (the
        dense Jacobian of H = 1536 on the driveline alone would be 680 MB).
    tol : float
        Max scaled residual for convergence.
    max_iter : int
        Newton iterations per stage.
    validate : bool
        Short time-domain check of the orbit (the spurious-solution guard).
    validate_periods : int
        Periods of that check (per response period).
    drift_tol : float
        Largest accepted scaled period-map drift (state after each period against the HB
        state at t = 0) of the validated orbit. Measured on correct driveline orbits:
        1e-4 to 3e-3 without impacts and on A-WOT, 1.9e-2 on A-coast (decaying over the
        periods: the truncation error of H = 256 relaxing); a wrong branch is caught by the
        contact checks rather than by this number.
    contact_rtol : float
        Largest accepted relative difference of the P-P deflection of every backlash
        element between the HB orbit and the time-domain check (impact types must agree).
    max_wall_time : float
        Wall-time budget [s] of the solve (inf for none): Newton stops with status
        ``timeout`` when it runs out, keeping its last iterate.

    Examples
    --------
    >>> from hbtool.solvers.hb.solve import HBOptions
    >>> HBOptions(harmonics=128, validate=True).harmonics
    128
    >>> try:
    ...     HBOptions(jacobian="newton")
    ... except ValueError as exc:
    ...     print(exc)
    jacobian must be one of ('auto', 'exact', 'resolved'), got 'newton'
    """

    harmonics: int = 64
    samples: int | None = None
    subharmonic: int = 1
    start: str = "auto"
    warmup_periods: int = 10
    condense: bool | str = "auto"
    jacobian: str = "exact"
    linear_solver: str = "auto"
    tol: float = 1e-9
    max_iter: int = 80
    validate: bool = False
    validate_periods: int = 3
    drift_tol: float = 5e-2
    contact_rtol: float = 0.05
    max_wall_time: float = math.inf

    def __post_init__(self) -> None:
        _positive_int("harmonics", self.harmonics)
        if self.samples is not None:
            _positive_int("samples", self.samples)
        _positive_int("subharmonic", self.subharmonic)
        for name, allowed in (("start", START_MODES), ("jacobian", JACOBIAN_MODES), ("linear_solver", LINEAR_SOLVERS)):
            if getattr(self, name) not in allowed:
                raise ModelError(f"{name} must be one of {allowed}, got {getattr(self, name)!r}")
        if self.condense not in ("auto", True, False):
            raise ModelError(f"condense must be 'auto', True or False, got {self.condense!r}")
        for name in ("warmup_periods", "max_iter", "validate_periods"):
            _positive_int(name, getattr(self, name))
        for name in ("tol", "drift_tol", "contact_rtol"):
            _positive(name, getattr(self, name))
        mw = self.max_wall_time
        if isinstance(mw, bool) or not isinstance(mw, (int, float)) or not mw > 0 or math.isnan(mw):
            raise ModelError(f"max_wall_time must be > 0 s (inf for none), got {mw!r}")
        if not isinstance(self.validate, bool):
            raise ModelError(f"validate must be True or False, got {self.validate!r}")

    @classmethod
    def build(cls, options: HBOptions | None = None, **overrides: Any) -> HBOptions:
        """``options`` (default: the defaults) with ``overrides`` replaced; an unknown name or
        an object that is not an :class:`HBOptions` is a clear error.

        Examples
        --------
        >>> from hbtool.solvers.hb.solve import HBOptions
        >>> HBOptions.build(HBOptions(harmonics=32), tol=1e-7).tol
        1e-07
        >>> try:
        ...     HBOptions.build(harmonic=32)
        ... except TypeError as exc:
        ...     print(exc)
        unknown HB option(s) 'harmonic'; valid: harmonics, samples, subharmonic, start, ..., max_wall_time
        """
        if options is not None and not isinstance(options, cls):
            raise TypeError(
                f"options must be an HBOptions, got {type(options).__name__} (use HBOptions(**table) for a table)"
            )
        names = [f.name for f in fields(cls)]
        unknown = [k for k in overrides if k not in names]
        if unknown:
            raise TypeError(f"unknown HB option(s) {', '.join(map(repr, unknown))}; valid: {', '.join(names)}")
        base = options or cls()
        return replace(base, **overrides) if overrides else base


@dataclass(frozen=True, eq=False)
class HBSolution:
    """A harmonic-balance solution with its convergence record.

    Attributes
    ----------
    status : Status
        ``converged`` (``success``), ``spurious`` (converged residual, orbit not confirmed
        by the time-domain check), or the Newton status of the last stage (``stalled``,
        ``max_iterations``, ...).
    message : str
    omega : float
        Excitation angular frequency [rad/s].
    harmonics, samples, subharmonic : int
        H, N and nu of the returned orbit.
    coefficients : ndarray, shape (n, 2H+1)
        Fourier coefficients of every coordinate (units of ``system.dof_units``), always of
        the system's own laws (the homotopy's regularised stages only lead there).
    residual : float
        Final max scaled residual (dimensionless).
    iterations, jacobians : int
        Newton iterations and Jacobian factorisations summed over the stages.
    condensed : bool
    start : str
        How the initial guess was made (``"given"``, ``"static"``, ``"time"``, ...).
    stages : tuple of NewtonStage
        One record per Newton run.
    validation : OrbitValidation or None
        The time-domain check when ``validate``.
    wall_time_s : float
        Everything included (guess, warm-up, all stages, validation).
    options : HBOptions
        The options the solve ran with.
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
    >>> sol.success, sol.status, sol.start, sol.coefficients.shape
    (True, 'converged', 'static', (1, 11))
    >>> q0, qdot0 = sol.state()
    >>> round(float(q0[0]), 4), round(float(qdot0[0]), 4), sol.orbit(64).q.shape
    (0.4454, 0.0678, (1, 64))
    """

    status: Status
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
    stages: tuple[NewtonStage, ...]
    validation: Any
    wall_time_s: float
    options: HBOptions = field(repr=False)
    system: MechanicalSystem = field(repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", Status(self.status))

    @property
    def success(self) -> bool:
        """Converged, and (when validated) confirmed by the time-domain check."""
        return self.status.success

    def orbit(self, samples: int | None = None) -> Orbit:
        """Time histories over one response period (see :func:`~hbtool.solvers.hb.post.orbit`)."""
        return orbit(self.system, self.coefficients, self.omega, self.subharmonic, samples)

    def floquet(self, harmonics: int | None = 16) -> FloquetResult:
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
        problem = HBProblem(self.system, harmonics=self.harmonics, samples=self.samples, subharmonic=self.subharmonic)
        return floquet_of(problem, self.coefficients, self.omega, harmonics)

    def state(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(q, q') at t = 0 [coordinate units, per s]."""
        b = HarmonicBasis(self.harmonics, 2 * self.harmonics + 1)
        c = self.coefficients
        om = self.omega / self.subharmonic
        return b.synthesize(c)[:, 0], b.synthesize(b.derivative(c, om))[:, 0]


def solve_periodic(
    system: MechanicalSystem,
    omega: float,
    options: HBOptions | None = None,
    *,
    initial: ArrayLike | None = None,
    initial_omega: float | None = None,
    **overrides: Any,
) -> HBSolution:
    """Periodic steady state of ``system`` at excitation frequency ``omega`` by HB.

    Parameters
    ----------
    system : MechanicalSystem
    omega : float
        Excitation angular frequency [rad/s], > 0.
    options : HBOptions, optional
        Default :class:`HBOptions`.
    initial : array_like, shape (n, P'), optional
        Fourier coefficients of a nearby solution (warm start; any number of harmonics).
    initial_omega : float, optional
        Excitation frequency [rad/s] of ``initial``. When given and the direct warm solve
        fails, omega is stepped from it in 5, then 20 equal sub-steps, each warm-started from
        the previous one (natural-parameter continuation; measured on A-WOT: a 1 % speed
        step fails directly at H = 128 and 256, five 0.2 % steps succeed).
    **overrides
        Fields of :class:`HBOptions` replaced for this call (``harmonics=128``, ...).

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
    opt = HBOptions.build(options, **overrides)
    if (
        isinstance(omega, bool)
        or not isinstance(omega, (int, float, np.floating))
        or not (np.isfinite(omega) and omega > 0)
    ):
        raise ModelError(f"omega must be a positive angular frequency [rad/s], got {omega!r}")
    # validates H, N, nu and the memory they need against the system before any work
    problem_args(system, opt, opt.harmonics)
    c0 = None
    if initial is not None:
        c0 = np.asarray(initial, dtype=float)
        if c0.ndim != 2 or c0.shape[0] != system.n_dof:
            raise ModelError(f"initial must have shape ({system.n_dof}, P), got {c0.shape}")
    ctx = StartContext(system, float(omega), opt, deadline=t0 + opt.max_wall_time)
    attempt = None
    for stage in start_stages(opt, c0, initial_omega):
        if attempt is not None and (attempt.status == Status.TIMEOUT or not stage.after(attempt)):
            break
        attempt = stage.run(ctx, c0, initial_omega, attempt)
    return _solution(ctx, attempt, time.perf_counter() - t0)


def _solution(ctx: StartContext, attempt: Attempt, wall: float) -> HBSolution:
    run = attempt.run
    prob, r = run.problem, run.result
    records = tuple(ctx.records)
    return HBSolution(
        status=attempt.status,
        message=attempt.message,
        omega=ctx.omega,
        harmonics=prob.harmonics,
        samples=prob.samples,
        subharmonic=prob.subharmonic,
        coefficients=prob.expand(r.x, ctx.omega),
        residual=r.residual,
        iterations=sum(s.iterations for s in records),
        jacobians=sum(s.jacobians for s in records),
        condensed=prob.condensed,
        start=attempt.how,
        stages=records,
        validation=attempt.validation,
        wall_time_s=wall,
        options=ctx.options,
        system=ctx.system,
    )
