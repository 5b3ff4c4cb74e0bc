"""Rattle boundaries of the driveline traced directly in (engine speed, a model parameter).

One engine-speed sweep at the first value of the parameter locates the grazings of both gear
pairs (the rattle-band edges, ``SweepOptions.locate_events``); from each, the grazing
condition of that pair and flank is continued in the parameter with the engine speed free
(:func:`hbtool.solvers.hb.grazing.continue_grazing`): one curve per band edge instead of one
sweep per parameter value (``hbtool map``). A curve's ``kind`` says what changes across it,
read off the sweep's impact types on the two sides of the edge: ``grazing-single`` (no impacts
on one side, single-sided on the other), ``grazing-double`` (single- and double-sided), or
``grazing`` (another change). The laws are the sweep's exact ones (the paper's contact law,
the clutch friction at the sweep's rate scale), so a curve passes through the band edges the
sweeps at other parameter values locate.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import xarray as xr

from hbtool.analysis.sweep import SweepOptions, sweep_case
from hbtool.analysis.sweep.laws import SweepLaws
from hbtool.eom.driveline import driveline_model
from hbtool.exceptions import ModelError
from hbtool.results.branch import IMPACT_NAMES
from hbtool.solvers.continuation import ContinuationOptions
from hbtool.solvers.hb.grazing import GrazingCondition, continue_grazing, solve_grazing
from hbtool.status import Status

#: (flank, held side) of the sweep's grazing events (hbtool.solvers.hb.events.GRAZINGS)
EVENT_CONDITIONS = {
    "reaches-upper": (1, "free"),
    "leaves-upper": (1, "contact"),
    "reaches-lower": (-1, "free"),
    "leaves-lower": (-1, "contact"),
}
#: the gear pairs by element name
PAIRS = {"engaged_mesh": "engaged", "unloaded_mesh": "unloaded"}
#: largest distance [r/min] between a start sweep's band edge and the grazing a curve's first
#: Newton finds from it (the edge is located to ~1e-3 r/min on the same laws)
START_RPM_TOL = 1.0
#: continuation of a boundary in the scaled parameter p / |p_start| (steps of a few % of it)
BOUNDARY_CONTINUATION = ContinuationOptions(ds=0.02, ds_max=0.1, max_steps=400)


@dataclass(frozen=True)
class BoundaryStart:
    """A located grazing of the start sweep: where a boundary curve starts, and the impact
    types of the pair just below and above it in engine speed."""

    kind: str
    below: str
    above: str
    pair: str
    element: int
    condition: GrazingCondition
    rpm: float
    coefficients: np.ndarray
    harmonics: int


def _kind(before: str, after: str) -> str:
    pair = {before, after}
    if pair == {"none", "single-sided"}:
        return "grazing-single"
    if pair == {"single-sided", "double-sided"}:
        return "grazing-double"
    return "grazing"


def grazing_starts(ds: xr.Dataset) -> list[BoundaryStart]:
    """The located grazings of a sweep dataset (special points of kind ``graze:<element>:<which>``
    with their ``grazing_orbit``), each with what changes across it.

    Examples
    --------
    >>> import xarray as xr
    >>> from hbtool.analysis.boundary import grazing_starts
    >>> grazing_starts(xr.Dataset())
    []
    """
    if "grazing_orbit" not in ds or "special" not in ds.dims:
        return []
    meshes = list(ds["mesh"].values)
    rpm, n = ds["rpm"].values, ds.sizes["point"]
    out = []
    specials = zip(ds["special_kind"].values, ds["special_value"].values, ds["special_point"].values)
    for k, (kind, lam, idx) in enumerate(specials):
        parts = str(kind).split(":")
        if len(parts) != 3 or parts[0] != "graze" or parts[1] not in PAIRS or parts[2] not in EVENT_CONDITIONS:
            continue
        # the located bracket's two ends are the points after the one the event is indexed by
        i = min(max(int(idx) + 1, 0), n - 2)
        codes = ds["impact"].values[[i, i + 1], meshes.index(PAIRS[parts[1]])]
        names = [IMPACT_NAMES[int(c)] for c in codes]
        if rpm[i] > rpm[i + 1]:  # a stretch traced downwards
            names.reverse()
        flank, held = EVENT_CONDITIONS[parts[2]]
        h = int(ds["harmonics"].values[i]) if "harmonics" in ds else int(ds.attrs["harmonics"])
        coef = np.asarray(ds["grazing_orbit"].values[k], float)[:, : 2 * h + 1]
        out.append(BoundaryStart(_kind(*names), names[0], names[1], PAIRS[parts[1]], -1,
                                 GrazingCondition(-1, flank, held), float(lam), coef, h))  # fmt: skip
    return out


def rattle_boundaries(
    build_case: Callable[[float], Any],
    key: str,
    value_range: tuple[float, float],
    rpm_range: tuple[float, float],
    options: SweepOptions | None = None,
    max_wall_time: float = math.inf,
    progress: Callable[[str], None] | None = None,
    at_values: tuple[float, ...] = (),
    start_sweep: xr.Dataset | None = None,
) -> dict[str, Any]:
    """The rattle boundaries over (engine speed, ``key``) from the grazings of one sweep.

    Parameters
    ----------
    build_case : callable
        ``build_case(value) -> DrivelineCase`` with the parameter set to ``value``.
    key : str
        The parameter's name (a config key), for the record.
    value_range : (float, float)
        The parameter range; the start sweep runs at its first value and the curves are
        continued towards the second.
    rpm_range : (float, float)
        Engine-speed range [r/min].
    options : SweepOptions, optional
        Of the start sweep (H, laws, friction rate); stability and checks are not needed.
    max_wall_time : float
        Budget [s] of the whole run: the sweep and every curve get what is left.
    progress : callable, optional
        ``progress(text)`` after the sweep and after each curve.
    start_sweep : xarray.Dataset, optional
        A sweep already made at the first value of the parameter (``hbtool sweep --out F.nc``, with
        its located band edges and their ``grazing_orbit``): the curves start from its band
        edges in ``rpm_range`` and no sweep is run. A curve whose first point is not within
        :data:`START_RPM_TOL` of its edge says so (the sweep was not made at that value).
    at_values : tuple of float
        Parameter values at which every curve is also solved exactly (Newton on the grazing
        system from the nearest traced point, :func:`~hbtool.solvers.hb.grazing.solve_grazing`):
        each curve's ``at_values`` lists ``value``, ``rpm``, ``converged`` (empty where the curve
        does not reach the value).

    Returns
    -------
    dict
        ``parameter``, ``value_range``, ``rpm_range``, ``status`` (``complete``: every start
        continued to the end of the parameter range or out of the speed range; ``partial``;
        ``no grazing``: the start sweep located none; ``failed``: the start sweep failed),
        ``message``, ``sweep`` (the start sweep's status, points and wall time), ``curves`` (per
        curve ``kind``, ``pair``, ``flank``, ``held``, ``start_rpm``, ``below`` and ``above``
        (the pair's impact type just below and above the start in engine speed), ``points`` as
        ``[{"rpm", "value"}]``, ``at_values``, ``status``, ``message``), ``wall_time_s``.
    """
    t0 = time.perf_counter()
    lo, hi = (float(v) for v in rpm_range)
    p0, p1 = (float(v) for v in value_range)
    if not (math.isfinite(p0) and math.isfinite(p1)) or p0 == p1:
        raise ModelError(f"need a parameter range of two different finite values, got {value_range!r}")
    opt = options or SweepOptions()
    # the sweep locates the grazings on the exact laws; stability and checks are not needed here
    opt = replace(opt, stability=False, check_points=0, spot_checks=0, locate_events=True, period_doubling=False)
    opt = replace(opt, max_wall_time=min(opt.max_wall_time, max_wall_time))
    out: dict[str, Any] = {
        "parameter": key,
        "value_range": [p0, p1],
        "rpm_range": [lo, hi],
        "curves": [],
    }
    if start_sweep is None:
        res = sweep_case(build_case(p0), lo, hi, opt)
        start_sweep, wall = res.dataset, res.wall_time_s
        if progress is not None:
            progress(f"start sweep at {key} = {p0:g}: {res.status}")
    else:
        wall = 0.0  # the caller's sweep: not run here
    n_points = int(start_sweep.sizes.get("point", 0))
    out["sweep"] = {"status": str(start_sweep.attrs.get("status", "")), "points": n_points, "wall_time_s": wall}
    if not n_points:
        out.update(status="failed", message=f"the start sweep found no solution: {start_sweep.attrs.get('message')}")
        out["wall_time_s"] = time.perf_counter() - t0
        return out
    starts = [s for s in grazing_starts(start_sweep) if lo <= s.rpm <= hi]
    if not starts:
        out.update(status="no grazing", message=f"the start sweep at {key} = {p0:g} locates no grazing in the range")
        out["wall_time_s"] = time.perf_counter() - t0
        return out
    case0 = build_case(p0)
    factor = driveline_model(case0.at_rpm(lo)).firing_omega / lo
    problems: dict[tuple[float, int], Any] = {}

    def build(p: float, h: int):
        k = (float(p), int(h))
        if k not in problems:
            if len(problems) > 8:
                problems.pop(next(iter(problems)))
            model = driveline_model(build_case(float(p)).at_rpm(lo))
            problems[k] = SweepLaws(model, opt, factor).at(h)[0].problem
        return problems[k]

    for s in starts:
        left = max_wall_time - (time.perf_counter() - t0)
        if left <= 0:
            out["curves"].append(_curve_record(s, None, "timeout", "wall-time budget used up before this curve"))
            continue
        prob = build(p0, s.harmonics)
        names = [e.name for e in prob.elements]
        element = next(i for i, n in enumerate(names) if PAIRS.get(n) == s.pair)
        cond = replace(s.condition, element=element)
        cont = replace(BOUNDARY_CONTINUATION, max_wall_time=left) if math.isfinite(left) else BOUNDARY_CONTINUATION
        curve = continue_grazing(
            lambda p, h=s.harmonics: build(p, h),
            cond,
            prob.reduce(s.coefficients),
            factor * s.rpm,
            p0,
            p1,
            cont,
            omega_bounds=(factor * lo, factor * hi),
            p_bounds=(min(p0, p1), max(p0, p1)),
        )
        status, message = str(curve.status), curve.message
        if curve.omega.size and abs(curve.omega[0] / factor - s.rpm) > START_RPM_TOL:
            status = "failed"
            message = (f"the grazing at {key} = {p0:g} is at {curve.omega[0] / factor:.1f} r/min, not at the start "
                       f"sweep's edge {s.rpm:.1f}: was the sweep made at that value?")  # fmt: skip
        rec = _curve_record(s, curve, status, message, factor)
        rec["at_values"] = [_solved_at(lambda p, h=s.harmonics: build(p, h), cond, curve, v, factor) for v in at_values]
        rec["at_values"] = [a for a in rec["at_values"] if a is not None]
        out["curves"].append(rec)
        if progress is not None:
            progress(f"{rec['kind']} of the {s.pair} pair from {s.rpm:.1f} r/min: {rec['status']}")
        if curve.status == Status.INTERRUPTED:
            break
    done = all(c["status"] in ("complete", "stopped") for c in out["curves"])
    out["status"] = "complete" if done else "partial"
    out["message"] = (
        f"{len(out['curves'])} curves from the grazings at {key} = {p0:g}"
        if done
        else "; ".join(f"{c['kind']} from {c['start_rpm']:.1f}: {c['message']}" for c in out["curves"])
    )
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def _solved_at(build, cond: GrazingCondition, curve, value: float, factor: float) -> dict[str, Any] | None:
    """The curve solved exactly at ``value`` from its nearest traced point, where the traced
    points bracket the value (None where they do not)."""
    p = curve.parameter
    if p.size < 2 or not (p.min() <= value <= p.max()):
        return None
    k = int(np.argmin(np.abs(p - value)))
    x, om, ok = solve_grazing(build, cond, curve.coefficients[k], float(curve.omega[k]), float(value))
    return {"value": float(value), "rpm": float(om / factor), "converged": ok}


def _curve_record(start: BoundaryStart, curve, status: str, message: str, factor: float = 1.0) -> dict[str, Any]:
    """One curve of :func:`rattle_boundaries` (the JSON form)."""
    pts = [] if curve is None else [
        {"rpm": float(om / factor), "value": float(p)} for om, p in zip(curve.omega, curve.parameter)
    ]  # fmt: skip
    # the driver's "stopped" is the callback's: the curve left the engine-speed range
    return {
        "kind": start.kind,
        "pair": start.pair,
        "flank": "upper" if start.condition.flank > 0 else "lower",
        "held": start.condition.held,
        "start_rpm": start.rpm,
        "below": start.below,
        "above": start.above,
        "points": pts,
        "at_values": [],
        "status": status,
        "message": message,
    }


def boundary_dataset(result: dict[str, Any]) -> xr.Dataset:
    """The boundaries as a dataset: dim ``boundary_point`` with ``curve`` (index), ``rpm`` and
    ``value`` along every curve; per curve (dim ``curve``) ``kind``, ``pair``, ``curve_status``;
    the curves' records (without their points) in the attribute ``curves``."""
    curves = result["curves"]
    along = [(k, p["rpm"], p["value"]) for k, c in enumerate(curves) for p in c["points"]]
    k, rpm, val = (np.array(v) for v in zip(*along)) if along else (np.zeros(0, int), np.zeros(0), np.zeros(0))

    def per_curve(name: str, long_name: str):
        return ("curve",), np.array([c[name] for c in curves], dtype=str), {"units": "1", "long_name": long_name}

    return xr.Dataset(
        {
            "curve": (("boundary_point",), k.astype(np.int32), {"units": "1", "long_name": "curve index"}),
            "rpm": (("boundary_point",), rpm.astype(float), {"units": "r/min", "long_name": "engine speed"}),
            "value": (
                ("boundary_point",),
                val.astype(float),
                {"units": "config units", "long_name": result["parameter"]},
            ),
            "kind": per_curve("kind", "what changes across the curve"),
            "pair": per_curve("pair", "gear pair"),
            "curve_status": per_curve("status", "how the curve ended"),
        },
        attrs={
            "parameter": result["parameter"],
            "status": result["status"],
            "message": result["message"],
            "curves": json.dumps([{key: v for key, v in c.items() if key != "points"} for c in curves]),
            "wall_time_s": float(result["wall_time_s"]),
        },
    )
