"""Steady-state time-domain response of the driveline, laid out like the paper's Figures 7-12.

Panels: (a) clutch torque T_C vs clutch deflection d1 over the steady window, with the
quasi-static loading/unloading branches of the damper for reference; (b) mesh forces vs
mesh deflection of both pairs; (c, d) engaged and unloaded mesh deflections d3(t), d4(t)
with the backlash limits +-b/2 (contact is outside the band).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from hbtool.eom.driveline import ENGAGED as ENGAGED_MESH_DOF
from hbtool.eom.driveline import UNLOADED as UNLOADED_MESH_DOF
from hbtool.eom.system import MechanicalSystem
from hbtool.plots.style import new_axes
from hbtool.solvers.timedomain import TimeDomainResult

_CLUTCH_DOF = 0


def timedomain_plot(
    result: TimeDomainResult,
    system: MechanicalSystem,
    half_gap: float,
    title: str = "",
    metrics: dict | None = None,
) -> Figure:
    """Figure of a driveline steady window (clutch loop, mesh forces, mesh motions).

    Parameters
    ----------
    result : TimeDomainResult
        Driveline window (coordinates d1..d5 of :mod:`hbtool.eom.driveline`).
    system : MechanicalSystem
        The driveline system, used to evaluate the element forces on the window.
    half_gap : float
        b/2 [m].
    title : str
        Figure title (e.g. the case label and status).
    metrics : dict, optional
        ``{"engaged": {...}, "unloaded": {...}}`` mesh metrics shown in the panel titles.

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import numpy as np
    >>> import matplotlib.pyplot as plt
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.eom.driveline import driveline_model
    >>> from hbtool.plots.timedomain import timedomain_plot
    >>> from hbtool.solvers.timedomain import static_solution, validate_orbit
    >>> case = load_vehicle().case("B", "wot", 1800.0)
    >>> model = driveline_model(case)
    >>> system = model.system
    >>> # one firing period from the static state, 64 samples: a cheap (transient) window
    >>> window = validate_orbit(system, model.firing_omega, static_solution(system), np.zeros(5), periods=1,
    ...                         samples_per_period=64).window
    >>> fig = timedomain_plot(window, system, 0.5 * case.driveline.mesh.backlash, title="B, WOT, 1800 r/min")
    >>> fig.get_suptitle(), [fig.axes[i].get_title() for i in (0, 2, 3)]
    ('B, WOT, 1800 r/min', ['(a) clutch torque', '(c) engaged pair', '(d) unloaded pair'])
    >>> plt.close(fig)
    """
    fig, ax = new_axes(2, 2, figsize=(11.0, 7.5))
    if result.t.size == 0:
        for a in ax.ravel():
            a.text(0.5, 0.5, "no steady window (integration failed)", ha="center", transform=a.transAxes)
        fig.suptitle(title)
        return fig
    f, _, _ = system.element_forces(result.q, result.qdot)
    names = [e.name for e in system.elements]
    t_ms = (result.t - result.t[0]) * 1e3
    d1 = result.q[_CLUTCH_DOF]

    a = ax[0, 0]
    if "clutch" in names:
        a.plot(d1, f[names.index("clutch")], "C0", lw=1.0)
        clutch = system.elements[names.index("clutch")]
        lo, hi = d1.min(), d1.max()
        pad = 0.15 * max(hi - lo, 1e-3)
        grid = np.linspace(lo - pad, hi + pad, 400)
        for sign, style in ((1.0, "C3:"), (-1.0, "C2:")):
            a.plot(
                grid,
                clutch.law(grid, sign * np.ones_like(grid))[0],
                style,
                lw=0.8,
                label="loading branch" if sign > 0 else "unloading branch",
            )
        a.legend(fontsize=8)
    a.set_xlabel(r"clutch deflection $d_1$ [rad]")
    a.set_ylabel(r"clutch torque $T_C$ [N m]")
    a.set_title("(a) clutch torque")

    a = ax[0, 1]
    # the unloaded mesh carries ~1 % of the engaged force: give it its own axis
    twin = a.twinx()
    for axis, name, dof, col in (
        (a, "engaged_mesh", ENGAGED_MESH_DOF, "C0"),
        (twin, "unloaded_mesh", UNLOADED_MESH_DOF, "C1"),
    ):
        if name in names:
            axis.plot(result.q[dof] * 1e3, f[names.index(name)], col, lw=1.0, label=name.replace("_", " "))
            axis.set_ylabel(f"{name.replace('_', ' ')} force [N]", color=col)
    for s in (-1, 1):
        a.axvline(s * half_gap * 1e3, color="0.5", ls="--", lw=0.7)
    a.set_xlabel("mesh deflection [mm]")
    a.set_title("(b) mesh forces (dashed: $\\pm b/2$)")

    for a, dof, lab in ((ax[1, 0], ENGAGED_MESH_DOF, "engaged"), (ax[1, 1], UNLOADED_MESH_DOF, "unloaded")):
        a.plot(t_ms, result.q[dof] * 1e3, "C0" if lab == "engaged" else "C1", lw=1.0)
        for s in (-1, 1):
            a.axhline(s * half_gap * 1e3, color="k", ls="--", lw=0.8)
        a.set_xlabel("time in steady window [ms]")
        a.set_ylabel(f"$d_{dof + 1}$ [mm]")
        sub = "(c)" if lab == "engaged" else "(d)"
        info = ""
        if metrics and lab in metrics:
            m = metrics[lab]
            info = f": {m['impact']}, P-P accel {m['pp_accel']:.4g} m/s$^2$"
        a.set_title(f"{sub} {lab} pair{info}", fontsize=10)
    for a in ax.ravel():
        a.grid(True, alpha=0.3)
    fig.suptitle(title)
    return fig
