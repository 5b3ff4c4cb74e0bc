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
from dataclasses import dataclass
from typing import Any

import numpy as np
import xarray as xr

from hbtool.driveline.metrics import MESHES
from hbtool.results.branch import IMPACT_NAMES

#: Code of a speed no traced branch reaches (as ``hbtool.analysis.rattle_map.NO_SOLUTION``).
NOT_TRACED = -1
#: Code of a speed where no traced response is stable and the time domain did not decide.
UNKNOWN = -2

#: Speeds closer than this [r/min] are the same speed.
RPM_TOL = 1e-6

#: Largest distance [r/min] between a period-doubled branch's end point and the doubling it
#: begins or rejoins at over which the branch is read at that end point. Next to the doubling
#: its orbits lie within the separation the tracer can tell from the T-orbit (they split like
#: the square root of the distance), so its first and last traced points stop short of it:
#: B-coast's exact branch ends 1.4 r/min before its rejoin at 3815.1 r/min. Without this, the
#: speeds between read as ones without a stable response, where the period-2 orbit is.
DOUBLING_REACH = 25.0

#: Located special points at which a branch's stability changes.
STABILITY_CHANGES = ("period-doubling", "neimark-sacker", "fold", "branch-point", "stability-change")


def _source(nu: int) -> str:
    return "periodic" if nu == 1 else f"period-{nu}"


def _crossings(
    rpm: np.ndarray,
    at: float,
    changes: dict[int, float] | None = None,
    breaks: set[int] | None = None,
    reach: tuple[float, ...] = (),
) -> list[int]:
    """Indices of the points that say what a branch (points in branch order) is where it crosses
    ``at``: the nearer of the two points around the crossing, or, where a stability change was
    located between them (``changes``: index of the point before -> speed), the point on the
    same side of it. Intervals in ``breaks`` (index of the point before) are not the branch (a
    bridged gap). Beyond the branch's lowest (highest) speed, up to a speed of ``reach`` (the
    doublings a period-doubled branch begins and rejoins at) within :data:`DOUBLING_REACH` below
    (above) it, the point at that speed says it."""
    out = _inner_crossings(rpm, at, changes, breaks)
    if out or not rpm.size or not reach:
        return out
    lo, hi = float(rpm.min()), float(rpm.max())
    # beyond the branch's speeds, on the side of a doubling within reach: the end point there
    for v in reach:
        if lo - DOUBLING_REACH <= v < lo and v - RPM_TOL <= at < lo:
            return [int(np.argmin(rpm))]
        if hi < v <= hi + DOUBLING_REACH and hi < at <= v + RPM_TOL:
            return [int(np.argmax(rpm))]
    return out


def _inner_crossings(rpm: np.ndarray, at: float, changes, breaks) -> list[int]:
    """:func:`_crossings` within the branch's points."""
    if rpm.size == 1:
        return [0] if abs(rpm[0] - at) <= RPM_TOL else []
    a, b = rpm[:-1], rpm[1:]
    # the tolerance: a sweep's last point may fall short of its range end by rounding
    hit = (a != b) & (np.minimum(a, b) - RPM_TOL <= at) & (at <= np.maximum(a, b) + RPM_TOL)
    if breaks:
        hit[[i for i in breaks if i < hit.size]] = False
    out: list[int] = []
    for i in np.flatnonzero(hit):
        if changes and i in changes:
            j = int(i) if (at - changes[i]) * (a[i] - changes[i]) > 0 else int(i) + 1
        else:
            j = int(i) if abs(a[i] - at) <= abs(b[i] - at) else int(i) + 1
        if not out or out[-1] != j:
            out.append(j)
    # a point between two bridged gaps (a direct solve on its own) is the branch at its speed
    for j in np.flatnonzero(np.abs(rpm - at) <= RPM_TOL):
        if int(j) not in out:
            out.append(int(j))
    return out


@dataclass(frozen=True)
class _Branch:
    """One traced branch of a sweep, as the crossing test reads it."""

    rpm: np.ndarray
    stable: np.ndarray
    impact: np.ndarray
    period_multiple: int
    index: int
    known: np.ndarray  # stability computed at the point
    changes: dict[int, float] | None = None
    breaks: set[int] | None = None
    reach: tuple[float, ...] = ()


