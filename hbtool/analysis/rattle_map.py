"""Two-parameter rattle maps: engine speed x a design parameter, one sweep per parameter value."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import xarray as xr

from hbtool.analysis.sweep import MESHES, SweepOptions, sweep_case
from hbtool.analysis.sweep.attractors import NOT_TRACED, UNKNOWN, attractor_codes
from hbtool.exceptions import ModelError

NO_SOLUTION = NOT_TRACED
#: Attributes of an ``impact`` variable of attractor-map codes (:func:`attractor_codes`).
ATTRACTOR_IMPACT_ATTRS = {
    "units": "1",
    "long_name": "impact type of the attractor map (the worst of coexisting stable responses)",
    "flag_values": np.array([UNKNOWN, NO_SOLUTION, 0, 1, 2], np.int8),
    "flag_meanings": "no_stable_response no_solution none single-sided double-sided",
}


def grid_codes(ds: xr.Dataset, rpm_grid: np.ndarray) -> np.ndarray:
    """Impact codes of a sweep's traced T-periodic branch (stable or not) on an engine-speed
    grid, shape (n_rpm, n_mesh). The map and the design ranking use the attractor map's codes
    instead (:func:`~hbtool.analysis.sweep.attractors.attractor_codes`).

    A grid speed between two consecutive points of one continuation segment takes the code
    of the nearer of the two (the first segment covering it wins where a branch folds back);
    speeds no segment covers (outside the sweep, or in a bridged gap) get :data:`NO_SOLUTION`.

    Examples
    --------
    >>> import numpy as np
    >>> import xarray as xr
    >>> from hbtool.analysis.rattle_map import grid_codes
    >>> # a sweep of 4 points in one segment: the unloaded pair starts rattling at 1100 r/min
    >>> ds = xr.Dataset({"rpm": ("point", [1000.0, 1100.0, 1200.0, 1300.0]),
    ...                  "segment": ("point", [0, 0, 0, 0]),
    ...                  "impact": (("point", "mesh"), [[0, 0], [0, 1], [0, 2], [0, 2]])})
    >>> grid_codes(ds, np.array([900.0, 1000.0, 1040.0, 1160.0, 1300.0])).tolist()
    [[-1, -1], [0, 0], [0, 0], [0, 2], [0, 2]]
    """
    out = np.full((rpm_grid.size, len(MESHES)), NO_SOLUTION, dtype=np.int8)
    if ds.sizes.get("point", 0) == 0:
        return out
    rpm = ds["rpm"].values
    codes = ds["impact"].values
    seg = ds["segment"].values
    done = np.zeros(rpm_grid.size, bool)
    for i in range(rpm.size):
        if i + 1 < rpm.size and seg[i + 1] == seg[i]:
            a, b = rpm[i], rpm[i + 1]
        else:
            a = b = rpm[i]
        sel = ~done & (rpm_grid >= min(a, b) - 1e-9) & (rpm_grid <= max(a, b) + 1e-9)
        if sel.any():
            near_a = np.abs(rpm_grid[sel] - a) <= np.abs(rpm_grid[sel] - b)
            out[sel] = np.where(near_a[:, None], codes[i], codes[min(i + 1, rpm.size - 1)])
            done |= sel
    return out


def rattle_map(
    build_case: Callable[[float], Any],
    key: str,
    values: Sequence[float],
    rpm_range: tuple[float, float],
    options: SweepOptions | None = None,
    rpm_points: int = 121,
    progress: Callable[[int, float], None] | None = None,
    max_wall_time: float = math.inf,
    boundaries: bool = False,
) -> xr.Dataset:
    """Sweep engine speed at each value of a design parameter; impact types on a common grid.

    Parameters
    ----------
    build_case : callable
        ``build_case(value) -> DrivelineCase`` with the design parameter set to ``value``.
    key : str
        Name of the design parameter (the config key), for labels.
    values : sequence of float
    rpm_range : (float, float)
        Engine-speed range [r/min].
    options : SweepOptions, optional
    rpm_points : int
        Points of the common engine-speed grid.
    progress : callable, optional
        ``progress(index, value)`` after each sweep.
    max_wall_time : float
        Wall-time budget [s] of the whole map: each sweep gets what is left (and stops with
        status ``timeout`` when it runs out); values not reached are left out, and the map says
        so (attribute ``status`` ``timeout``).
    boundaries : bool
        Also continue the band edges and doublings of the first value's sweep over the
        values (:func:`hbtool.analysis.boundary.rattle_boundaries` from that sweep, no sweep
        more): the curves to draw over the map, in variables ``boundary_*`` (dims
        ``boundary_point``, ``curve``) and the attribute ``boundaries`` (the curves' records).

    Returns
    -------
    xarray.Dataset
        Dims ``value``, ``rpm``, ``mesh``: ``impact`` (int8: the attractor map's, the worst of
        coexisting stable responses; -1 where no solution, -2 where no traced response is stable
        and the time domain did not decide), ``coexisting`` (value, rpm), and per value
        the sweep ``status``, ``points`` and ``wall_time_s``. A sweep that fails is recorded as
        such; the map keeps the others. Ctrl-C returns the values finished so far.

    Examples
    --------
    >>> from hbtool.analysis.rattle_map import rattle_map
    >>> from hbtool.analysis.sweep import SweepOptions
    >>> from hbtool.config import load_vehicle
    >>> def build(share):                       # the unloaded-gear drag share; < 0 is invalid
    ...     return load_vehicle(overrides=[f"drag.unloaded_drag_share={share}"]).case("B", "wot", 1800.0)
    >>> coarse = SweepOptions(harmonics=12, check_points=0, stability_harmonics=4)
    >>> ds = rattle_map(build, "drag.unloaded_drag_share", [0.1, -1.0], (1800.0, 1850.0), coarse, rpm_points=6)
    >>> dict(ds.sizes), ds["sweep_status"].values.tolist()
    ({'value': 2, 'rpm': 6, 'mesh': 2}, ['complete', 'invalid: drag.unloaded_drag_share must be >= 0, got -1.0'])
    >>> ds["impact"].sel(mesh="unloaded").values.tolist()        # -1: no solution
    [[0, 0, 0, 0, 0, 0], [-1, -1, -1, -1, -1, -1]]
    """
    vals = [float(v) for v in values]
    if not vals or any(not math.isfinite(v) for v in vals):
        raise ModelError(f"need finite values of {key}, got {values!r}")
    lo, hi = rpm_range
    grid = np.linspace(lo, hi, int(rpm_points))
    codes, coexist, status, points, walls, done = [], [], [], [], [], []
    t0 = time.perf_counter()
    opt = options or SweepOptions()
    opt.require_hb("rattle_map")
    ended = ""
    first = None
    for k, v in enumerate(vals):
        left = max_wall_time - (time.perf_counter() - t0)
        if left <= 0:
            ended = "timeout"
            break
        try:
            res = sweep_case(build_case(v), lo, hi, replace(opt, max_wall_time=min(opt.max_wall_time, left)))
        except ModelError as exc:
            codes.append(np.full((grid.size, len(MESHES)), NO_SOLUTION, np.int8))
            coexist.append(np.zeros(grid.size, bool))
            status.append(f"invalid: {exc}")
            points.append(0)
            walls.append(0.0)
            done.append(v)
            continue
        except KeyboardInterrupt:
            ended = "interrupted"
            break
        if k == 0:
            first = res.dataset
        c, both = attractor_codes(res.dataset, grid)
        codes.append(c)
        coexist.append(both)
        status.append(res.status)
        points.append(res.dataset.sizes["point"])
        walls.append(res.wall_time_s)
        done.append(v)
        if progress is not None:
            progress(k, v)
        if res.status in ("interrupted", "timeout"):
            ended = str(res.status)
            break
    n = len(done)
    arr = np.array(codes, dtype=np.int8).reshape(n, grid.size, len(MESHES))
    ds = xr.Dataset(
        {
            "impact": (("value", "rpm", "mesh"), arr, ATTRACTOR_IMPACT_ATTRS),
            "coexisting": (
                ("value", "rpm"),
                np.array(coexist, bool).reshape(n, grid.size),
                {"units": "1", "long_name": "several stable responses coexist (impact: the worst of them)"},
            ),
            "sweep_status": (
                ("value",),
                np.array(status, dtype=object).astype(str),
                {"units": "1", "long_name": "status of the sweep"},
            ),
            "sweep_points": (("value",), np.array(points, np.int32), {"units": "1", "long_name": "sweep points"}),
            "sweep_wall_time_s": (("value",), np.array(walls), {"units": "s", "long_name": "sweep wall time"}),
        },
        coords={
            "value": ("value", np.array(done), {"units": "config units", "long_name": key}),
            "rpm": ("rpm", grid, {"units": "r/min", "long_name": "engine speed"}),
            "mesh": ("mesh", list(MESHES), {"units": "1", "long_name": "gear pair"}),
        },
        attrs={
            "parameter": key,
            "complete": int(n == len(vals) and not ended),
            "status": ended or ("complete" if n == len(vals) else "partial"),
            "message": f"{n} of {len(vals)} values swept" + (f" ({ended})" if ended else ""),
            "wall_time_s": time.perf_counter() - t0,
        },
    )
    if boundaries and first is not None and len(vals) > 1 and not ended:
        left = max_wall_time - (time.perf_counter() - t0)
        ds = with_boundaries(ds, build_case, key, (vals[0], vals[-1]), rpm_range, opt, first, left)
        ds.attrs["wall_time_s"] = time.perf_counter() - t0
    return ds


#: the boundary dataset's variables in a map (prefixed: the map has its own rpm and value)
BOUNDARY_NAMES = {"curve": "boundary_curve", "rpm": "boundary_rpm", "value": "boundary_value",
                  "kind": "boundary_kind", "pair": "boundary_pair", "curve_status": "boundary_status"}  # fmt: skip


def with_boundaries(ds, build_case, key, value_range, rpm_range, options, first_sweep, max_wall_time) -> xr.Dataset:
    """The map with the boundary curves continued from its first sweep (see :func:`rattle_map`)."""
    from hbtool.analysis.boundary import boundary_dataset, rattle_boundaries

    res = rattle_boundaries(build_case, key, value_range, rpm_range, options, max_wall_time=max_wall_time,
                            start_sweep=first_sweep, stability=options.stability)  # fmt: skip
    bds = boundary_dataset(res).rename(BOUNDARY_NAMES)
    out = ds.assign({name: bds[name] for name in BOUNDARY_NAMES.values()})
    records = [{k: v for k, v in c.items() if k != "points"} for c in res["curves"]]
    out.attrs.update(boundaries=json.dumps(records, default=float), boundaries_status=res["status"],
                     boundaries_message=res["message"])  # fmt: skip
    return out


def boundary_curves(ds: xr.Dataset) -> list[dict]:
    """The boundary curves stored in a map (``rattle_map(..., boundaries=True)``) as records with
    ``points`` (``[{rpm, value}]``), the form :func:`hbtool.plots.boundary.boundary_plot` draws;
    [] without them."""
    if "boundaries" not in ds.attrs:
        return []
    curves = json.loads(ds.attrs["boundaries"])
    idx, rpm, val = (ds[n].values for n in ("boundary_curve", "boundary_rpm", "boundary_value"))
    for k, c in enumerate(curves):
        c["points"] = [{"rpm": float(r), "value": float(v)} for r, v in zip(rpm[idx == k], val[idx == k])]
    return curves
