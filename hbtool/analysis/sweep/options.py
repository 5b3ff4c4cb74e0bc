"""Options of an engine-speed sweep (:class:`SweepOptions`), validated where they are built."""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields

import numpy as np

from hbtool.exceptions import ModelError
from hbtool.solvers.continuation import ContinuationOptions
from hbtool.solvers.hb.floquet import FLOQUET_METHODS

#: An orbit "clearly rattles" (and may use the smoothed impact law) when it leaves a flank it
#: touches by more than this fraction of b/2 (2.5e-6 m on the paper's gears, 50 smoothing
#: widths): drag-loaded contact stays within ~1e-7 m of the flank.
IMPACT_LAW_CLEARANCE = 0.05


#: The mesh metrics :attr:`SweepOptions.harmonics_outputs` may compare between levels of H.
HARMONICS_OUTPUTS = ("pp_disp", "pp_accel", "min_disp", "max_disp")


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


#: The sweep solvers (:attr:`SweepOptions.solver`) and the exact solver's knot sets.
SOLVERS = ("hb", "exact")
KNOTS = ("default", "fine")
#: The options the exact solver takes (HB takes every one but ``knots``).
EXACT_OPTIONS = frozenset(
    {"solver", "knots", "friction_rate", "period_doubling", "locate_events", "spot_checks", "spot_check_periods",
     "max_wall_time"}
)  # fmt: skip


def _default(f):
    """A dataclass field's default value."""
    return f.default_factory() if f.default_factory is not MISSING else f.default


