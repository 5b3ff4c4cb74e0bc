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
  solved directly from the last point (:func:`hbtool.solvers.hb.solve.solve_periodic`
  with its smoothing homotopy and speed sub-stepping) and a new continuation segment
  starts there. The gap is recorded (``segment`` per point, ``gaps`` attribute); a fold
  inside a gap is not located.
- **Convergence in H.** Every point carries the truncation residual: the solution padded
  to 2H satisfies the 2H equations to this scaled residual. At ``check_points`` points
  spread over the sweep the solution is re-solved at 2H and its P-P deflections and impact
  types compared (``h_check_*`` attributes).
- **Escalation.** Where no bridge converges at H, the stop is re-solved at 2H from its own
  orbit and traced 25 r/min at 2H, then back to H; the cold restart (with a long time-domain
  warm-up) is the last resort.
- **Stability.** The monodromy matrix of the linearisation sampled along the orbit at every
  point (``stability_method``), Hill's method on ``stability_harmonics`` harmonics as the
  check at the check points.
- **Attractors.** The rattle a sweep reports (``rattle`` of :func:`sweep_summary`) is that of
  the attractor map: at each speed the stable responses of every traced branch (the T-branch,
  the period-doubled ones with ``period_doubling``), the time domain's verdict where none is
  stable (``non_periodic_periods``); the T-branch's own impacts, stable or not, are
  ``rattle_branch``.
- **Stretches.** ``stretches`` cuts the range into stretches traced from their own starts,
  on ``workers`` processes, joined where they meet on one orbit (traced again where not).

Modules: ``options`` (:class:`SweepOptions`), ``laws`` (exact and impact laws), ``trace``
(points by segment), ``tracer`` (continuation segments and the restart policies),
``stretches`` (the range as stretches, serial or concurrent, and their join), ``dataset``
(post-processing into xarray), ``attractors`` (the attractor map), ``summary`` (bands, JSON),
``run`` (:func:`sweep_case`).
"""

from hbtool.analysis.sweep.attractors import attractor_bands, attractor_codes, attractor_rattle
from hbtool.analysis.sweep.dataset import SweepResult, sweep_dataset
from hbtool.analysis.sweep.laws import sweep_law_width, sweep_system
from hbtool.analysis.sweep.options import IMPACT_LAW_CLEARANCE, LONG_WARMUP_PERIODS, SWEEP_CONTINUATION, SweepOptions
from hbtool.analysis.sweep.run import sweep_case
from hbtool.analysis.sweep.summary import MARGINAL_MULTIPLIER, rattle_bands, sweep_summary, unstable_bands
from hbtool.driveline.metrics import MESHES

__all__ = [
    "IMPACT_LAW_CLEARANCE",
    "LONG_WARMUP_PERIODS",
    "MARGINAL_MULTIPLIER",
    "MESHES",
    "SWEEP_CONTINUATION",
    "SweepOptions",
    "SweepResult",
    "attractor_bands",
    "attractor_codes",
    "attractor_rattle",
    "rattle_bands",
    "sweep_case",
    "sweep_dataset",
    "sweep_law_width",
    "sweep_summary",
    "sweep_system",
    "unstable_bands",
]
