"""A finished design study as data: the sweeps on a common engine-speed grid, and the ranking."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import xarray as xr

from hbtool.analysis.rattle_map import ATTRACTOR_IMPACT_ATTRS, NO_SOLUTION
from hbtool.analysis.sweep.attractors import UNKNOWN, attractor_codes, attractor_peak
from hbtool.driveline.metrics import MESHES
from hbtool.results.branch import IMPACT_NAMES
from hbtool.study.batch import TaskResult
from hbtool.study.spec import Study


def _free_length(codes: np.ndarray, grid: np.ndarray) -> float:
    """Engine-speed length [r/min] of the grid intervals whose both ends are rattle-free on
    both meshes (no-solution speeds count as not rattle-free: nothing is known there)."""
    free = np.all(codes == 0, axis=1)
    both = free[:-1] & free[1:]
    return float(np.sum(np.diff(grid)[both]))


def _per_case(study: Study, results: list[TaskResult], grid: np.ndarray) -> dict[str, Any]:
    """Each case's impact codes on the grid, largest P-P values, rattle-free length, status."""
    by_name = {r.name: r for r in results}
    nc, nm = len(study.cases), len(MESHES)
    out: dict[str, Any] = {
        "impact": np.full((nc, grid.size, nm), NO_SOLUTION, np.int8),
        "pp_accel": np.full((nc, nm), np.nan),
        "pp_disp": np.full((nc, nm), np.nan),
        "free": np.zeros(nc),
        "points": np.zeros(nc, np.int32),
        "wall": np.zeros(nc),
        "status": [],
        "message": [],
        "error": [],
    }
    for i, c in enumerate(study.cases):
        r = by_name.get(c.name)
        if r is None or not r.ok:
            out["status"].append("failed" if r is not None else "not run")
            out["message"].append("")
            out["error"].append(r.error if r is not None else "not run")
            continue
        ds = r.dataset
        out["impact"][i] = attractor_codes(ds, grid)[0]
        if ds.sizes.get("point", 0):
            out["pp_accel"][i] = attractor_peak(ds, "pp_accel")
            out["pp_disp"][i] = attractor_peak(ds, "pp_disp")
        out["free"][i] = _free_length(out["impact"][i], grid)
        out["status"].append(str(ds.attrs.get("status", "")))
        out["message"].append(str(ds.attrs.get("message", "")))
        out["error"].append("")
        out["points"][i] = ds.sizes.get("point", 0)
        out["wall"][i] = float(ds.attrs.get("wall_time_s", r.wall_time_s))
    return out


