"""Rattle-boundary figures: the continued grazing curves over (engine speed, parameter)."""

from __future__ import annotations

from typing import Any

from hbtool.plots.style import new_axes

#: line style per boundary kind, colour per pair
KIND_STYLES = {"grazing-single": "-", "grazing-double": "--", "grazing": ":"}
PAIR_COLORS = {"unloaded": "C3", "engaged": "C0"}


def boundary_plot(result: dict[str, Any], ax=None):
    """The curves of :func:`hbtool.analysis.boundary.rattle_boundaries` (or the ``curves`` of
    ``hbtool boundary --json``): engine speed on x, the parameter on y, one line per curve
    (solid: onset of single-sided impacts, dashed: of double-sided ones), its start marked.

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
        label = f"{c['pair']} pair: {c['kind']}"
        ax.plot(
            rpm,
            val,
            KIND_STYLES.get(c["kind"], "-."),
            color=PAIR_COLORS.get(c["pair"], "k"),
            label=None if label in seen else label,
        )
        seen.add(label)
        ax.plot(rpm[0], val[0], "o", color=PAIR_COLORS.get(c["pair"], "k"), ms=4)
    ax.set_xlabel("engine speed [r/min]")
    ax.set_ylabel(result["parameter"])
    ax.set_title("rattle boundaries (grazing of a flank, continued from the start sweep's band edges)", fontsize=9)
    if seen:
        ax.legend(fontsize=8)
    return ax
