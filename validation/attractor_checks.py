"""What the vehicle does, against what the sweep's branches say -> validation/results/attractor_checks_<case>.md.

For a case and speed range, the sweep with its period-doubled branches
(``SweepOptions(period_doubling=True)``; cached in ``validation/results/sweeps/`` per source
hash and options) gives at each checked speed every response it traced there: the T-periodic branch and
the branches of twice the period, each stable or not, with the impact type of both pairs. The
time-domain validator from rest (``simulate_steady_state``, up to ``TD_SETTINGS`` periods,
period multiples up to 4; cached per speed in ``validation/results/cache/`` by the hash of the
time-domain code) says what the vehicle settles on: its period multiple and impact types. A
speed agrees when the time domain's (period multiple, unloaded impact type) is that of a stable
HB response there; where no traced response is stable the band is non-periodic for HB (torus,
chaos, or a branch not traced) and the map's answer is the sweep's own time-domain verdict for
the band (``NON_PERIODIC_PERIODS`` periods from the unstable T-orbit, one run per stretch of at most 100 r/min),
checked against the run from rest on the unloaded impact type. A periodic run from rest near a
located period doubling of the T-branch, or with a period multiple no stable HB response has,
is continued to a tighter tolerance (``CONFIRM_SETTINGS``): a period-2 component can hide below
the first.

Usage::

    python validation/attractor_checks.py --case B-coast --rpm 1000:4000 --step 100 --workers 2
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import xarray as xr

from hbtool.analysis.sweep import SweepOptions, sweep_summary
from hbtool.analysis.sweep.attractors import attractor_codes, attractors_at, responses_at
from hbtool.config import load_vehicle
from hbtool.driveline.metrics import MESHES
from hbtool.provenance import provenance_line
from hbtool.results.branch import IMPACT_NAMES
from hbtool.runtime import limit_worker_threads

sys.path.insert(0, str(Path(__file__).resolve().parent))  # sweep_checks.py, beside this script
import sweep_checks  # noqa: E402

HERE = sweep_checks.HERE
#: the time domain from rest: B-coast's period-2 orbit is reached after ~1000 periods at 3000 r/min
TD_SETTINGS = {"max_periods": 2400, "max_period_multiple": 4}
#: the sweep's own time-domain verdict where no traced response is stable (SweepOptions.
#: non_periodic_periods), from the unstable orbit: B-coast's torus band 1690-2270 r/min has
#: |mu| ~ 1.04, so a perturbation of the HB orbit's size (1e-3) grows to O(1) in ~180 periods
NON_PERIODIC_PERIODS = 600


def load_sweep(vehicle, name: str, rpm_range: tuple[float, float]) -> xr.Dataset:
    """The sweep of ``name`` over ``rpm_range`` with its period-doubled branches, cached per source hash."""
    opt = SweepOptions(period_doubling=True, check_points=0, spot_checks=1, non_periodic_periods=NON_PERIODIC_PERIODS)
    file_name = f"{name}_period_doubling_{rpm_range[0]:.0f}_{rpm_range[1]:.0f}.nc"
    return sweep_checks.load_sweep(vehicle, name, rpm_range, options=opt, file_name=file_name)


def td_from_rest(name: str, rpm: float) -> dict:
    """The time domain from rest at ``rpm`` (``sweep_checks.td_point`` with TD_SETTINGS)."""
    return sweep_checks.td_point(load_vehicle(), name, rpm, TD_SETTINGS, "td_attractor")


#: a run from rest judged periodic to TD_SETTINGS' tolerance (1e-3) can hide a period-2
#: component below it: just past a period doubling the doubled orbit is that close to the
#: T-orbit (B-coast 3800 r/min: "1 x T" after 264 periods, period 2 when continued to 1e-6).
#: Such runs are continued from their last window to this tolerance.
CONFIRM_SETTINGS = {"max_periods": 1200, "max_period_multiple": 4, "periodicity_tol": 1e-6}
#: speeds within this distance [r/min] of a period doubling located on the T-branch get the
#: continued run (and so does every speed where HB has stable responses, none with its multiple)
CONFIRM_NEAR_DOUBLING = 100.0


def td_confirmed(name: str, rpm: float, rest: dict) -> dict:
    """The run from rest continued from its last window to CONFIRM_SETTINGS' tolerance."""
    return sweep_checks.td_point(load_vehicle(), name, rpm, CONFIRM_SETTINGS, "td_confirm", start=rest["state"])


