"""Engine-speed sweep figures: P-P mesh deflection and acceleration, rattle zones, rattle maps."""

from __future__ import annotations

import numpy as np

from hbtool.plots.branch import branch_plot
from hbtool.plots.style import new_axes

MESH_COLORS = {"engaged": "C0", "unloaded": "C3"}
ZONE_COLORS = {"single-sided": "#f6c9a0", "double-sided": "#e88a8a"}
IMPACT_LABELS = ("no stable response", "no solution", "none", "single-sided", "double-sided")  # codes -2 .. 2


def impact_colormap():
    """(cmap, norm) of the impact codes -2 (no stable response, the time domain did not decide),
    -1 (no solution), 0, 1, 2 for pcolormesh.

    Examples
    --------
    >>> from hbtool.plots.sweep import impact_colormap
    >>> cmap, norm = impact_colormap()
    >>> cmap.N, [int(norm(c)) for c in (-2, -1, 0, 1, 2)]
    (5, [0, 1, 2, 3, 4])
    """
    from matplotlib.colors import BoundaryNorm, ListedColormap

    colors = ["#c9b3e6", "#bbbbbb", "#9fd49f", ZONE_COLORS["single-sided"], ZONE_COLORS["double-sided"]]
    cmap = ListedColormap(colors)
    return cmap, BoundaryNorm([-2.5, -1.5, -0.5, 0.5, 1.5, 2.5], cmap.N)


def impact_colorbar(fig, image, ax, **kw):
    """A colour bar labelled with the impact types.

    Examples
    --------
    >>> import matplotlib.pyplot as plt
    >>> from hbtool.plots.sweep import impact_colorbar, impact_colormap
    >>> fig, ax = plt.subplots()
    >>> cmap, norm = impact_colormap()
    >>> im = ax.pcolormesh([[0, 1], [2, -1]], cmap=cmap, norm=norm)
    >>> [t.get_text() for t in impact_colorbar(fig, im, ax).ax.get_yticklabels()]
    ['no stable response', 'no solution', 'none', 'single-sided', 'double-sided']
    >>> plt.close(fig)
    """
    cb = fig.colorbar(image, ax=ax, ticks=[-2, -1, 0, 1, 2], **kw)
    cb.ax.set_yticklabels(list(IMPACT_LABELS))
    return cb


def _shade_zones(ax, ds) -> None:
    """The unloaded pair's rattle bands of the attractor map, shaded by impact type: from a
    stable T-periodic response plain, from a period-nu response or the time domain's verdict
    (where none is stable) hatched; the bands where no response is stable and the time domain
    did not look grey and hatched."""
    from hbtool.analysis.sweep import attractor_bands, attractor_rattle

    seen = set()
    for band in attractor_rattle(attractor_bands(ds))["unloaded"]:
        src, imp = band["source"], band["impact"]
        name = f"unloaded rattle: {imp}" + ("" if src == "periodic" else f" ({src})")
        if imp == "unknown":
            name = "no stable response (not checked)"
        lab = None if name in seen else name
        seen.add(name)
        kw = {"hatch": "xx" if imp == "unknown" else "//", "edgecolor": "#777777"} if src != "periodic" else {}
        color = ZONE_COLORS.get(imp, "#dddddd")
        ax.axvspan(band["rpm_from"], band["rpm_to"], facecolor=color, alpha=0.5, lw=0, label=lab, **kw)


#: Colours of the period-doubled branches' curves, per mesh (lighter than the T-branch's).
DOUBLED_COLORS = {"engaged": "#6fa8dc", "unloaded": "#e69138"}


