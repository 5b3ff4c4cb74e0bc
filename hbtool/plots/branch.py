"""Branch figures: response vs parameter, stable solid / unstable dashed, bifurcation markers."""

from __future__ import annotations

import numpy as np

from hbtool.plots.style import new_axes

MARKERS = {
    "fold": ("^", "fold"),
    "period-doubling": ("s", "period doubling"),
    "neimark-sacker": ("D", "Neimark-Sacker"),
    "branch-point": ("o", "branch point"),
}


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs of the runs of equal values in ``mask``."""
    if mask.size == 0:
        return []
    edges = np.flatnonzero(np.diff(mask.astype(int))) + 1
    starts = np.concatenate([[0], edges])
    stops = np.concatenate([edges, [mask.size]])
    return list(zip(starts, stops))


def branch_plot(x, y, stable=None, specials=(), ax=None, color="C0", label=None, special_y=None):
    """Draw one branch: solid where stable, dashed where unstable, markers at bifurcations.

    Consecutive runs share their boundary point, so the line switches style exactly between
    the two points that bracket the stability change (which the located bifurcation marks).

    Parameters
    ----------
    x, y : array_like, shape (n,)
        Parameter and response along the branch (continuation order).
    stable : array_like of bool, optional
        Stability per point; all solid when omitted.
    specials : iterable of (kind, x_value, y_value)
    ax : matplotlib Axes, optional
    color : str
    label : str, optional
        Legend label of the stable part.

    Returns
    -------
    matplotlib Axes

    Examples
    --------
    >>> import matplotlib.pyplot as plt
    >>> from hbtool.plots.branch import branch_plot
    >>> ax = branch_plot([0.0, 1.0, 2.0, 3.0], [0.0, 1.0, 4.0, 9.0], stable=[True, True, False, False],
    ...                  specials=[("period-doubling", 1.5, 2.0)], label="q1")
    >>> [line.get_linestyle() for line in ax.lines]       # stable, unstable, marker
    ['-', '--', 'None']
    >>> ax.get_legend_handles_labels()[1]
    ['q1', 'q1 (unstable)', 'period doubling']
    >>> plt.close("all")
    """
    if ax is None:
        _, ax = new_axes()
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    st = np.ones(x.size, bool) if stable is None else np.asarray(stable, bool)
    names = {True: label, False: f"{label} (unstable)" if label else "unstable"}
    labelled = set()
    for a, b in _runs(st):
        lo = a - 1 if a else a  # share the boundary point with the previous run
        ok = bool(st[a])
        lab = names[ok] if ok not in labelled else None
        labelled.add(ok)
        ax.plot(x[lo:b], y[lo:b], color=color, ls="-" if ok else "--", lw=1.6 if ok else 1.2, label=lab)
    seen = set()
    for kind, xv, yv in specials:
        mk, name = MARKERS.get(kind, ("x", kind))
        ax.plot([xv], [yv], mk, color="k", mfc="none", ms=7, label=None if kind in seen else name)
        seen.add(kind)
    return ax
