"""Design comparison view: the rattle maps of several designs side by side."""

from __future__ import annotations

import numpy as np

from hbtool.plots.style import new_axes
from hbtool.plots.sweep import impact_colorbar, impact_colormap


def design_comparison_plot(ds):
    """Impact type over engine speed for every variant: one column per condition, one row per
    gear pair (unloaded on top), variants on the vertical axis in study order.

    Parameters
    ----------
    ds : xarray.Dataset
        A study dataset (:func:`hbtool.study.ranking.study_dataset`).

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import numpy as np
    >>> import xarray as xr
    >>> import matplotlib.pyplot as plt
    >>> from hbtool.plots.designs import design_comparison_plot
    >>> codes = np.zeros((4, 3, 2), np.int8)             # (case, rpm, mesh); -1 no solution, 2 double-sided
    >>> codes[1, :, 1], codes[3, 0, :] = 2, -1
    >>> ds = xr.Dataset({"impact": (("case", "rpm", "mesh"), codes)},
    ...                 coords={"variant": ("case", ["base", "base", "stiff", "stiff"]),
    ...                         "condition": ("case", ["wot", "coast", "wot", "coast"]),
    ...                         "rpm": ("rpm", [1000.0, 2000.0, 3000.0]), "mesh": ("mesh", ["engaged", "unloaded"])},
    ...                 attrs={"study": "demo"})
    >>> fig = design_comparison_plot(ds)
    >>> fig.get_suptitle(), [ax.get_title() for ax in fig.axes[:4]]
    ('demo: impact type by design',
     ['wot: unloaded gear pair', 'coast: unloaded gear pair', 'wot: engaged gear pair', 'coast: engaged gear pair'])
    >>> plt.close(fig)
    """
    conds = list(dict.fromkeys(ds["condition"].values.tolist()))
    variants = list(dict.fromkeys(ds["variant"].values.tolist()))
    meshes = [m for m in ("unloaded", "engaged") if m in ds["mesh"].values]
    height = min(2.0 + 0.22 * len(variants), 9.0)
    fig, axes = new_axes(
        len(meshes),
        len(conds),
        figsize=(5.0 * len(conds) + 1.5, 2.0 * height),
        squeeze=False,
        sharex=True,
        layout="constrained",
    )
    cmap, norm = impact_colormap()
    rpm = ds["rpm"].values
    im = None
    for j, cond in enumerate(conds):
        for i, mesh in enumerate(meshes):
            ax = axes[i][j]
            codes = np.full((len(variants), rpm.size), -1.0)
            for k, v in enumerate(variants):
                sel = np.flatnonzero((ds["variant"].values == v) & (ds["condition"].values == cond))
                if sel.size:
                    codes[k] = ds["impact"].sel(mesh=mesh).values[sel[0]]
            im = ax.pcolormesh(rpm, np.arange(len(variants)), codes, cmap=cmap, norm=norm, shading="nearest")
            ax.set_yticks(np.arange(len(variants)))
            ax.set_yticklabels(variants if j == 0 else [""] * len(variants), fontsize=7 if len(variants) > 20 else 8)
            ax.invert_yaxis()
            ax.set_title(f"{cond}: {mesh} gear pair", fontsize=9)
            if i == len(meshes) - 1:
                ax.set_xlabel("engine speed [r/min]")
    if im is not None:
        impact_colorbar(fig, im, [a for row in axes for a in row], fraction=0.04)
    fig.suptitle(f"{ds.attrs.get('study', 'study')}: impact type by design", fontsize=10)
    return fig