def study_dataset(study: Study, results: list[TaskResult]) -> xr.Dataset:
    """The finished sweeps combined along ``case`` on the study's engine-speed grid.

    Variables: ``impact`` (case, rpm, mesh; the attractor map's codes: the worst of the stable
    responses, -1 where no sweep point covers the speed, -2 where none is stable and the time
    domain did not decide), ``pp_accel_max`` and ``pp_disp_max`` (case, mesh; the largest over
    the sweep's stable responses, :func:`~hbtool.analysis.sweep.attractors.attractor_peak`),
    ``rattle_free_rpm`` (case), the sweep ``status``/``message``/``points``/``wall_time_s``
    and the error of a failed task; coordinates ``variant``, ``condition``, ``clutch`` and one
    per grid key (NaN for variants that do not vary it).

    Examples
    --------
    A study dataset from hand-made sweep results (two points each; "B" rattles single-sided
    between 1500 and 2000 r/min):

    >>> import numpy as np, xarray as xr
    >>> from hbtool.study.batch import TaskResult
    >>> from hbtool.study.spec import parse_study
    >>> from hbtool.study.ranking import ranking, study_dataset
    >>> s = parse_study({"study": {"conditions": ["wot"], "rpm": [1000.0, 2000.0], "rpm_points": 3},
    ...                  "variant": [{"name": "A", "clutch": "A"}, {"name": "B", "clutch": "B"}]})
    >>> def sweep(codes, accel):
    ...     return xr.Dataset({"impact": (("point", "mesh"), np.array(codes, np.int8)),
    ...                        "pp_accel": (("point", "mesh"), np.array(accel, float)),
    ...                        "pp_disp": (("point", "mesh"), np.full((3, 2), 1e-6)),
    ...                        "segment": (("point",), np.zeros(3, np.int32))},
    ...                       coords={"rpm": ("point", [1000.0, 1500.0, 2000.0])}, attrs={"status": "complete"})
    >>> res = [TaskResult("A/wot", "k1", sweep([[0, 0]] * 3, [[5.0, 1.0]] * 3), "", False, 1.0),
    ...        TaskResult("B/wot", "k2", sweep([[0, 0], [0, 1], [0, 1]], [[5.0, 1.0], [5.0, 30.0], [6.0, 40.0]]),
    ...                   "", False, 1.0)]
    >>> ds = study_dataset(s, res)
    >>> ds["impact"].dims, ds["rattle_free_rpm"].values.tolist()
    (('case', 'rpm', 'mesh'), [1000.0, 0.0])
    >>> ds["pp_accel_max"].sel(mesh="unloaded").values.tolist(), ds["sweep_status"].values.tolist()
    ([1.0, 40.0], ['complete', 'complete'])
    """
    grid = study.rpm_grid
    per = _per_case(study, results, grid)
    impact, ppa, ppd, free = per["impact"], per["pp_accel"], per["pp_disp"], per["free"]
    status, message, error, points, wall = (per[k] for k in ("status", "message", "error", "points", "wall"))
    keys = sorted({k for c in study.cases for k in c.parameters})
    coords: dict[str, Any] = {
        "case": ("case", [c.name for c in study.cases], {"long_name": "variant/condition", "units": "1"}),
        "variant": ("case", [c.variant for c in study.cases], {"long_name": "design variant", "units": "1"}),
        "condition": ("case", [c.condition for c in study.cases], {"long_name": "operating condition", "units": "1"}),
        "clutch": ("case", [c.clutch for c in study.cases], {"long_name": "base clutch", "units": "1"}),
        "rpm": ("rpm", grid, {"units": "r/min", "long_name": "engine speed"}),
        "mesh": ("mesh", list(MESHES), {"units": "1", "long_name": "gear pair"}),
    }
    for j, k in enumerate(keys):
        coords[f"parameter_{j}"] = (
            "case",
            [c.parameters.get(k, np.nan) for c in study.cases],
            {"long_name": k, "units": "config units"},
        )
    return xr.Dataset(
        {
            "impact": (("case", "rpm", "mesh"), impact, ATTRACTOR_IMPACT_ATTRS),
            "pp_accel_max": (
                ("case", "mesh"),
                ppa,
                {
                    "units": "m s-2",
                    "long_name": "largest peak-to-peak mesh acceleration of the sweep's stable responses",
                },
            ),
            "pp_disp_max": (
                ("case", "mesh"),
                ppd,
                {"units": "m", "long_name": "largest peak-to-peak mesh deflection of the sweep's stable responses"},
            ),
            "rattle_free_rpm": (
                ("case",),
                free,
                {"units": "r/min", "long_name": "engine-speed length without impacts on either pair"},
            ),
            "sweep_status": (("case",), np.array(status, dtype=str), {"units": "1", "long_name": "sweep status"}),
            "sweep_message": (("case",), np.array(message, dtype=str), {"units": "1", "long_name": "sweep message"}),
            "case_error": (
                ("case",),
                np.array(error, dtype=str),
                {"units": "1", "long_name": "error of a failed task"},
            ),
            "sweep_points": (("case",), points, {"units": "1", "long_name": "sweep points"}),
            "sweep_wall_time_s": (("case",), wall, {"units": "s", "long_name": "sweep wall time"}),
        },
        coords=coords,
        attrs={
            "study": study.name,
            "rpm_min": study.rpm[0],
            "rpm_max": study.rpm[1],
            "sweep_options": repr(study.sweep_options()),
            "parameters": ", ".join(keys),
        },
    )