def _doubled(ax, ds, var: str) -> None:
    """The period-doubled branches (``pd_*`` variables) of a sweep, stable solid, unstable
    dashed, and their unloaded-pair rattle bands hatched along the bottom of the axes."""
    if "pd_point" not in ds.dims or not ds.sizes["pd_point"]:
        return
    rpm, branch = ds["pd_rpm"].values, ds["pd_branch"].values
    stable = ds["pd_stable"].values.astype(bool)
    for k in np.unique(branch):
        sel = branch == k
        nu = int(ds["pd_period_multiple"].values[sel][0])
        for j, mesh in enumerate(ds["mesh"].values):
            branch_plot(
                rpm[sel],
                ds[f"pd_{var}"].values[sel, j],
                stable[sel],
                ax=ax,
                color=DOUBLED_COLORS.get(str(mesh), f"C{j + 4}"),
                label=f"{mesh}, period {nu}T",
            )
        codes = ds["pd_impact"].values[sel, 1]
        order = np.argsort(rpm[sel], kind="stable")
        from hbtool.results.branch import bands

        for b in bands(rpm[sel][order], codes[order]):
            ax.axvspan(
                b["from"], b["to"], ymin=0.0, ymax=0.04, facecolor="none", edgecolor="#e69138", hatch="///", lw=0,
                label=f"unloaded rattle, period {nu}T: {b['impact']}",
            )  # fmt: skip


def sweep_plot(ds, title: str | None = None):
    """Figure of a sweep dataset (:func:`hbtool.analysis.sweep.sweep_case`).

    Top: peak-to-peak deflection of the engaged and unloaded meshes [m]; bottom: their
    peak-to-peak accelerations [m/s^2]; stable solid, unstable dashed, bifurcation markers,
    unloaded-pair rattle zones shaded. Each continuation segment is drawn separately (the
    bridged gaps between them are not joined). Period-doubled branches (``pd_*`` variables),
    when present, in lighter colours, their unloaded-pair rattle bands hatched along the bottom.

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import numpy as np
    >>> import xarray as xr
    >>> import matplotlib.pyplot as plt
    >>> from hbtool.plots.sweep import sweep_plot
    >>> rpm = np.array([1000.0, 1500.0, 2000.0, 2500.0])   # a synthetic sweep: the unloaded pair rattles mid-range
    >>> ds = xr.Dataset({"rpm": ("point", rpm), "segment": ("point", [0, 0, 0, 0]), "stable": ("point", [1, 1, 0, 1]),
    ...                  "pp_disp": (("point", "mesh"), [[2e-6, 1e-6], [2e-6, 5e-5], [2e-6, 1e-4], [2e-6, 1e-6]]),
    ...                  "pp_accel": (("point", "mesh"), [[4.0, 0.5], [4.0, 80.0], [4.0, 300.0], [4.0, 0.5]]),
    ...                  "impact": (("point", "mesh"), [[0, 0], [0, 1], [0, 2], [0, 0]])},
    ...                 coords={"mesh": ("mesh", ["engaged", "unloaded"])},
    ...                 attrs={"clutch": "A", "condition": "wot", "harmonics": 12, "laws": "exact"})
    >>> fig = sweep_plot(ds)
    >>> fig.axes[0].get_title(), fig.axes[1].get_xlabel(), fig.axes[0].get_yscale()
    ('clutch A, wot: H = 12, exact', 'engine speed [r/min]', 'log')
    >>> plt.close(fig)
    """
    fig, axes = new_axes(2, 1, figsize=(8.0, 6.5), sharex=True)
    rpm = ds["rpm"].values
    seg = ds["segment"].values if "segment" in ds else np.zeros(rpm.size, int)
    stable = ds["stable"].values.astype(bool)
    for ax, var, ylabel in (
        (axes[0], "pp_disp", "P-P mesh deflection [m]"),
        (axes[1], "pp_accel", "P-P mesh acceleration [m/s$^2$]"),
    ):
        _shade_zones(ax, ds)
        for j, mesh in enumerate(ds["mesh"].values):
            y = ds[var].values[:, j]
            for k, s in enumerate(np.unique(seg)):
                sel = seg == s
                branch_plot(
                    rpm[sel],
                    y[sel],
                    stable[sel],
                    ax=ax,
                    color=MESH_COLORS.get(str(mesh), f"C{j}"),
                    label=str(mesh) if k == 0 else None,
                )
        _doubled(ax, ds, var)
        if "special" in ds.dims and ds.sizes["special"]:
            for kind, val, idx in zip(
                ds["special_kind"].values, ds["special_value"].values, ds["special_point"].values
            ):
                if str(kind).startswith("graze:"):  # contact events: the shaded rattle zones show them
                    continue
                i = int(np.clip(idx, 0, rpm.size - 1))
                branch_plot([], [], specials=[(str(kind), float(val), float(ds[var].values[i, 1]))], ax=ax)
        ax.set_yscale("log")
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.3)
        handles, labels = ax.get_legend_handles_labels()
        uniq = dict(zip(labels, handles))
        ax.legend(uniq.values(), uniq.keys(), fontsize=7, loc="best")
    axes[1].set_xlabel("engine speed [r/min]")
    import textwrap

    h = ds.attrs.get("harmonics", "?")
    solved = "exact solver" if "exact" in str(h) else f"H = {h}"
    default = (
        f"clutch {ds.attrs.get('clutch', '?')}, {ds.attrs.get('condition', '?')}: {solved}, {ds.attrs.get('laws', '')}"
    )
    axes[0].set_title(textwrap.fill(title or default, 120), fontsize=8)
    return fig


