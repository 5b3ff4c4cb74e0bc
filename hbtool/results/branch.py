"""Continuation branches as xarray Datasets, and the rattle bands along a sweep.

Schema (NetCDF3-safe: no complex or bool variables, attributes are str/int/float):

- dim ``point`` along the branch (continuation order, not necessarily monotone in the
  parameter); coordinates: the parameter (e.g. ``rpm`` [r/min] or ``omega`` [rad/s]) and
  ``arclength`` (scaled, dimensionless);
- per-point variables given by the caller, each with ``units`` and ``long_name``;
  flags stored as int8 with ``flag_values``/``flag_meanings``;
- dim ``special`` for the located bifurcations: ``special_kind`` (str), ``special_value``,
  ``special_lo``, ``special_hi`` (bracket), ``special_point`` (index of the point before);
- global attributes: ``status``, ``message``, ``success`` (0/1), and what the caller adds
  (configuration as TOML text, solver options flattened).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import xarray as xr

IMPACT_CODES = {"none": 0, "single-sided": 1, "double-sided": 2}
IMPACT_NAMES = {v: k for k, v in IMPACT_CODES.items()}
IMPACT_FLAG_ATTRS = {"flag_values": np.array([0, 1, 2], dtype=np.int8),
                     "flag_meanings": "none single-sided double-sided"}
SPECIAL_KINDS = ("fold", "period-doubling", "neimark-sacker", "branch-point")


def attr_value(v: Any) -> Any:
    """A NetCDF-safe attribute value (bool -> int, None -> "", containers -> JSON text).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.results.branch import attr_value
    >>> attr_value(True), attr_value(None), attr_value(np.float64(2.5))
    (1, '', 2.5)
    >>> attr_value({"rtol": 1e-8})
    '{"rtol": 1e-08}'
    """
    if isinstance(v, bool) or isinstance(v, np.bool_):
        return int(v)
    if v is None:
        return ""
    if isinstance(v, (int, float, str, np.integer, np.floating)):
        return v.item() if isinstance(v, np.generic) else v
    if isinstance(v, np.ndarray) and v.dtype.kind in "if":
        return v
    try:
        return json.dumps(v, default=str)
    except TypeError:
        return str(v)


def branch_dataset(
    parameter: str,
    values: Sequence[float],
    units: str,
    long_name: str,
    arclength: Sequence[float],
    variables: Mapping[str, tuple[tuple[str, ...], Any, Mapping[str, Any]]],
    special_points: Iterable[Mapping[str, Any]] = (),
    coords: Mapping[str, tuple[str, Sequence[Any], Mapping[str, Any]]] | None = None,
    attrs: Mapping[str, Any] | None = None,
) -> xr.Dataset:
    """Assemble a branch Dataset.

    Parameters
    ----------
    parameter : str
        Name of the continuation parameter coordinate (e.g. ``"rpm"``).
    values : sequence of float
        Parameter value at each point.
    units, long_name : str
        Attributes of the parameter coordinate.
    arclength : sequence of float
    variables : mapping
        ``name -> (dims, data, attrs)``; dims start with ``"point"``; ``attrs`` must hold
        ``units`` and ``long_name``. Boolean data are stored as int8.
    special_points : iterable of mapping
        Each with ``kind``, ``value``, ``lo``, ``hi``, ``index``.
    coords : mapping, optional
        Extra coordinates ``name -> (dim, values, attrs)`` (e.g. ``mesh``, ``dof``).
    attrs : mapping, optional
        Global attributes (made NetCDF-safe).

    Returns
    -------
    xarray.Dataset

    Examples
    --------
    >>> from hbtool.results.branch import branch_dataset
    >>> ds = branch_dataset(
    ...     "rpm", [1000.0, 1500.0, 2000.0], "r/min", "engine speed", [0.0, 0.5, 1.0],
    ...     {"rattle": (("point",), [False, True, True], {"units": "1", "long_name": "rattle flag"})},
    ...     special_points=[{"kind": "fold", "value": 1700.0, "lo": 1500.0, "hi": 2000.0, "index": 1}],
    ... )
    >>> dict(ds.sizes), str(ds["rattle"].dtype), ds["rattle"].values.tolist()
    ({'point': 3, 'special': 1}, 'int8', [0, 1, 1])
    >>> ds["special_kind"].values.tolist(), ds.attrs["parameter"]
    (['fold'], 'rpm')
    """
    n = len(values)
    data_vars = {}
    for name, (dims, data, va) in variables.items():
        arr = np.asarray(data)
        if arr.dtype == bool:
            arr = arr.astype(np.int8)
            va = {**va, "flag_values": np.array([0, 1], dtype=np.int8)}
        if arr.dtype.kind == "c":
            raise TypeError(f"variable {name!r} is complex; split it into real parts before saving")
        if arr.shape[:1] != (n,):
            raise ValueError(f"variable {name!r} has {arr.shape[:1]} points, the branch has {n}")
        missing = {"units", "long_name"} - set(va)
        if missing:
            raise ValueError(f"variable {name!r} lacks attributes {sorted(missing)}")
        data_vars[name] = (dims, arr, {k: attr_value(v) for k, v in va.items()})
    sp = list(special_points)
    data_vars["special_kind"] = (("special",), np.array([str(p["kind"]) for p in sp], dtype=object),
                                 {"long_name": "bifurcation type", "units": "1"})
    for key, ln in (("value", f"located {long_name}"), ("lo", "bracket lower end"), ("hi", "bracket upper end")):
        data_vars[f"special_{key}"] = (("special",), np.array([float(p[key]) for p in sp], dtype=float),
                                       {"long_name": ln, "units": units})
    data_vars["special_point"] = (("special",), np.array([int(p["index"]) for p in sp], dtype=np.int32),
                                  {"long_name": "index of the branch point before the bifurcation", "units": "1"})
    c = {
        parameter: (("point",), np.asarray(values, dtype=float), {"units": units, "long_name": long_name}),
        "arclength": (("point",), np.asarray(arclength, dtype=float),
                      {"units": "1", "long_name": "pseudo-arc length (scaled variables)"}),
    }
    for name, (dim, vals, ca) in (coords or {}).items():
        c[name] = ((dim,), np.asarray(vals), dict(ca))
    ds = xr.Dataset(data_vars, coords={k: v for k, v in c.items()},
                    attrs={k: attr_value(v) for k, v in (attrs or {}).items()})
    ds.attrs.setdefault("parameter", parameter)
    ds.attrs.setdefault("Conventions", "CF-1.10")
    return ds


def bands(values: Sequence[float], codes: Sequence[int], valid: Sequence[bool] | None = None) -> list[dict]:
    """Contiguous runs of a nonzero impact code along a branch.

    Parameters
    ----------
    values : sequence of float
        Parameter at each point (in branch order).
    codes : sequence of int
        Impact code per point (:data:`IMPACT_CODES`).
    valid : sequence of bool, optional
        Points to use (e.g. converged ones); others split the bands.

    Returns
    -------
    list of dict
        ``{"from": lo, "to": hi, "impact": name}``; a band's ends are the first and last
        point of the run (each end is good to half the local point spacing).

    Examples
    --------
    >>> from hbtool.results.branch import bands
    >>> bands([1000, 1200, 1400, 1600, 1800], [0, 2, 2, 1, 0])
    [{'from': 1200.0, 'to': 1400.0, 'impact': 'double-sided'},
     {'from': 1600.0, 'to': 1600.0, 'impact': 'single-sided'}]
    >>> len(bands([1000, 1200, 1400], [2, 2, 2], valid=[True, False, True]))
    2
    """
    v = np.asarray(values, dtype=float)
    c = np.asarray(codes, dtype=int)
    ok = np.ones(v.size, bool) if valid is None else np.asarray(valid, bool)
    out: list[dict] = []
    start = None
    for i in range(v.size + 1):
        cur = c[i] if i < v.size and ok[i] else -1
        prev = c[i - 1] if i > 0 and ok[i - 1] else -1
        if start is not None and cur != prev:
            seg = v[start:i]
            out.append({"from": float(np.min(seg)), "to": float(np.max(seg)), "impact": IMPACT_NAMES[int(prev)]})
            start = None
        if start is None and cur > 0:
            start = i
    return out


def finite_or_nan(x: Any) -> float:
    """float(x), NaN when x is None or not finite.

    Examples
    --------
    >>> from hbtool.results.branch import finite_or_nan
    >>> finite_or_nan("3.5"), finite_or_nan(None), finite_or_nan(float("inf"))
    (3.5, nan, nan)
    """
    try:
        f = float(x)
    except (TypeError, ValueError):
        return math.nan
    return f if math.isfinite(f) else math.nan
