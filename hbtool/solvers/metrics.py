"""Metrics of sampled responses: periodicity, impact type and mesh figures of merit.

Pure functions on arrays, shared by the time-domain and the harmonic-balance solvers (generic: any
system with clearance elements).
Every signal is sampled on a uniform time grid; "a period" is a whole number of samples.

Impact types of a gear mesh follow spec section 4: from the mesh deflection r over one
steady period (or the whole steady window when the response is not periodic),

- ``"none"``: contact is never lost (r >= b/2 throughout, or r <= -b/2 throughout);
- ``"single-sided"``: contact is lost on one flank and regained on the same flank only;
- ``"double-sided"``: both flanks are touched (r reaches +b/2 and -b/2).

A deflection that touches neither flank in the window (a free-floating gear, which the drag
torques exclude here) is reported as ``"single-sided"``: contact is lost, the other flank
is not reached.

Touching is judged on closed intervals (r >= b/2 is contact), so a deflection resting
exactly on a flank counts as contact; there is no tolerance band, because the backlash law
itself has none (its force is zero at r = +-b/2).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hbtool.eom.system import MechanicalSystem
from hbtool.exceptions import ModelError

IMPACT_TYPES = ("none", "single-sided", "double-sided")
MESH_METRIC_KEYS = ("pp_accel", "pp_disp", "min_disp", "max_disp", "impact", "impacts_per_period")


def _signal(name: str, x: ArrayLike) -> NDArray[np.float64]:
    a = np.asarray(x, dtype=float)
    if a.size == 0:
        raise ModelError(f"{name} is empty")
    if not np.all(np.isfinite(a)):
        raise ModelError(f"{name} has non-finite samples")
    return a


def _half_gap(half_gap: float) -> float:
    h = float(half_gap)
    if not (np.isfinite(h) and h >= 0.0):
        raise ModelError(f"half_gap must be a finite number >= 0, got {half_gap!r}")
    return h


def period_errors(
    x: ArrayLike, samples_per_period: int, multiples: ArrayLike, scale: ArrayLike | float = 1.0
) -> NDArray[np.float64]:
    """Scaled period-to-period difference of a sampled signal for each period multiple.

    Parameters
    ----------
    x : array_like, shape (n_channels, n_samples) or (n_samples,)
        Signal on a uniform grid, ``samples_per_period`` samples per fundamental period T.
    samples_per_period : int
        Samples per fundamental period.
    multiples : array_like of int
        Candidate period multiples m.
    scale : float or array_like, shape (n_channels,)
        Typical magnitude of each channel; the difference is divided by it.

    Returns
    -------
    ndarray, shape (len(multiples),)
        e_m = max over the last m periods and all channels of |x(t) - x(t - m T)| / scale;
        ``inf`` where fewer than 2 m periods are available.

    Examples
    --------
    >>> t = np.arange(400) / 100.0
    >>> period_errors(np.sin(2 * np.pi * t), 100, [1, 2]).round(12).tolist()
    [0.0, 0.0]
    """
    a = np.atleast_2d(_signal("x", x))
    n = int(samples_per_period)
    if n < 1:
        raise ModelError(f"samples_per_period must be >= 1, got {samples_per_period!r}")
    s = np.broadcast_to(np.asarray(scale, dtype=float), (a.shape[0],))[:, None]
    if not np.all(s > 0):
        raise ModelError("scale must be > 0")
    out = []
    for m in np.atleast_1d(np.asarray(multiples, dtype=int)):
        lag = m * n
        if m < 1 or a.shape[1] < 2 * lag:
            out.append(np.inf)
            continue
        d = np.abs(a[:, -lag:] - a[:, -2 * lag : -lag]) / s
        out.append(float(d.max()))
    return np.array(out)


def _divisors(m: int) -> list[int]:
    return [d for d in range(1, m) if m % d == 0]


def detect_period(
    x: ArrayLike,
    samples_per_period: int,
    tol: float,
    max_multiple: int = 4,
    scale: ArrayLike | float = 1.0,
    separation: float = 10.0,
) -> tuple[int | None, NDArray[np.float64]]:
    """Smallest period multiple m <= ``max_multiple`` of a sampled signal (see :func:`period_errors`).

    m is accepted when e_m < ``tol`` and, for m > 1, every period d that divides m fails
    clearly: e_d >= ``separation`` x ``tol``. Without the separation a decaying transient,
    whose lag differences e_1, e_2, ... are all of the same order and fall together, would
    be called a subharmonic as soon as the first of them crosses ``tol``. ``separation=1``
    gives the plain rule (the smallest m with e_m < tol).

    Parameters
    ----------
    x : array_like, shape (n_channels, n_samples) or (n_samples,)
    samples_per_period : int
    tol : float
        Tolerance on the scaled period-to-period difference, > 0.
    max_multiple : int
        Largest multiple of the fundamental period tried.
    scale : float or array_like
    separation : float
        Factor (>= 1) by which the divisors of a subharmonic period must fail.

    Returns
    -------
    multiple : int or None
        Detected period multiple, ``None`` when no multiple passes (not periodic within the
        window, a transient not yet settled, or fewer than 2 m periods available).
    errors : ndarray, shape (max_multiple,)
        e_1 .. e_max_multiple at the end of the signal.

    Notes
    -----
    A transient at a frequency within its damping bandwidth of omega/m repeats after m T
    almost exactly; over a few periods it cannot be told from a subharmonic by any lag test.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.metrics import detect_period
    >>> t = np.arange(400) / 100.0
    >>> x = np.sin(2 * np.pi * t) + 0.5 * np.sin(np.pi * t)
    >>> multiple, errors = detect_period(x, 100, tol=1e-9)
    >>> multiple, errors.round(4).tolist()
    (2, [1.0, 0.0, inf, inf])
    """
    if not (np.isfinite(tol) and tol > 0):
        raise ModelError(f"periodicity tolerance must be > 0, got {tol!r}")
    if int(max_multiple) < 1:
        raise ModelError(f"max_multiple must be >= 1, got {max_multiple!r}")
    if not (np.isfinite(separation) and separation >= 1):
        raise ModelError(f"separation must be >= 1, got {separation!r}")
    errs = period_errors(x, samples_per_period, np.arange(1, int(max_multiple) + 1), scale)
    for m in range(1, int(max_multiple) + 1):
        if errs[m - 1] >= tol:
            continue
        divs = [d for d in range(1, m) if m % d == 0]
        if all(errs[d - 1] >= separation * tol for d in divs):
            return m, errs
        return None, errs  # a divisor is close to passing: undecided, not a subharmonic
    return None, errs


def flank_contact(r: ArrayLike, half_gap: float) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Drive-flank (r >= b/2) and coast-flank (r <= -b/2) contact at each sample.

    Examples
    --------
    >>> from hbtool.solvers.metrics import flank_contact
    >>> drive, coast = flank_contact([6e-5, 0.0, -6e-5], 5e-5)
    >>> drive.tolist(), coast.tolist()
    ([True, False, False], [False, False, True])
    """
    a = _signal("r", r)
    h = _half_gap(half_gap)
    return a >= h, a <= -h


