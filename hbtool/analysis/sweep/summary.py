"""What a sweep dataset says: rattle bands, unstable bands, and the JSON summary of ``hbtool sweep``."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import xarray as xr

from hbtool.analysis.sweep.attractors import attractor_bands, attractor_rattle, run_jumps
from hbtool.driveline.metrics import MESHES
from hbtool.results.branch import bands
from hbtool.solvers.stability import UNIT_CIRCLE_TOL


def rattle_bands(ds: xr.Dataset) -> dict[str, list[dict[str, Any]]]:
    """Engine-speed bands where the traced T-periodic branch has impacts, stable or not, per mesh:
    ``{"unloaded": [{"rpm_from", "rpm_to", "impact"}], ...}``. What the vehicle does is the
    attractor map's rattle (:func:`~hbtool.analysis.sweep.attractors.attractor_rattle`, the
    ``rattle`` key of :func:`sweep_summary`); these are its ``rattle_branch``.

    Examples
    --------
    >>> import numpy as np, xarray as xr
    >>> from hbtool.analysis.sweep import rattle_bands
    >>> ds = xr.Dataset({"impact": (("point", "mesh"), np.array([[0, 0], [0, 1], [0, 1], [0, 0]], np.int8))},
    ...                 coords={"rpm": ("point", [1000.0, 1100.0, 1200.0, 1300.0])})
    >>> rattle_bands(ds)
    {'engaged': [], 'unloaded': [{'rpm_from': 1100.0, 'rpm_to': 1200.0, 'impact': 'single-sided'}]}
    """
    out = {}
    order = np.argsort(ds["rpm"].values, kind="stable") if ds.sizes.get("point", 0) else np.zeros(0, int)
    for j, k in enumerate(MESHES):
        codes = ds["impact"].values[order, j] if order.size else []
        b = bands(ds["rpm"].values[order] if order.size else [], codes)
        out[k] = [{"rpm_from": x["from"], "rpm_to": x["to"], "impact": x["impact"]} for x in b]
    return out


def rattle_text(band: dict[str, Any], unit: str = " r/min") -> str:
    """One rattle band of :func:`sweep_summary`'s ``rattle`` as text: speeds, impact type, and
    where it is not the only stable T-periodic response, its source and the coexisting ones.

    Examples
    --------
    >>> from hbtool.analysis.sweep.summary import rattle_text
    >>> rattle_text({"rpm_from": 2996.2, "rpm_to": 3251.9, "impact": "single-sided", "source": "period-2",
    ...              "coexisting": [], "stability": "stable"})
    '2996-3252 r/min single-sided (period-2)'
    """
    notes = [] if band.get("source", "periodic") == "periodic" else [str(band["source"])]
    if band.get("impact") == "unknown":
        notes = ["no stable response, not checked"]
    if band.get("coexisting"):
        notes.append(f"coexists with {len(band['coexisting'])} other")
    if band.get("stability") == "not computed":
        notes.append("stability not computed")
    text = f"{band['rpm_from']:.0f}-{band['rpm_to']:.0f}{unit} {band['impact']}"
    return text + (f" ({', '.join(notes)})" if notes else "")


#: Stable stretches between two unstable ones whose largest multiplier stays within this
#: distance of the unit circle are merged with them into one marginal band: on B-coast's
#: double-sided stretch (1690-2270 r/min) |mu| wanders around 1 +- 0.01 and Hill's method
#: and the monodromy matrix differ by 2e-3 there, so each crossing alone means little.
MARGINAL_MULTIPLIER = 0.01


def unstable_bands(ds: xr.Dataset, margin: float = MARGINAL_MULTIPLIER) -> list[dict[str, Any]]:
    """Engine-speed bands where the T-periodic response is unstable, in increasing r/min.

    Stretches of unstable points are taken along the branch (point order), so that past a
    fold the coexisting solutions are not mixed, and neither a stretch nor a merge runs
    across a break of the branch (a bridged gap, or points without a converged multiplier).
    Each band: ``rpm_from``/``rpm_to`` (the
    speed range of its unstable points), the largest multiplier modulus of those, the number
    of separate unstable stretches merged into it, and
    ``marginal``: True when its largest multiplier is within ``margin`` of 1, or when it
    merges stretches separated only by points with |mu| >= 1 - margin. Empty when the
    sweep computed no stability.

    Examples
    --------
    >>> import numpy as np, xarray as xr
    >>> from hbtool.analysis.sweep import unstable_bands
    >>> mu = [0.5, 1.2, 1.3, 0.6, 1.004, 0.998, 1.006, 0.7]
    >>> ds = xr.Dataset({"max_multiplier": ("point", mu), "stable": ("point", np.array(mu) < 1.0)},
    ...                 coords={"rpm": ("point", 1000.0 + 100.0 * np.arange(8))})
    >>> [(b["rpm_from"], b["rpm_to"], b["stretches"], b["marginal"]) for b in unstable_bands(ds)]
    [(1100.0, 1200.0, 1, False), (1400.0, 1600.0, 2, True)]
    """
    if not ds.sizes.get("point", 0) or "max_multiplier" not in ds:
        return []
    mu_all = np.asarray(ds["max_multiplier"].values, float)
    ok = np.isfinite(mu_all)
    if not ok.any():
        return []
    rpm_all = np.asarray(ds["rpm"].values, float)
    unstable_all = ~np.asarray(ds["stable"].values, bool) if "stable" in ds else mu_all > 1.0 + UNIT_CIRCLE_TOL
    # along the branch (point order), not sorted by speed: past a fold the branch runs back
    # over speeds it already covered, and sorting would interleave coexisting solutions.
    # Between two kept points the branch is broken where points were dropped (not converged,
    # no multiplier) or a bridged gap lies between them: no run or merge crosses a break.
    idx = np.flatnonzero(ok)
    rpm, mu, unstable = rpm_all[idx], mu_all[idx], unstable_all[idx]
    broken = np.diff(idx) > 1
    for lo, hi in _json_attr(ds.attrs.get("gaps_rpm", "[]")):
        a, b = np.minimum(rpm[:-1], rpm[1:]), np.maximum(rpm[:-1], rpm[1:])
        broken |= (a <= lo + 1e-9) & (b >= hi - 1e-9)
    # runs of unstable points: [start, stop) index pairs, split at breaks
    runs: list[tuple[int, int]] = []
    for i in np.flatnonzero(unstable):
        if runs and runs[-1][1] == i and not broken[i - 1]:
            runs[-1] = (runs[-1][0], i + 1)
        else:
            runs.append((i, i + 1))
    merged: list[list[int]] = []
    for a, b in runs:
        if merged and not broken[merged[-1][1] - 1 : a].any() and np.all(mu[merged[-1][1] : a] >= 1.0 - margin):
            merged[-1][1] = b
            merged[-1][2] += 1
        else:
            merged.append([a, b, 1])
    out = []
    for a, b, k in merged:
        top = float(mu[a:b][unstable[a:b]].max())
        out.append(
            {
                "rpm_from": float(rpm[a:b].min()),
                "rpm_to": float(rpm[a:b].max()),
                "max_multiplier": top,
                "stretches": int(k),
                "marginal": bool(k > 1 or top <= 1.0 + margin),
            }
        )
    return sorted(out, key=lambda band: band["rpm_from"])


def sweep_summary(ds: xr.Dataset) -> dict[str, Any]:
    """The JSON summary of a sweep (keys of ``hbtool sweep --json``).

    Examples
    --------
    >>> from hbtool.analysis.sweep import SweepOptions, sweep_case, sweep_summary
    >>> from hbtool.config import load_vehicle
    >>> ds = sweep_case(load_vehicle().case("B", "wot"), 1800.0, 1850.0,
    ...                 SweepOptions(harmonics=12, stability=False, check_points=0)).dataset
    >>> s = sweep_summary(ds)
    >>> s["status"], s["rpm_min"], round(s["rpm_max"], 6), s["failed_attempts"], s["rattle"], s["bifurcations"]
    ('complete', 1800.0, 1850.0, 0, {'engaged': [], 'unloaded': []}, [])
    """
    rpm = ds["rpm"].values
    n = int(rpm.size)
    kinds = {"fold", "period-doubling", "neimark-sacker", "branch-point"}
    bif = []
    if "special" in ds.dims:
        for k, v in zip(ds["special_kind"].values, ds["special_value"].values):
            if str(k) in kinds:
                bif.append({"type": str(k), "rpm": float(v)})
    return {
        "points": n,
        "rpm_min": float(rpm.min()) if n else None,
        "rpm_max": float(rpm.max()) if n else None,
        # only converged points are stored: the attempts that failed are counted instead
        "failed_attempts": len(_json_attr(ds.attrs.get("failed_attempts", "[]"))),
        "status": str(ds.attrs.get("status", "")),
        "message": str(ds.attrs.get("message", "")),
        "bifurcations": bif,
        # what the vehicle does: rattle bands of the attractor map (the stable responses, the
        # time domain's verdict where none is stable), each with its source and period multiple
        "rattle": attractor_rattle(bands := attractor_bands(ds) if n else []),
        # the traced T-periodic branch's impacts, stable or not
        "rattle_branch": rattle_bands(ds),
        "unstable": unstable_bands(ds),
        "gaps": [list(g) for g in _json_attr(ds.attrs.get("gaps_rpm", "[]"))],
        "stretches": _json_attr(ds.attrs.get("stretches", "[]")),
        "stretch_joins": _json_attr(ds.attrs.get("stretch_joins", "[]")),
        # None for the exact solver (no truncation in harmonics)
        "harmonics": int(h) if str(h := ds.attrs.get("harmonics", 0)).isdigit() else None,
        # every H the points used (more than one after an escalation to 2H)
        "harmonics_used": sorted({int(v) for v in ds["harmonics"].values}) if "harmonics" in ds else [],
        # H chosen per stretch (harmonics_min): where H was checked, the levels compared, the H chosen
        "harmonics_checks": _json_attr(ds.attrs.get("harmonics_checks", "[]")),
        # the branches of twice the period traced from the period doublings (period_doubling)
        "period_doubled": doubled_summary(ds),
        # period doublings of the T-branch not switched at (the wall-time budget ran out first)
        "period_doubled_skipped": _json_attr(ds.attrs.get("period_doubled_skipped", "[]")),
        # per speed band, every stable response traced there (the T-branch and the doubled ones)
        "attractor": bands,
        # where a run-up and a run-down jump between the attractors (past folds, at losses of stability)
        "jumps": run_jumps(bands),
        "laws": str(ds.attrs.get("laws", "")),
        "spot_checks": [
            {"rpm": float(r), "agree": bool(a), "impact_agree": bool(ia), "problems": str(pr)}
            for r, a, ia, pr in zip(
                ds["check_rpm"].values,
                ds["check_agree"].values,
                ds["check_impact_agree"].values if "check_impact_agree" in ds else ds["check_agree"].values,
                ds["check_problems"].values,
            )
        ]
        if "check_rpm" in ds
        else [],
        "wall_time_s": float(ds.attrs.get("wall_time_s", math.nan)),
    }


def doubled_summary(ds: xr.Dataset) -> list[dict[str, Any]]:
    """Per period-doubled branch: its record (``from_rpm``, ``period_multiple``, ``status``,
    ``message``, ``start_rpm``, ``rejoin_rpm``, ``points``, ...), its rattle bands along it
    (``rattle``, as :func:`rattle_bands`), the speed ranges where it is stable (``stable``:
    ``rpm_from``, ``rpm_to``, in branch order) and its time-domain spot checks (``spot_checks``:
    ``rpm``, ``agree``, ``impact_agree``, ``problems``; with ``spot_checks`` > 0). Empty without
    ``period_doubling``.

    Examples
    --------
    >>> import xarray as xr
    >>> from hbtool.analysis.sweep.summary import doubled_summary
    >>> doubled_summary(xr.Dataset())
    []
    """
    recs = _json_attr(ds.attrs.get("period_doubled_branches", "[]"))
    checks = _json_attr(ds.attrs.get("period_doubled_checks", "[]"))
    out = []
    for k, rec in enumerate(recs, start=1):
        sel = ds["pd_branch"].values == k if "pd_branch" in ds else np.zeros(0, bool)
        rpm = ds["pd_rpm"].values[sel] if sel.size else np.zeros(0)
        sub = xr.Dataset(
            {"impact": (("point", "mesh"), ds["pd_impact"].values[sel] if sel.size else np.zeros((0, len(MESHES))))},
            coords={"rpm": ("point", rpm)},
        )
        stable = ds["pd_stable"].values[sel].astype(bool) if sel.size else np.zeros(0, bool)
        runs, start = [], None
        for i, st in enumerate(stable):
            if st and start is None:
                start = i
            if (not st or i == stable.size - 1) and start is not None:
                end = i if st else i - 1
                runs.append({"rpm_from": float(min(rpm[start], rpm[end])), "rpm_to": float(max(rpm[start], rpm[end]))})
                start = None
        out.append(
            {
                "branch": k,
                **rec,
                "rattle": rattle_bands(sub) if rpm.size else {m: [] for m in MESHES},
                "stable": runs,
                "spot_checks": [
                    {key: c[key] for key in ("rpm", "agree", "impact_agree", "problems")}
                    for c in checks
                    if c["branch"] == k
                ],
            }
        )
    return out


def _json_attr(v):
    if isinstance(v, str):
        try:
            return json.loads(v) if v else []
        except ValueError:
            return []
    return v
