"""HB against the time-domain validator on the six driveline cases of Table 4.

Writes ``validation/results/hb_vs_td.md``. Per case: the time-domain steady state
(:func:`hbtool.solvers.timedomain.simulate_steady_state`, default settings: LSODA with the
exact Jacobian, periodicity 1e-4), and HB from a cold start with convergence control in H
(:func:`hbtool.driveline.hb.solve_case`, levels 32, 64, 128, 256; P-P deflections within
0.5 % and P-P accelerations within 3 % between two levels, same impact types), validated by
a 3-period time-domain run on the HB orbit. Both wall times are measured in this run.

Usage: ``.venv/bin/python validation/hb_driveline.py [--td-cache DIR] [CASE ...]`` with
CASE like ``A-wot``. The cache (npz + json per case) only avoids recomputing the time-domain
references between runs; its files are keyed by the case and the hash of the code that
computes them (``<case>_<hash>.json``), so a change to that code recomputes them, and each
JSON records its provenance (a record made with other settings is recomputed too). Delete it
to remeasure.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from hbtool.config import load_vehicle  # noqa: E402
from hbtool.driveline.hb import DRIVELINE_LEVELS, hb_metrics, solve_case  # noqa: E402
from hbtool.driveline.metrics import window_metrics  # noqa: E402
from hbtool.eom.driveline import driveline_model  # noqa: E402
from hbtool.model.reference import TABLE4  # noqa: E402
from hbtool.provenance import code_hash, provenance, provenance_line  # noqa: E402
from hbtool.solvers.hb.basis import HarmonicBasis  # noqa: E402
from hbtool.solvers.hb.solve import solve_periodic  # noqa: E402
from hbtool.solvers.timedomain import simulate_steady_state  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "hb_vs_td.md"
CASES = ("B-wot", "C-wot", "C-coast", "A-wot", "A-coast", "B-coast")
PAPER = {f"{c}-{k}": v for (c, k), v in TABLE4.items()}


TD_MAX_PERIODS = 2400
#: the package modules the time-domain references depend on: their hash is part of the cache
#: key, so a change to the solver, the model or the configuration recomputes them (a change
#: to HB does not: they are the independent reference)
# the vehicle's configuration files, not the built-in study's (hbtool/config/study.toml): a
# change of the study's solver or options must not invalidate hours of time-domain runs
TD_CODE = ("solvers/timedomain", "solvers/metrics.py", "eom", "model", "config/default.toml", "config/__init__.py",
           "config/problem.py", "driveline/metrics.py")  # fmt: skip


def cache_file(cache: Path, label: str, suffix: str) -> Path:
    """The cache file of case ``label`` (``suffix``: ``".json"``, ``".npz"``, ``"_tight.json"``),
    named by the hash of the code in TD_CODE."""
    return cache / f"{label}_{code_hash(*TD_CODE)}{suffix}"


def cached(path: Path, settings: dict) -> dict | None:
    """The record at ``path`` when it was computed with ``settings`` (the file name holds the
    case and the code hash, not the script's settings: those are checked against the record)."""
    if not path.exists():
        return None
    d = json.loads(path.read_text())
    options = (d.get("provenance") or {}).get("options") or {}
    if any(options.get(k) != v for k, v in settings.items()):
        return None
    d["cached"] = True
    return d


def time_domain(case, label: str, cache: Path | None) -> dict:
    settings = {"max_periods": TD_MAX_PERIODS}
    d = cached(cache_file(cache, label, ".json"), settings) if cache is not None else None
    if d is not None:
        return d
    model = driveline_model(case)
    # up to 2400 periods: B-coast settles on its period-2 orbit only after ~1000
    r = simulate_steady_state(model.system, model.firing_omega, **settings)
    met = window_metrics(model.system, r)
    d = {
        "status": r.status,
        "success": r.success,
        "message": r.message,
        "period_multiple": r.period_multiple,
        "periods": r.periods_simulated,
        "wall": r.wall_time_s,
        "metrics": met,
        "cached": False,
        "provenance": provenance({"case": label, **settings}),
    }
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
        np.savez(cache_file(cache, label, ".npz"), t=r.t, q=r.q, qdot=r.qdot, qddot=r.qddot)
        cache_file(cache, label, ".json").write_text(json.dumps(d, indent=1))
    return d


#: Tolerances of the tight time-domain reference (integration, periodicity test): the
#: validator's defaults (1e-7, 1e-3) leave B-coast's unloaded P-P acceleration 26 % low (its
#: pair separates by only ~7 nm per response period, so the impact speed is set by nm of the
#: orbit); rtol 1e-9 and 1e-10 agree to 0.3 % there.
TIGHT_RTOL = 1e-10
TIGHT_PERIODICITY = 1e-6
#: H multiples (of the accepted level) of the H study run where HB's P-P acceleration is
#: more than 10 % from the tight reference, at N = ``STUDY_SAMPLES``.
STUDY_FACTORS = (3, 4, 6)
STUDY_SAMPLES = 65536


def tight_time_domain(case, label: str, cache: Path | None, compute: bool = True) -> dict:
    """The validator's steady state continued with tight tolerances (independent of HB: it
    starts from the validator's own end state at a period boundary); with ``compute=False``
    only a cached one (else an empty record: the case gets no tight row)."""
    settings = {"rtol": TIGHT_RTOL, "periodicity_tol": TIGHT_PERIODICITY, "max_periods": TD_MAX_PERIODS}
    d = cached(cache_file(cache, label, "_tight.json"), settings) if cache is not None else None
    if d is not None:
        return d
    if not compute:
        return {}
    if cache is None or not cache_file(cache, label, ".npz").exists():
        return {}
    model = driveline_model(case)
    z = np.load(cache_file(cache, label, ".npz"))
    period = 2.0 * np.pi / model.firing_omega
    phase = np.mod(z["t"] / period + 1e-9, 1.0)
    j = int(np.argmin(phase))  # first sample of a period in the window
    r = simulate_steady_state(
        model.system,
        model.firing_omega,
        q0=z["q"][:, j],
        qdot0=z["qdot"][:, j],
        **settings,
    )
    met = window_metrics(model.system, r)
    d = {
        "status": r.status,
        "success": r.success,
        "message": r.message,
        "period_multiple": r.period_multiple,
        "periods": r.periods_simulated,
        "wall": r.wall_time_s,
        "metrics": met,
        "cached": False,
        "provenance": provenance({"case": label, "start": "end state of the validator's run", **settings}),
    }
    cache_file(cache, label, "_tight.json").write_text(json.dumps(d, indent=1))
    return d


def h_study(case, sol, tight: dict) -> list[tuple]:
    """HB at STUDY_FACTORS x the accepted H (N = STUDY_SAMPLES), warm-started level to level:
    how the P-P accelerations approach the tight reference."""
    model = driveline_model(case)
    hg = 0.5 * case.driveline.mesh.backlash
    tm = tight["metrics"]
    rows = []
    c = sol.coefficients
    for f in STUDY_FACTORS:
        h = f * sol.harmonics
        t0 = time.perf_counter()
        s = solve_periodic(
            model.system,
            model.firing_omega,
            harmonics=h,
            samples=STUDY_SAMPLES,
            subharmonic=sol.subharmonic,
            initial=c,
            jacobian="auto",
        )
        wall = time.perf_counter() - t0
        if not s.success:
            rows.append((h, STUDY_SAMPLES, s.status, f"{wall:.0f}", "-", "-", "-", "-", "-"))
            continue
        c = s.coefficients
        m = hb_metrics(s, samples=2 * STUDY_SAMPLES)
        rows.append(
            (
                h,
                STUDY_SAMPLES,
                s.status,
                f"{wall:.0f}",
                *(
                    f"{m[k][q]:.4g} ({rel(m[k][q], tm[k][q])})"
                    for q in ("pp_disp", "pp_accel")
                    for k in ("engaged", "unloaded")
                ),
                f"{(m['unloaded']['min_disp'] - hg) * 1e9:+.2f}",
            )
        )
    return rows


def md_table(header: list[str], rows: list[tuple]) -> list[str]:
    """Markdown lines of a table."""
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + [
        "| " + " | ".join(str(x) for x in r) + " |" for r in rows
    ]


def rel(a, b) -> str:
    return f"{100 * (a - b) / b:+.2f} %"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--td-cache", default=None)
    ap.add_argument(
        "--tight",
        default=",".join(CASES),
        help="cases whose tight reference is computed if not cached (the others use a cached one or none)",
    )
    ap.add_argument("cases", nargs="*", default=list(CASES))
    a = ap.parse_args()
    new_tight = set(filter(None, a.tight.split(",")))
    cache = Path(a.td_cache) if a.td_cache else None
    v = load_vehicle()
    rows, details, level_rows, sub_notes, tight_rows, study_rows = [], [], [], [], [], []
    for label in a.cases:
        cl, co = label.split("-")
        case = v.case(cl, co)
        td = time_domain(case, label, cache)
        tight = tight_time_domain(case, label, cache, compute=label in new_tight)
        t0 = time.perf_counter()
        hb = solve_case(case, levels=DRIVELINE_LEVELS, validate=True, period_doubling=True)
        t_hb = time.perf_counter() - t0
        sol = hb.solution
        tm, hm = td.get("metrics", {}), hb.metrics
        print(label, sol.status, sol.harmonics, f"{t_hb:.1f} s", flush=True)
        if tm and hm:
            same = all(tm[k]["impact"] == hm[k]["impact"] for k in ("engaged", "unloaded"))
            rows.append(
                (
                    label,
                    f"{tm['unloaded']['impact']} / {hm['unloaded']['impact']}",
                    "yes" if same else "**no**",
                    f"{tm['engaged']['pp_disp']:.4e} / {hm['engaged']['pp_disp']:.4e} ({rel(hm['engaged']['pp_disp'], tm['engaged']['pp_disp'])})",
                    f"{tm['unloaded']['pp_disp']:.4e} / {hm['unloaded']['pp_disp']:.4e} ({rel(hm['unloaded']['pp_disp'], tm['unloaded']['pp_disp'])})",
                    f"{tm['engaged']['pp_accel']:.4g} / {hm['engaged']['pp_accel']:.4g} ({rel(hm['engaged']['pp_accel'], tm['engaged']['pp_accel'])})",
                    f"{tm['unloaded']['pp_accel']:.4g} / {hm['unloaded']['pp_accel']:.4g} ({rel(hm['unloaded']['pp_accel'], tm['unloaded']['pp_accel'])})",
                    f"{sol.harmonics}" + (f" of omega/{sol.subharmonic}" if sol.subharmonic > 1 else ""),
                    sol.samples,
                    f"{sol.status}{'' if hb.converged_in_h else ' (H not settled)'}",
                    f"{t_hb:.1f}",
                    f"{td['wall']:.1f}",
                    td["status"],
                )
            )
        else:
            rows.append(
                (
                    label,
                    "-",
                    "-",
                    "-",
                    "-",
                    "-",
                    "-",
                    sol.harmonics,
                    sol.samples,
                    sol.status,
                    f"{t_hb:.1f}",
                    f"{td['wall']:.1f}",
                    td["status"],
                )
            )
        if tm and hm and not same and cache is not None and cache_file(cache, label, ".npz").exists():
            # the time-domain response is not T-periodic here: look for a period-2 orbit from the
            # last two periods of the time-domain window (nu = 2, same harmonic density)
            q_td = np.load(cache_file(cache, label, ".npz"))["q"]
            spp = q_td.shape[1] // 4
            h2 = 2 * sol.harmonics
            c2 = HarmonicBasis(h2, 2 * spp).analyze(q_td[:, -2 * spp :])
            model = driveline_model(case)
            t1 = time.perf_counter()
            s2 = solve_periodic(
                model.system, model.firing_omega, harmonics=h2, subharmonic=2, initial=c2, validate=True
            )
            t2 = time.perf_counter() - t1
            m2 = hb_metrics(s2)
            txt = ", ".join(
                f"{k}: P-P disp {m2[k]['pp_disp']:.4e} m ({rel(m2[k]['pp_disp'], tm[k]['pp_disp'])}), "
                f"P-P accel {m2[k]['pp_accel']:.4g} ({rel(m2[k]['pp_accel'], tm[k]['pp_accel'])}), "
                f"{m2[k]['impact']}, {m2[k]['impacts_per_period']:g} impacts/period"
                for k in m2
            )
            sub_notes.append(
                f"- **{label}**, period-2 HB (nu = 2, H = {h2} of omega/2) from the last two periods of the "
                f"time-domain window: Newton {s2.stages[-1].status} (residual {s2.residual:.1e}); "
                f"guard: {s2.status} ({s2.message}); {txt}; {t2:.1f} s."
            )
        tt = tight.get("metrics", {})
        if tt and hm and tm:
            tight_rows.append(
                (
                    label,
                    tight["status"],
                    tight["periods"],
                    f"{tight['wall']:.0f}",
                    *(
                        f"{tt[k][q]:.4g} ({rel(tt[k][q], tm[k][q])})"
                        for q in ("pp_disp", "pp_accel")
                        for k in ("engaged", "unloaded")
                    ),
                    f"{(tt['unloaded']['min_disp'] - 0.5 * case.driveline.mesh.backlash) * 1e9:+.2f}",
                    *(rel(hm[k]["pp_accel"], tt[k]["pp_accel"]) for k in ("engaged", "unloaded")),
                )
            )
            if any(abs(hm[k]["pp_accel"] / tt[k]["pp_accel"] - 1.0) > 0.10 for k in ("engaged", "unloaded")):
                study_rows += [(label, *r) for r in h_study(case, sol, tight)]
        lv = "; ".join(
            f"H={r['harmonics']}: {r['status']} (start {r['start']}), {r['wall_time_s']:.1f} s"
            for r in (lv.record() for lv in hb.levels)
        )
        for r in (lv.record() for lv in hb.levels):
            if r["outputs"] and tm:
                lm = r["outputs"]
                level_rows.append(
                    (
                        label,
                        r["harmonics"],
                        r["samples"],
                        f"{r['wall_time_s']:.1f}",
                        *(rel(lm[k][q], tm[k][q]) for q in ("pp_disp", "pp_accel") for k in ("engaged", "unloaded")),
                        f"{lm['engaged']['impact']} / {lm['unloaded']['impact']}",
                    )
                )
        drift = f"{np.max(sol.validation.endpoint_drift):.1e}" if sol.validation is not None else "n/a"
        details.append(
            f"- **{label}**: {sol.iterations} Newton iterations in "
            f"{len(sol.stages)} stages (last level), levels: {lv}; period-map drift of the HB orbit in "
            f"the 3-period time-domain check: {drift}; TD: {td['message']} ({td['periods']} periods)"
            f"{' [TD from cache]' if td.get('cached') else ''}; paper (engaged / unloaded P-P accel, "
            f"impact): {PAPER[label]}."
        )
    hdr = [
        "case",
        "unloaded impact TD / HB",
        "all impact types equal",
        "engaged P-P disp [m] TD / HB",
        "unloaded P-P disp [m] TD / HB",
        "engaged P-P accel [m/s^2] TD / HB",
        "unloaded P-P accel [m/s^2] TD / HB",
        "H",
        "N",
        "HB status",
        "HB wall [s]",
        "TD wall [s]",
        "TD status",
    ]
    options = {
        "cases": list(a.cases),
        "levels": list(DRIVELINE_LEVELS),
        "td_max_periods": TD_MAX_PERIODS,
        "tight": {"rtol": TIGHT_RTOL, "periodicity_tol": TIGHT_PERIODICITY},
        "study": {"factors": list(STUDY_FACTORS), "samples": STUDY_SAMPLES},
        "td_cache": a.td_cache,
        "tight_computed_for": sorted(new_tight),
    }
    lines = [
        "# HB versus the time-domain validator, six driveline cases",
        "",
        provenance_line(options),
        "",
        "Generated by `validation/hb_driveline.py`. HB: cold start of `solve_periodic(start='auto')` "
        "(homotopy from the static state, time-domain warm-up fallback), convergence control over "
        "H = 32, 64, 128, 256 (P-P deflections within 0.5 %, P-P accelerations within 3 % between two "
        "levels, same impact types), the paper's laws exactly (exact backlash, clutch s_C = 1e3), "
        "accelerations from the equation of motion on the orbit, orbit checked by a 3-period "
        "time-domain run; an accepted orbit that Hill's method finds unstable by period doubling is "
        "followed to the period-2 orbit next to it (`solve_case(period_doubling=True)`: time domain "
        "off the unstable orbit, HB at 2H of omega/2, guard). Time domain up to 2400 periods. "
        "HB wall time includes everything (cold start, all levels, validation, period doubling). "
        "Percentages are HB relative to TD. Machine: 2 cores shared with other jobs, so wall times "
        "are indicative.",
        "",
    ] + md_table(hdr, rows)
    lines += ["", "Error of every solved H level against the time domain (per output: the H an output needs):", ""]
    lines += md_table(
        [
            "case",
            "H",
            "N",
            "level wall [s]",
            "engaged P-P disp",
            "unloaded P-P disp",
            "engaged P-P accel",
            "unloaded P-P accel",
            "impact types",
        ],
        level_rows,
    )
    if tight_rows:
        lines += [
            "",
            f"Tight time-domain reference: the validator's end state (at a period boundary) integrated "
            f"on with rtol {TIGHT_RTOL:g} and periodicity tolerance {TIGHT_PERIODICITY:g} until periodic "
            "(independent of HB). Its metrics (relative to the validator with default tolerances), the "
            "smallest unloaded-mesh deflection minus b/2 (negative: the drive flank separates, by that "
            "many nm), and HB's P-P accelerations relative to it:",
            "",
        ]
        lines += md_table(
            [
                "case",
                "status",
                "periods",
                "wall [s]",
                "engaged P-P disp",
                "unloaded P-P disp",
                "engaged P-P accel",
                "unloaded P-P accel",
                "unloaded margin [nm]",
                "HB engaged P-P accel vs tight",
                "HB unloaded P-P accel vs tight",
            ],
            tight_rows,
        )
        without = [c for c in a.cases if c not in {r[0] for r in tight_rows}]
        if without:
            lines += ["", f"No tight reference in this run for {', '.join(without)} (not computed, none cached)."]
    if study_rows:
        lines += [
            "",
            f"H study where HB's P-P acceleration is more than 10 % from the tight reference: HB at "
            f"{', '.join(str(f) for f in STUDY_FACTORS)} x the accepted H, N = {STUDY_SAMPLES}, warm-started "
            "level to level (values relative to the tight reference):",
            "",
        ]
        lines += md_table(
            [
                "case",
                "H",
                "N",
                "status",
                "wall [s]",
                "engaged P-P disp",
                "unloaded P-P disp",
                "engaged P-P accel",
                "unloaded P-P accel",
                "unloaded margin [nm]",
            ],
            study_rows,
        )
    lines += ["", "Details:", ""] + details + [""]
    if sub_notes:
        lines += ["Cases whose time-domain response is not T-periodic and whose impact types differ:", ""]
        lines += sub_notes + [""]
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(lines) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