def confirm_speeds(ds: xr.Dataset, tds: list[dict]) -> list[float]:
    """The speeds whose periodic run from rest is continued (CONFIRM_SETTINGS): near a located
    period doubling of the T-branch, or where HB has stable responses but none with its period
    multiple."""
    pd = []
    if "special" in ds.dims:
        kinds, values = ds["special_kind"].values, ds["special_value"].values
        pd = [float(v) for k, v in zip(kinds, values) if str(k) == "period-doubling"]
    out = []
    for t in tds:
        if not t["periodic"] or not t.get("state"):
            continue
        stable = [r for r in responses_at(ds, t["rpm"]) if r["stable"]]
        near = any(abs(t["rpm"] - x) <= CONFIRM_NEAR_DOUBLING for x in pd)
        if near or (stable and all(r["period_multiple"] != t["period_multiple"] for r in stable)):
            out.append(t["rpm"])
    return out


def td_from_neighbour(name: str, rpm: float, neighbour: dict) -> dict:
    """The time domain at ``rpm`` started on the state the run from rest at a neighbouring
    speed settled on (a run-up from below, a run-down from above)."""
    prefix = f"td_attractor_from{neighbour['rpm']:.0f}"
    return sweep_checks.td_point(load_vehicle(), name, rpm, TD_SETTINGS, prefix, start=neighbour["state"])


def coexisting_speeds(ds: xr.Dataset, speeds: list[float]) -> list[float]:
    """The checked speeds at which the sweep has more than one stable response (past a fold)."""
    return [r for r in speeds if sum(x["stable"] for x in responses_at(ds, r)) > 1]


def _matches(stable: list[dict], t: dict) -> list[int]:
    """Indices of the stable HB responses with the time domain's period multiple and unloaded impact type."""
    imp = t["metrics"].get("unloaded", {}).get("impact", "?")
    return [
        i
        for i, r in enumerate(stable)
        if r["period_multiple"] == t["period_multiple"] and r["impact"]["unloaded"] == imp
    ]


def row(ds: xr.Dataset, t: dict, others: list[dict] | None = None, confirmed: dict | None = None) -> dict:
    """One speed: the HB responses, the time domain's verdict from rest (and, past a fold, from
    the neighbouring speeds' attractors: ``others``), and whether they agree: every time-domain
    run settles on a stable HB response (None where HB has none). ``confirmed``: the run from
    rest continued to CONFIRM_SETTINGS' tolerance; where it is periodic it is the verdict."""
    rest = t
    if confirmed is not None and confirmed["periodic"]:
        t = {**confirmed, "rpm": rest["rpm"]}
    rpm = t["rpm"]
    hb = responses_at(ds, rpm)
    stable = [r for r in hb if r["stable"]]
    td_imp = [t["metrics"].get(m, {}).get("impact", "?") for m in MESHES]
    others = others or []
    if stable:
        agree = all(_matches(stable, x) for x in [t, *others])
        verdict = ", ".join(f"{r['source']}: {r['impact']['unloaded']}" for r in stable)
    else:
        # the map's answer there: the sweep's time-domain verdict of the non-periodic band (none
        # where no branch reaches the speed or the stability was not computed)
        kind = attractors_at(ds, rpm)[1]
        code = int(attractor_codes(ds, np.array([rpm]))[0][0, MESHES.index("unloaded")])
        if kind != "none stable" or code < 0:
            agree, verdict = None, {"none stable": "none stable, no time-domain verdict"}.get(kind, kind)
        else:
            name = IMPACT_NAMES[code]
            agree = all(x["metrics"].get("unloaded", {}).get("impact", "?") == name for x in [t, *others])
            verdict = f"none stable; the sweep's time-domain verdict: {name}"
    reached = sorted({i for x in [t, *others] for i in _matches(stable, x)})
    return {
        "rpm": rpm,
        "hb": hb,
        "verdict": verdict,
        "td_impact": td_imp,
        "td": t,
        "rest": rest,
        "confirmed": confirmed,
        "others": others,
        "reached": reached,
        "n_stable": len(stable),
        "agree": agree,
    }


