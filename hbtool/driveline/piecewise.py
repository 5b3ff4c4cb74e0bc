"""The driveline's laws for the exact solver (:mod:`hbtool.solvers.piecewise`).

The clutch damper's law (:mod:`hbtool.model.clutch`) is smooth: tanh switches of sharpness s_C.
As a piecewise-linear law its displacement dependence (stages, pre-load, hysteresis levels) is
interpolated linearly on knots around every switch (``SWITCH_OFFSETS``), and its friction switch
tanh(s zdot) is replaced by the ramp clip(s zdot, -1, 1) of the same slope at zero rate, with the
friction amplitude of each displacement cell taken at its middle (so it steps, by a fraction of
a hysteresis increment, between knots). The ramp and the tanh regularise the sign of the rate
over the same width and differ inside |zdot| < 1/s (measured against the time domain in
``validation/results/exact_checks.md``). The contacts are the generic exact laws.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from hbtool.eom.elements import ClutchElement
from hbtool.exceptions import ModelError
from hbtool.model.clutch import ClutchDamper, elastic_torque, hysteresis_torque, preload_torque
from hbtool.solvers.hb.laws import RateScaled
from hbtool.solvers.piecewise.laws import PiecewiseLinearLaw, piecewise_linear_law

#: Knots around every displacement switch of the clutch law, in units of 1/s_C: the law's own
#: tanh smoothing is interpolated linearly between them (its sharp limit lies beyond
#: 3.5/s_C, where tanh is within 2e-3 of +-1). Measured in validation/results/exact_checks.md:
#: where an orbit dwells in a switch's smoothing, these 13 knots put the P-P deflections within
#: 2 % of 33 equally spaced ones, and the sharp switches (no knots) 13-20 % off.
SWITCH_OFFSETS = (-3.5, -2.5, -1.75, -1.25, -0.8, -0.4, 0.0, 0.4, 0.8, 1.25, 1.75, 2.5, 3.5)
#: Fine knots for orbits that hinge on nanometres of a flank: 89 equally spaced within 5.5/s_C
#: (tanh within 3e-5 of +-1 beyond). B-coast's period-2 orbit at 3000 r/min, whose unloaded pair
#: separates by nanometres, has its unloaded P-P acceleration 34 % above the tight time domain
#: with the 13 default knots and within a few % with these
#: (``validation/results/exact_period2.md``).
FINE_SWITCH_OFFSETS = tuple(float(v) for v in np.linspace(-5.5, 5.5, 89))
#: The knot sets by name (the sweep's ``knots`` option and ``hbtool sweep --knots``).
KNOT_SETS = {"default": SWITCH_OFFSETS, "fine": FINE_SWITCH_OFFSETS}


def clutch_switches(c: ClutchDamper) -> set[float]:
    """The displacement switches of a damper's law [rad, in d = d1 - pre-load angle]: the stage
    transitions where the stiffness steps, the enabled stoppers, the pre-load and the transitions
    where the hysteresis level steps.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.piecewise import clutch_switches
    >>> sorted(clutch_switches(load_vehicle().clutches["B"]))   # -0.24: its coast stopper
    [-0.24, -0.19, 0.0]
    """
    k = np.asarray(c.stiffness, float)
    pa, na = np.asarray(c.positive_angles, float), np.asarray(c.negative_angles, float)
    dk = np.diff(k)
    out = {float(p) for p, d in zip(pa[:-1], dk) if d} | {float(p) for p, d in zip(na[:-1], dk) if d}
    if c.stopper_stiffness != k[-1]:
        out |= {float(pa[-1])} if c.stopper_positive else set()
        out |= {float(na[-1])} if c.stopper_negative else set()
    if c.preload_positive or c.preload_negative:
        out.add(0.0)
    dh = np.diff(np.asarray(c.hysteresis, float))
    out |= {float(p) for p, d in zip(pa[:-1], dh) if d} | {float(p) for p, d in zip(na[:-1], dh) if d}
    return out


def clutch_law(c: ClutchDamper, rate_scale: float = 1.0, offsets=SWITCH_OFFSETS) -> PiecewiseLinearLaw:
    """The damper's law as a :class:`~hbtool.solvers.piecewise.PiecewiseLinearLaw` (module
    docstring); ``rate_scale`` scales the friction switch's slope (1: the paper's s_C),
    ``offsets`` are the knots around each switch in 1/s_C (``()``: sharp switches).

    Examples
    --------
    >>> from hbtool.model.clutch import ClutchDamper
    >>> from hbtool.driveline.piecewise import clutch_law
    >>> damper = ClutchDamper("X", stiffness=(10.0, 100.0), hysteresis=(1.0, 4.0),
    ...                       positive_angles=(0.1, 0.3), negative_angles=(-0.1, -0.3), sharpness=1e3)
    >>> law = clutch_law(damper, offsets=())
    >>> [float(b) for b in law.z_breaks], float(law.force(0.2, 1.0))   # sharp switches; stage 2, sliding: 11 + 3.5 N m
    ([-0.1, 0.1], 14.5)
    >>> law = clutch_law(damper)
    >>> len(law.z_breaks), round(float(law.force(0.2, 1.0)), 2)          # 13 knots around each switch
    (26, 14.5)
    """
    if not math.isfinite(c.sharpness):
        raise ModelError("the exact solver needs a finite friction sharpness (the ramp's slope)")
    slope = rate_scale * c.sharpness
    switches = clutch_switches(c)
    # the displacement switches keep the law's own tanh smoothing: knots around each, the law
    # interpolated linearly between them (its sharp limit beyond the outermost knots)
    if not len(offsets):
        return _sharp_clutch(c, slope, switches)
    offsets = np.asarray(offsets, float) / c.sharpness
    zb = np.unique(np.concatenate([sw + offsets for sw in sorted(switches)])) if switches else np.zeros(0)
    if zb.size:  # knots of two nearby switches that coincide to rounding: one knot
        zb = zb[np.concatenate([[True], np.diff(zb) > 1e-9 / c.sharpness])]
    edges = np.concatenate([[zb[0] - 1.0], zb, [zb[-1] + 1.0]]) if zb.size else np.array([-1.0, 1.0])
    d_edges = edges  # in d = d1 - preload angle
    t_el = elastic_torque(c, d_edges)[0] + preload_torque(c, d_edges)[0]
    h_up = hysteresis_torque(c, d_edges, np.full_like(d_edges, np.inf))[0]
    h_down = hysteresis_torque(c, d_edges, np.full_like(d_edges, -np.inf))[0]
    mid_e = 0.5 * (h_up + h_down)  # T_H = mid(d) + half(d) sign(rate) outside the friction band
    coef = np.empty((zb.size + 1, 3, 3))
    for i in range(zb.size + 1):
        lo, hi = d_edges[i], d_edges[i + 1]
        k = (t_el[i + 1] + mid_e[i + 1] - t_el[i] - mid_e[i]) / (hi - lo)
        base = t_el[i] + mid_e[i] - k * lo - k * c.preload_angle
        dm = np.array([0.5 * (lo + hi)])
        half = 0.5 * float(
            hysteresis_torque(c, dm, np.array([np.inf]))[0][0] - hysteresis_torque(c, dm, np.array([-np.inf]))[0][0]
        )
        coef[i, 0] = (k, 0.0, base - half)
        coef[i, 1] = (k, half * slope, base)
        coef[i, 2] = (k, 0.0, base + half)
    return PiecewiseLinearLaw(tuple(float(b) for b in zb + c.preload_angle), (-1.0 / slope, 1.0 / slope), coef)


def _sharp_clutch(c: ClutchDamper, slope: float, switches: set[float]) -> PiecewiseLinearLaw:
    """The clutch law with sharp displacement switches (``switch_offsets=()``): affine on each
    stage, the pre-load and hysteresis levels stepping at the switches."""
    sharp = replace(c, sharpness=math.inf)
    zb = np.array(sorted(switches))
    edges = np.concatenate([[zb[0] - 1.0], zb, [zb[-1] + 1.0]]) if zb.size else np.array([-1.0, 1.0])
    coef = np.empty((zb.size + 1, 3, 3))
    for i in range(zb.size + 1):
        dm = np.array([0.5 * (edges[i] + edges[i + 1])])
        ts, ks = elastic_torque(sharp, dm)
        tp, _ = preload_torque(sharp, dm)
        hp = hysteresis_torque(sharp, dm, np.array([1.0]))[0][0]
        hm = hysteresis_torque(sharp, dm, np.array([-1.0]))[0][0]
        mid, half = 0.5 * (hp + hm), 0.5 * (hp - hm)  # T_H = mid + half * sign(rate)
        k = float(ks[0])
        base = float(ts[0] + tp[0]) - k * (dm[0] + c.preload_angle) + mid
        coef[i, 0] = (k, 0.0, base - half)
        coef[i, 1] = (k, half * slope, base)
        coef[i, 2] = (k, 0.0, base + half)
    return PiecewiseLinearLaw(tuple(float(b) for b in zb + c.preload_angle), (-1.0 / slope, 1.0 / slope), coef)


def driveline_laws(system, switch_offsets=SWITCH_OFFSETS) -> tuple[PiecewiseLinearLaw, ...]:
    """The piecewise-linear law of every element of a driveline system (the clutch, also
    rate-scaled, by :func:`clutch_law`; the contacts exact).

    Examples
    --------
    >>> from hbtool.analysis.sweep import SweepOptions, sweep_system
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.piecewise import driveline_laws
    >>> from hbtool.eom.driveline import driveline_model
    >>> system = sweep_system(driveline_model(load_vehicle().case("B", "wot")), SweepOptions(friction_rate=1.0))
    >>> [len(law.z_breaks) for law in driveline_laws(system)]
    [26, 2, 2]
    """
    out = []
    for e in system.elements:
        if isinstance(e, RateScaled) and isinstance(e.element, ClutchElement):
            out.append(clutch_law(e.element.clutch, float(e.alpha), switch_offsets))
        elif isinstance(e, ClutchElement):
            out.append(clutch_law(e.clutch, 1.0, switch_offsets))
        else:
            out.append(piecewise_linear_law(e))
    return tuple(out)
