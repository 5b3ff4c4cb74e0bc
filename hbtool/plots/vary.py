"""Figures of a response continued in a model parameter at fixed engine speed."""

from __future__ import annotations

import numpy as np

from hbtool.plots.branch import branch_plot
from hbtool.plots.style import new_axes
from hbtool.plots.sweep import MESH_COLORS, ZONE_COLORS


def vary_plot(ds):
    """P-P deflection (top) and acceleration (bottom) of both pairs against the parameter
    (:func:`hbtool.analysis.vary.vary_parameter`), stable solid, unstable dashed, the unloaded
    pair's impacting stretches shaded.

    Examples
    --------
    >>> import numpy as np, xarray as xr
    >>> import matplotlib.pyplot as plt
    >>> from hbtool.plots.vary import vary_plot
    >>> ds = xr.Dataset({"pp_disp": (("point", "mesh"), [[1e-6, 1e-6], [1e-6, 2e-4]]),
    ...                  "pp_accel": (("point", "mesh"), [[1.0, 1.0], [1.0, 90.0]]),
    ...                  "impact": (("point", "mesh"), np.array([[0, 0], [0, 1]], np.int8)),
    ...                  "stable": ("point", [1, 1])},
    ...                 coords={"value": ("point", [400.0, 500.0]), "mesh": ("mesh", ["engaged", "unloaded"])},
    ...                 attrs={"parameter": "k", "rpm": 2280.0})
    >>> fig = vary_plot(ds)
    >>> fig.axes[1].get_xlabel(), fig.axes[0].get_title()
    ('k', 'continued in k at 2280 r/min')
    >>> plt.close(fig)
    """
    fig, axes = new_axes(2, 1, figsize=(8.0, 6.0), sharex=True)
    x = ds["value"].values
    stable = ds["stable"].values.astype(bool)
    codes = ds["impact"].values[:, list(ds["mesh"].values).index("unloaded")]
    for ax, var, label in ((axes[0], "pp_disp", "P-P mesh deflection [m]"),
                           (axes[1], "pp_accel", "P-P mesh acceleration [m/s$^2$]")):  # fmt: skip
        for i in np.flatnonzero(codes[:-1] > 0):
            ax.axvspan(x[i], x[i + 1], color=ZONE_COLORS.get({1: "single-sided", 2: "double-sided"}[int(codes[i])]),
                       alpha=0.5, lw=0)  # fmt: skip
        for j, mesh in enumerate(ds["mesh"].values):
            branch_plot(
                x, ds[var].values[:, j], stable, ax=ax, color=MESH_COLORS.get(str(mesh), f"C{j}"), label=str(mesh)
            )
        ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.legend(fontsize=8)
    axes[0].set_title(f"continued in {ds.attrs['parameter']} at {float(ds.attrs['rpm']):g} r/min", fontsize=9)
    axes[1].set_xlabel(str(ds.attrs["parameter"]))
    return fig
