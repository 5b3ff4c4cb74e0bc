"""One vocabulary for the outcome of every computation.

Every result object of hbtool (a Newton solve, an HB solution, a continuation branch, a
time-domain run, an H-convergence study, a sweep, a batch task) has ``status`` (a
:class:`Status`), ``message`` (a sentence saying what happened, with the numbers) and
``success`` (``status.success``: derived, so the two cannot disagree). Numerical outcomes
never raise; bad input raises :class:`hbtool.exceptions.ModelError`.

Because :class:`Status` is a :class:`str` enum, a status compares equal to its value
(``res.status == "complete"``) and is written to JSON and NetCDF as that string.

=====================  =========  ====================================================
status                 success    meaning
=====================  =========  ====================================================
``converged``          yes        a point solve met its tolerance
``periodic``           yes        a time-domain run reached a periodic steady state
``complete``           yes        a traced range (continuation, sweep, batch) reached its end
``settled``            yes        outputs stopped changing with the number of harmonics
``spurious``           no         converged, but the time-domain check disagrees
``max_iterations``     no         Newton's iteration limit
``line_search_failed`` no         no descent along the Newton direction
``stalled``            no         Newton made no progress
``non_finite``         no         the residual or a step became inf/nan
``singular``           no         a linear solve failed
``not_periodic``       no         no period found within the time-domain budget
``not_settled``        no         outputs still change between the last levels in H
``not_applicable``     no         the request does not apply (e.g. doubling a stable orbit)
``start_failed``       no         the first point of a branch did not converge
``step_too_small``     no         the continuation step fell below its minimum
``max_steps``          no         the continuation's step limit
``out_of_bounds``      no         the branch left the parameter bounds
``stopped``            no         a callback asked to stop
``stuck``              no         the branch keeps turning back at one parameter value
``partial``            no         a range stopped early; every point computed is kept
``timeout``            no         the wall-time budget was used up
``interrupted``        no         Ctrl-C; every point computed is kept
``failed``             no         nothing usable was produced (the message says why)
=====================  =========  ====================================================
"""

from __future__ import annotations

from enum import StrEnum


class Status(StrEnum):
    """Outcome of a computation (see the module docstring for the table).

    Examples
    --------
    >>> from hbtool.status import Status
    >>> Status.COMPLETE == "complete", Status.COMPLETE.success, Status("partial").success
    (True, True, False)
    >>> import json
    >>> json.dumps({"status": Status.NOT_PERIODIC})
    '{"status": "not_periodic"}'
    """

    CONVERGED = "converged"
    PERIODIC = "periodic"
    COMPLETE = "complete"
    SETTLED = "settled"
    SPURIOUS = "spurious"
    MAX_ITERATIONS = "max_iterations"
    LINE_SEARCH_FAILED = "line_search_failed"
    STALLED = "stalled"
    NON_FINITE = "non_finite"
    SINGULAR = "singular"
    NOT_PERIODIC = "not_periodic"
    NOT_SETTLED = "not_settled"
    NOT_APPLICABLE = "not_applicable"
    START_FAILED = "start_failed"
    STEP_TOO_SMALL = "step_too_small"
    MAX_STEPS = "max_steps"
    OUT_OF_BOUNDS = "out_of_bounds"
    STOPPED = "stopped"
    STUCK = "stuck"
    PARTIAL = "partial"
    TIMEOUT = "timeout"
    INTERRUPTED = "interrupted"
    FAILED = "failed"

    def __repr__(self) -> str:
        # shown as its value: a status reads like the string it is written as
        return repr(self.value)

    @property
    def success(self) -> bool:
        """True for the outcomes that deliver what was asked."""
        return self in _SUCCESS


_SUCCESS = frozenset({Status.CONVERGED, Status.PERIODIC, Status.COMPLETE, Status.SETTLED})
