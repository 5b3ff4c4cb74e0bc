"""Continuation of the driveline's periodic response in a model parameter at a fixed engine speed.

The parameter is any numeric config key (the ``--set`` keys: a clutch stage stiffness, a
hysteresis, a transition angle, the backlash, a drag share, an inertia): for each value the
vehicle is rebuilt and the harmonic balance problem with it
(:class:`hbtool.solvers.hb.continuation.ModelParameter`: dR/dp a central finite difference of
the model build, dR/dx exact). The branch is traced by the same pseudo-arc-length continuation
as an engine-speed sweep, on the sweep's exact laws, with the same stability (sampled monodromy),
bifurcation detection and located grazings (rattle-band edges in the parameter). The start
is the engine-speed sweep's own start at the first value (a sweep of a few r/min from ``rpm``).
No bridging: where the continuation stops (an impacting branch on the exact law, a corner the
step cannot pass) the result is partial and says so.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, replace
from typing import Any

import numpy as np
import xarray as xr

from hbtool.analysis.sweep import SweepOptions, sweep_case
from hbtool.analysis.sweep.dataset import point_metrics
from hbtool.analysis.sweep.laws import SweepLaws, samples_at
from hbtool.driveline.metrics import MESHES
from hbtool.eom.driveline import driveline_model
from hbtool.exceptions import ModelError
from hbtool.results.branch import IMPACT_CODES, IMPACT_FLAG_ATTRS, bands, branch_dataset
from hbtool.solvers.hb.continuation import ModelParameter, continue_periodic
from hbtool.solvers.hb.events import contact_events
from hbtool.status import Status

#: engine-speed span [r/min] of the start sweep at the first value
START_SPAN = 2.0


def vary_parameter(
    build_case: Callable[[float], Any],
    key: str,
    value_range: tuple[float, float],
    rpm: float,
    options: SweepOptions | None = None,
    max_wall_time: float = math.inf,
) -> xr.Dataset:
    """The periodic response at ``rpm`` [r/min] continued in ``key`` over ``value_range``.

    Parameters
    ----------
    build_case : callable
        ``build_case(value) -> DrivelineCase`` with the parameter set to ``value``.
    key : str
        The parameter's config key (for the record).
    value_range : (float, float)
        From the first value (the start) towards the second.
    rpm : float
    options : SweepOptions, optional
        H, laws, stability, located events, continuation options (as for a speed sweep).
    max_wall_time : float
        Budget [s] of the whole run (start and continuation).

    Returns
    -------
    xarray.Dataset
        Dim ``point`` (branch order) with coordinate ``value`` (the parameter) and dim ``mesh``:
        ``pp_disp``, ``pp_accel``, ``impact``, ``stable``, ``max_multiplier``; the located
        special points (folds, period doublings, grazings: ``special_*``); attributes
        ``status``, ``message``, ``parameter``, ``rpm``, ``harmonics``, ``wall_time_s``.
    """
    t0 = time.perf_counter()
    v0, v1 = (float(v) for v in value_range)
    if not (math.isfinite(v0) and math.isfinite(v1)) or v0 == v1:
        raise ModelError(f"need a parameter range of two different finite values, got {value_range!r}")
    opt = options or SweepOptions()
    opt.require_hb("vary_parameter")
    budget = min(opt.max_wall_time, max_wall_time)
    start_opt = replace(opt, check_points=0, spot_checks=0, period_doubling=False, max_wall_time=budget)
    start = sweep_case(build_case(v0), float(rpm), float(rpm) + START_SPAN, start_opt)
    pts = start.trace.concatenated() if start.trace is not None else {}
    if not pts or abs(float(pts["rpm"][0]) - float(rpm)) > 1e-6 * float(rpm):
        raise ModelError(f"no periodic response found at {rpm:g} r/min with {key} = {v0:g}: {start.message}")
    h = int(pts["harmonics"][0])
    factor = driveline_model(build_case(v0).at_rpm(float(rpm))).firing_omega / float(rpm)
    omega = factor * float(rpm)

    def build(v: float):
        model = driveline_model(build_case(float(v)).at_rpm(float(rpm)))
        return SweepLaws(model, opt, factor).at(h)[0].problem

    par = ModelParameter(build, omega=lambda v: omega, abs_floor=max(1e-3, 1e-6 * abs(v0)))
    prob0 = par.problem_at(v0)
    left = max_wall_time - (time.perf_counter() - t0)
    cont = replace(opt.continuation, max_wall_time=min(opt.continuation.max_wall_time, max(left, 1e-3)))
    br = continue_periodic(
        par,
        prob0.reduce(pts["coefficients"][0]),
        v0,
        v1,
        cont,
        stability=opt.stability,
        stability_method=opt.stability_method,
        stability_harmonics=opt.stability_harmonics,
        stability_samples=opt.stability_samples_at(h),
        events=contact_events(prob0) if opt.locate_events else None,
    )
    return _dataset(br, par, key, float(rpm), omega, opt, h, t0)


def _dataset(br, par: ModelParameter, key: str, rpm: float, omega: float, opt: SweepOptions, h: int, t0: float):
    """The branch as a dataset, its metrics on the system of each point's value."""
    n = samples_at(opt, h)
    mets = [point_metrics(par.problem_at(float(v)).system, br.coefficients[j], omega, n) for j, v in enumerate(br.lam)]

    def per_mesh(q):
        return np.array([[m[mesh][q] for mesh in MESHES] for m in mets], float).reshape(len(mets), len(MESHES))

    mu = np.array([f.max_multiplier if f is not None else np.nan for f in br.floquet], float)
    impact = np.array([[IMPACT_CODES[m[mesh]["impact"]] for mesh in MESHES] for m in mets], np.int8)
    pm = ("point", "mesh")
    variables = {
        "pp_disp": (pm, per_mesh("pp_disp"), {"units": "m", "long_name": "peak-to-peak mesh deflection"}),
        "pp_accel": (pm, per_mesh("pp_accel"), {"units": "m s-2", "long_name": "peak-to-peak mesh acceleration"}),
        "impact": (pm, impact.reshape(len(mets), len(MESHES)), {"units": "1", "long_name": "impact type",
                                                               **IMPACT_FLAG_ATTRS}),
        "stable": (("point",), np.asarray(br.stable, bool), {"units": "1", "long_name": "stable (Floquet)"}),
        "max_multiplier": (("point",), mu, {"units": "1", "long_name": "largest Floquet multiplier modulus"}),
    }  # fmt: skip
    sp = [{"kind": p.kind, "value": p.lam, "lo": p.bracket[0], "hi": p.bracket[1], "index": p.index}
          for p in br.special_points]  # fmt: skip
    status = Status(br.status)
    attrs = {
        "status": str(status),
        "message": br.message,
        "success": status.success,
        "parameter": key,
        "rpm": rpm,
        "harmonics": h,
        "options": {k: v for k, v in asdict(opt).items() if k != "continuation"},
        "wall_time_s": time.perf_counter() - t0,
    }
    return branch_dataset(
        "value",
        np.asarray(br.lam, float),
        "config units",
        key,
        np.asarray(br.result.arclength, float),
        variables,
        sp,
        coords={"mesh": ("mesh", list(MESHES), {"units": "1", "long_name": "gear pair"})},
        attrs=attrs,
    )


