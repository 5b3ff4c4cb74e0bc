"""Rattle boundaries of the driveline traced directly in (engine speed, a model parameter).

One engine-speed sweep at the first value of the parameter locates the grazings of both gear
pairs (the rattle-band edges, ``SweepOptions.locate_events``), its folds and, with stability,
its period doublings; from each, the grazing condition of that pair and flank
(:func:`hbtool.solvers.hb.grazing.continue_grazing`), or the fold or doubling condition
(:func:`hbtool.solvers.hb.bifurcation_curves.continue_bifurcation_curve`), is continued in the
parameter with the engine speed free: one curve per band edge, jump or doubling instead of one
sweep per parameter value (``hbtool map``). A grazing curve's ``kind`` says what changes across
it, read off the sweep's impact types on the two sides of the edge: ``grazing-single`` (no
impacts on one side, single-sided on the other), ``grazing-double`` (single- and double-sided),
or ``grazing`` (another change); ``fold`` curves are where the response jumps (the ends of a
hysteresis range in speed), ``period-doubling`` curves where the T-periodic orbit doubles. The
laws are the sweep's (the paper's contact law, or the sweep's smoothed impact law on the
stretches it traced with it; the clutch friction at the sweep's rate scale), so a curve passes
through the band edges and bifurcations the sweeps at other parameter values locate.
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
from hbtool.analysis.sweep.laws import SweepLaw, SweepLaws
from hbtool.analysis.sweep.run import check_torque_map_range
from hbtool.eom.driveline import driveline_model
from hbtool.exceptions import ModelError
from hbtool.results.branch import IMPACT_NAMES
from hbtool.solvers.continuation import ContinuationOptions
from hbtool.solvers.hb.bifurcation_curves import continue_bifurcation_curve, solve_bifurcation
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
#: the sweep's special points that start a fold or period-doubling curve
BIFURCATIONS = ("fold", "period-doubling")
#: largest distance [r/min] between a start sweep's band edge and the grazing a curve's first
#: Newton finds from it (the edge is located to ~1e-3 r/min on the same laws)
START_RPM_TOL = 1.0
#: the same for a fold or period doubling [r/min]: the sweep locates these by its own test functions
#: (the tangent, the sampled monodromy's multiplier), the curve by the singularity of the HB Jacobian
#: or of its doubled odd block; B-coast's doubling: 2927.4 r/min by the sweep, 2932.2 by the curve
BIFURCATION_START_TOL = 10.0
#: continuation of a boundary in the scaled parameter p / |p_start| (steps of a few % of it)
BOUNDARY_CONTINUATION = ContinuationOptions(ds=0.02, ds_max=0.1, max_steps=400)


@dataclass(frozen=True)
class BoundaryStart:
    """A located grazing, fold or period doubling of the start sweep: where a boundary curve
    starts, and (grazings) the impact types of the pair just below and above it in engine speed
    (empty for a fold or doubling, whose ``pair`` and ``condition`` are None)."""

    kind: str
    below: str
    above: str
    pair: str | None
    element: int
    condition: GrazingCondition | None
    rpm: float
    coefficients: np.ndarray
    harmonics: int
    width: float = 0.0  # the contact law's softplus width [m] at the start (0: exact)


def _kind(before: str, after: str) -> str:
    pair = {before, after}
    if pair == {"none", "single-sided"}:
        return "grazing-single"
    if pair == {"single-sided", "double-sided"}:
        return "grazing-double"
    return "grazing"


def grazing_starts(ds: xr.Dataset, bifurcations: bool = True) -> list[BoundaryStart]:
    """The located grazings of a sweep dataset (special points of kind ``graze:<element>:<which>``
    with their ``special_orbit``), each with what changes across it; with ``bifurcations`` also
    its folds and period doublings (kinds ``fold``, ``period-doubling``).

    Examples
    --------
    >>> import xarray as xr
    >>> from hbtool.analysis.boundary import grazing_starts
    >>> grazing_starts(xr.Dataset())
    []
    """
    if "special_orbit" not in ds and "grazing_orbit" in ds:  # a sweep stored before the rename
        ds = ds.rename({"grazing_orbit": "special_orbit"})
    if "special_orbit" not in ds or "special" not in ds.dims:
        return []
    meshes = list(ds["mesh"].values)
    rpm, n = ds["rpm"].values, ds.sizes["point"]
    out = []
    specials = zip(ds["special_kind"].values, ds["special_value"].values, ds["special_point"].values)
    for k, (kind, lam, idx) in enumerate(specials):
        if bifurcations and str(kind) in BIFURCATIONS:
            i = min(max(int(idx) + 1, 0), n - 1)
            coef = np.asarray(ds["special_orbit"].values[k], float)
            h = int(ds["harmonics"].values[i]) if "harmonics" in ds else int(ds.attrs["harmonics"])
            if np.all(np.isfinite(coef)):
                w = float(ds["contact_width"].values[i]) if "contact_width" in ds else 0.0
                out.append(BoundaryStart(str(kind), "", "", None, -1, None, float(lam), coef[:, : 2 * h + 1], h, w))
            continue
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
        coef = np.asarray(ds["special_orbit"].values[k], float)[:, : 2 * h + 1]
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
    stability: bool = False,
    folds: bool = False,
) -> dict[str, Any]:
    """The rattle boundaries over (engine speed, ``key``) from the grazings, folds and period
    doublings of one sweep.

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
        Of the start sweep (H, laws, friction rate); its checks are not needed.
    max_wall_time : float
        Budget [s] of the whole run: the sweep and every curve get what is left.
    progress : callable, optional
        ``progress(text)`` after the sweep and after each curve.
    start_sweep : xarray.Dataset, optional
        A sweep already made at the first value of the parameter (``hbtool sweep --out F.nc``, with
        its located special points and their ``special_orbit``): the curves start from its band
        edges, folds and doublings in ``rpm_range`` and no sweep is run. A curve whose first point
        is not within :data:`START_RPM_TOL` of its start says so (the sweep was not made at that value).
    at_values : tuple of float
        Parameter values at which every curve is also solved exactly (Newton on the extended
        system from the nearest traced point): each curve's ``at_values`` lists ``value``,
        ``rpm``, ``converged`` (empty where the curve does not reach the value).
    stability : bool
        Run the start sweep with its stability (sampled monodromy), so that its period doublings
        start curves too (a stored sweep has them when it was made with stability).
    folds : bool
        Also continue the start sweep's folds (off by default: on the paper's cases they are the
        kinks of impacting branches, docs/boundaries.md).

    Returns
    -------
    dict
        ``parameter``, ``value_range``, ``rpm_range``, ``status`` (``complete``: every start
        continued to an end of the parameter range or out of the speed range; ``partial``;
        ``no grazing``: the start sweep located no grazing, fold or doubling; ``failed``: the
        start sweep failed), ``message``, ``sweep`` (the start sweep's status, points and wall
        time), ``curves`` (per curve ``kind`` (``grazing-single``, ``grazing-double``,
        ``grazing``, ``fold``, ``period-doubling``), ``pair`` (None for a fold or doubling),
        ``flank``, ``held``, ``start_rpm``, ``below`` and ``above`` (the pair's impact type just
        below and above a grazing in engine speed), ``points`` as ``[{"rpm", "value"}]``,
        ``at_values``, ``status``, ``message``, ``wall_time_s``), ``wall_time_s``.
    """
    t0 = time.perf_counter()
    lo, hi = (float(v) for v in rpm_range)
    p0, p1 = (float(v) for v in value_range)
    if not (math.isfinite(p0) and math.isfinite(p1)) or p0 == p1:
        raise ModelError(f"need a parameter range of two different finite values, got {value_range!r}")
    opt = options or SweepOptions()
    opt.require_hb("the rattle-boundary trace")
    # the sweep locates the grazings on the exact laws; its checks are not needed here
    opt = replace(opt, stability=stability, check_points=0, spot_checks=0, locate_events=True, period_doubling=False)
    opt = replace(opt, max_wall_time=min(opt.max_wall_time, max_wall_time))
    for v in np.linspace(p0, p1, 5):  # an engine torque map must hold over the whole range
        case = build_case(float(v))
        if case.torque_map is not None:
            check_torque_map_range(case, lo, hi)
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
    kinds = {"period-doubling"} | ({"fold"} if folds else set())
    starts = [s for s in grazing_starts(start_sweep) if lo <= s.rpm <= hi and (s.condition or s.kind in kinds)]
    if not starts:
        message = f"the start sweep at {key} = {p0:g} locates no grazing, fold or doubling in the range"
        out.update(status="no grazing", message=message)
        out["wall_time_s"] = time.perf_counter() - t0
        return out
    case0 = build_case(p0)
    factor = driveline_model(case0.at_rpm(lo)).firing_omega / lo
    problems: dict[tuple[float, int, float], Any] = {}

    def build(p: float, h: int, width: float = 0.0):
        k = (float(p), int(h), float(width))
        if k not in problems:
            if len(problems) > 8:
                problems.pop(next(iter(problems)))
            model = driveline_model(build_case(float(p)).at_rpm(lo))
            law = SweepLaws(model, opt, factor).at(h)[0] if not width else SweepLaw.build(model, opt, factor, width, h)
            problems[k] = law.problem
        return problems[k]

    for s in starts:
        left = max_wall_time - (time.perf_counter() - t0)
        if left <= 0:
            out["curves"].append(_curve_record(s, None, "timeout", "wall-time budget used up before this curve"))
            continue
        t_curve = time.perf_counter()
        cont = replace(BOUNDARY_CONTINUATION, max_wall_time=left) if math.isfinite(left) else BOUNDARY_CONTINUATION
        bounds = {"omega_bounds": (factor * lo, factor * hi), "p_bounds": (min(p0, p1), max(p0, p1))}
        curve, solve_at = _trace(s, build, p0, p1, cont, bounds, factor)
        status, message = str(curve.status), curve.message
        if status == "out_of_bounds" and any(math.isclose(curve.parameter[-1], b, rel_tol=1e-9) for b in (p0, p1)):
            status = "complete"  # it turned in the parameter and came back to the range's other end
        tol = START_RPM_TOL if s.condition is not None else BIFURCATION_START_TOL
        if curve.omega.size and abs(curve.omega[0] / factor - s.rpm) > tol:
            status = "failed"
            message = (f"the {s.kind} at {key} = {p0:g} is at {curve.omega[0] / factor:.1f} r/min, not at the start "
                       f"sweep's {s.rpm:.1f}: was the sweep made at that value?")  # fmt: skip
        rec = _curve_record(s, curve, status, message, factor)
        rec["at_values"] = [a for a in (_solved_at(solve_at, curve, v, factor) for v in at_values) if a is not None]
        rec["wall_time_s"] = time.perf_counter() - t_curve
        out["curves"].append(rec)
        if progress is not None:
            what = f"of the {s.pair} pair " if s.pair else ""
            progress(f"{rec['kind']} {what}from {s.rpm:.1f} r/min: {rec['status']}")
        if curve.status == Status.INTERRUPTED:
            break
    done = all(c["status"] in ("complete", "stopped") for c in out["curves"])
    out["status"] = "complete" if done else "partial"
    out["message"] = (
        f"{len(out['curves'])} curves from the start sweep at {key} = {p0:g}"
        if done
        else "; ".join(f"{c['kind']} from {c['start_rpm']:.1f}: {c['message']}" for c in out["curves"])
    )
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def _trace(s: BoundaryStart, build, p0: float, p1: float, cont, bounds: dict, factor: float):
    """The curve from start ``s`` (a grazing on the exact law; a fold or doubling on the law of its
    stretch), and ``solve_at(x, omega, value)``, the curve's condition solved at a fixed value."""
    if s.condition is None:

        def build_at(p, h=s.harmonics, w=s.width):
            return build(p, h, w)

        x0 = build_at(p0).reduce(s.coefficients)
        curve = continue_bifurcation_curve(build_at, s.kind, x0, factor * s.rpm, p0, p1, cont, **bounds)

        def solve_at(x, om, v):
            return solve_bifurcation(build_at, s.kind, x, om, v)

        return curve, solve_at

    def build_h(p, h=s.harmonics):
        return build(p, h)

    prob = build_h(p0)
    names = [e.name for e in prob.elements]
    element = next(i for i, n in enumerate(names) if PAIRS.get(n) == s.pair)
    cond = replace(s.condition, element=element)
    curve = continue_grazing(build_h, cond, prob.reduce(s.coefficients), factor * s.rpm, p0, p1, cont, **bounds)

    def solve_grazing_at(x, om, v):
        return solve_grazing(build_h, cond, x, om, v)

    return curve, solve_grazing_at


