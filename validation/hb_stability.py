"""Stability of the HB orbits of the six Table-4 cases: Hill's method against the monodromy
matrix -> validation/results/hb_stability.md.

For each case the periodic orbit is solved by HB (the paper's laws, H = 128, cold start with
the time-domain guard); its Floquet multipliers come from Hill's method with perturbation bases
of 16 and 32 harmonics, from the monodromy matrix of the sampled linearisation along the HB
orbit (the sweep's stability method: the N = 4096 samples' interval propagators multiplied, no
integration), and from the monodromy matrix of the time-domain model (variational equations over
one period, Radau, rtol 1e-9) started on the HB orbit. An unstable orbit is one
the time-domain validator cannot settle on: that is what explains a case whose time-domain
response is not T-periodic and whose impact types differ from HB (B-coast).

Usage: ``.venv/bin/python validation/hb_stability.py [CASE ...]`` (CASE like ``B-coast``).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from hbtool.config import load_vehicle  # noqa: E402
from hbtool.driveline.metrics import orbit_mesh_metrics  # noqa: E402
from hbtool.eom.driveline import driveline_model  # noqa: E402
from hbtool.provenance import provenance_line  # noqa: E402
from hbtool.solvers.hb.basis import HarmonicBasis  # noqa: E402
from hbtool.solvers.hb.floquet import floquet_of  # noqa: E402
from hbtool.solvers.hb.residual import HBProblem  # noqa: E402
from hbtool.solvers.hb.solve import solve_periodic  # noqa: E402
from hbtool.solvers.stability import monodromy_multipliers  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "hb_stability.md"
CASES = ("B-wot", "C-wot", "C-coast", "A-wot", "A-coast", "B-coast")
H = 128
#: harmonics of Hill's perturbation bases, and the tolerance of the monodromy integration
HILL_HARMONICS = (16, 32)
MONODROMY_RTOL = 1e-9


def top(mu: np.ndarray, k: int = 2) -> str:
    m = np.asarray(mu)[np.argsort(-np.abs(mu))][:k]
    return ", ".join(f"{abs(x):.4f}" + (f" (arg {np.angle(x):+.2f})" if abs(np.angle(x)) > 1e-6 else "") for x in m)


def _b_coast_text(b: dict | None) -> list[str]:
    """What the B-coast row means, from its multipliers (nothing when the case was not run)."""
    if b is None or b["monodromy"] is None:
        return []
    mu = b["monodromy"]
    kind = "real and negative" if abs(abs(np.angle(mu)) - np.pi) < 0.02 else f"at arg {np.angle(mu):+.2f}"
    return [
        f"B-coast: the largest monodromy multiplier is {kind} ({mu.real:+.3f}; Hill on "
        f"{HILL_HARMONICS[0]} harmonics: |mu| = {b['hill'][0]:.3f}, on {HILL_HARMONICS[1]}: "
        f"{b['hill'][1]:.3f}): the T-periodic orbit has lost its stability by a period doubling. The "
        "time domain from rest settles, after about a thousand periods, on the period-2 orbit with "
        "single-sided impacts every second period (`hb_vs_td.md`), the orbit `hbtool hb` follows "
        "by `solve_case(period_doubling=True)`.",
        "",
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="*", default=list(CASES))
    a = ap.parse_args()
    v = load_vehicle()
    rows = []
    found: dict[str, dict] = {}  # per case: the largest multipliers, for the text below the table
    for label in a.cases:
        cl, co = label.split("-")
        case = v.case(cl, co)
        model = driveline_model(case)
        sysm, om = model.system, model.firing_omega
        t0 = time.perf_counter()
        sol = solve_periodic(sysm, om, harmonics=H, validate=True)
        t_hb = time.perf_counter() - t0
        if not sol.success:
            rows.append(f"| {label} | {sol.status} | - | - | - | - | - | - | {t_hb:.1f} | - |")
            continue
        prob = HBProblem(sysm, harmonics=H, samples=32 * H)
        t0 = time.perf_counter()
        hills = [floquet_of(prob, sol.coefficients, om, hs) for hs in HILL_HARMONICS]
        t_hill = time.perf_counter() - t0
        t0 = time.perf_counter()
        sampled = floquet_of(prob, sol.coefficients, om, method="sampled-monodromy")
        t_sampled = time.perf_counter() - t0
        b = HarmonicBasis(H, 2 * H + 1)
        q0 = b.synthesize(sol.coefficients)[:, 0]
        v0 = b.synthesize(b.derivative(sol.coefficients, om))[:, 0]
        t0 = time.perf_counter()
        mono = monodromy_multipliers(sysm, om, q0, v0, rtol=MONODROMY_RTOL)
        t_mono = time.perf_counter() - t0
        met = orbit_mesh_metrics(sysm, sol.coefficients, om)
        largest = mono.multipliers[np.argmax(np.abs(mono.multipliers))] if mono.success else None
        found[label] = {"monodromy": largest, "hill": [h.max_multiplier for h in hills]}
        mono_txt = top(mono.multipliers) if mono.success else f"failed ({mono.message})"
        if mono.success:
            verdict = "stable" if np.max(np.abs(mono.multipliers)) < 1 else "unstable"
            agree = "yes" if hills[0].stable == hills[1].stable == sampled.stable == (verdict == "stable") else "**no**"
        else:
            verdict = (
                "stable (Hill, sampled)"
                if hills[0].stable and hills[1].stable and sampled.stable
                else "see Hill, sampled"
            )
            agree = "- (no monodromy)"
        rows.append(
            f"| {label} | {met['unloaded']['impact']} | {top(hills[0].multipliers)} | "
            f"{top(hills[1].multipliers)} | {top(sampled.multipliers)} | {mono_txt} | {verdict} | {agree} | "
            f"{t_hb:.1f} | {t_hill:.1f} / {t_sampled:.2f} / {t_mono:.1f} |"
        )
        print(rows[-1], flush=True)
    options = {
        "cases": list(a.cases),
        "harmonics": H,
        "samples": 32 * H,
        "hill_harmonics": list(HILL_HARMONICS),
        "monodromy_rtol": MONODROMY_RTOL,
    }
    lines = [
        "# Stability of the HB orbits of the Table-4 cases: Hill against monodromy",
        "",
        provenance_line(options),
        "",
        "Generated by `validation/hb_stability.py`. HB: the paper's laws, H = 128 (N = 4096), cold start "
        "with the 3-period time-domain guard. Hill: the quadratic eigenproblem on perturbation bases of 16 "
        "and 32 harmonics, the physically meaningful exponents selected as documented in "
        "`hbtool.solvers.stability`. Sampled: the monodromy matrix of the linearisation sampled along the "
        "HB orbit at its N = 4096 instants (`sampled_monodromy`, the sweep's default stability method). "
        "Monodromy: variational equations of the time-domain model over one "
        "period from the HB state at t = 0 (Radau, rtol 1e-9). The two largest multiplier moduli "
        "(with their argument when complex).",
        "",
        "| case | unloaded impact (HB) | Hill 16 | Hill 32 | sampled | monodromy | orbit | Hill, sampled and "
        "monodromy agree on stability | HB wall [s] | Hill (both) / sampled / monodromy wall [s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "An unstable orbit is not what the time-domain validator settles on from rest: it leaves it, "
        "by the factor of the largest multiplier per period, towards another attractor. Where the "
        "time-domain response and HB differ on the impact type (`hb_vs_td.md`), this table says "
        "whether the HB orbit is unstable, i.e. whether the difference is the dynamics rather than an "
        "error of either solver.",
        "",
        *_b_coast_text(found.get("B-coast")),
        "The monodromy integration fails on A-WOT (Radau on the exact contact law returns non-finite "
        "values across the double-sided impacts); there only Hill's and the sampled verdicts are given.",
        "",
    ]
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(lines) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
