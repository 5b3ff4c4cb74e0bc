"""Linear-model figures: torsional mobility FRFs."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from hbtool.plots.style import figure_for

LABELS = {
    "flywheel": r"$|Y_{ff}|$ flywheel",
    "clutch_hub": r"$|Y_{hf}|$ clutch hub",
    "input_shaft": r"$|Y_{if}|$ input shaft",
}


def mobility_plot(frequency_hz: ArrayLike, mobilities: dict, natural_hz: ArrayLike = (), ax=None):
    """Log-magnitude torsional mobilities vs frequency (the paper's Figure 3).

    Parameters
    ----------
    frequency_hz : array_like
        Frequencies [Hz].
    mobilities : dict
        Body name -> complex mobility [rad/(N m s)]; flywheel, clutch hub and input shaft
        are drawn.
    natural_hz : array_like
        Natural frequencies [Hz] marked by vertical lines.
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import numpy as np
    >>> import matplotlib.pyplot as plt
    >>> from hbtool.plots.linear import mobility_plot
    >>> f = np.logspace(0.0, 3.0, 50)
    >>> mobility = 1.0 / (2j * np.pi * f)                  # a free unit inertia
    >>> fig = mobility_plot(f, {"flywheel": mobility, "clutch_hub": 0.5 * mobility, "input_shaft": 0.1 * mobility},
    ...                     natural_hz=[7.6, 60.6, 5000.0])  # 5000 Hz is outside the range: not marked
    >>> fig.axes[0].get_title(), len(fig.axes[0].lines)
    ('Torsional mobility, unit torque at the flywheel', 5)
    >>> plt.close(fig)
    """
    fig, ax = figure_for(ax)
    for key, label in LABELS.items():
        ax.loglog(frequency_hz, np.abs(mobilities[key]), label=label)
    for f in natural_hz:
        if np.min(frequency_hz) <= f <= np.max(frequency_hz):
            ax.axvline(f, color="0.7", lw=0.8, ls=":")
            ax.annotate(
                f"{f:.1f} Hz",
                (f, 1),
                xycoords=("data", "axes fraction"),
                rotation=90,
                va="top",
                ha="right",
                fontsize=8,
                color="0.4",
            )
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("mobility |Y| [rad/(N m s)]")
    ax.set_title("Torsional mobility, unit torque at the flywheel")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return fig