def branches_of(ds: xr.Dataset) -> list[_Branch]:
    """The sweep's branches (the T-branch, each period-doubled one) read once, for many
    :func:`responses_at` calls (an attractor map reads every point's speed)."""
    computed = "stable" in ds and ds.attrs.get("stability_method", "") != "none"

    def known(mu, n):
        if not computed:
            return np.zeros(n, bool)
        return np.ones(n, bool) if mu is None else np.isfinite(np.asarray(mu, float))

    located = {}
    if "special" in ds.dims:
        for kind, val, idx in zip(ds["special_kind"].values, ds["special_value"].values, ds["special_point"].values):
            if str(kind) in STABILITY_CHANGES:
                located[int(idx)] = float(val)
    # the T-branch is one sequence across its segments, except across a bridged gap
    r = np.asarray(ds["rpm"].values, float)
    gaps = ds.attrs.get("gaps_rpm", "[]")
    gaps = json.loads(gaps) if isinstance(gaps, str) and gaps else list(gaps) if gaps is not None else []
    lo_i, hi_i = np.minimum(r[:-1], r[1:]), np.maximum(r[:-1], r[1:])
    broken = np.zeros(max(r.size - 1, 0), bool)
    for lo, hi in gaps:
        broken |= np.isclose(lo_i, lo, rtol=1e-9) & np.isclose(hi_i, hi, rtol=1e-9)
    mu = ds["max_multiplier"].values if "max_multiplier" in ds else None
    stable = np.asarray(ds["stable"].values, bool) if computed else np.zeros(r.size, bool)
    out = [_Branch(r, stable, ds["impact"].values, 1, 0, known(mu, r.size), located,
                   {int(i) for i in np.flatnonzero(broken)})]  # fmt: skip
    if "pd_point" in ds.dims:
        records = _records(ds.attrs.get("period_doubled_branches", "[]"))
        for k in np.unique(ds["pd_branch"].values):
            sel = ds["pd_branch"].values == k
            nu = int(ds["pd_period_multiple"].values[sel][0])
            pmu = ds["pd_max_multiplier"].values[sel] if "pd_max_multiplier" in ds else None
            rr = np.asarray(ds["pd_rpm"].values[sel], float)
            out.append(_Branch(rr, np.asarray(ds["pd_stable"].values[sel], bool), ds["pd_impact"].values[sel], nu,
                               int(k), known(pmu, rr.size), reach=_reach(records, int(k))))  # fmt: skip
    return out


def _records(v) -> list:
    """The ``period_doubled_branches`` attribute (JSON text in a NetCDF file)."""
    if isinstance(v, str):
        return json.loads(v) if v else []
    return list(v)


def _reach(records: list, k: int) -> tuple[float, ...]:
    """The doublings doubled branch ``k`` (from 1) begins and rejoins at."""
    rec = records[k - 1] if 0 < k <= len(records) else {}
    return tuple(float(rec[key]) for key in ("from_rpm", "rejoin_rpm") if rec.get(key) is not None)


def responses_at(ds: xr.Dataset | list[_Branch], rpm: float) -> list[dict[str, Any]]:
    """Every response the sweep traced at ``rpm`` [r/min]: per crossing of a branch (the T-branch
    across its segments but not across a bridged gap, each period-doubled branch), its
    ``source`` (``periodic``, ``period-2``, ...), ``period_multiple``, ``branch`` (0: the
    T-branch), ``stable`` (None where the sweep did not compute it), ``impact`` per pair and
    ``rpm_point`` (the speed of the point it is read at). ``ds`` may be the
    :func:`branches_of` of a sweep, read once for many speeds.

    Examples
    --------
    >>> import numpy as np, xarray as xr
    >>> from hbtool.analysis.sweep.attractors import responses_at
    >>> ds = xr.Dataset({"impact": (("point", "mesh"), np.zeros((3, 2), np.int8)), "stable": ("point", [1, 1, 0]),
    ...                  "segment": ("point", [0, 0, 0])}, coords={"rpm": ("point", [1000.0, 1100.0, 1200.0])})
    >>> [(r["source"], r["stable"], r["impact"]["unloaded"]) for r in responses_at(ds, 1180.0)]
    [('periodic', False, 'none')]
    """
    branches = branches_of(ds) if isinstance(ds, xr.Dataset) else ds
    out: list[dict[str, Any]] = []
    for b in branches:
        for j in _crossings(b.rpm, float(rpm), b.changes, b.breaks, b.reach):
            out.append(
                {
                    "source": _source(b.period_multiple),
                    "period_multiple": b.period_multiple,
                    "branch": b.index,
                    "stable": bool(b.stable[j]) if b.known[j] else None,
                    "impact": {m: IMPACT_NAMES[int(b.impact[j][k])] for k, m in enumerate(MESHES)},
                    "rpm_point": float(b.rpm[j]),
                }
            )
    return out