def rattle_map_plot(rpm, values, codes, parameter: str, mesh: str = "unloaded", ax=None, coexisting=None):
    """Two-parameter rattle map: impact type of one mesh over engine speed x a design parameter.

    Parameters
    ----------
    rpm : array_like, shape (n_rpm,)
    values : array_like, shape (n_values,)
        Design-parameter values (rows).
    codes : array_like, shape (n_values, n_rpm)
        Impact codes (0 none, 1 single-sided, 2 double-sided, -1 no solution, -2 no stable
        response and the time domain did not decide).
    parameter : str
        Axis label of the design parameter.
    coexisting : array_like of bool, shape (n_values, n_rpm), optional
        Cells where several stable responses coexist (the code is the worst of them): dotted.

    Returns
    -------
    matplotlib Axes

    Examples
    --------
    >>> import numpy as np
    >>> import matplotlib.pyplot as plt
    >>> from hbtool.plots.sweep import rattle_map_plot
    >>> codes = np.array([[0, 0, 1, 2, 2], [0, 1, 2, 2, 0], [-1, 0, 0, 1, 0]])   # (value, rpm)
    >>> ax = rattle_map_plot(np.linspace(1000.0, 3000.0, 5), [0.5, 1.0, 2.0], codes, "drag multiple")
    >>> ax.get_title(), ax.get_ylabel(), len(ax.figure.axes)             # with its colour bar
    ('unloaded gear pair: impact type', 'drag multiple', 2)
    >>> plt.close("all")
    """
    if ax is None:
        _, ax = new_axes(figsize=(8.0, 4.5))
    cmap, norm = impact_colormap()
    im = ax.pcolormesh(
        np.asarray(rpm, float),
        np.asarray(values, float),
        np.asarray(codes, float),
        cmap=cmap,
        norm=norm,
        shading="nearest",
    )
    impact_colorbar(ax.figure, im, ax)
    if coexisting is not None and np.any(coexisting):
        vi, ri = np.nonzero(np.asarray(coexisting, bool))
        ax.plot(np.asarray(rpm, float)[ri], np.asarray(values, float)[vi], "k.", ms=3, label="responses coexist")
        ax.legend(loc="upper right", fontsize=7)
    # the axes end at the outer cell edges (autoscaling leaves wide margins around the cells)
    ax.set_xlim(*_cell_edges(rpm))
    ax.set_ylim(*_cell_edges(values))
    ax.set_xlabel("engine speed [r/min]")
    ax.set_ylabel(parameter)
    ax.set_title(f"{mesh} gear pair: impact type", fontsize=9)
    return ax


def _cell_edges(centres) -> tuple[float, float]:
    """The outer edges of "nearest" cells around sorted centres (+-5 % of one lone centre)."""
    c = np.asarray(centres, float)
    if c.size == 1:
        half = 0.05 * abs(c[0]) or 0.5
        return float(c[0] - half), float(c[0] + half)
    return float(c[0] - 0.5 * (c[1] - c[0])), float(c[-1] + 0.5 * (c[-1] - c[-2]))
