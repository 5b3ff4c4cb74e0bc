"""Frequency-response curve of a generic system: one panel per coordinate."""

from __future__ import annotations

import numpy as np
import xarray as xr

from hbtool.plots.branch import branch_plot
from hbtool.plots.style import new_axes


def frc_plot(ds: xr.Dataset):
    """Half peak-to-peak of every coordinate vs excitation frequency; stable solid, unstable
    dashed, bifurcations marked.

    Parameters
    ----------
    ds : xarray.Dataset
        From :func:`hbtool.analysis.frc.frc_dataset`.

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import matplotlib.pyplot as plt
    >>> from hbtool.analysis.frc import frequency_response
    >>> from hbtool.config.problem import FrequencySweep
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.plots.frc import frc_plot
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 0.5),),
    ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
    >>> fig = frc_plot(frequency_response(duffing, FrequencySweep(0.5, 0.7, harmonics=3)).dataset)
    >>> len(fig.axes), fig.axes[0].get_title()
    (1, 'HB continuation, H = 3: reached the end of the parameter range')
    >>> plt.close(fig)
    """
    dofs = list(ds["dof"].values)
    fig, axes = new_axes(len(dofs), 1, figsize=(7.0, 2.8 * len(dofs) + 0.6), squeeze=False, sharex=True)
    omega = ds["omega"].values
    stable = ds["stable"].values.astype(bool)
    for i, (ax, name) in enumerate(zip(axes[:, 0], dofs)):
        amp = 0.5 * (ds["max"].values[:, i] - ds["min"].values[:, i])
        specials = []
        for kind, idx, val in zip(ds["special_kind"].values, ds["special_point"].values, ds["special_value"].values):
            j = int(idx)
            frac = (
                0.0 if j + 1 >= omega.size or omega[j + 1] == omega[j] else (val - omega[j]) / (omega[j + 1] - omega[j])
            )
            yv = amp[j] + np.clip(frac, 0, 1) * ((amp[min(j + 1, amp.size - 1)]) - amp[j])
            specials.append((str(kind), float(val), float(yv)))
        branch_plot(omega, amp, stable, specials, ax=ax, label=str(name))
        ax.set_ylabel(f"{name}: (max - min)/2 [{ds['max'].attrs.get('units', '')}]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel("excitation frequency [rad/s]")
    axes[0, 0].set_title(f"HB continuation, H = {ds.attrs.get('harmonics')}: {ds.attrs.get('message', '')}", fontsize=9)
    return fig
