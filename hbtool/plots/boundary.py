"""Rattle-boundary figures: the continued grazing, fold and period-doubling curves over (engine
speed, parameter)."""

from __future__ import annotations

from typing import Any

from hbtool.plots.style import new_axes

#: line style per boundary kind, colour per pair
KIND_STYLES = {"grazing-single": "-", "grazing-double": "--", "grazing": ":", "fold": "-.", "period-doubling": "-."}
PAIR_COLORS = {"unloaded": "C3", "engaged": "C0"}
#: colour of the curves that belong to no pair
KIND_COLORS = {"fold": "C2", "period-doubling": "C4"}


def boundary_plot(result: dict[str, Any], ax=None):
    """The curves of :func:`hbtool.analysis.boundary.rattle_boundaries` (or the ``curves`` of
    ``hbtool boundary --json``): engine speed on x, the parameter on y, one line per curve
    (solid: onset of single-sided impacts, dashed: of double-sided ones; dash-dotted: a fold, where
    the response jumps, or a period doubling), its start marked.

    Examples
    --------
    >>> import matplotlib.pyplot as plt
    >>> from hbtool.plots.boundary import boundary_plot
    >>> res = {"parameter": "k", "curves": [{"kind": "grazing-single", "pair": "unloaded", "start_rpm": 2300.0,
    ...        "points": [{"rpm": 2300.0, "value": 400.0}, {"rpm": 2250.0, "value": 600.0}]}]}
    >>> ax = boundary_plot(res)
    >>> ax.get_xlabel(), ax.get_ylabel(), ax.get_legend_handles_labels()[1]
    ('engine speed [r/min]', 'k', ['unloaded pair: grazing-single'])
    >>> plt.close("all")
    """
    if ax is None:
        _, ax = new_axes(figsize=(7.5, 4.5))
    seen = set()
    for c in result["curves"]:
        if not c["points"]:
            continue
        rpm = [p["rpm"] for p in c["points"]]
        val = [p["value"] for p in c["points"]]
        label = f"{c['pair']} pair: {c['kind']}" if c.get("pair") else c["kind"].replace("-", " ")
        color = PAIR_COLORS.get(c.get("pair"), KIND_COLORS.get(c["kind"], "k"))
        ax.plot(rpm, val, KIND_STYLES.get(c["kind"], "-."), color=color, label=None if label in seen else label)
        seen.add(label)
        ax.plot(rpm[0], val[0], "o", color=color, ms=4)
    ax.set_xlabel("engine speed [r/min]")
    ax.set_ylabel(result["parameter"])
    ax.set_title("rattle boundaries (continued from the start sweep's band edges, folds and doublings)", fontsize=9)
    if seen:
        ax.legend(fontsize=8)
    return ax
