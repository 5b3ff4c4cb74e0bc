"""Academic validation of the harmonic-balance solver (issue 4, "Done means").

Writes ``validation/results/hb_academic.md``: linear FRF, Duffing (three frequencies and the
three coexisting branches at w = 1.2), tanh dry friction and a clearance oscillator, each
against an independent time-domain reference computed here with scipy's solve_ivp, with
tables of error versus H.

Time-domain references: the periodic orbit is found by shooting (Newton on the one-period
map y(T) - y(0) = 0 with ``scipy.optimize.fsolve``, each period integrated by DOP853 at
rtol = 1e-12, or event-restarted at the clearance kinks) started from the end of a long
run, or from the HB state for the unstable Duffing branch, which no forward run can reach.
A shooting fixed point is a time-domain solution whatever its starting point; its accuracy
is that of the integrator, not of HB.

Run: ``.venv/bin/python validation/hb_benchmarks.py`` (about a minute).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402
from scipy.optimize import fsolve  # noqa: E402

from hbtool.eom.elements import Backlash, CubicSpring, TanhFriction  # noqa: E402
from hbtool.eom.system import HarmonicExcitation, MechanicalSystem  # noqa: E402
from hbtool.provenance import provenance_line  # noqa: E402
from hbtool.solvers.hb.basis import HarmonicBasis  # noqa: E402
from hbtool.solvers.hb.convergence import converge_harmonics  # noqa: E402
from hbtool.solvers.hb.solve import solve_periodic  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "hb_academic.md"
GRID = 4096  # common time grid for amplitudes: both solvers are compared on the same samples
#: tolerances of the DOP853 time-domain references
TD_RTOL, TD_ATOL = 1e-12, 1e-13


def sdof(c: float, k: float, element, force: float) -> MechanicalSystem:
    exc = HarmonicExcitation(np.zeros(1), np.array([[force]]), np.zeros((1, 1)))
    return MechanicalSystem(np.eye(1), np.array([[c]]), np.array([[k]]), (element,), exc)


def td_rhs(system: MechanicalSystem, omega: float):
    def rhs(t, y):
        q, v = y[:1], y[1:]
        f, _, _ = system.elements[0].law(q, v)
        a = system.excitation.cos[0, 0] * np.cos(omega * t) - system.damping[0, 0] * v - system.stiffness[0, 0] * q - f
        return np.concatenate([v, a])

    return rhs


def integrate(system, omega, y0, t_span, t_eval=None, events=None):
    rhs = td_rhs(system, omega)
    if events is None:
        return solve_ivp(rhs, t_span, y0, method="DOP853", rtol=TD_RTOL, atol=TD_ATOL, t_eval=t_eval)
    # restart at every kink of a piecewise law so that the integrator never steps across one
    t0, y, ts, ys = t_span[0], np.asarray(y0, float), [], []
    evs = [lambda t, y, g=g: y[0] - g for g in events]
    for e in evs:
        e.terminal = True
    while t0 < t_span[1] - 1e-14:
        sol = solve_ivp(
            rhs, (t0, t_span[1]), y, method="DOP853", rtol=TD_RTOL, atol=TD_ATOL, events=evs, dense_output=True
        )
        t1 = sol.t[-1]
        if t_eval is not None:
            sel = t_eval[(t_eval >= t0) & (t_eval <= t1)]
            if sel.size:
                ts.append(sel)
                ys.append(sol.sol(sel))
        y = sol.y[:, -1].copy()
        if t1 <= t0 + 1e-12:  # sitting on an event: step past it
            y = sol.sol(t0 + 1e-9) if sol.sol is not None else y
            t1 = t0 + 1e-9
        t0 = t1

    class R:
        pass

    r = R()
    r.y = np.concatenate(ys, axis=1) if ys else None
    r.t = np.concatenate(ts) if ts else None
    r.end = y
    return r


def period_map(system, omega, events=None):
    T = 2 * np.pi / omega

    def f(y0):
        sol = integrate(system, omega, y0, (0.0, T), events=events)
        end = sol.end if events is not None else sol.y[:, -1]
        return end - y0

    return f


def td_orbit(system, omega, y_guess, events=None):
    """Shooting fixed point and its samples on the common grid."""
    y0, info, ier, msg = fsolve(period_map(system, omega, events), y_guess, xtol=1e-13, full_output=True)
    T = 2 * np.pi / omega
    tg = np.arange(GRID) * T / GRID
    sol = integrate(system, omega, y0, (0.0, T), t_eval=tg, events=events)
    res = float(np.max(np.abs(info["fvec"])))
    return y0, sol.y[0], res


def long_run_end(system, omega, periods, y0=(0.0, 0.0), events=None):
    T = 2 * np.pi / omega
    sol = integrate(system, omega, np.array(y0, float), (0.0, periods * T), events=events)
    return sol.end if events is not None else sol.y[:, -1]


def hb_samples(sol) -> np.ndarray:
    b = HarmonicBasis(sol.harmonics, max(GRID, 2 * sol.harmonics + 1))
    return b.synthesize(sol.coefficients[0])


def amp(x: np.ndarray) -> float:
    """Half the peak-to-peak range (independent of the mean, which a clearance leaves free)."""
    return float(0.5 * (np.max(x) - np.min(x)))


def duffing_branches(om: float, c: float = 0.05, a3: float = 0.1, f: float = 0.18) -> list[np.ndarray]:
    """Single-harmonic Duffing solutions q = a cos + b sin (the HB initial guesses).

    With A^2 = a^2 + b^2: ((1 - w^2) + 3/4 a3 A^2)^2 A^2 + (c w)^2 A^2 = f^2, a cubic in A^2.
    """
    k = 1 - om**2
    e = 0.75 * a3
    roots = np.roots([e**2, 2 * k * e, k**2 + (c * om) ** 2, -(f**2)])
    out = []
    for r in sorted(x.real for x in roots if abs(x.imag) < 1e-9 and x.real > 0):
        s = k + e * r
        mat = np.array([[s, c * om], [-c * om, s]])
        a, b = np.linalg.solve(mat, [f, 0.0])
        out.append(np.array([[0.0, a, b]]))
    return out


def guess(a: float, b: float = 0.0) -> np.ndarray:
    return np.array([[0.0, a, b]])


def table(rows, header) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(x) for x in r) + " |" for r in rows]
    return out


def linear_section() -> list[str]:
    m = np.array([[2.0, 0.3], [0.3, 1.0]])
    k = np.array([[3.0, -1.0], [-1.0, 1.5]])
    c = 0.02 * k + 0.01 * m
    exc = HarmonicExcitation(
        np.array([0.2, -0.1]),
        np.array([[1.0, 0.0], [0.0, 0.3], [0.1, 0.1]]),
        np.array([[0.0, 0.5], [0.2, 0.0], [0.0, 0.0]]),
    )
    sysm = MechanicalSystem(m, c, k, (CubicSpring(np.array([1.0, 0.0]), 0.0),), exc)
    rows = []
    for om in (0.3, 0.9, 1.7):
        sol = solve_periodic(sysm, om, harmonics=5, tol=1e-13)
        err = abs(sol.coefficients[:, 0] - np.linalg.solve(k, exc.mean)).max() / abs(np.linalg.solve(k, exc.mean)).max()
        for h in (1, 2, 3):
            z = k - (h * om) ** 2 * m + 1j * h * om * c
            ref = np.linalg.solve(z, exc.cos[h - 1] - 1j * exc.sin[h - 1])
            got = sol.coefficients[:, 2 * h - 1] - 1j * sol.coefficients[:, 2 * h]
            err = max(err, abs(got - ref).max() / abs(ref).max())
        rows.append((om, sol.status, f"{err:.1e}"))
    return (
        [
            "## Linear 2-DOF system, three forced harmonics plus a static load",
            "",
            "HB (H = 5, zero-coefficient element so that condensation is exercised) against the analytic "
            "FRF (K - (k w)^2 M + i k w C)^-1 F_k, k = 0..3.",
            "",
        ]
        + table(rows, ["w", "status", "max relative error"])
        + [""]
    )


def duffing_section() -> list[str]:
    sysm = sdof(0.05, 1.0, CubicSpring(np.ones(1), 0.1), 0.18)
    br = duffing_branches(1.2)
    assert len(br) == 3, "three coexisting single-harmonic branches expected at w = 1.2"
    cases = [
        (0.8, "from rest", guess(0.0)),
        (1.0, "from rest", guess(0.0)),
        (1.4, "from rest", guess(0.0)),
        (1.2, "low branch", br[0]),
        (1.2, "middle branch", br[1]),
        (1.2, "high branch", br[2]),
    ]
    hs = (1, 3, 5, 7, 9, 11, 13, 15)
    rows, conv = [], []
    for om, label, g in cases:
        t0 = time.perf_counter()
        ref_sol = solve_periodic(sysm, om, harmonics=25, initial=g, tol=1e-12)
        tb = time.perf_counter() - t0
        y_hb = np.array(
            [
                hb_samples(ref_sol)[0],
                HarmonicBasis(25, 51).synthesize(HarmonicBasis(25, 51).derivative(ref_sol.coefficients[0], om))[0],
            ]
        )
        if label == "middle branch":
            y_guess, how = y_hb, "shooting from the HB state (unstable orbit)"
        else:
            y_guess = (
                long_run_end(sysm, om, 400, y0=y_hb * (1 + 1e-3))
                if label != "from rest"
                else long_run_end(sysm, om, 400)
            )
            how = "shooting from the end of a 400-period run" + (
                " from rest" if label == "from rest" else " started 0.1 % off the HB state"
            )
        t0 = time.perf_counter()
        y0, q_td, res = td_orbit(sysm, om, y_guess)
        tt = time.perf_counter() - t0
        a_td = amp(q_td)
        errs = []
        for h in hs:
            s = solve_periodic(sysm, om, harmonics=h, initial=ref_sol.coefficients, tol=1e-12)
            errs.append(abs(amp(hb_samples(s)) - a_td) / a_td if s.success else float("nan"))
        a_hb = amp(hb_samples(ref_sol))
        rows.append(
            (
                om,
                label,
                f"{a_td:.8f}",
                f"{a_hb:.8f}",
                f"{abs(a_hb - a_td) / a_td:.1e}",
                ref_sol.status,
                f"{tb * 1e3:.0f}",
                f"{tt * 1e3:.0f}",
                how,
                f"{res:.0e}",
            )
        )
        conv.append([om, label] + [f"{e:.1e}" for e in errs])
    out = [
        "## Duffing oscillator q'' + 0.05 q' + q + 0.1 q^3 = 0.18 cos(w t)",
        "",
        "Amplitude = half the peak-to-peak range of q(t) on a common 4096-point grid of one period. HB at H = 25 (N = 4H+1 rounded to a "
        "fast FFT length: exact AFT). The branch at w = 1.2 is selected by the initial guess of HB "
        "(the three roots of the single-harmonic amplitude equation); 'from rest': HB from a zero guess; the time-domain orbit on the same branch is found by shooting.",
        "",
    ]
    out += table(
        rows,
        [
            "w",
            "branch",
            "TD amplitude",
            "HB amplitude",
            "rel. error",
            "HB status",
            "HB ms",
            "TD ms",
            "TD reference",
            "shooting residual",
        ],
    )
    out += [
        "",
        "Relative amplitude error against the time-domain orbit versus H (exponential decay until the "
        "time-domain accuracy floor ~1e-10 is reached):",
        "",
    ]
    out += table(conv, ["w", "branch"] + [f"H={h}" for h in hs])
    return out + [""]


def friction_section() -> list[str]:
    sysm = sdof(0.02, 1.0, TanhFriction(np.ones(1), 0.05, 0.01), 0.1)
    rows, conv_rows = [], []
    for om in (0.9, 1.0, 1.1):
        t0 = time.perf_counter()
        cc = converge_harmonics(
            sysm, om, output=lambda s: amp(hb_samples(s)), rtol=1e-3, harmonics=(4, 8, 16, 32, 64), initial=guess(0.5)
        )
        tb = time.perf_counter() - t0
        y_end = long_run_end(sysm, om, 300)
        y0, q_td, res = td_orbit(sysm, om, y_end)
        a_td = amp(q_td)
        sol = cc.solution
        a_hb = amp(hb_samples(sol))
        rows.append(
            (
                om,
                f"{a_td:.6f}",
                f"{a_hb:.6f}",
                f"{abs(a_hb - a_td) / a_td * 100:.3f} %",
                cc.success,
                sol.harmonics,
                sol.samples,
                f"{tb:.2f}",
            )
        )
        conv_rows.append([om] + [f"H={h}: {abs(v - a_td) / a_td:.1e}" for h, v in zip(cc.harmonics_tried, cc.outputs)])
    out = [
        "## Dry friction q'' + 0.02 q' + q + 0.05 tanh(q'/0.01) = 0.1 cos(w t)",
        "",
        "Convergence control: H doubled from 4 until the amplitude changes by less than 0.1 % between two "
        "levels; N from the sampling rule for nonsmooth laws (next power of two >= 16 H). TD: shooting from the "
        "end of a 300-period DOP853 run from rest.",
        "",
    ]
    out += table(rows, ["w", "TD amplitude", "HB amplitude", "rel. error", "converged", "H needed", "N", "HB s"])
    out += ["", "Error of each level against the time domain:", ""]
    out += ["- w = " + " ; ".join(str(x) for x in r) for r in conv_rows]
    return out + [""]


def clearance_section() -> list[str]:
    sysm = sdof(0.1, 0.0, Backlash(np.ones(1), 1.0, 0.5), 0.5)
    hs = (4, 8, 16, 32, 64, 128)
    rows, conv = [], []
    for om in (0.8, 1.0, 1.2):
        t0 = time.perf_counter()
        cc = converge_harmonics(
            sysm, om, output=lambda s: amp(hb_samples(s)), rtol=2e-3, harmonics=hs, initial=guess(1.0)
        )
        tb = time.perf_counter() - t0
        y_end = long_run_end(sysm, om, 150, events=(0.5, -0.5))
        y0, q_td, res = td_orbit(sysm, om, y_end, events=(0.5, -0.5))
        a_td = amp(q_td)
        sol = cc.solution
        a_hb = amp(hb_samples(sol))
        errs = [abs(v - a_td) / a_td for v in cc.outputs]
        rows.append(
            (
                om,
                f"{a_td:.6f}",
                f"{a_hb:.6f}",
                f"{abs(a_hb - a_td) / a_td * 100:.3f} %",
                cc.success,
                sol.harmonics,
                sol.samples,
                f"{tb:.2f}",
                f"{res:.0e}",
            )
        )
        # rate: slope of log(error) against log(H) over the levels tried
        hh = np.array(cc.harmonics_tried, float)
        ee = np.array(errs)
        ok = ee > 0
        rate = np.polyfit(np.log(hh[ok]), np.log(ee[ok]), 1)[0] if ok.sum() >= 2 else float("nan")
        conv.append([om] + [f"{e:.1e}" for e in errs] + [""] * (len(hs) - len(errs)) + [f"{rate:.2f}"])
    out = [
        "## Clearance q'' + 0.1 q' + g(q) = 0.5 cos(w t), g = q - 0.5 sign(q) for |q| > 0.5, 0 inside",
        "",
        "The exact piecewise-linear law (Backlash, gap 0.5). Convergence control: H doubled from 4 until the "
        "amplitude changes by less than 0.2 %. TD: event-restarted DOP853 (no step across a kink), shooting "
        "from the end of a 150-period run from rest.",
        "",
    ]
    out += table(
        rows,
        ["w", "TD amplitude", "HB amplitude", "rel. error", "converged", "H needed", "N", "HB s", "shooting residual"],
    )
    out += [
        "",
        "Error against the time domain versus H (convergence-control levels only), and the fitted "
        "algebraic rate p (error ~ H^p). At w = 1.0 and 1.2 the steady orbit does not touch the stops "
        "(half-range < 0.5: the free oscillator 0.5/|1 - w^2 + 0.1 i w| fits inside the clearance, with a "
        "mean that no force fixes), so the law is linear (zero) on the orbit and H = 8 is already exact; "
        "those two points say nothing about the nonsmooth rate.",
        "",
    ]
    out += table(conv, ["w"] + [f"H={h}" for h in hs] + ["p"])
    # the rate of the nonsmooth law, on contact orbits, over a fixed H sequence
    rate_rows = []
    for om in (0.5, 0.8):
        y_end = long_run_end(sysm, om, 150, events=(0.5, -0.5))
        _, q_td, _ = td_orbit(sysm, om, y_end, events=(0.5, -0.5))
        a_td = amp(q_td)
        g = guess(1.0)
        errs = []
        for h in hs:
            s_h = solve_periodic(sysm, om, harmonics=h, initial=g)
            if s_h.success:
                g = s_h.coefficients
            errs.append(abs(amp(hb_samples(s_h)) - a_td) / a_td if s_h.success else float("nan"))
        ee = np.array(errs)
        ok = np.isfinite(ee) & (ee > 0)
        p = np.polyfit(np.log(np.array(hs, float)[ok]), np.log(ee[ok]), 1)[0] if ok.sum() >= 2 else float("nan")
        rate_rows.append([om, f"{a_td:.6f}"] + [f"{e:.1e}" for e in errs] + [f"{p:.2f}"])
    out += [
        "",
        "Convergence rate of the exact clearance law on orbits with contact (every H solved, warm-started "
        "from the previous level):",
        "",
    ]
    out += table(rate_rows, ["w", "TD amplitude"] + [f"H={h}" for h in hs] + ["p"])
    return out + [""]


def main() -> None:
    t0 = time.perf_counter()
    lines = [
        "# Harmonic balance: academic validation",
        "",
        provenance_line({"grid": GRID, "td_rtol": TD_RTOL, "td_atol": TD_ATOL}),
        "",
        "Generated by `validation/hb_benchmarks.py`; every time-domain reference is computed there with "
        "scipy (independent of hbtool's solvers).",
        "",
    ]
    for sec in (linear_section, duffing_section, friction_section, clearance_section):
        lines += sec()
        print(sec.__name__, f"{time.perf_counter() - t0:.1f} s", flush=True)
    lines.append(f"Total run time {time.perf_counter() - t0:.0f} s.")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(lines) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
