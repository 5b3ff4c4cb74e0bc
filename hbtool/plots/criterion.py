"""Figures of the 5DOF linear rattle criterion (like the paper's Figures 14-18).

Panel (a): d_M53t, |d53|max, |d53|min and the b/2 line against the study parameter, rattle
regions shaded and the boundaries marked. Panels (b), (c): the first-harmonic (or multi-harmonic)
d53(t) against +-b/2 at chosen parameter values.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import xarray as xr

from hbtool.plots.style import figure_for, new_axes

UM = 1e6  # plotted in micrometres: b/2 = 50 um, deflection offsets are fractions of a um


def _focus_limits(ds: xr.Dataset) -> tuple[float, float]:
    """y-limits [um] around b/2 that show where |d53|min crosses it.

    The undamped amplitude is unbounded at resonances, so the window is set by the mean offset
    (d_M53t - b/2) and the typical amplitude, not by the extremes.
    """
    hb = ds.attrs["half_backlash_m"]
    off = np.nanmax(np.abs(ds["d53_mean"].values - hb))
    alt = np.nanmedian(np.abs(ds["d53_alt"].values))
    half = 3.0 * max(off, min(alt, 10 * off), 1e-12)
    return (hb - half) * UM, (hb + half) * UM


def criterion_study_plot(ds: xr.Dataset, ax=None, reference: float | None = None):
    """Panel (a): the criterion quantities against the study parameter.

    Parameters
    ----------
    ds : xarray.Dataset
        A study from :func:`hbtool.solvers.criterion.criterion_study`.
    ax : matplotlib Axes, optional
    reference : float, optional
        A parameter value to mark (e.g. the clutch's own stage stiffness).

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import numpy as np
    >>> import xarray as xr
    >>> import matplotlib.pyplot as plt
    >>> from hbtool.plots.criterion import criterion_study_plot
    >>> hb, rpm = 5e-5, np.linspace(1000.0, 3000.0, 5)      # a synthetic study: rattle in the middle
    >>> mean, alt = np.full(5, hb + 1e-7), np.array([0.5, 2.0, 3.0, 2.0, 0.5]) * 1e-7
    >>> ds = xr.Dataset({"d53_mean": ("rpm", mean), "d53_max": ("rpm", mean + alt), "d53_min": ("rpm", mean - alt),
    ...                  "d53_alt": ("rpm", alt), "rattle": ("rpm", (mean - alt <= hb).astype(int))},
    ...                 coords={"rpm": ("rpm", rpm, {"long_name": "engine speed", "units": "r/min"})},
    ...                 attrs={"parameter": "rpm", "half_backlash_m": hb, "boundaries": np.array([1500.0, 2500.0]),
    ...                        "n_boundaries": 2, "clutch": "A", "condition": "wot",
    ...                        "clutch_stiffness_N_m_per_rad": 1838.0, "rpm": "varied"})
    >>> ax = criterion_study_plot(ds, reference=1800.0).axes[0]
    >>> ax.get_title(), ax.get_xlabel()
    ('(a) clutch A, wot, k_C = 1838 N m/rad', 'engine speed [r/min]')
    >>> plt.close("all")
    """
    fig, ax = figure_for(ax)
    par = ds.attrs["parameter"]
    x = ds[par].values
    hb = ds.attrs["half_backlash_m"]
    ax.plot(x, ds["d53_max"] * UM, color="C3", lw=1.2, label=r"$|d_{53}|_{max}$")
    ax.plot(x, ds["d53_mean"] * UM, color="k", lw=1.2, label=r"$d_{M53t}$")
    ax.plot(x, ds["d53_min"] * UM, color="C0", lw=1.2, label=r"$|d_{53}|_{min}$")
    ax.axhline(hb * UM, color="C2", lw=1.5, ls="--", label="b/2")
    lo, hi = _focus_limits(ds)
    ax.set_ylim(lo, hi)
    edges = (
        [x[0], *np.atleast_1d(ds.attrs["boundaries"]).tolist(), x[-1]] if ds.attrs["n_boundaries"] else [x[0], x[-1]]
    )
    rattle = ds["rattle"].values.astype(bool)
    first = True
    for a, b in zip(edges[:-1], edges[1:]):
        mid = 0.5 * (a + b)
        if rattle[int(np.argmin(np.abs(x - mid)))]:
            ax.axvspan(a, b, color="C3", alpha=0.10, lw=0, label="rattle" if first else None)
            first = False
    if ds.attrs["n_boundaries"]:
        for bnd in np.atleast_1d(ds.attrs["boundaries"]):
            ax.axvline(bnd, color="0.3", lw=0.9, ls=":")
            ax.annotate(
                f"{bnd:.4g}",
                (bnd, 1.0),
                xycoords=("data", "axes fraction"),
                rotation=90,
                va="top",
                ha="right",
                fontsize=8,
                color="0.3",
            )
    if reference is not None and x[0] <= reference <= x[-1]:
        ax.axvline(reference, color="C1", lw=1.0, ls="-.", label=f"reference {reference:g}")
    units = ds[par].attrs.get("units", "")
    ax.set_xlabel(f"{ds[par].attrs.get('long_name', par)}" + (f" [{units}]" if units and units != "1" else ""))
    ax.set_ylabel(r"$d_{53}$ from backlash centre [$\mu$m]")
    ax.set_title(
        f"(a) clutch {ds.attrs['clutch']}, {ds.attrs['condition']}, "
        f"k_C = {ds.attrs['clutch_stiffness_N_m_per_rad']:.4g} N m/rad"
        + (f", {ds.attrs['rpm']:g} r/min" if not isinstance(ds.attrs["rpm"], str) else ""),
        fontsize=9,
    )
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return fig


def criterion_time_history_plot(hist: xr.Dataset, ax=None, label: str = "(b)"):
    """Panel (b)/(c): d53(t) of the criterion against +-b/2.

    Parameters
    ----------
    hist : xarray.Dataset
        From :func:`hbtool.solvers.criterion.criterion_time_history`.
    ax : matplotlib Axes, optional
    label : str
        Panel label.

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import numpy as np
    >>> import xarray as xr
    >>> import matplotlib.pyplot as plt
    >>> from hbtool.plots.criterion import criterion_time_history_plot
    >>> t = np.linspace(0.0, 2.0 / 60.0, 50)                # two firing periods at 60 Hz
    >>> hist = xr.Dataset({"d53": ("time", 5.01e-5 + 2e-7 * np.cos(2 * np.pi * 60.0 * t))}, coords={"time": t},
    ...                   attrs={"half_backlash_m": 5e-5, "d53_mean_m": 5.01e-5, "rattle": 1, "value": 1800.0,
    ...                          "parameter_long_name": "engine speed", "parameter_units": "r/min"})
    >>> ax = criterion_time_history_plot(hist, label="(b)").axes[0]
    >>> ax.get_title(), ax.get_xlabel()
    ('(b) engine speed = 1800 r/min: rattle', 'time [ms]')
    >>> plt.close("all")
    """
    fig, ax = figure_for(ax)
    t = hist["time"].values * 1e3
    d = hist["d53"].values * UM
    hb = hist.attrs["half_backlash_m"] * UM
    ax.plot(t, d, color="C0", lw=1.3, label=r"$d_{53}(t)$")
    ax.axhline(hist.attrs["d53_mean_m"] * UM, color="k", lw=0.9, ls="-.", label=r"$d_{M53t}$")
    ax.axhline(hb, color="C2", lw=1.5, ls="--", label="+b/2")
    if d.min() < 0.5 * hb:
        ax.axhline(-hb, color="C2", lw=1.5, ls=":", label="-b/2")
    # the b/2 line must stay visible even when the oscillation is far smaller than the gap
    span = max(d.max() - d.min(), 4 * abs(hist.attrs["d53_mean_m"] * UM - hb), 1e-6)
    ax.set_ylim(min(d.min(), hb) - 0.15 * span, max(d.max(), hb) + 0.15 * span)
    verdict = "rattle" if hist.attrs["rattle"] else "no rattle"
    units = hist.attrs["parameter_units"]
    ax.set_title(
        f"{label} {hist.attrs['parameter_long_name']} = {hist.attrs['value']:.4g}"
        + (f" {units}" if units != "1" else "")
        + f": {verdict}",
        fontsize=9,
    )
    ax.set_xlabel("time [ms]")
    ax.set_ylabel(r"$d_{53}$ [$\mu$m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return fig


def criterion_figure(ds: xr.Dataset, histories: Sequence[xr.Dataset] = (), reference: float | None = None):
    """One study figure: panel (a) on top, one time-history panel per entry of ``histories``.

    Parameters
    ----------
    ds : xarray.Dataset
        The study.
    histories : sequence of xarray.Dataset
        Time histories (the paper shows two: one on each side of a boundary).
    reference : float, optional
        Passed to :func:`criterion_study_plot`.

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import numpy as np
    >>> import xarray as xr
    >>> import matplotlib.pyplot as plt
    >>> from hbtool.plots.criterion import criterion_figure
    >>> hb, rpm = 5e-5, np.linspace(1000.0, 3000.0, 5)      # a synthetic study and two time histories
    >>> mean, alt = np.full(5, hb + 1e-7), np.array([0.5, 2.0, 3.0, 2.0, 0.5]) * 1e-7
    >>> ds = xr.Dataset({"d53_mean": ("rpm", mean), "d53_max": ("rpm", mean + alt), "d53_min": ("rpm", mean - alt),
    ...                  "d53_alt": ("rpm", alt), "rattle": ("rpm", (mean - alt <= hb).astype(int))},
    ...                 coords={"rpm": ("rpm", rpm, {"long_name": "engine speed", "units": "r/min"})},
    ...                 attrs={"parameter": "rpm", "half_backlash_m": hb, "boundaries": np.array([1500.0, 2500.0]),
    ...                        "n_boundaries": 2, "clutch": "A", "condition": "wot",
    ...                        "clutch_stiffness_N_m_per_rad": 1838.0, "rpm": "varied"})
    >>> def history(value, amplitude):
    ...     t = np.linspace(0.0, 2.0 / 60.0, 50)
    ...     d53 = hb + 1e-7 + amplitude * np.cos(2 * np.pi * 60.0 * t)
    ...     return xr.Dataset({"d53": ("time", d53)}, coords={"time": t},
    ...                       attrs={"half_backlash_m": hb, "d53_mean_m": hb + 1e-7, "value": value,
    ...                              "rattle": int(amplitude >= 1e-7), "parameter_long_name": "engine speed",
    ...                              "parameter_units": "r/min"})
    >>> fig = criterion_figure(ds, [history(2000.0, 3e-7), history(2800.0, 5e-8)], reference=1800.0)
    >>> [ax.get_title()[:3] for ax in fig.axes], fig.axes[2].get_title()
    (['(b)', '(c)', '(a)'], '(a) clutch A, wot, k_C = 1838 N m/rad')
    >>> plt.close(fig)
    """
    n = len(histories)
    if n == 0:
        return criterion_study_plot(ds, reference=reference)
    fig, axes = new_axes(2, n, figsize=(4.2 * max(n, 2), 7.5), squeeze=False)
    gs = axes[0, 0].get_gridspec()
    for a in axes[0, :]:
        a.remove()
    top = fig.add_subplot(gs[0, :])
    criterion_study_plot(ds, ax=top, reference=reference)
    for i, (h, a) in enumerate(zip(histories, axes[1, :])):
        criterion_time_history_plot(h, ax=a, label=f"({chr(ord('b') + i)})")
        v = h.attrs["value"]
        top.axvline(v, color="C4", lw=0.8, ls="--")
        top.annotate(
            f"({chr(ord('b') + i)})", (v, 0.02), xycoords=("data", "axes fraction"), fontsize=8, color="C4", ha="left"
        )
    return fig