def attractors_at(ds: xr.Dataset | list[_Branch], rpm: float) -> tuple[list[dict[str, Any]], str]:
    """What the vehicle may settle on at ``rpm`` [r/min] by the sweep's branches: the stable
    responses (``source``, ``period_multiple``, ``impact`` per pair; one entry per distinct
    response) and what they are: ``"stable"``, ``"not computed"`` (no stable one, but some whose
    stability the sweep did not compute: they are all returned), ``"none stable"`` (every
    response there is unstable: non-periodic for HB) or ``"not traced"`` (no branch reaches
    ``rpm``).

    Examples
    --------
    >>> import numpy as np, xarray as xr
    >>> from hbtool.analysis.sweep.attractors import attractors_at
    >>> ds = xr.Dataset({"impact": (("point", "mesh"), np.zeros((2, 2), np.int8)), "stable": ("point", [1, 0])},
    ...                 coords={"rpm": ("point", [1000.0, 1100.0])})
    >>> attractors_at(ds, 1010.0)[1], attractors_at(ds, 1090.0)[1], attractors_at(ds, 1200.0)[1]
    ('stable', 'none stable', 'not traced')
    """
    every = responses_at(ds, rpm)
    if not every:
        return [], "not traced"
    stable = [x for x in every if x["stable"]]
    kind = "stable"
    if not stable:
        stable = [x for x in every if x["stable"] is None]
        kind = "not computed" if stable else "none stable"
    resp = sorted(
        ({"source": x["source"], "period_multiple": x["period_multiple"], "impact": x["impact"]} for x in stable),
        key=lambda x: (x["period_multiple"], x["impact"]["unloaded"], x["impact"]["engaged"]),
    )
    return [x for i, x in enumerate(resp) if x not in resp[:i]], kind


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
    branches = branches_of(ds)
    for r in grid:
        uniq, kind = attractors_at(branches, float(r))
        if bands and bands[-1]["responses"] == uniq and bands[-1]["stability"] == kind:
            bands[-1]["rpm_to"] = float(r)
            continue
        bands.append(
            {
                "rpm_from": float(r),
                "rpm_to": float(r),
                "responses": uniq,
                "coexisting": len(uniq) > 1,
                "non_periodic": kind == "none stable",
                "stability": kind,
            }
        )
    # where none is stable, the time domain's verdicts (SweepOptions.non_periodic_periods): one
    # per stretch of a wide band, each the answer for its part of the band
    checks = _time_domain_checks(ds)
    out: list[dict[str, Any]] = []
    for b in bands:
        recs = sorted(
            (r for r in checks if b["non_periodic"] and b["rpm_from"] - RPM_TOL <= r["rpm"] <= b["rpm_to"] + RPM_TOL),
            key=lambda r: r["rpm"],
        )
        if not recs:
            out.append(b)
            continue
        # the parts meet where the checks' stretches meet (between the two check speeds)
        cuts = [b["rpm_from"]]
        for r0, r1 in zip(recs, recs[1:]):
            edge = float((r0.get("band") or [0.0, 0.5 * (r0["rpm"] + r1["rpm"])])[1])
            cuts.append(min(max(edge, r0["rpm"]), r1["rpm"]))
        cuts.append(b["rpm_to"])
        for k, rec in enumerate(recs):
            part = {**b, "rpm_from": cuts[k], "rpm_to": cuts[k + 1]}
            if _is_verdict(rec):
                part["responses"] = [_verdict(rec)]
                part["time_domain"] = rec
            out.append(part)
    return out