def write_report(name: str, rpm_range, ds: xr.Dataset, rows: list[dict], options: dict) -> Path:
    s = sweep_summary(ds)
    lines = [
        f"# {name}: attractors against the time domain from rest",
        "",
        provenance_line(options),
        "",
        "Generated by `validation/attractor_checks.py`. HB: the sweep "
        f"{rpm_range[0]:.0f}-{rpm_range[1]:.0f} r/min with its period-doubled branches "
        "(`SweepOptions(period_doubling=True)`, H = 128, the doubled branches at 256 harmonics of omega/2), "
        "stable or not at each speed (every branch crossing the speed). Time domain: `simulate_steady_state` "
        f"from the static equilibrium, up to {TD_SETTINGS['max_periods']} periods, period multiples up to "
        f"{TD_SETTINGS['max_period_multiple']}. Agree: the time domain's period multiple and unloaded impact "
        "type are those of a stable HB response at that speed; where no traced response is stable, that the "
        "sweep's time-domain verdict for the band (`non_periodic_periods`) has the unloaded impact type the "
        "time domain from rest shows.",
        "",
        f"Sweep: status {s['status']}; bifurcations of the T-branch: "
        + (", ".join(f"{b['type']} at {b['rpm']:.1f}" for b in s["bifurcations"]) or "none")
        + ".",
        "",
    ]
    for b in s["period_doubled"]:
        lines.append(
            f"Period-doubled branch {b['branch']}: from the period doubling at {b['from_rpm']:.1f} r/min, "
            f"{b['points']} points, {b['status']} ({b['message']}); unloaded rattle "
            + (
                ", ".join(f"{x['rpm_from']:.1f}-{x['rpm_to']:.1f} {x['impact']}" for x in b["rattle"]["unloaded"])
                or "none"
            )
            + "; stable "
            + (", ".join(f"{x['rpm_from']:.1f}-{x['rpm_to']:.1f}" for x in b["stable"]) or "nowhere")
            + "; spot checks: "
            + (
                ", ".join(
                    f"{c['rpm']:.0f} r/min {'agree' if c['agree'] and c['impact_agree'] else 'differ'}"
                    for c in b["spot_checks"]
                )
                or "none"
            )
            + "."
        )
    lines += [
        "",
        "| r/min | HB responses (source: stable?, unloaded impact) | HB attractor(s) | TD period multiple | "
        "TD unloaded impact | TD periods | agree |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        hb = "; ".join(
            f"{x['source']}: {'stable' if x['stable'] else 'unstable'}, {x['impact']['unloaded']}" for x in r["hb"]
        )
        t, c = r["rest"], r["confirmed"]
        nu = t["period_multiple"] if t["period_multiple"] is not None else f"not periodic ({t['status']})"
        periods = f"{t['periods_simulated']}"
        if c is not None:
            cnu = c["period_multiple"] if c["periodic"] else f"not periodic in {c['periods_simulated']}"
            nu = f"{nu}; continued to 1e-6: {cnu}"
            periods += f" + {c['periods_simulated']}"
        agree = {True: "yes", False: "**no**", None: "(no verdict)"}[r["agree"]]
        for o in r["others"]:
            onu = o["period_multiple"] if o["period_multiple"] is not None else "not periodic"
            nu = f"{nu}; from {o['start_rpm']:.0f}: {onu}"
        imp = r["rest"]["metrics"].get("unloaded", {}).get("impact", "?")
        if c is not None and c["periodic"]:
            imp += f"; continued: {r['td_impact'][1]}"
        imp += "".join(
            f"; from {o['start_rpm']:.0f}: {o['metrics'].get('unloaded', {}).get('impact', '?')}" for o in r["others"]
        )
        if r["n_stable"] > 1:
            agree += f" (time domain reached {len(r['reached'])} of {r['n_stable']})"
        lines.append(f"| {r['rpm']:.0f} | {hb} | {r['verdict']} | {nu} | {imp} | {periods} | {agree} |")
    n_yes = sum(r["agree"] is True for r in rows)
    n_no = sum(r["agree"] is False for r in rows)
    n_none = sum(r["agree"] is None for r in rows)
    n_td = sum(r["n_stable"] == 0 and r["agree"] is not None for r in rows)
    lines += [
        "",
        f"Agree at {n_yes} of {len(rows)} speeds; differ at {n_no}; no verdict at {n_none}. At {n_td} of the "
        "speeds no traced response is stable and the map's answer is the sweep's own time-domain verdict of "
        f"that band ({NON_PERIODIC_PERIODS} periods from the unstable T-orbit, one run per stretch of at most 100 r/min), compared "
        "on the unloaded impact type only.",
        "",
    ]
    if any(r["confirmed"] is not None for r in rows):
        lines += [
            "A run from rest judged periodic to 1e-3 can hide a period-2 component below that tolerance (just past "
            "a period doubling the doubled orbit is that close to the T-orbit). So at every speed within "
            f"{CONFIRM_NEAR_DOUBLING:.0f} r/min of a period doubling located on the T-branch, and at every speed "
            "where HB has stable responses but none with the run's period multiple, the run is continued from its last window to "
            f"the tolerance {CONFIRM_SETTINGS['periodicity_tol']:g} (up to {CONFIRM_SETTINGS['max_periods']} "
            "periods; `continued to 1e-6`). Where it is periodic there, its period multiple and impacts are "
            "the time domain's verdict. Where it is not, the verdict stays the run from rest.",
            "",
        ]
    if any(r["others"] for r in rows):
        lines += [
            "Where HB has more than one stable response (past a fold), the time domain also starts on "
            "the state the run from rest settled on at each neighbouring checked speed (`from R`: a "
            "run-up from below, a run-down from above); agree then means every run settles on a "
            "stable HB response, and the count says how many of them some run reached.",
            "",
        ]
    out = HERE / f"attractor_checks_{name}.md"
    out.write_text("\n".join(lines) + "\n")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="B-coast")
    ap.add_argument("--rpm", default="2800:3800", metavar="LO:HI")
    ap.add_argument("--step", type=float, default=100.0)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    lo, hi = (float(x) for x in a.rpm.split(":"))
    speeds = [float(x) for x in np.arange(lo, hi + 1e-9, a.step)]
    for case in a.case.split(","):
        check_case(case, lo, hi, speeds, a.step, a.workers)