def impact_type(r: ArrayLike, half_gap: float) -> str:
    """Impact type of a mesh from its deflection over a steady period (spec section 4).

    Parameters
    ----------
    r : array_like, shape (n_samples,)
        Mesh deflection [m] over one steady period (or the whole steady window).
    half_gap : float
        b/2 [m].

    Returns
    -------
    {"none", "single-sided", "double-sided"}

    Examples
    --------
    >>> impact_type([6e-5, 7e-5, 6e-5], 5e-5), impact_type([6e-5, 4e-5, 6e-5], 5e-5)
    ('none', 'single-sided')
    >>> impact_type([6e-5, -6e-5, 6e-5], 5e-5)
    'double-sided'
    """
    drive, coast = flank_contact(r, half_gap)
    if drive.any() and coast.any():
        return "double-sided"
    if drive.all() or coast.all():
        return "none"
    return "single-sided"


def impacts_per_period(r: ArrayLike, half_gap: float, periods: float = 1.0, periodic: bool = True) -> float:
    """Number of contact re-establishments per period.

    A re-establishment is a sample in contact (on either flank) whose predecessor was not in
    contact on that same flank; a passage straight from one flank to the other within one
    sample step counts as one impact.

    Parameters
    ----------
    r : array_like, shape (n_samples,)
        Mesh deflection [m] over the window.
    half_gap : float
        b/2 [m].
    periods : float
        Number of periods the window spans.
    periodic : bool
        Treat the window as one cycle of a periodic signal (the sample before the first is
        the last); otherwise the first sample has no predecessor.

    Returns
    -------
    float
        Impacts per period (0 when contact is never lost or never made).

    Examples
    --------
    >>> impacts_per_period([6e-5, 4e-5, 6e-5, 4e-5], 5e-5)
    2.0
    """
    if not (np.isfinite(periods) and periods > 0):
        raise ModelError(f"periods must be > 0, got {periods!r}")
    drive, coast = flank_contact(r, half_gap)
    if periodic:
        prev_d, prev_c = np.roll(drive, 1), np.roll(coast, 1)
    else:
        # the first sample has no predecessor: it cannot be an onset
        prev_d, prev_c = np.r_[drive[:1], drive[:-1]], np.r_[coast[:1], coast[:-1]]
    onsets = np.count_nonzero(drive & ~prev_d) + np.count_nonzero(coast & ~prev_c)
    return float(onsets) / float(periods)


def peak_to_peak(x: ArrayLike, axis: int = -1) -> NDArray[np.float64] | float:
    """max - min along ``axis`` (same unit as ``x``).

    Examples
    --------
    >>> from hbtool.solvers.metrics import peak_to_peak
    >>> float(peak_to_peak([1.0, -2.0, 3.0]))
    5.0
    >>> peak_to_peak([[0.0, 1.0], [2.0, 5.0]], axis=1).tolist()
    [1.0, 3.0]
    """
    a = _signal("x", x)
    return np.ptp(a, axis=axis)


