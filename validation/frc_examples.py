"""Validation of HB continuation on the generic examples of issue 5.

Writes ``validation/results/frc_examples.md`` and figures ``validation/results/frc_*.png``:

1. Duffing q'' + 0.05 q' + q + 0.1 q^3 = 0.18 cos(w t), w 0.5 -> 1.6 (H = 9): folds against
   the single-harmonic balance and against the jumps of a time-domain up/down sweep; Hill
   against monodromy multipliers on points of all three branches.
2. 2DOF chain with a unilateral spring (examples/two_dof_unilateral.toml), w 0.8 -> 0.5,
   H = 21, N = 1024: the branch, its folds, period doublings and Neimark-Sacker points, each
   checked by monodromy on the points that bracket it; the folds against the contact
   smoothing width.
3. 2DOF backlash chain (examples/two_dof_backlash.toml), w 0.2 -> 2.0: the branch, and
   time-domain spot checks at 10 frequencies.

Run: ``.venv/bin/python validation/frc_examples.py`` (several minutes).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hbtool.analysis.frc import frequency_response  # noqa: E402
from hbtool.config.problem import load_problem  # noqa: E402
from hbtool.plots.frc import frc_plot  # noqa: E402
from hbtool.plots.style import save_figure  # noqa: E402
from hbtool.provenance import provenance_line  # noqa: E402
from hbtool.solvers.hb.basis import HarmonicBasis  # noqa: E402
from hbtool.solvers.stability import monodromy_multipliers  # noqa: E402
from hbtool.solvers.timedomain import simulate_steady_state  # noqa: E402

OUT = ROOT / "validation" / "results"
EX = ROOT / "examples"
#: the problem files of the three parts (outside the package, so their content is recorded)
EXAMPLES = ("duffing.toml", "two_dof_unilateral.toml", "two_dof_backlash.toml")
#: contact smoothing widths (relative to the gap) of the unilateral chain's fold study
SMOOTHING_WIDTHS = (1e-2, 3e-3, 1e-3)


def state_at_zero(branch, i):
    b = HarmonicBasis(branch.harmonics, 2 * branch.harmonics + 1)
    c = branch.coefficients[i]
    om = branch.omega[i] / branch.subharmonic
    return b.synthesize(c)[:, 0], b.synthesize(b.derivative(c, om))[:, 0]


def with_laws(system, elements):
    return dataclasses.replace(system, elements=tuple(elements)) if elements is not None else system


def half_pp(branch, i, dof=0, samples=512):
    b = HarmonicBasis(branch.harmonics, max(samples, 2 * branch.harmonics + 1))
    x = b.synthesize(branch.coefficients[i][dof])
    return 0.5 * (x.max() - x.min())


def single_harmonic_folds():
    from scipy.optimize import fsolve

    def g(v):
        x, w = v
        k = 1 - w**2 + 0.075 * x
        return [(k**2 + (0.05 * w) ** 2) * x - 0.18**2, k**2 + (0.05 * w) ** 2 + 2 * k * 0.075 * x]

    return sorted(fsolve(g, guess, xtol=1e-12)[1] for guess in ([8.0, 1.27], [1.3, 1.12]))


def duffing(lines):
    system, sweep = load_problem(EX / "duffing.toml")
    t0 = time.perf_counter()
    res = frequency_response(system, sweep)
    t_hb = time.perf_counter() - t0
    br = res.branch
    save_figure(frc_plot(res.dataset), OUT / "frc_duffing.png")
    folds = sorted(p.lam for p in br.special_points if p.kind == "fold")
    sh = single_harmonic_folds()
    lines += [
        "## 1. Duffing oscillator",
        "",
        f"HB (H = {br.harmonics}, N = {br.samples}): {br.message}, {br.lam.size} points, {t_hb:.1f} s.",
        "",
        "| fold | HB H=9 | single-harmonic balance | difference |",
        "|---|---|---|---|",
    ]
    for f_hb, f_sh in zip(folds, sh):
        lines.append(f"| {'lower' if f_hb < 1.2 else 'upper'} | {f_hb:.5f} | {f_sh:.5f} | {f_hb - f_sh:+.2e} |")
    # time-domain up/down sweep with the state carried over
    grid = np.linspace(1.0, 1.35, 36)
    up, down = [], []
    q, v = np.zeros(1), np.zeros(1)
    for w in grid:
        r = simulate_steady_state(system, w, q0=q, qdot0=v, max_period_multiple=1, max_periods=2000)
        q, v = r.q[:, -1], r.qdot[:, -1]
        up.append(0.5 * np.ptp(r.q[0]))
    q, v = np.zeros(1), np.zeros(1)
    for w in grid[::-1]:
        r = simulate_steady_state(system, w, q0=q, qdot0=v, max_period_multiple=1, max_periods=2000)
        q, v = r.q[:, -1], r.qdot[:, -1]
        down.append(0.5 * np.ptp(r.q[0]))
    down = down[::-1]
    jump_up = grid[int(np.argmax(-np.diff(up)))]
    jump_down = grid[int(np.argmax(-np.diff(down))) + 1] if np.any(np.diff(down) < -0.3) else math.nan
    dw = grid[1] - grid[0]
    lines += [
        "",
        f"Time-domain sweep (steps of {dw:.3f} rad/s, state carried over): the upward sweep drops from the "
        f"upper branch between w = {jump_up:.3f} and {jump_up + dw:.3f} (HB upper fold {folds[1]:.4f}); "
        f"the downward sweep jumps up between w = {jump_down - dw:.3f} and {jump_down:.3f} "
        f"(HB lower fold {folds[0]:.4f}).",
        "",
    ]
    ok_up = jump_up <= folds[1] <= jump_up + dw
    ok_down = jump_down - dw <= folds[0] <= jump_down
    lines.append(
        f"Jumps bracket the HB folds: upward {'yes' if ok_up else 'NO'}, downward {'yes' if ok_down else 'NO'}."
    )
    # Hill vs monodromy
    lines += [
        "",
        "| point | w | branch | Hill max abs(mu) | monodromy max abs(mu) | difference | stable (Hill / monodromy) |",
        "|---|---|---|---|---|---|---|",
    ]
    fi = sorted(p.index for p in br.special_points if p.kind == "fold")
    picks = [
        (fi[0] // 2, "lower-frequency stable"),
        ((fi[0] + fi[1]) // 2, "middle"),
        ((fi[1] + br.lam.size) // 2, "upper-frequency stable"),
    ]
    worst = 0.0
    for i, label in picks:
        q0, v0 = state_at_zero(br, i)
        mono = monodromy_multipliers(system, br.omega[i], q0, v0, rtol=1e-11)
        d = abs(br.floquet[i].max_multiplier - mono.max_multiplier)
        worst = max(worst, d)
        lines.append(
            f"| {i} | {br.lam[i]:.4f} | {label} | {br.floquet[i].max_multiplier:.6f} | "
            f"{mono.max_multiplier:.6f} | {d:.1e} | {br.floquet[i].stable} / {mono.stable} |"
        )
    lines += ["", f"Largest Hill-monodromy difference of the leading multiplier: {worst:.1e} (target 1e-3).", ""]


def unilateral(lines):
    system, sweep = load_problem(EX / "two_dof_unilateral.toml")
    t0 = time.perf_counter()
    res = frequency_response(system, sweep)
    t_hb = time.perf_counter() - t0
    br = res.branch
    save_figure(frc_plot(res.dataset), OUT / "frc_unilateral.png")
    lines += [
        "## 2. 2DOF chain with a unilateral spring",
        "",
        f"HB (H = {br.harmonics}, N = {br.samples}, contact law softplus-smoothed over "
        f"{res.contact_smoothing:g} x gap): {br.message}, {br.lam.size} points, "
        f"{br.result.n_rejected} rejected steps, {t_hb:.1f} s.",
        "",
        "| bifurcation | w | bracket | stable before / after (Hill) | stable before / after (monodromy) | "
        "leading multiplier after (Hill / monodromy) |",
        "|---|---|---|---|---|---|",
    ]
    smooth_system = with_laws(system, res.problem.elements)  # monodromy of the same (smoothed) law
    agree = 0
    for p in br.special_points:
        i = p.index
        row = []
        for j in (i, min(i + 1, br.lam.size - 1)):
            q0, v0 = state_at_zero(br, j)
            row.append(monodromy_multipliers(smooth_system, br.omega[j], q0, v0, rtol=1e-9))
        hill = (br.floquet[i].stable, br.floquet[min(i + 1, br.lam.size - 1)].stable)
        mono = (row[0].stable, row[1].stable)
        agree += hill == mono
        lines.append(
            f"| {p.kind} | {p.lam:.5f} | [{p.bracket[0]:.5f}, {p.bracket[1]:.5f}] | {hill[0]} / {hill[1]} | "
            f"{mono[0]} / {mono[1]} | {br.floquet[min(i + 1, br.lam.size - 1)].max_multiplier:.4f} / "
            f"{row[1].max_multiplier:.4f} |"
        )
    lines += [
        "",
        f"Stability verdicts on both sides of each bifurcation agree between Hill and monodromy in "
        f"{agree} of {len(br.special_points)} cases.",
        "",
    ]
    lines += ["Folds against the contact smoothing width (relative to the gap):", "", "| width | folds |", "|---|---|"]
    for width in SMOOTHING_WIDTHS:
        r = frequency_response(system, sweep, contact_smoothing=width, stability=False)
        lines.append(
            f"| {width:g} | {', '.join(f'{p.lam:.5f}' for p in r.branch.special_points if p.kind == 'fold')} "
            f"({r.branch.message}) |"
        )
    lines.append("")


def backlash(lines):
    system, sweep = load_problem(EX / "two_dof_backlash.toml")
    t0 = time.perf_counter()
    res = frequency_response(system, sweep)
    t_hb = time.perf_counter() - t0
    br = res.branch
    save_figure(frc_plot(res.dataset), OUT / "frc_backlash.png")
    lines += [
        "## 3. 2DOF backlash chain",
        "",
        f"HB (H = {br.harmonics}, N = {br.samples}, backlash softplus-smoothed over {res.contact_smoothing:g} x gap): "
        f"{br.message}, {br.lam.size} points, {br.result.n_rejected} rejected steps, {t_hb:.1f} s; bifurcations: "
        + (", ".join(f"{p.kind} at {p.lam:.4f}" for p in br.special_points) or "none")
        + ".",
        "",
        "Time-domain spot checks (exact backlash law, from the HB state, to a periodic steady state):",
        "",
        "| w | HB (max-min)/2 of q1 | TD | difference | HB stable | TD periodic |",
        "|---|---|---|---|---|---|",
    ]
    stable_idx = np.flatnonzero(br.stable)
    picks = stable_idx[np.linspace(0, stable_idx.size - 1, 10).astype(int)] if stable_idx.size >= 10 else stable_idx
    worst = 0.0
    for i in picks:
        q0, v0 = state_at_zero(br, i)
        r = simulate_steady_state(system, br.omega[i], q0=q0, qdot0=v0, max_periods=1500, max_period_multiple=2)
        td = 0.5 * np.ptp(r.q[0])
        hb = half_pp(br, i)
        rel = abs(hb - td) / max(td, 1e-12)
        worst = max(worst, rel)
        lines.append(
            f"| {br.lam[i]:.4f} | {hb:.5f} | {td:.5f} | {100 * rel:.2f} % | {br.stable[i]} | "
            f"{r.periodic} (x{r.period_multiple}) |"
        )
    lines += ["", f"Largest difference: {100 * worst:.2f} %.", ""]


def main() -> None:
    # the HB settings are in the example files: a hash of each says which version made the numbers
    options = {
        "examples": {name: hashlib.sha256((EX / name).read_bytes()).hexdigest()[:16] for name in EXAMPLES},
        "smoothing_widths": list(SMOOTHING_WIDTHS),
    }
    lines = [
        "# HB continuation of the generic examples (issue 5)",
        "",
        provenance_line(options),
        "",
        "Generated by `validation/frc_examples.py`. Stability by Hill's method on every point; "
        "monodromy multipliers from the variational equations integrated along the orbit (Radau).",
        "",
    ]
    for part in (duffing, unilateral, backlash):
        part(lines)
        (OUT / "frc_examples.md").write_text("\n".join(lines) + "\n")
        print(f"{part.__name__} done", flush=True)


if __name__ == "__main__":
    main()