def check_case(case: str, lo: float, hi: float, speeds: list[float], step: float, workers: int) -> None:
    """The table of one case: the time domain from rest at every speed (on the pool, while the
    sweep runs), then, at the speeds with coexisting HB responses, from the neighbours' attractors."""
    with ProcessPoolExecutor(max_workers=workers, initializer=limit_worker_threads) as pool:
        futures = [pool.submit(td_from_rest, case, r) for r in speeds]
        ds = load_sweep(load_vehicle(), case, (lo, hi))
        tds = [f.result() for f in futures]
        by_rpm = {t["rpm"]: t for t in tds}
        later = {}
        for r in coexisting_speeds(ds, speeds):
            for nb in (r - step, r + step):
                t = by_rpm.get(nb)
                if t is not None and t.get("state"):
                    later.setdefault(r, []).append((nb, pool.submit(td_from_neighbour, case, r, t)))
        cont = {r: pool.submit(td_confirmed, case, r, by_rpm[r]) for r in confirm_speeds(ds, tds)}
        others = {r: [{**f.result(), "start_rpm": nb} for nb, f in fs] for r, fs in later.items()}
        confirmed = {r: f.result() for r, f in cont.items()}
    rows = [row(ds, t, others.get(t["rpm"]), confirmed.get(t["rpm"])) for t in tds]
    options = {"case": case, "rpm": [lo, hi], "step": step, **TD_SETTINGS, "confirm": CONFIRM_SETTINGS}
    print(write_report(case, (lo, hi), ds, rows, options).read_text(), flush=True)


if __name__ == "__main__":
    main()