def vary_summary(ds: xr.Dataset) -> dict[str, Any]:
    """The JSON summary of :func:`vary_parameter` (``hbtool vary --json``): ``parameter``,
    ``rpm``, ``points``, ``status``, ``message``, ``bifurcations`` (``type``, ``value``),
    ``grazings`` (located band edges: ``pair``, ``which``, ``value``), ``rattle`` (per pair, the
    ranges of the parameter with impacts, in branch order: ``from``, ``to``, ``impact``),
    ``unstable_points`` and ``wall_time_s``."""
    kinds = ("fold", "period-doubling", "neimark-sacker", "branch-point")
    special = list(zip(ds["special_kind"].values, ds["special_value"].values)) if "special" in ds.dims else []
    grazings = []
    for k, v in special:
        parts = str(k).split(":")
        if parts[0] == "graze" and len(parts) == 3:
            grazings.append({"pair": parts[1].replace("_mesh", ""), "which": parts[2], "value": float(v)})
    val = ds["value"].values
    return {
        "parameter": str(ds.attrs["parameter"]),
        "rpm": float(ds.attrs["rpm"]),
        "points": int(val.size),
        "status": str(ds.attrs["status"]),
        "message": str(ds.attrs["message"]),
        "bifurcations": [{"type": str(k), "value": float(v)} for k, v in special if str(k) in kinds],
        "grazings": grazings,
        "rattle": {m: bands(val, ds["impact"].values[:, j]) for j, m in enumerate(MESHES)},
        "unstable_points": int((~ds["stable"].values.astype(bool)).sum()),
        "wall_time_s": float(ds.attrs["wall_time_s"]),
    }