@dataclass(frozen=True)
class SweepOptions:
    """Options of :func:`sweep_case` (validated at construction).

    Parameters
    ----------
    solver : str
        ``"hb"`` (harmonic balance and continuation, :func:`sweep_case`) or ``"exact"`` (the
        exact piecewise-linear shooting, :func:`hbtool.analysis.sweep.exact.exact_sweep`). The
        exact solver takes ``friction_rate``, ``knots``, ``period_doubling``,
        ``locate_events``, ``spot_checks``, ``spot_check_periods`` and ``max_wall_time``; an
        HB-only option set to other than its default is refused with it.
    knots : str
        ``solver = "exact"``: knots of the clutch's tanh switches, ``"default"`` (13 within
        3.5/s_C) or ``"fine"`` (89 within 5.5/s_C, where a pair separates by nanometres:
        docs/sweeps.md).
    harmonics : int
        H of the continuation (of the firing frequency).
    samples : int, optional
        AFT samples N (default 32 H: impacting orbits of the unloaded gear need far more
        samples than harmonics, and the Jacobian cost grows only like N log N).
    friction_rate : float, optional
        Rate scale alpha of the clutch friction switches (1: the paper's s_C). Default: 0.1
        with HB (its orbits need the smoother switch), 1 with the exact solver.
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
        Floquet multipliers at every point, period-doubling / Neimark-Sacker detection.
    stability_method : str
        ``"sampled-monodromy"`` (the monodromy matrix of the linearisation sampled at the N
        AFT instants; all 2n multipliers, no selection) or ``"hill"`` (Hill's method on
        ``stability_harmonics``); see :func:`hbtool.solvers.hb.floquet.floquet_of`.
    stability_harmonics : int
        Harmonics of the Hill perturbation basis (``stability_method="hill"``, and Hill's
        check at the check points).
    stability_samples : int, optional
        Sample intervals of the sampled monodromy at H = ``harmonics`` (default 16H, half the
        default AFT samples; scaled with H where the sweep escalates). The error of the
        multipliers falls as 1/N^2 where the laws are smooth and as 1/N at transitions.
    period_doubling : bool
        At every period doubling located on the T-periodic branch, switch to the branch of twice
        the period (by HB alone, along the critical mode: :mod:`hbtool.solvers.hb.switching`)
        and trace it over the range until it rejoins, with its stability and grazings; stored
        beside the sweep's points (``pd_*`` variables, dim ``pd_point``;
        :mod:`hbtool.analysis.sweep.doubled`).
    non_periodic_periods : int
        Where no traced response is stable (a ``non_periodic`` band of the attractor map,
        :mod:`hbtool.analysis.sweep.attractors`), run the time domain on the paper's laws for
        this many periods from the unstable T-orbit nearest the middle of every stretch of at
        most 100 r/min of the band (each the answer for its stretch; a stretch without a point
        of the branch is run at its middle from the nearest orbit), the first half a
        warm-up not tested for periodicity (on the unstable orbit a run is periodic to the
        tolerance until the instability shows), and take its verdict (``non_periodic_checks``
        attribute; 0: none).
    locate_events : bool
        Locate where a mesh grazes a flank (the contact pattern, and with it the impact type,
        changes) by bisection inside each continuation segment, and store both ends of the
        located bracket as points, so that the rattle-band edges do not depend on the step
        (:func:`hbtool.solvers.hb.events.contact_events`).
    stretches : int
        Stretches of equal speed span the range is cut into, each traced from its own start
        point and joined where they meet (:mod:`hbtool.analysis.sweep.stretches`), so that
        :func:`sweep_case` can trace them on several processes (``workers``); the points
        depend on the stretches, not on the workers. 1: one trace over the whole range.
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
    harmonics_min : int, optional
        Choose H per stretch (None: H = ``harmonics`` throughout). The sweep then checks, at
        its start and every ``harmonics_span`` r/min, whether H/2 gives the
        ``harmonics_outputs`` of both pairs within ``harmonics_rtol`` of H and the same impact
        types (a direct solve at H/2 from the truncated orbit), and goes down while it does,
        not below ``harmonics_min``; where it does not, whether 2H changes them by more than
        that, and goes up while it does, not beyond ``harmonics``. A segment that stops below
        ``harmonics`` goes on at 2H before any bridge. Every check is listed in the
        ``harmonics_checks`` attribute, every change of H in ``law_switches``.
    harmonics_rtol : float
        Relative change of the compared outputs between two levels below which the lower
        level is used.
    harmonics_outputs : tuple of str
        Mesh metrics compared between levels (``pp_disp``, ``pp_accel``, ``min_disp``,
        ``max_disp``); the impact types always are. The unloaded pair's P-P acceleration
        converges far more slowly in H than the deflections (4-9 % between H = 128 and 256 on
        B-WOT without impacts), so including it keeps H high nearly everywhere.
    harmonics_span : float
        Speed span [r/min] between the checks of H.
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
    >>> SweepOptions(solver="exact").friction_rate   # the paper's friction switch
    1.0
    >>> try:
    ...     SweepOptions(solver="exact", harmonics=64)
    ... except ValueError as exc:
    ...     print(str(exc)[:46])
    harmonics: not options of solver = 'exact' (it
    >>> try:
    ...     SweepOptions(harmonics=0)
    ... except ValueError as exc:
    ...     print(exc)
    harmonics must be an integer >= 1, got 0
    """

    solver: str = "hb"
    knots: str = "default"
    harmonics: int = 128
    samples: int | None = None
    friction_rate: float | None = None
    contact_width: float = 0.0
    impact_width: float = 1e-3
    stability: bool = True
    stability_method: str = "sampled-monodromy"
    stability_harmonics: int = 16
    stability_samples: int | None = None
    period_doubling: bool = False
    non_periodic_periods: int = 0
    locate_events: bool = True
    stretches: int = 1
    bridge_steps: tuple[float, ...] = (2.0, 5.0, 10.0, 25.0, 50.0)
    max_segments: int = 200
    check_points: int = 4
    spot_checks: int = 0
    spot_check_periods: int = 3
    max_wall_time: float = math.inf
    harmonics_min: int | None = None
    harmonics_rtol: float = 0.01
    harmonics_outputs: tuple[str, ...] = ("pp_disp",)
    harmonics_span: float = 100.0
    escalate_harmonics: bool = True
    continuation: ContinuationOptions = field(default_factory=lambda: SWEEP_CONTINUATION)

    def __post_init__(self) -> None:
        def integer(name: str, minimum: int) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < minimum:
                raise ModelError(f"{name} must be an integer >= {minimum}, got {v!r}")

        def number(name: str) -> float:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)):
                raise ModelError(f"{name} must be a number, got {v!r}")
            return float(v)

        if self.solver not in SOLVERS:
            raise ModelError(f"solver must be one of {', '.join(SOLVERS)}, got {self.solver!r}")
        if self.knots not in KNOTS:
            raise ModelError(f"knots must be one of {', '.join(KNOTS)}, got {self.knots!r}")
        if self.friction_rate is None:  # frozen: the resolved default is set once, here
            object.__setattr__(self, "friction_rate", 1.0 if self.solver == "exact" else 0.1)
        integer("harmonics", 1)
        if self.samples is not None:
            integer("samples", 2 * int(self.harmonics) + 1)
        if not (math.isfinite(number("friction_rate")) and 0 < self.friction_rate <= 1):
            raise ModelError(f"friction_rate must be in (0, 1], got {self.friction_rate!r}")
        for name in ("contact_width", "impact_width"):
            v = number(name)
            if not (math.isfinite(v) and 0 <= v < 1):
                raise ModelError(f"{name} must be in [0, 1) (relative to b/2), got {v!r}")
        for name in ("stability", "escalate_harmonics", "locate_events", "period_doubling"):
            if not isinstance(getattr(self, name), bool):
                raise ModelError(f"{name} must be true or false, got {getattr(self, name)!r}")
        integer("stability_harmonics", 1)
        if self.stability_samples is not None:
            integer("stability_samples", 2 * int(self.harmonics) + 1)
        if self.stability_method not in FLOQUET_METHODS:
            raise ModelError(
                f"stability_method must be one of {', '.join(FLOQUET_METHODS)}, got {self.stability_method!r}"
            )
        steps = self.bridge_steps
        if (
            not isinstance(steps, tuple)
            or not steps
            or any(
                isinstance(s, bool) or not isinstance(s, (int, float)) or not (math.isfinite(s) and s > 0)
                for s in steps
            )
        ):
            raise ModelError(f"bridge_steps must be a tuple of positive speeds [r/min], got {steps!r}")
        integer("stretches", 1)
        integer("max_segments", 1)
        integer("check_points", 0)
        integer("spot_checks", 0)
        integer("spot_check_periods", 1)
        integer("non_periodic_periods", 0)
        if self.harmonics_min is not None:
            integer("harmonics_min", 1)
            if self.harmonics_min > self.harmonics:
                raise ModelError(
                    f"harmonics_min must not exceed harmonics ({self.harmonics}), got {self.harmonics_min!r}"
                )
        if not (math.isfinite(number("harmonics_rtol")) and 0 < self.harmonics_rtol < 1):
            raise ModelError(f"harmonics_rtol must be in (0, 1), got {self.harmonics_rtol!r}")
        outs = self.harmonics_outputs
        if not isinstance(outs, tuple) or any(o not in HARMONICS_OUTPUTS for o in outs):
            raise ModelError(f"harmonics_outputs must be a tuple of {', '.join(HARMONICS_OUTPUTS)}, got {outs!r}")
        if not (math.isfinite(number("harmonics_span")) and self.harmonics_span > 0):
            raise ModelError(f"harmonics_span must be a positive speed span [r/min], got {self.harmonics_span!r}")
        if not (number("max_wall_time") > 0):
            raise ModelError(f"max_wall_time must be > 0 [s], got {self.max_wall_time!r}")
        if not isinstance(self.continuation, ContinuationOptions):
            raise ModelError(f"continuation must be a ContinuationOptions, got {type(self.continuation).__name__}")
        self._check_solver_options()

    def require_hb(self, what: str) -> None:
        """Refuse options of the exact solver where only harmonic balance runs (``what``)."""
        if self.solver != "hb":
            raise ModelError(
                f"{what} runs harmonic balance: its options must have solver = 'hb', got {self.solver!r} "
                "(the exact solver's sweeps: hbtool.analysis.sweep.exact.exact_case_sweep, a study's "
                "[sweep] table, hbtool sweep --solver exact)"
            )

    def _check_solver_options(self) -> None:
        """An option the chosen solver does not take is refused unless it has its default."""
        names = {f.name for f in fields(self)}
        own = EXACT_OPTIONS if self.solver == "exact" else names - {"knots"}
        given = [f.name for f in fields(self) if f.name not in own and getattr(self, f.name) != _default(f)]
        if given:
            raise ModelError(
                f"{', '.join(given)}: not options of solver = {self.solver!r} "
                + (
                    f"(it takes {', '.join(sorted(own - {'solver'}))}; docs/sweeps.md)"
                    if self.solver == "exact"
                    else "(the exact solver's: solver = 'exact')"
                )
            )

    @classmethod
    def from_table(cls, table: dict) -> SweepOptions:
        """Options from a ``[sweep]`` table (TOML: lists for tuples); an unknown key is a
        clear error naming the valid ones.

        Examples
        --------
        >>> from hbtool.analysis.sweep.options import SweepOptions
        >>> o = SweepOptions.from_table({"harmonics": 64, "bridge_steps": [2.0, 10.0], "max_wall_time": 60.0})
        >>> o.harmonics, o.time_samples, o.bridge_steps, o.max_wall_time
        (64, 2048, (2.0, 10.0), 60.0)
        >>> try:
        ...     SweepOptions.from_table({"harmonic": 64})
        ... except ValueError as exc:
        ...     print(str(exc)[:54])
        unknown sweep option 'harmonic'; valid: solver, knots,
        """
        if not isinstance(table, dict):
            raise ModelError(f"a [sweep] table must be a table of options, got {type(table).__name__}")
        names = [f.name for f in fields(cls) if f.name != "continuation"]
        for k in table:
            if k not in names:
                raise ModelError(f"unknown sweep option {k!r}; valid: {', '.join(names)}")
        kw = dict(table)
        for name in ("bridge_steps", "harmonics_outputs"):
            if isinstance(kw.get(name), list):
                kw[name] = tuple(kw[name])
        return cls(**kw)

    def stability_samples_at(self, harmonics: int) -> int:
        """Sample intervals of the sampled monodromy for an orbit of ``harmonics``."""
        base = self.stability_samples if self.stability_samples is not None else 16 * int(self.harmonics)
        return max(2 * int(harmonics) + 1, round(base * int(harmonics) / int(self.harmonics)))

    @property
    def adapts_harmonics(self) -> bool:
        """H is chosen per stretch (``harmonics_min`` given)."""
        return self.harmonics_min is not None

    def harmonics_ladder(self) -> tuple[int, ...]:
        """The H a sweep may choose, lowest first: ``harmonics`` halved down to
        ``harmonics_min`` (just ``harmonics`` when H is not chosen).

        Examples
        --------
        >>> from hbtool.analysis.sweep.options import SweepOptions
        >>> SweepOptions(harmonics=128, harmonics_min=20).harmonics_ladder(), SweepOptions().harmonics_ladder()
        ((32, 64, 128), (128,))
        """
        h, out = int(self.harmonics), []
        while self.harmonics_min is not None and h // 2 >= self.harmonics_min and h % 2 == 0:
            out.append(h)
            h //= 2
        return tuple(reversed([*out, h]))

    @property
    def time_samples(self) -> int:
        """N actually used."""
        return int(self.samples) if self.samples is not None else 32 * int(self.harmonics)