#: Statuses of a time-domain check that give no verdict (it did not run to its end).
NO_VERDICT = ("skipped", "timeout", "failed", "interrupted")


def _time_domain_checks(ds: xr.Dataset) -> list[dict[str, Any]]:
    """The sweep's ``non_periodic_checks``, verdicts or not."""
    checks = ds.attrs.get("non_periodic_checks", "[]")
    return json.loads(checks) if isinstance(checks, str) and checks else []


def _is_verdict(rec: dict[str, Any]) -> bool:
    """A check that ran to its end."""
    return str(rec.get("status", "")) not in NO_VERDICT


def _time_domain_verdicts(ds: xr.Dataset) -> list[dict[str, Any]]:
    """The sweep's ``non_periodic_checks`` that ran to their end."""
    return [r for r in _time_domain_checks(ds) if _is_verdict(r)]


def _verdict(rec: dict[str, Any]) -> dict[str, Any]:
    return {"source": "time-domain", "period_multiple": rec["period_multiple"], "impact": rec["impact"]}


def attractor_rattle(bands: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """Rattle bands per pair from the attractor map (:func:`attractor_bands`): where a stable
    response (or, where none is stable, the time domain's verdict) has impacts on the pair.
    Each: ``rpm_from``, ``rpm_to``, ``impact``, ``source`` (``periodic``, ``period-2``, ...,
    ``time-domain``), ``period_multiple`` (None: the time domain found no period),
    ``coexisting`` (the other responses at those speeds: ``source``, ``period_multiple``,
    ``impact`` per pair; empty where this one is the only one) and ``stability`` (``stable``,
    or ``not computed`` when the sweep computed no stability there). Where no response is stable
    and the time domain did not look (``non_periodic_periods`` = 0) the pair's behaviour is
    unknown: such a band has ``impact`` ``unknown`` and ``source`` ``none``.

    Examples
    --------
    >>> from hbtool.analysis.sweep.attractors import attractor_rattle
    >>> quiet = {"source": "periodic", "period_multiple": 1, "impact": {"engaged": "none", "unloaded": "none"}}
    >>> p2 = {"source": "period-2", "period_multiple": 2, "impact": {"engaged": "none", "unloaded": "single-sided"}}
    >>> bands = [{"rpm_from": 1000.0, "rpm_to": 1100.0, "responses": [quiet], "stability": "stable"},
    ...          {"rpm_from": 1150.0, "rpm_to": 1300.0, "responses": [p2], "stability": "stable"},
    ...          {"rpm_from": 1350.0, "rpm_to": 1400.0, "responses": [], "stability": "none stable"}]
    >>> [(b["rpm_from"], b["rpm_to"], b["impact"], b["source"]) for b in attractor_rattle(bands)["unloaded"]]
    [(1150.0, 1300.0, 'single-sided', 'period-2'), (1350.0, 1400.0, 'unknown', 'none')]
    """
    out: dict[str, list[dict[str, Any]]] = {m: [] for m in MESHES}
    for mesh in MESHES:
        open_: list[dict[str, Any]] = []  # the entries of the band before, to extend
        for band in bands:
            if band.get("stability") == "not traced":
                continue  # a bridged gap: the bands on its two sides join where they are the same
            now = []
            responses = band["responses"]
            if not responses and band.get("stability") == "none stable":
                key = {"impact": "unknown", "source": "none", "period_multiple": None, "coexisting": []}
                now.append({**key, "stability": "none stable"})
            for r in responses:
                if r["impact"].get(mesh, "none") in ("none", ""):
                    continue
                others = [x for x in responses if x is not r]
                now.append(
                    {
                        "impact": r["impact"][mesh],
                        "source": r["source"],
                        "period_multiple": r["period_multiple"],
                        "coexisting": others,
                        "stability": "stable" if r["source"] == "time-domain" else band.get("stability", "stable"),
                    }
                )
            nxt = []
            for e in now:
                prev = next((x for x in open_ if all(x[k] == e[k] for k in e)), None)
                if prev is not None:
                    prev["rpm_to"] = band["rpm_to"]
                    nxt.append(prev)
                else:
                    entry = {"rpm_from": band["rpm_from"], "rpm_to": band["rpm_to"], **e}
                    out[mesh].append(entry)
                    nxt.append(entry)
            open_ = nxt
    return out


def attractor_codes(ds: xr.Dataset, rpm_grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Impact codes of the attractor map on an engine-speed grid: shape (n_rpm, n_mesh), per
    speed the worst impact of the responses :func:`attractors_at` finds there (where several
    coexist the vehicle may be on any of them), where none is stable the time domain's verdict
    (``non_periodic_checks``) or :data:`UNKNOWN` without one, :data:`NOT_TRACED` where no branch
    reaches the speed; and whether responses coexist (shape (n_rpm,)).

    Examples
    --------
    >>> import numpy as np, xarray as xr
    >>> from hbtool.analysis.sweep.attractors import attractor_codes
    >>> ds = xr.Dataset({"impact": (("point", "mesh"), np.array([[0, 0], [0, 1], [0, 1]], np.int8)),
    ...                  "stable": ("point", [1, 1, 0])}, coords={"rpm": ("point", [1000.0, 1100.0, 1200.0])})
    >>> codes, both = attractor_codes(ds, np.array([900.0, 1000.0, 1100.0, 1200.0]))
    >>> codes[:, 1].tolist(), both.tolist()
    ([-1, 0, 1, -2], [False, False, False, False])
    """
    from hbtool.results.branch import IMPACT_CODES

    codes = np.full((rpm_grid.size, len(MESHES)), NOT_TRACED, np.int8)
    coexisting = np.zeros(rpm_grid.size, bool)
    verdicts = _time_domain_verdicts(ds)
    bands = attractor_bands(ds) if verdicts else []
    branches = branches_of(ds)
    for i, r in enumerate(np.asarray(rpm_grid, float)):
        resp, kind = attractors_at(branches, float(r))
        if kind == "not traced":
            continue
        if kind == "none stable":
            # the verdict of the band around r (bands run between point speeds: the nearest one)
            b = min(bands, key=lambda b: max(b["rpm_from"] - r, r - b["rpm_to"], 0.0)) if bands else None
            resp = [_verdict(b["time_domain"])] if b is not None and "time_domain" in b else []
            if not resp:
                codes[i] = UNKNOWN
                continue
        coexisting[i] = len(resp) > 1
        for j, m in enumerate(MESHES):
            codes[i, j] = max(IMPACT_CODES.get(x["impact"].get(m, ""), UNKNOWN) for x in resp)
    return codes, coexisting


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


def attractor_peak(ds: xr.Dataset, var: str) -> np.ndarray:
    """The largest ``var`` (``pp_accel``, ``pp_disp``; per pair, shape (n_mesh,)) over the points
    of every branch that are stable or whose stability was not computed: what the vehicle can
    reach, not the unstable orbits. NaN where there is none.

    Examples
    --------
    >>> import numpy as np, xarray as xr
    >>> from hbtool.analysis.sweep.attractors import attractor_peak
    >>> ds = xr.Dataset({"pp_accel": (("point", "mesh"), [[1.0, 5.0], [2.0, 50.0]]), "stable": ("point", [1, 0])},
    ...                 coords={"rpm": ("point", [1000.0, 1100.0])})
    >>> attractor_peak(ds, "pp_accel").tolist()
    [1.0, 5.0]
    """
    computed = "stable" in ds and ds.attrs.get("stability_method", "") != "none"
    vals = [np.asarray(ds[var].values, float)]
    keep = [np.asarray(ds["stable"].values, bool) if computed else np.ones(vals[0].shape[0], bool)]
    if "pd_point" in ds.dims and f"pd_{var}" in ds:
        vals.append(np.asarray(ds[f"pd_{var}"].values, float))
        keep.append(np.asarray(ds["pd_stable"].values, bool))
    if computed and "max_multiplier" in ds:
        keep[0] |= ~np.isfinite(np.asarray(ds["max_multiplier"].values, float))
    v = np.concatenate([x[k] for x, k in zip(vals, keep)], axis=0)
    if not v.shape[0] or np.all(np.isnan(v)):
        return np.full(v.shape[1] if v.ndim == 2 else len(MESHES), np.nan)
    return np.nanmax(v, axis=0)
