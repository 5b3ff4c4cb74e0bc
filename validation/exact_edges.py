"""The rattle-band edges the exact sweep locates, checked by the time domain at 2 r/min either
side, with the stored HB sweeps' edges beside them -> validation/results/exact_edges.md.

The accuracy target "rattle-band edges within 2 r/min" cannot be held against the stored HB
sweeps themselves: they are at H = 128 and not converged near grazing (on identical laws HB at
B-WOT 1300 r/min differs from the exact orbit by 27 % at H = 128, 1 % at H = 512,
``exact_checks.hb_limit``). So the exact edges are checked against the independent validator, and
the HB edges are set beside them.

For each case the exact sweep 1000-4000 r/min (:func:`hbtool.analysis.sweep.exact.exact_sweep`,
defaults) is traced and its located rattle-band edges are read from its special points: the
grazings ``graze:<element>:<which>`` whose search ended ``located`` (a grazing between two points
at a fold is not searched and is left out, as are the ends of the range). For every such edge
at speed e:

* the exact T-orbit at e - 2 and e + 2 r/min, by shooting on the sweep's flow from the state of
  the edge's bracket end on that side, and the pair's impact type from its samples (as the
  sweep: :func:`hbtool.analysis.sweep.exact.orbit_metrics`), with the grazing test function of
  the edge (:func:`hbtool.solvers.piecewise.events.grazing_values`: its sign is the side);
* the time domain on the paper's laws started on that exact orbit's state, the short validator
  of the sweeps' spot checks (:func:`hbtool.solvers.check.state_check`, as
  :func:`hbtool.analysis.sweep.exact_checks.exact_spot_check`): 3 periods first, then 10, 30,
  100 until two successive lengths give the same impact type and a grazing value within 20 %
  (the longer of the two is reported, with its period-map drift: a run that drifts more than
  the spot checks' 5e-2 has left the orbit and gives no verdict); its impact type and grazing
  value over the last period;
* tangles: an edge with a fold, or more than one exact T-orbit (shooting from every pair of
  consecutive branch points around the speed), within 2 r/min is reported as tangled, without
  a verdict; an unstable exact orbit on either side is flagged;
* the verdict "within 2 r/min" when the time domain's impact type of the pair is the sweep's
  on both sides (the change the sweep locates happens between e - 2 and e + 2);
* the stored HB sweep (``validation/results/sweeps/<case>.nc``, H = 128): its edges are the
  consecutive points (in trace order) whose impact type of the pair changes; the nearest one of
  the same pair and change to e is given as its bracket (the two points) and an estimate (the
  grazing value from ``min_disp``/``max_disp`` interpolated linearly between them), with the
  estimate's difference to e. The stored sweeps locate no grazings, and they ran the clutch's
  friction switch at rate 0.1 s_C (the exact sweep and the time domain at the paper's s_C).

Usage: ``.venv/bin/python validation/exact_edges.py [--cases A-wot,...]``.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import xarray as xr

from hbtool.analysis.sweep.exact import DEFAULT_STEPS, exact_sweep, orbit_metrics
from hbtool.analysis.sweep.laws import sweep_system
from hbtool.analysis.sweep.options import SweepOptions
from hbtool.config import load_vehicle
from hbtool.driveline.metrics import MESH_ELEMENTS, MESHES
from hbtool.driveline.piecewise import SWITCH_OFFSETS, driveline_laws
from hbtool.eom.driveline import driveline_model
from hbtool.provenance import provenance_line
from hbtool.results.branch import IMPACT_NAMES
from hbtool.solvers.check import state_check
from hbtool.solvers.hb.events import GRAZINGS, clearance_elements
from hbtool.solvers.metrics import contact_metrics
from hbtool.solvers.piecewise import PiecewiseLinearFlow, shoot
from hbtool.solvers.piecewise.events import grazing_values

RESULTS = Path(__file__).resolve().parent / "results"
CASES = ("A-wot", "B-wot", "C-wot", "A-coast", "B-coast", "C-coast")
RPM_RANGE = (1000.0, 4000.0)
#: The distance [r/min] either side of an edge at which the time domain is run: the target.
SIDE = 2.0
#: Run lengths [periods] of the time domain, tried in turn until two successive ones agree.
PERIODS = (3, 10, 30, 100)
#: Largest relative change of the time domain's grazing value between two lengths that agree.
SETTLE_RTOL = 0.2
#: Largest period-map drift of a time-domain run from the exact orbit's state (the spot checks'
#: tolerance, :func:`hbtool.solvers.check.state_check`): beyond it the run is not that orbit's.
DRIFT_TOL = 5e-2
#: Two shooting solutions at one speed closer than this (scaled state) are the same orbit.
SAME_ORBIT = 1e-6
PAIR_OF = {e: p for p, e in MESH_ELEMENTS.items()}


def setup(name: str) -> dict:
    """The exact sweep of a case and what is needed to re-solve its orbits (the sweep's laws
    and flow, the paper's laws for the time domain, the firing omega per r/min)."""
    clutch, cond = name.split("-")
    case = load_vehicle().case(clutch, cond)
    t0 = time.perf_counter()
    ds = exact_sweep(case, *RPM_RANGE)
    wall = time.perf_counter() - t0
    model = driveline_model(case.at_rpm(RPM_RANGE[0]))
    system = sweep_system(model, SweepOptions(friction_rate=float(ds.attrs["friction_rate"])))
    factor = model.firing_omega / RPM_RANGE[0]
    base = PiecewiseLinearFlow(system, factor * RPM_RANGE[0], steps=DEFAULT_STEPS,
                               laws=driveline_laws(system, switch_offsets=SWITCH_OFFSETS))  # fmt: skip
    return {"name": name, "ds": ds, "wall": wall, "system": system, "td_system": model.system,
            "factor": factor, "flow_at": lambda rpm: base.at(factor * rpm)}  # fmt: skip


def located_edges(ds: xr.Dataset) -> tuple[list[dict], list[str]]:
    """The sweep's located grazings that change an impact type (edges), and a note of every
    grazing left out. Each edge: ``kind``, ``pair``, ``value``, ``lo``, ``hi``, the impact
    types below and above (``before``, ``after``) and the indices of the bracket's ends."""
    msgs = {(e["kind"], round(float(e["value"]), 9)): e["message"] for e in _attr_list(ds, "events")}
    rpm, impact = ds["rpm"].values, ds["impact"].values
    edges, skipped = [], []
    for kind, val, lo, hi, i in zip(ds["special_kind"].values, ds["special_value"].values, ds["special_lo"].values,
                                    ds["special_hi"].values, ds["special_point"].values):  # fmt: skip
        kind, val, i = str(kind), float(val), int(i)
        if not kind.startswith("graze:"):
            continue
        msg = msgs.get((kind, round(val, 9)), "")
        pair = PAIR_OF[kind.split(":")[1]]
        j = MESHES.index(pair)
        below, above = sorted((i, i + 1), key=lambda k: rpm[k])
        before, after = IMPACT_NAMES[int(impact[below, j])], IMPACT_NAMES[int(impact[above, j])]
        if msg != "located" or before == after or val in RPM_RANGE:
            skipped.append(f"{kind} at {val:.1f} r/min ({msg or 'no message'}; {before} -> {after})")
            continue
        edges.append({"kind": kind, "pair": pair, "value": val, "lo": float(lo), "hi": float(hi),
                      "before": before, "after": after, "ends": (below, above)})  # fmt: skip
    return edges, skipped


def _attr_list(ds: xr.Dataset, key: str) -> list:
    """A list attribute of the sweep (NetCDF-safe attributes may hold it as JSON text)."""
    v = ds.attrs.get(key, [])
    return json.loads(v) if isinstance(v, str) else list(v)


def shoot_at(s: dict, rpm: float, start: np.ndarray, kind: str, pair: str) -> dict | None:
    """The exact T-orbit at ``rpm`` by shooting from ``start``: the point, its stability, the
    pair's impact type and the edge's grazing value (None where shooting fails)."""
    pt, _ = shoot(s["flow_at"](rpm), start, rpm)
    if pt is None:
        return None
    n = s["system"].n_dof
    return {"point": pt, "stable": bool(pt.stable), "mu": float(pt.max_multiplier),
            "impact": orbit_metrics(s["system"], pt)[pair]["impact"],
            "graze": grazing_values(s["system"], pt.orbit.samples[:, :n])[kind]}  # fmt: skip


def orbit_count(s: dict, rpm: float) -> int:
    """Distinct exact T-orbits at ``rpm``: shooting from the nearer point of every pair of
    consecutive branch points (of one segment) around the speed."""
    ds = s["ds"]
    r, seg, states = ds["rpm"].values, ds["segment"].values, ds["state"].values
    flow = s["flow_at"](rpm)
    found: list[np.ndarray] = []
    for i in range(r.size - 1):
        if seg[i] != seg[i + 1] or r[i] == r[i + 1] or not (min(r[i], r[i + 1]) <= rpm <= max(r[i], r[i + 1])):
            continue
        k = i if abs(r[i] - rpm) <= abs(r[i + 1] - rpm) else i + 1
        pt, _ = shoot(flow, states[k], rpm)
        if pt is not None and all(np.max(np.abs(pt.state - y) / flow.state_scale) > SAME_ORBIT for y in found):
            found.append(pt.state)
    return len(found)


def td_run(s: dict, orbit: dict, rpm: float, kind: str, pair: str, periods: int) -> dict:
    """The time-domain validator on the paper's laws for ``periods`` periods from the exact
    orbit's state: the pair's impact type and the edge's grazing value over the last period."""
    system, td_system = s["system"], s["td_system"]
    n, pt = system.n_dof, orbit["point"]
    claimed = contact_metrics(system, pt.orbit.samples[:-1, :n].T, pt.orbit.accelerations[:-1].T, periods=1.0)
    chk = state_check(td_system, pt.state[:n], pt.state[n:], s["factor"] * rpm, claimed, 1, periods, solver="exact")
    window = chk.validation.window
    ok = bool(chk.validation.success) and window.q.size > 0
    return {"periods": periods, "ok": ok, "drift": chk.drift, "agree": chk.agree,
            "impact": chk.time_domain.get(MESH_ELEMENTS[pair], {}).get("impact", "failed") if ok else "failed",
            "graze": grazing_values(td_system, window.q.T)[kind] if ok else math.nan}  # fmt: skip


def td_settled(s: dict, orbit: dict, rpm: float, kind: str, pair: str) -> dict:
    """:func:`td_run` at the lengths ``PERIODS`` in turn until two successive ones give the same
    impact type and a grazing value within ``SETTLE_RTOL``: the longer of the two, with
    ``settled`` (and ``confirmed_by``, the shorter's length); the longest run with ``settled``
    False when none agree. ``drifted``: the longer run's period-map drift is above the spot
    checks' tolerance, i.e. the run leaves the exact orbit's neighbourhood."""
    prev = td_run(s, orbit, rpm, kind, pair, PERIODS[0])
    for p in PERIODS[1:]:
        cur = td_run(s, orbit, rpm, kind, pair, p)
        if not (prev["ok"] and cur["ok"]):
            return {**cur, "settled": False, "drifted": False}
        if prev["impact"] == cur["impact"] and abs(cur["graze"] - prev["graze"]) <= SETTLE_RTOL * abs(cur["graze"]):
            return {**cur, "settled": True, "confirmed_by": prev["periods"], "drifted": cur["drift"] > DRIFT_TOL}
        prev = cur
    return {**prev, "settled": False, "drifted": prev["drift"] > DRIFT_TOL}


def fold_near(ds: xr.Dataset, value: float) -> list[float]:
    """Folds of the sweep within ``SIDE`` of ``value`` (its turning points and fold events)."""
    folds = [float(f) for f in _attr_list(ds, "folds_rpm")]
    folds += [float(v) for k, v in zip(ds["special_kind"].values, ds["special_value"].values) if str(k) == "fold"]
    return sorted({round(f, 3) for f in folds if abs(f - value) <= SIDE})


def check_edge(s: dict, edge: dict) -> dict:
    """The exact orbits and the time domain at ``SIDE`` either side of an edge, its tangles
    and its verdict (``within`` True/False, None where tangled or unsettled)."""
    ds = s["ds"]
    states = ds["state"].values
    e, kind, pair = edge["value"], edge["kind"], edge["pair"]
    row = {**edge, "sides": [], "folds": fold_near(ds, e), "orbits": []}
    for rpm, end, claim in ((e - SIDE, edge["ends"][0], edge["before"]), (e + SIDE, edge["ends"][1], edge["after"])):
        orbit = shoot_at(s, rpm, states[end], kind, pair)
        row["orbits"].append(orbit_count(s, rpm))
        td = td_settled(s, orbit, rpm, kind, pair) if orbit is not None else None
        row["sides"].append({"rpm": rpm, "claim": claim, "exact": orbit, "td": td})
    row["tangled"] = bool(row["folds"]) or any(c > 1 for c in row["orbits"])
    sides = row["sides"]
    if row["tangled"] or any(x["exact"] is None or not x["td"]["settled"] or x["td"]["drifted"] for x in sides):
        row["within"] = None
    else:
        row["within"] = all(x["td"]["impact"] == x["claim"] for x in sides)
    return row


def hb_edges(hb: xr.Dataset, pair: str, gap: float) -> list[dict]:
    """The stored HB sweep's edges of a pair: consecutive points (in trace order) whose impact
    type changes, oriented by speed, with the grazing values of every kind at both points."""
    j = MESHES.index(pair)
    rpm, impact = hb["rpm"].values, hb["impact"].values[:, j]
    lo_d, hi_d = hb["min_disp"].values[:, j], hb["max_disp"].values[:, j]
    out = []
    for i in np.nonzero(impact[1:] != impact[:-1])[0]:
        a, b = sorted((int(i), int(i) + 1), key=lambda k: rpm[k])
        graze = {w: [(({"max": hi_d, "min": lo_d}[ext][k]) - sign * gap) / gap for k in (a, b)]
                 for w, ext, sign in GRAZINGS}  # fmt: skip
        out.append({"before": IMPACT_NAMES[int(impact[a])], "after": IMPACT_NAMES[int(impact[b])],
                    "lo": float(rpm[a]), "hi": float(rpm[b]), "graze": graze})  # fmt: skip
    return out


def hb_nearest(edges: list[dict], edge: dict) -> dict | None:
    """The HB edge of the same change nearest to the exact one, with ``estimate`` (the edge's
    grazing value interpolated linearly between the two points; the bracket's middle where it
    does not change sign) and ``diff`` (estimate - exact)."""
    which = edge["kind"].split(":")[-1]
    same = [h for h in edges if (h["before"], h["after"]) == (edge["before"], edge["after"])]
    if not same:
        return None
    h = min(same, key=lambda h: abs(0.5 * (h["lo"] + h["hi"]) - edge["value"]))
    ga, gb = h["graze"][which]
    est = h["lo"] + ga / (ga - gb) * (h["hi"] - h["lo"]) if ga * gb < 0 else 0.5 * (h["lo"] + h["hi"])
    return {**h, "estimate": float(est), "diff": float(est - edge["value"]), "interpolated": bool(ga * gb < 0)}


def mesh_gap(system, pair: str) -> float:
    """The half clearance of a pair's contact element (the grazing values' unit)."""
    return next(g for _, name, g, _ in clearance_elements(system) if name == MESH_ELEMENTS[pair])


def check_case(name: str) -> tuple[list[dict], dict]:
    """Every located edge of a case checked (:func:`check_edge`) with its HB edge beside it, and
    the case's notes (the sweep's status and wall time, the grazings left out)."""
    s = setup(name)
    edges, skipped = located_edges(s["ds"])
    rows = []
    with xr.open_dataset(RESULTS / "sweeps" / f"{name}.nc") as hb:
        for edge in edges:
            row = check_edge(s, edge)
            row["hb"] = hb_nearest(hb_edges(hb, edge["pair"], mesh_gap(s["td_system"], edge["pair"])), edge)
            rows.append(row)
    note = {"name": name, "status": s["ds"].attrs["status"], "wall": s["wall"], "skipped": skipped}
    return rows, note


def _exact_text(x: dict) -> str:
    o = x["exact"]
    if o is None:
        return "no orbit"
    flag = f"max abs(mu) {o['mu']:.3f}" if o["stable"] else f"**unstable**, max abs(mu) {o['mu']:.3f}"
    return f"{o['impact']} ({o['graze']:+.1e}, {flag})"


def _td_text(x: dict) -> str:
    td = x["td"]
    if td is None:
        return "not run"
    runs = f"{td['periods']} periods" + (f", {td['confirmed_by']} agree" if td["settled"] else ", not settled")
    return f"{td['impact']} ({td['graze']:+.1e}; {runs}; drift {td['drift']:.1e})"


def _verdict_text(r: dict) -> str:
    if r["tangled"]:
        parts = [f"fold at {', '.join(f'{f:.1f}' for f in r['folds'])}"] if r["folds"] else []
        parts += [f"{r['orbits'][0]} / {r['orbits'][1]} exact orbits at e-2 / e+2"] if max(r["orbits"]) > 1 else []
        return "tangled: " + "; ".join(parts)
    if r["within"] is None:
        return "undecided (the time domain did not settle or left the orbit, or an orbit is missing)"
    if r["within"]:
        return "yes"
    seen = " / ".join(x["td"]["impact"] for x in r["sides"])
    return f"**no**: the time domain has {seen}"


def hb_bracket(r: dict) -> str:
    """What the HB edge's two bracketing points alone say: ``inside`` (both within ``SIDE`` of
    the exact edge), ``outside`` (both beyond it on one side) or ``open`` (the bracket spans
    more than the window)."""
    h, e = r["hb"], r["value"]
    if h["lo"] >= e - SIDE and h["hi"] <= e + SIDE:
        return "inside"
    return "outside" if h["hi"] < e - SIDE or h["lo"] > e + SIDE else "open"


def _hb_text(r: dict) -> tuple[str, str]:
    h = r["hb"]
    if h is None:
        return "none of this change", ""
    how = "interpolated" if h["interpolated"] else "bracket middle"
    ok = "within 2" if abs(h["diff"]) <= SIDE else "not within 2"
    says = {"inside": "the bracket alone: within 2", "outside": "the bracket alone: not within 2",
            "open": "the bracket alone cannot tell"}[hb_bracket(r)]  # fmt: skip
    return (f"{h['estimate']:.1f} ({how}; points {h['lo']:.1f}-{h['hi']:.1f})",
            f"{h['diff']:+.1f} ({ok}; {says})")  # fmt: skip


def fmt_row(name: str, r: dict) -> str:
    which = r["kind"].split(":")[-1]
    hb_edge, hb_diff = _hb_text(r)
    a, b = r["sides"]
    return (f"| {name} | {r['pair']} | {r['before']} -> {r['after']} ({which}) | {r['value']:.2f} | "
            f"{_exact_text(a)} / {_exact_text(b)} | {_td_text(a)} / {_td_text(b)} | {_verdict_text(r)} | "
            f"{hb_edge} | {hb_diff} |")  # fmt: skip


def summary_line(rows: list[dict]) -> str:
    m = len(rows)
    ok = sum(r["within"] is True for r in rows)
    tangled = sum(r["tangled"] for r in rows)
    with_hb = [r for r in rows if r["hb"] is not None]
    hb_ok = sum(abs(r["hb"]["diff"]) <= SIDE for r in with_hb)
    told = {k: sum(hb_bracket(r) == k for r in with_hb) for k in ("inside", "outside", "open")}
    return (f"{ok} of {m} located edges confirmed by the time domain within 2 r/min ({tangled} tangled, not judged); "
            f"{hb_ok} of {m} stored HB edges within 2 r/min of the exact ones (by the interpolated estimate; by "
            f"the bracketing HB points alone {told['inside']} within, {told['outside']} not within, {told['open']} "
            f"undecided{'' if len(with_hb) == m else f'; {m - len(with_hb)} without an HB edge of the same change'}).")  # fmt: skip


def report(names: list[str], rows: dict, notes: list[dict], wall: float) -> list[str]:
    """The Markdown page."""
    every = [r for n in names for r in rows[n]]
    head = [
        "# The exact sweep's rattle-band edges against the time domain at 2 r/min either side, and the stored "
        "HB sweeps' edges",
        "",
        provenance_line(
            {
                "cases": names,
                "rpm": list(RPM_RANGE),
                "steps": DEFAULT_STEPS,
                "friction_rate": 1.0,
                "side_rpm": SIDE,
                "td_periods": list(PERIODS),
                "settle_rtol": SETTLE_RTOL,
            }
        ),
        "",
        "Generated by `validation/exact_edges.py` (module docstring: the method). Every rattle-band edge the exact "
        "sweep 1000-4000 r/min locates (a grazing searched to 0.01 r/min, not at a fold) is checked by the time "
        "domain on the paper's laws (the sweeps' spot-check validator), started on the exact T-orbit at 2 r/min "
        "below and above it: the edge is within 2 r/min when the time domain's impact type of the pair is the "
        "exact sweep's on both sides; an edge with a fold of the sweep, or a second exact T-orbit of the traced "
        "branch, within 2 r/min is marked tangled instead (other attractors, off the traced branch, are not "
        "sought). Impact types are given with the edge's grazing value (extreme deflection "
        "minus the flank, over the half clearance: its sign is the side of the grazing) and the time domain's "
        "run length (the longer of two successive lengths that agree) and its period-map drift (above the spot "
        "checks' 5e-2 the run has left the orbit: no verdict); the exact orbit's with its largest Floquet "
        "multiplier. The stored HB sweep's (H = 128, clutch "
        "friction switch at 0.1 s_C, no located grazings) edge of the same pair and change nearest to the exact "
        "one is set beside it: its two bracketing points and an estimate from their grazing values interpolated "
        "linearly.",
        "",
        "| case | pair | edge (with rising speed) | exact located edge e [r/min] | exact at e-2 / e+2 | "
        "time domain at e-2 / e+2 | within 2 r/min of the time domain | stored HB edge [r/min] | "
        "HB - exact [r/min] |",
        "|---|---|---|---|---|---|---|---|---|",
        *[fmt_row(n, r) for n in names for r in rows[n]],
        "",
        summary_line(every),
        "",
        "## Cases",
        "",
    ]
    for nt in notes:
        left = "; ".join(nt["skipped"]) or "none"
        head.append(f"* {nt['name']}: exact sweep {nt['status']} in {nt['wall']:.1f} s; grazings left out: {left}.")
    return [*head, "", f"Total wall time {wall:.0f} s."]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated cases (default: all six)")
    names = ap.parse_args().cases.split(",")
    unknown = [n for n in names if n not in CASES]
    if unknown:
        ap.error(f"unknown case(s) {unknown}; use {', '.join(CASES)}")
    t0 = time.perf_counter()
    rows, notes = {}, []
    for name in names:
        rows[name], note = check_case(name)
        notes.append(note)
        for r in rows[name]:
            print(fmt_row(name, r), flush=True)
    lines = report(names, rows, notes, time.perf_counter() - t0)
    (RESULTS / "exact_edges.md").write_text("\n".join(lines) + "\n")
    print(summary_line([r for n in names for r in rows[n]]))
    print(f"wrote {RESULTS / 'exact_edges.md'} in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
