"""What a continuation run returns: its points, special points, status and message."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from hbtool.status import Status

Residual = Callable[[NDArray, float], tuple[NDArray, NDArray, NDArray]]


#: The sentence that starts the message of each way a run can end.
STATUS_MESSAGES = {
    Status.COMPLETE: "reached the end of the parameter range",
    Status.MAX_STEPS: "reached the maximum number of steps",
    Status.OUT_OF_BOUNDS: "left the parameter bounds",
    Status.START_FAILED: "the first point did not converge",
    Status.STEP_TOO_SMALL: "the step size fell below ds_min",
    Status.INTERRUPTED: "interrupted",
    Status.STOPPED: "stopped by the callback",
    Status.TIMEOUT: "the wall-time budget was used up",
    Status.STUCK: "the branch keeps turning back at one parameter value",
}


@dataclass(frozen=True)
class SpecialPoint:
    """A bifurcation located on the branch.

    Attributes
    ----------
    kind : str
        ``"fold"``, ``"branch-point"`` or a monitor's name (e.g. ``"period-doubling"``).
    lam : float
        Located parameter value.
    bracket : (float, float)
        Parameter values of the final bisection bracket.
    index : int
        Index of the accepted point just before it.
    x : ndarray
        The state at ``lam``.
    located : bool
        False when the bisection did not converge (``lam`` is then the bracket midpoint).
    ends : tuple of (ndarray, float), or None
        The states and parameter values at the two ends of the final bracket (the test
        function differs between them): what a classification of the event compares.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.continuation import continue_branch
    >>> # x^3 - x + lam = 0 folds at x = +-1 / sqrt 3, lam = x - x^3 = +-2 / (3 sqrt 3) = +-0.3849
    >>> fun = lambda x, l: (np.array([x[0]**3 - x[0] + l]), np.array([[3*x[0]**2 - 1]]), np.array([1.0]))
    >>> fold = continue_branch(fun, np.array([-1.3247]), -1.0, 1.0).special_points[0]
    >>> fold.kind, round(float(fold.lam), 4), round(float(fold.x[0]), 4), fold.located
    ('fold', 0.3849, 0.5774, True)
    """

    kind: str
    lam: float
    bracket: tuple[float, float]
    index: int
    x: NDArray[np.float64] = field(repr=False)
    located: bool = True
    ends: tuple[tuple[NDArray[np.float64], float], tuple[NDArray[np.float64], float]] | None = field(
        default=None, repr=False
    )


@dataclass(frozen=True)
class ContinuationResult:
    """A traced branch: every accepted point, whatever ended the run.

    Attributes
    ----------
    status : Status
        How the run ended (:data:`STATUS_MESSAGES`); ``success`` is True when it reached the
        end of the range (``complete``).
    message : str
    x : ndarray, shape (n_points, n)
    lam : ndarray, shape (n_points,)
    arclength : ndarray, shape (n_points,)
        Cumulative weighted arc length.
    tangent_lam : ndarray, shape (n_points,)
        Parameter component of the unit tangent (its sign changes at folds).
    newton_iterations : ndarray of int, shape (n_points,)
    residual_norm : ndarray, shape (n_points,)
        Scaled max-norm of R at each point.
    special_points : tuple of SpecialPoint
    monitors : dict of str to ndarray
        Values of the monitor functions at each point.
    n_rejected : int
        Rejected steps (corrector failure or too large a turn).
    n_kinks : int
        Steps accepted at a kink of the branch: the tangent turned by more than
        ``max_turn`` and the turn did not shrink when the step was halved (a
        piecewise-smooth branch, e.g. at contact onset), or still exceeded it at
        ``ds_min`` (a corner sharper than the smallest step).
    wall_time_s : float

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.continuation import continue_branch
    >>> # R = x - lam: the straight branch x = lam
    >>> res = continue_branch(lambda x, l: (x - l, np.eye(1), -np.ones(1)), np.zeros(1), 0.0, 1.0)
    >>> res.success, res.status, res.message
    (True, 'complete', 'reached the end of the parameter range')
    >>> res.n_points == res.lam.size, float(res.lam[-1]), bool(np.allclose(res.x[:, 0], res.lam))
    (True, 1.0, True)
    """

    status: Status
    message: str
    x: NDArray[np.float64]
    lam: NDArray[np.float64]
    arclength: NDArray[np.float64]
    tangent_lam: NDArray[np.float64]
    newton_iterations: NDArray[np.int64]
    residual_norm: NDArray[np.float64]
    special_points: tuple[SpecialPoint, ...]
    monitors: dict[str, NDArray[np.float64]]
    n_rejected: int
    n_kinks: int
    wall_time_s: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", Status(self.status))

    @property
    def success(self) -> bool:
        """True if the run reached the end of the range."""
        return self.status.success

    @property
    def n_points(self) -> int:
        """Number of accepted points."""
        return self.lam.size