def _solved_at(solve_at, curve, value: float, factor: float) -> dict[str, Any] | None:
    """The curve solved exactly at ``value`` from its nearest traced point, where the traced
    points bracket the value (None where they do not)."""
    p = curve.parameter
    if p.size < 2 or not (p.min() <= value <= p.max()):
        return None
    k = int(np.argmin(np.abs(p - value)))
    x, om, ok = solve_at(curve.coefficients[k], float(curve.omega[k]), float(value))
    return {"value": float(value), "rpm": float(om / factor), "converged": ok}


def _curve_record(start: BoundaryStart, curve, status: str, message: str, factor: float = 1.0) -> dict[str, Any]:
    """One curve of :func:`rattle_boundaries` (the JSON form)."""
    pts = [] if curve is None else [
        {"rpm": float(om / factor), "value": float(p)} for om, p in zip(curve.omega, curve.parameter)
    ]  # fmt: skip
    # the driver's "stopped" is the callback's: the curve left the engine-speed range
    cond = start.condition
    return {
        "kind": start.kind,
        "pair": start.pair,
        "flank": None if cond is None else "upper" if cond.flank > 0 else "lower",
        "held": None if cond is None else cond.held,
        "start_rpm": start.rpm,
        "below": start.below,
        "above": start.above,
        "points": pts,
        "at_values": [],
        "status": status,
        "message": message,
        "wall_time_s": 0.0,
    }


def boundary_dataset(result: dict[str, Any]) -> xr.Dataset:
    """The boundaries as a dataset: dim ``boundary_point`` with ``curve`` (index), ``rpm`` and
    ``value`` along every curve; per curve (dim ``curve``) ``kind``, ``pair``, ``curve_status``;
    the curves' records (without their points) in the attribute ``curves``."""
    curves = result["curves"]
    along = [(k, p["rpm"], p["value"]) for k, c in enumerate(curves) for p in c["points"]]
    k, rpm, val = (np.array(v) for v in zip(*along)) if along else (np.zeros(0, int), np.zeros(0), np.zeros(0))

    def per_curve(name: str, long_name: str):
        values = np.array([c[name] or "" for c in curves], dtype=str)
        return ("curve",), values, {"units": "1", "long_name": long_name}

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
            "pair": per_curve("pair", "gear pair (empty for a fold or period doubling)"),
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
