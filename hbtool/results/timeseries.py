"""Time histories of a simulation as an :class:`xarray.Dataset` (NetCDF-safe).

Layout: dims ``time`` and ``dof``; variables ``q``, ``qdot``, ``qddot`` (dof, time), the
element forces ``element_force`` (element, time) when a system is given, and the mesh
metrics as scalar variables. NetCDF3 (the scipy engine) has no bool, complex or
unsigned types, so flags are stored as int8 and labels as strings; ``None`` becomes an
empty string or -1 and is documented in the attribute.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import xarray as xr

from hbtool.eom.system import MechanicalSystem
from hbtool.solvers.timedomain import TimeDomainResult

from hbtool.provenance import stamp


def _attr(v: Any) -> Any:
    """A NetCDF-safe attribute value (str, int, float or a 1-D numeric array)."""
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return np.int8(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    if isinstance(v, str):
        return v
    return json.dumps(v, default=str)


def to_dataset(
    result: TimeDomainResult,
    *,
    system: MechanicalSystem | None = None,
    label: str = "",
    metrics: Mapping[str, Mapping[str, Any]] | None = None,
    attrs: Mapping[str, Any] | None = None,
) -> xr.Dataset:
    """Convert a :class:`~hbtool.solvers.timedomain.TimeDomainResult` to a Dataset.

    Parameters
    ----------
    result : TimeDomainResult
    system : MechanicalSystem, optional
        When given, the element forces along the window are added (``element_force``,
        units from the element directions: force conjugate to the element deflection).
    label : str
        Case label stored as the ``case`` attribute (e.g. ``"A-wot-1800"``).
    metrics : mapping, optional
        ``{mesh_name: mesh_metrics(...)}``; stored as variables ``<mesh>_<key>`` (impact
        type as a string variable).
    attrs : mapping, optional
        Further global attributes (stringified if not scalar).

    Returns
    -------
    xarray.Dataset
        Writable with ``ds.to_netcdf(path, engine="scipy")``.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.results.timeseries import to_dataset
    >>> from hbtool.solvers.timedomain import TimeDomainResult
    >>> t = np.arange(4) * (np.pi / 2)
    >>> q = np.cos(t)[None, :]
    >>> result = TimeDomainResult(
    ...     t=t, q=q, qdot=-np.sin(t)[None, :], qddot=-q, omega=1.0, period_multiple=1,
    ...     periods_simulated=3, periodicity_errors=np.zeros(1), status="periodic",
    ...     message="", wall_time_s=0.0, n_rhs=0, n_jac=0, dof_names=("x",), dof_units=("m",))
    >>> ds = to_dataset(result, label="demo", metrics={"engaged": {"pp_accel": 2.0, "impact": "none"}})
    >>> dict(ds.sizes), ds.attrs["case"], ds.attrs["period_multiple"]
    ({'dof': 1, 'time': 4}, 'demo', 1)
    >>> float(ds["engaged_pp_accel"]), str(ds["engaged_impact"].values)
    (2.0, 'none')
    """
    names = list(result.dof_names) or [f"q{i + 1}" for i in range(result.q.shape[0])]
    units = list(result.dof_units) or ["1"] * len(names)
    coords = {
        "time": ("time", np.asarray(result.t, dtype=float), {"units": "s", "long_name": "time"}),
        "dof": ("dof", np.array(names, dtype=str), {"long_name": "coordinate name"}),
        "dof_unit": ("dof", np.array(units, dtype=str), {"long_name": "unit of the coordinate"}),
    }
    data = {
        "q": (("dof", "time"), result.q, {"long_name": "coordinate", "units": "see dof_unit"}),
        "qdot": (("dof", "time"), result.qdot, {"long_name": "velocity", "units": "dof_unit/s"}),
        "qddot": (("dof", "time"), result.qddot,
                  {"long_name": "acceleration from the equation of motion", "units": "dof_unit/s^2"}),
    }
    if system is not None and result.t.size:
        f, _, _ = system.element_forces(result.q, result.qdot)
        coords["element"] = ("element", np.array([e.name for e in system.elements], dtype=str),
                             {"long_name": "nonlinear element"})
        data["element_force"] = (("element", "time"), f,
                                 {"long_name": "element force (N m for rotations, N for meshes)",
                                  "units": "conjugate to the element deflection"})
    for mesh, m in (metrics or {}).items():
        for key, val in m.items():
            unit = {"pp_accel": "m/s^2", "impacts_per_period": "1"}.get(key, "m")
            if isinstance(val, str):
                data[f"{mesh}_{key}"] = ((), np.array(val, dtype=str), {"long_name": f"{mesh} mesh {key}"})
            else:
                data[f"{mesh}_{key}"] = ((), float(val), {"long_name": f"{mesh} mesh {key}", "units": unit})
    global_attrs = {
        "title": "hbtool time-domain steady state",
        "case": label,
        "status": str(result.status),
        "success": np.int8(result.success),
        "message": result.message,
        "omega_rad_s": float(result.omega),
        "period_multiple": -1 if result.period_multiple is None else int(result.period_multiple),
        "period_multiple_note": "-1: not periodic",
        "periods_simulated": int(result.periods_simulated),
        "periodicity_errors": np.asarray(result.periodicity_errors, dtype=float),
        "wall_time_s": float(result.wall_time_s),
        "n_rhs": int(result.n_rhs),
        "n_jac": int(result.n_jac),
    }
    for k, v in result.settings.items():
        global_attrs[f"solver_{k}"] = _attr(v)
    for k, v in (attrs or {}).items():
        global_attrs[k] = _attr(v)
    return xr.Dataset(data, coords=coords, attrs=global_attrs)


def write_netcdf(ds: xr.Dataset, path: str | Path) -> Path:
    """Write ``ds`` as NetCDF3 with the scipy engine (parent folders created), with the
    provenance attributes of :func:`hbtool.provenance.stamp` (kept if it has them).

    Examples
    --------
    >>> import os, tempfile
    >>> import xarray as xr
    >>> from hbtool.results.timeseries import write_netcdf
    >>> ds = xr.Dataset({"x": ("time", [1.0, 2.0])}, attrs={"case": "demo"})
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = write_netcdf(ds, os.path.join(tmp, "new", "demo.nc"))
    ...     with xr.open_dataset(path, engine="scipy") as back:
    ...         print(path.name, back.attrs["case"], back["x"].values.tolist())
    demo.nc demo [1.0, 2.0]
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    stamp(ds).to_netcdf(p, engine="scipy")
    return p
