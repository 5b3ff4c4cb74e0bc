"""Clutch damper characteristic: torque vs deflection with the hysteresis loops."""

from __future__ import annotations

import numpy as np

from hbtool.model.clutch import ClutchDamper, clutch_torque
from hbtool.plots.style import new_axes


def clutch_curve(clutch: ClutchDamper, n: int = 2001, margin: float = 0.05):
    """Loading (d1dot > 0) and unloading (d1dot < 0) branches of T_C over the travel.

    Returns
    -------
    d1, t_loading, t_unloading : ndarray
        Deflection [rad] and torque [N m] on each branch, quasi-static (|d1dot| = 1 rad/s,
        far beyond the friction switch width 1/s_C).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.plots.clutch import clutch_curve
    >>> d1, loading, unloading = clutch_curve(load_vehicle().clutches["A"], n=5)
    >>> np.round(d1, 2).tolist()
    [-0.2, -0.04, 0.12, 0.28, 0.44]
    >>> bool(np.all(loading > unloading))                 # the hysteresis loop
    True
    """
    lo = min(clutch.negative_angles[-1], 0.0) - margin
    hi = max(clutch.positive_angles[-1], 0.0) + margin
    d = np.linspace(lo, hi, n)
    up = clutch_torque(clutch, d, np.ones_like(d))[0]
    down = clutch_torque(clutch, d, -np.ones_like(d))[0]
    return d, up, down


def clutch_curves_plot(clutches: list[ClutchDamper], axes=None):
    """T_C vs d1 for each clutch, one panel each, with both hysteresis branches.

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import matplotlib.pyplot as plt
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.plots.clutch import clutch_curves_plot
    >>> fig = clutch_curves_plot(list(load_vehicle().clutches.values()))
    >>> [ax.get_title() for ax in fig.axes]
    ['clutch A (stopper -)', 'clutch B (stopper -)', 'clutch C']
    >>> plt.close(fig)
    """
    if axes is None:
        fig, axes = new_axes(1, len(clutches), figsize=(4.2 * len(clutches), 4.0), squeeze=False)
        axes = axes[0]
    else:
        fig = axes[0].figure
    for ax, c in zip(axes, clutches):
        d, up, down = clutch_curve(c)
        ax.fill_between(d, down, up, color="C0", alpha=0.15, lw=0)
        ax.plot(d, up, "C3", label=r"loading $\dot d_1>0$")
        ax.plot(d, down, "C0", label=r"unloading $\dot d_1<0$")
        for a in c.positive_angles + c.negative_angles:
            ax.axvline(a, color="0.8", lw=0.6, ls=":")
        stops = [s for s, on in (("+", c.stopper_positive), ("-", c.stopper_negative)) if on]
        ax.set_title(f"clutch {c.name}" + (f" (stopper {', '.join(stops)})" if stops else ""))
        ax.set_xlabel(r"$d_1$ [rad]")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel(r"clutch torque $T_C$ [N m]")
    axes[0].legend(fontsize=8)
    return fig