def mesh_metrics(
    r: ArrayLike, rddot: ArrayLike, half_gap: float, periods: float = 1.0, periodic: bool = True
) -> dict[str, Any]:
    """Figures of merit of one gear mesh over a steady window.

    Parameters
    ----------
    r : array_like, shape (n_samples,)
        Mesh deflection [m].
    rddot : array_like, shape (n_samples,)
        Its second time derivative [m/s^2] (the relative acceleration of the pair).
    half_gap : float
        b/2 [m].
    periods : float
        Number of periods the window spans (for the impacts per period).
    periodic : bool
        Whether the window is one cycle of a periodic response (see :func:`impacts_per_period`).

    Returns
    -------
    dict
        ``pp_accel`` [m/s^2], ``pp_disp`` [m], ``min_disp`` [m], ``max_disp`` [m],
        ``impact`` (str, :func:`impact_type`), ``impacts_per_period`` (float).

    Examples
    --------
    >>> from hbtool.solvers.metrics import mesh_metrics
    >>> m = mesh_metrics([6e-5, 4e-5, 6e-5, 4e-5], [1.0, -1.0, 2.0, 0.0], 5e-5)
    >>> m["pp_accel"], m["impact"], m["impacts_per_period"]
    (3.0, 'single-sided', 2.0)
    >>> f"{m['pp_disp']:.4g}"
    '2e-05'
    """
    a = _signal("r", r)
    acc = _signal("rddot", rddot)
    if a.shape != acc.shape or a.ndim != 1:
        raise ModelError(f"r and rddot must be 1-D of equal length, got {a.shape} and {acc.shape}")
    return {
        "pp_accel": float(np.ptp(acc)),
        "pp_disp": float(np.ptp(a)),
        "min_disp": float(a.min()),
        "max_disp": float(a.max()),
        "impact": impact_type(a, half_gap),
        "impacts_per_period": impacts_per_period(a, half_gap, periods, periodic),
    }


def contact_metrics(
    system: MechanicalSystem, q: ArrayLike, qddot: ArrayLike, periods: float = 1.0, periodic: bool = True
) -> dict[str, dict[str, Any]]:
    """:func:`mesh_metrics` of every two-sided clearance element of ``system``, by element name.

    An element counts when it has a ``gap`` attribute and does not use the velocity (the
    backlash laws, exact or smoothed); its deflection is z = w^T q and b/2 is its ``gap``.
    This is the one definition of the contact figures of merit: the time-domain validator,
    the HB post-processing and the driveline's mesh metrics all call it.

    Parameters
    ----------
    system : MechanicalSystem
    q, qddot : array_like, shape (n, n_samples)
        Coordinates and their second derivatives over the window.
    periods, periodic
        As in :func:`mesh_metrics`.

    Returns
    -------
    dict of str to dict
        Element name -> :func:`mesh_metrics` (empty for a window without samples).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import Backlash
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.metrics import contact_metrics
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.0]], stiffness=[[4.0]],
    ...                        elements=(Backlash([1.0], stiffness=10.0, gap=0.5),),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> q = np.array([[0.6, 0.0, -0.6, 0.0]])             # flank to flank
    >>> m = contact_metrics(osc, q, -q)["backlash"]
    >>> m["impact"], round(m["pp_disp"], 6), m["impacts_per_period"]
    ('double-sided', 1.2, 2.0)
    """
    qa, qdd = np.asarray(q, dtype=float), np.asarray(qddot, dtype=float)
    if qa.ndim != 2 or qa.shape != qdd.shape or qa.shape[0] != system.n_dof:
        raise ModelError(f"q and qddot must be ({system.n_dof}, n_samples) arrays, got {qa.shape} and {qdd.shape}")
    out = {}
    for e in system.elements:
        if hasattr(e, "gap") and not e.uses_velocity and qa.shape[1]:
            d = np.asarray(e.direction, dtype=float)
            out[e.name] = mesh_metrics(d @ qa, d @ qdd, float(e.gap), periods, periodic)
    return out


def relative_change(new: dict[str, Any], old: dict[str, Any]) -> dict[str, float]:
    """|new - old| / |old| for the numeric entries of two metric dictionaries.

    Used for the convergence evidence; a zero reference gives ``inf`` unless both are zero.

    Examples
    --------
    >>> from hbtool.solvers.metrics import relative_change
    >>> relative_change({"pp_accel": 110.0, "impact": "none"}, {"pp_accel": 100.0, "impact": "none"})
    {'pp_accel': 0.1}
    >>> relative_change({"pp_accel": 1.0}, {"pp_accel": 0.0})
    {'pp_accel': inf}
    """
    out = {}
    for k, v in new.items():
        if isinstance(v, (int, float)) and not isinstance(v, bool) and k in old:
            ref = float(old[k])
            diff = abs(float(v) - ref)
            out[k] = 0.0 if diff == 0 else (diff / abs(ref) if ref else np.inf)
    return out
