"""The continuation options, validated where built."""

from __future__ import annotations

import math
from dataclasses import dataclass

from hbtool.exceptions import ModelError


@dataclass(frozen=True)
class ContinuationOptions:
    """Options of :func:`continue_branch` (validated at construction).

    Parameters
    ----------
    ds : float
        Initial step in the weighted arc length (scaled variables).
    ds_min, ds_max : float
        Step bounds, 0 < ds_min <= ds <= ds_max.
    max_steps : int
        Maximum number of accepted steps.
    param_weight : float
        Weight w of the parameter in the arc-length norm ||(dx, w dlam)||.
    newton_tol : float
        Corrector convergence: max-norm of R (scaled) below this.
    newton_max_iter : int
        Corrector iteration limit.
    target_iterations : int
        Newton iterations aimed at per step (step control).
    max_turn : float
        Largest accepted angle [rad] between successive tangents.
    max_correction : float
        Largest accepted corrector distance relative to the step (weighted norm of the
        correction / ds); larger corrections mean the corrector jumped to another sheet of
        the solution set (near folds of nonsmooth branches), so the step is rejected.
    growth : float
        Largest step growth factor per step (> 1).
    lam_bounds : (float, float) or None
        Parameter bounds; default: the continuation span.
    detect_folds, detect_branch_points : bool
        Monitor the tangent's parameter component and the bordered determinant.
    locate_tol : float
        Bisection stops when the bracket is shorter than this both in the parameter and in
        the arc length (at a fold the parameter error is then O(locate_tol^2)).
    max_wall_time : float
        Wall-time budget [s] (inf for none).

    Examples
    --------
    >>> from hbtool.exceptions import ModelError
    >>> from hbtool.solvers.continuation import ContinuationOptions
    >>> opt = ContinuationOptions(ds=0.01, ds_max=0.1, lam_bounds=(0.0, 2.0))
    >>> opt.ds, opt.ds_min, opt.ds_max, opt.max_steps
    (0.01, 1e-06, 0.1, 500)
    >>> try:
    ...     ContinuationOptions(ds=1.0)             # ds above the default ds_max = 0.5
    ... except ModelError as exc:
    ...     print(exc)
    need 0 < ds_min <= ds <= ds_max < inf; got ds_min=1e-06, ds=1.0, ds_max=0.5
    """

    ds: float = 0.05
    ds_min: float = 1e-6
    ds_max: float = 0.5
    max_steps: int = 500
    param_weight: float = 1.0
    newton_tol: float = 1e-9
    newton_max_iter: int = 12
    target_iterations: int = 4
    max_turn: float = 0.5
    max_correction: float = 0.5
    growth: float = 2.0
    lam_bounds: tuple[float, float] | None = None
    detect_folds: bool = True
    detect_branch_points: bool = True
    locate_tol: float = 1e-6
    max_wall_time: float = math.inf

    def __post_init__(self) -> None:
        if not (0 < self.ds_min <= self.ds <= self.ds_max) or not math.isfinite(self.ds_max):
            raise ModelError(
                f"need 0 < ds_min <= ds <= ds_max < inf; got ds_min={self.ds_min}, ds={self.ds}, ds_max={self.ds_max}"
            )
        for name in ("max_steps", "newton_max_iter", "target_iterations"):
            if int(getattr(self, name)) < 1:
                raise ModelError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        if not self.param_weight > 0:
            raise ModelError(f"param_weight must be > 0, got {self.param_weight!r}")
        if not self.newton_tol > 0:
            raise ModelError(f"newton_tol must be > 0, got {self.newton_tol!r}")
        if not 0 < self.max_turn <= math.pi:
            raise ModelError(f"max_turn must be in (0, pi], got {self.max_turn!r}")
        if not self.max_correction > 0:
            raise ModelError(f"max_correction must be > 0, got {self.max_correction!r}")
        if not self.growth > 1:
            raise ModelError(f"growth must be > 1, got {self.growth!r}")
        if self.lam_bounds is not None and not self.lam_bounds[0] < self.lam_bounds[1]:
            raise ModelError(f"lam_bounds must be (lo, hi) with lo < hi, got {self.lam_bounds!r}")
        if not self.locate_tol > 0:
            raise ModelError(f"locate_tol must be > 0, got {self.locate_tol!r}")