def ranking(ds: xr.Dataset) -> list[dict[str, Any]]:
    """Variants ordered best first: longest rattle-free range (all conditions), then mildest
    worst impact (largest unloaded-pair P-P acceleration over every sweep).

    Returns
    -------
    list of dict
        ``variant``, ``rattle_free_rpm`` (per condition), ``rattle_free_total``,
        ``worst_pp_accel`` [m/s^2], ``worst_impact`` (name; of the stable responses),
        ``undecided_points`` (grid speeds of any condition where no traced response is stable and
        the time domain did not decide: not rattle-free), ``complete`` (every sweep complete).

    Examples
    --------
    A study dataset from hand-made sweep results (two points each; "B" rattles single-sided
    between 1500 and 2000 r/min):

    >>> import numpy as np, xarray as xr
    >>> from hbtool.study.batch import TaskResult
    >>> from hbtool.study.spec import parse_study
    >>> from hbtool.study.ranking import ranking, study_dataset
    >>> s = parse_study({"study": {"conditions": ["wot"], "rpm": [1000.0, 2000.0], "rpm_points": 3},
    ...                  "variant": [{"name": "A", "clutch": "A"}, {"name": "B", "clutch": "B"}]})
    >>> def sweep(codes, accel):
    ...     return xr.Dataset({"impact": (("point", "mesh"), np.array(codes, np.int8)),
    ...                        "pp_accel": (("point", "mesh"), np.array(accel, float)),
    ...                        "pp_disp": (("point", "mesh"), np.full((3, 2), 1e-6)),
    ...                        "segment": (("point",), np.zeros(3, np.int32))},
    ...                       coords={"rpm": ("point", [1000.0, 1500.0, 2000.0])}, attrs={"status": "complete"})
    >>> res = [TaskResult("A/wot", "k1", sweep([[0, 0]] * 3, [[5.0, 1.0]] * 3), "", False, 1.0),
    ...        TaskResult("B/wot", "k2", sweep([[0, 0], [0, 1], [0, 1]], [[5.0, 1.0], [5.0, 30.0], [6.0, 40.0]]),
    ...                   "", False, 1.0)]
    >>> ds = study_dataset(s, res)
    >>> ds["impact"].dims, ds["rattle_free_rpm"].values.tolist()
    (('case', 'rpm', 'mesh'), [1000.0, 0.0])
    >>> [(r["variant"], r["rattle_free_total"], r["worst_pp_accel"], r["worst_impact"]) for r in ranking(ds)]
    [('A', 1000.0, 1.0, 'none'), ('B', 0.0, 40.0, 'single-sided')]
    """

    rows = []
    unl = list(ds["mesh"].values).index("unloaded")
    for v in dict.fromkeys(ds["variant"].values.tolist()):
        sel = ds.isel(case=np.flatnonzero(ds["variant"].values == v))
        free = {str(c): float(f) for c, f in zip(sel["condition"].values, sel["rattle_free_rpm"].values)}
        codes = sel["impact"].values
        known = codes[codes >= 0]
        worst = int(known.max()) if known.size else NO_SOLUTION
        acc = sel["pp_accel_max"].values[:, unl]
        rows.append(
            {
                "variant": str(v),
                "rattle_free_rpm": free,
                "rattle_free_total": float(sum(free.values())),
                "worst_pp_accel": float(np.nanmax(acc)) if np.isfinite(acc).any() else math.nan,
                "worst_impact": IMPACT_NAMES.get(worst, "no solution"),
                # grid speeds where no response is stable and the time domain did not decide
                "undecided_points": int(np.any(codes == UNKNOWN, axis=-1).sum()),
                "complete": bool(all(s == "complete" for s in sel["sweep_status"].values)),
            }
        )
    rows.sort(
        key=lambda r: (-r["rattle_free_total"], r["worst_pp_accel"] if math.isfinite(r["worst_pp_accel"]) else math.inf)
    )
    return rows


def ranking_markdown(rows: list[dict[str, Any]], conditions: tuple[str, ...]) -> str:
    """The ranking as a markdown table.

    Examples
    --------
    >>> from hbtool.study.ranking import ranking_markdown
    >>> rows = [{"variant": "A", "rattle_free_rpm": {"wot": 3000.0}, "worst_pp_accel": 1.2,
    ...          "worst_impact": "none", "complete": True}]
    >>> print(ranking_markdown(rows, ("wot",)))
    | rank | variant | rattle-free wot [r/min] | worst unloaded P-P accel [m/s^2] | worst impact | sweeps complete |
    |---|---|---|---|---|---|
    | 1 | A | 3000 | 1.2 | none | yes |
    """
    head = (
        "| rank | variant | "
        + " | ".join(f"rattle-free {c} [r/min]" for c in conditions)
        + " | worst unloaded P-P accel [m/s^2] | worst impact | sweeps complete |"
    )
    lines = [head, "|" + "---|" * (len(conditions) + 5)]
    for k, r in enumerate(rows, start=1):
        free = " | ".join(f"{r['rattle_free_rpm'].get(c, math.nan):.0f}" for c in conditions)
        lines.append(
            f"| {k} | {r['variant']} | {free} | {r['worst_pp_accel']:.4g} | {r['worst_impact']} | "
            f"{'yes' if r['complete'] else 'no'} |"
        )
    return "\n".join(lines)
