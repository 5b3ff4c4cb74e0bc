"""The attractor map of a sweep: at each speed, every stable response the sweep traced there.

A sweep dataset holds the T-periodic branch (dim ``point``) and, with
``SweepOptions.period_doubling``, the branches of twice the period (dim ``pd_point``). A branch
crosses a speed once, or several times past folds; each crossing is a response, stable or not
(:func:`responses_at`). The vehicle settles on a stable one: :func:`attractor_bands` merges the
speeds with the same set of stable responses (source, period multiple, impact type of both
pairs) into bands, marks where several coexist (a run-up and a run-down may then follow
different ones) and where none is stable (``non-periodic`` for HB: a torus, chaos, or a branch
not traced; the time domain decides there).
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import xarray as xr

from hbtool.driveline.metrics import MESHES
from hbtool.results.branch import IMPACT_NAMES

#: Located special points at which a branch's stability changes.
STABILITY_CHANGES = ("period-doubling", "neimark-sacker", "fold", "branch-point", "stability-change")


def _source(nu: int) -> str:
    return "periodic" if nu == 1 else f"period-{nu}"


def _crossings(
    rpm: np.ndarray, at: float, changes: dict[int, float] | None = None, breaks: set[int] | None = None
) -> list[int]:
    """Indices of the points that say what a branch (points in branch order) is where it crosses
    ``at``: the nearer of the two points around the crossing, or, where a stability change was
    located between them (``changes``: index of the point before -> speed), the point on the
    same side of it. Intervals in ``breaks`` (index of the point before) are not the branch (a
    bridged gap)."""
    out: list[int] = []
    for i in range(rpm.size - 1):
        a, b = rpm[i], rpm[i + 1]
        if breaks and i in breaks:
            continue
        if a != b and min(a, b) <= at <= max(a, b):
            if changes and i in changes:
                j = i if (at - changes[i]) * (a - changes[i]) > 0 else i + 1
            else:
                j = i if abs(a - at) <= abs(b - at) else i + 1
            if not out or out[-1] != j:
                out.append(j)
    if rpm.size == 1 and rpm[0] == at:
        out.append(0)
    return out


def responses_at(ds: xr.Dataset, rpm: float) -> list[dict[str, Any]]:
    """Every response the sweep traced at ``rpm`` [r/min]: per crossing of a branch (the T-branch
    across its segments but not across a bridged gap, each period-doubled branch), its
    ``source`` (``periodic``, ``period-2``, ...), ``period_multiple``, ``branch`` (0: the
    T-branch), ``stable``, ``impact`` per pair and ``rpm_point`` (the speed of the point it is
    read at).

    Examples
    --------
    >>> import numpy as np, xarray as xr
    >>> from hbtool.analysis.sweep.attractors import responses_at
    >>> ds = xr.Dataset({"impact": (("point", "mesh"), np.zeros((3, 2), np.int8)), "stable": ("point", [1, 1, 0]),
    ...                  "segment": ("point", [0, 0, 0])}, coords={"rpm": ("point", [1000.0, 1100.0, 1200.0])})
    >>> [(r["source"], r["stable"], r["impact"]["unloaded"]) for r in responses_at(ds, 1180.0)]
    [('periodic', False, 'none')]
    """
    out: list[dict[str, Any]] = []

    def add(rpm_pts, stable, impact, nu: int, branch: int, changes=None, breaks=None) -> None:
        for j in _crossings(np.asarray(rpm_pts, float), float(rpm), changes, breaks):
            out.append(
                {
                    "source": _source(nu),
                    "period_multiple": nu,
                    "branch": branch,
                    "stable": bool(stable[j]),
                    "impact": {m: IMPACT_NAMES[int(impact[j][k])] for k, m in enumerate(MESHES)},
                    "rpm_point": float(rpm_pts[j]),
                }
            )

    located = {}
    if "special" in ds.dims:
        for kind, val, idx in zip(ds["special_kind"].values, ds["special_value"].values, ds["special_point"].values):
            if str(kind) in STABILITY_CHANGES:
                located[int(idx)] = float(val)
    # the T-branch is one sequence across its segments, except across a bridged gap
    r = np.asarray(ds["rpm"].values, float)
    gaps = ds.attrs.get("gaps_rpm", "[]")
    gaps = json.loads(gaps) if isinstance(gaps, str) and gaps else list(gaps) if gaps is not None else []
    breaks = {
        i
        for i in range(r.size - 1)
        for lo, hi in gaps
        if np.isclose(min(r[i], r[i + 1]), lo, rtol=1e-9) and np.isclose(max(r[i], r[i + 1]), hi, rtol=1e-9)
    }
    add(r, ds["stable"].values, ds["impact"].values, 1, 0, located, breaks)
    if "pd_point" in ds.dims:
        for k in np.unique(ds["pd_branch"].values):
            sel = ds["pd_branch"].values == k
            nu = int(ds["pd_period_multiple"].values[sel][0])
            add(ds["pd_rpm"].values[sel], ds["pd_stable"].values[sel], ds["pd_impact"].values[sel], nu, int(k))
    return out


def attractor_bands(ds: xr.Dataset) -> list[dict[str, Any]]:
    """Speed bands of equal attractors, in increasing r/min: ``rpm_from``, ``rpm_to``,
    ``responses`` (the stable ones: ``source``, ``period_multiple``, ``impact`` per pair),
    ``coexisting`` (more than one) and ``non_periodic`` (none stable; with the sweep's
    ``non_periodic_checks`` its ``responses`` are then the time domain's verdict, ``source``
    ``time-domain``, ``period_multiple`` None when it is not periodic, and ``time_domain`` the
    whole record). The speeds looked at are those of every point of every branch.

    Examples
    --------
    >>> import numpy as np, xarray as xr
    >>> from hbtool.analysis.sweep.attractors import attractor_bands
    >>> ds = xr.Dataset({"impact": (("point", "mesh"), np.array([[0, 0], [0, 1], [0, 1], [0, 1]], np.int8)),
    ...                  "stable": ("point", [1, 1, 0, 0]), "segment": ("point", [0, 0, 0, 0])},
    ...                 coords={"rpm": ("point", [1000.0, 1100.0, 1200.0, 1300.0])})
    >>> [(b["rpm_from"], b["rpm_to"], b["non_periodic"], [r["impact"]["unloaded"] for r in b["responses"]])
    ...  for b in attractor_bands(ds)]
    [(1000.0, 1000.0, False, ['none']), (1100.0, 1100.0, False, ['single-sided']), (1200.0, 1300.0, True, [])]
    """
    speeds = [ds["rpm"].values] + ([ds["pd_rpm"].values] if "pd_point" in ds.dims else [])
    grid = np.unique(np.concatenate([np.asarray(v, float) for v in speeds])) if speeds else np.zeros(0)
    bands: list[dict[str, Any]] = []
    for r in grid:
        stable = [x for x in responses_at(ds, float(r)) if x["stable"]]
        resp = sorted(
            ({"source": x["source"], "period_multiple": x["period_multiple"], "impact": x["impact"]} for x in stable),
            key=lambda x: (x["period_multiple"], x["impact"]["unloaded"], x["impact"]["engaged"]),
        )
        uniq = [x for i, x in enumerate(resp) if x not in resp[:i]]
        if bands and bands[-1]["responses"] == uniq:
            bands[-1]["rpm_to"] = float(r)
            continue
        bands.append(
            {
                "rpm_from": float(r),
                "rpm_to": float(r),
                "responses": uniq,
                "coexisting": len(uniq) > 1,
                "non_periodic": not uniq,
            }
        )
    # where none is stable, the time domain's verdict (SweepOptions.non_periodic_periods)
    checks = ds.attrs.get("non_periodic_checks", "[]")
    for rec in json.loads(checks) if isinstance(checks, str) and checks else []:
        for b in bands:
            if b["non_periodic"] and b["rpm_from"] <= rec["rpm"] <= b["rpm_to"]:
                nu = rec["period_multiple"]
                b["responses"] = [{"source": "time-domain", "period_multiple": nu, "impact": rec["impact"]}]
                b["time_domain"] = rec
    return bands


def _key(response: dict[str, Any]) -> tuple:
    return response["source"], response["period_multiple"], tuple(sorted(response["impact"].items()))


def run_jumps(bands: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """Where an engine run-up and a run-down jump between responses: each follows the response
    it is on (by its source, period multiple and impact types) from band to band while the next
    band still has it, and jumps to the next band's first response where it has not (past a
    fold, or where the response loses stability). Each jump: the bracket of speeds it happens in
    (``rpm_from``, ``rpm_to``: the ends of the two bands), ``from`` and ``to`` (None where the
    band has no response).

    Examples
    --------
    >>> from hbtool.analysis.sweep.attractors import run_jumps
    >>> none = {"source": "periodic", "period_multiple": 1, "impact": {"engaged": "none", "unloaded": "none"}}
    >>> rattle = {"source": "periodic", "period_multiple": 1, "impact": {"engaged": "none", "unloaded": "single-sided"}}
    >>> bands = [{"rpm_from": 1000.0, "rpm_to": 1000.0, "responses": [none]},
    ...          {"rpm_from": 1100.0, "rpm_to": 1300.0, "responses": [none, rattle]},
    ...          {"rpm_from": 1400.0, "rpm_to": 1400.0, "responses": [rattle]}]
    >>> j = run_jumps(bands)
    >>> [(x["rpm_from"], x["rpm_to"]) for x in j["run_up"]], [(x["rpm_from"], x["rpm_to"]) for x in j["run_down"]]
    ([(1300.0, 1400.0)], [(1000.0, 1100.0)])
    """

    def follow(seq: list[dict[str, Any]], up: bool) -> list[dict[str, Any]]:
        jumps: list[dict[str, Any]] = []
        current = seq[0]["responses"][0] if seq and seq[0]["responses"] else None
        for prev, band in zip(seq, seq[1:]):
            keys = [_key(r) for r in band["responses"]]
            if current is not None and _key(current) in keys:
                continue
            nxt = band["responses"][0] if band["responses"] else None
            if current is None and nxt is None:
                continue
            lo, hi = (prev["rpm_to"], band["rpm_from"]) if up else (band["rpm_to"], prev["rpm_from"])
            jumps.append({"rpm_from": lo, "rpm_to": hi, "from": current, "to": nxt})
            current = nxt
        return jumps

    return {"run_up": follow(bands, True), "run_down": follow(list(reversed(bands)), False)}
