"""HB continuation of the Duffing oscillator: folds vs the single-harmonic balance, stability
of the three branches, Hill vs monodromy on the continued orbits, and the frc CLI."""

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import fsolve

from hbtool.config.problem import load_problem
from hbtool.solvers.continuation import ContinuationOptions
from hbtool.solvers.hb.basis import HarmonicBasis
from hbtool.solvers.hb.continuation import FrequencyParameter, continue_periodic
from hbtool.solvers.hb.guess import linear_guess
from hbtool.solvers.hb.residual import HBProblem
from hbtool.solvers.stability import monodromy_multipliers

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
F, ZETA2, ALPHA = 0.18, 0.05, 0.1


def single_harmonic_folds():
    """Folds of [(1 - w^2 + 3/4 alpha X)^2 + (c w)^2] X = F^2 in w, X = A^2 (independent algebra)."""

    def g(v):
        x, w = v
        k = 1 - w**2 + 0.75 * ALPHA * x
        return [(k**2 + (ZETA2 * w) ** 2) * x - F**2, k**2 + (ZETA2 * w) ** 2 + 2 * k * 0.75 * ALPHA * x]

    return sorted(fsolve(g, guess, xtol=1e-12)[1] for guess in ([8.0, 1.27], [1.3, 1.12]))


@pytest.fixture(scope="module")
def duffing():
    system, _ = load_problem(EXAMPLES / "duffing.toml")
    return system


def trace(system, h):
    prob = HBProblem(system, h)
    return prob, continue_periodic(
        FrequencyParameter(prob),
        linear_guess(prob, 0.5),
        0.5,
        1.6,
        ContinuationOptions(ds=0.05, ds_max=0.2, locate_tol=1e-9),
    )


def test_one_harmonic_folds_equal_the_single_harmonic_balance(duffing):
    _, br = trace(duffing, 1)
    assert br.success
    folds = sorted(p.lam for p in br.special_points if p.kind == "fold")
    np.testing.assert_allclose(folds, single_harmonic_folds(), rtol=1e-6)


def test_multi_harmonic_branch_stability_and_folds(duffing):
    prob, br = trace(duffing, 9)
    assert br.success and br.lam[-1] == pytest.approx(1.6)
    folds = [p for p in br.special_points if p.kind == "fold"]
    assert len(folds) == 2
    lo, hi = sorted(p.index for p in folds)
    # outer branches stable, the middle one (between the two turning points) unstable
    assert br.stable[: lo + 1].all() and br.stable[hi + 1 :].all()
    assert not br.stable[lo + 1 : hi + 1].any()
    # higher harmonics move the folds of this weakly nonlinear oscillator by well under 1 %
    np.testing.assert_allclose(sorted(p.lam for p in folds), single_harmonic_folds(), rtol=1e-2)
    # Hill and monodromy agree on the leading multiplier on each of the three branches
    basis = HarmonicBasis(9, 2 * 9 + 1)
    for i in (lo // 2, (lo + hi) // 2, (hi + br.lam.size) // 2):
        c = br.coefficients[i]
        q0 = basis.synthesize(c)[:, 0]
        v0 = basis.synthesize(basis.derivative(c, br.omega[i]))[:, 0]
        mono = monodromy_multipliers(duffing, br.omega[i], q0, v0, rtol=1e-11)
        assert abs(br.floquet[i].max_multiplier - mono.max_multiplier) < 1e-3, i
        assert br.floquet[i].stable == mono.stable


def test_frc_cli_json(run_cli, tmp_path):
    png, nc = tmp_path / "frc.png", tmp_path / "frc.nc"
    code, out, _ = run_cli("frc", str(EXAMPLES / "duffing.toml"), "--json", "--plot", str(png), "--out", str(nc))
    assert code == 0
    data = json.loads(out)
    for key in ("points", "status", "message", "omega", "dofs", "stable", "bifurcations", "wall_time_s"):
        assert key in data
    assert set(data["dofs"][0]) == {"amplitude_h1", "max", "min", "mean"}
    assert len(data["omega"]) == data["points"] == len(data["stable"]) == len(data["dofs"][0]["max"])
    assert [b["type"] for b in data["bifurcations"]] == ["fold", "fold"]
    assert png.stat().st_size > 10_000 and nc.exists()


def test_frc_cli_bad_problem(run_cli, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[system]\nmass = [[1.0]]\n")
    code, _, err = run_cli("frc", str(bad))
    assert code == 3 and "missing system.stiffness" in err


def test_frc_convergence_control_in_h_when_the_problem_does_not_fix_it(duffing):
    from dataclasses import replace

    from hbtool.analysis.frc import frequency_response

    _, sweep = load_problem(EXAMPLES / "duffing.toml")
    res = frequency_response(duffing, replace(sweep, harmonics=None), stability=False)
    assert res.branch.success
    levels = json.loads(res.dataset.attrs["harmonic_levels"])
    residuals = json.loads(res.dataset.attrs["truncation_residuals"])
    assert res.dataset.attrs["converged_in_h"] == 1 and levels[-1] == res.branch.harmonics
    assert residuals[-1] < res.dataset.attrs["h_rtol"]
    assert all(r >= res.dataset.attrs["h_rtol"] for r in residuals[:-1])
    # an independent check of the accepted level: its folds agree with H = 17 to 1e-4
    from hbtool.solvers.hb.residual import HBProblem

    prob = HBProblem(duffing, 17)
    fine = continue_periodic(
        FrequencyParameter(prob),
        linear_guess(prob, 0.5),
        0.5,
        1.6,
        ContinuationOptions(ds=0.05, ds_max=0.2),
        stability=False,
    )
    folds = sorted(p.lam for p in res.branch.special_points if p.kind == "fold")
    folds_fine = sorted(p.lam for p in fine.special_points if p.kind == "fold")
    np.testing.assert_allclose(folds, folds_fine, rtol=1e-4)


def test_state_callback_stops_the_branch_where_the_solution_leaves_a_regime(duffing):
    """The callback sees each point's unknowns; True ends the run (status stopped) with the points kept."""
    prob = HBProblem(duffing, 5)
    b = prob.basis

    def amplitude(x):
        return float(np.ptp(b.synthesize(np.asarray(x).reshape(1, -1))[0])) / 2

    seen = []

    def leave(i, lam, x):
        seen.append((lam, amplitude(x)))
        return amplitude(x) > 1.0

    br = continue_periodic(
        FrequencyParameter(prob),
        linear_guess(prob, 0.5),
        0.5,
        1.6,
        ContinuationOptions(ds=0.05, ds_max=0.2),
        stability=False,
        state_callback=leave,
    )
    assert br.status == "stopped" and "callback" in br.message
    assert len(seen) == br.lam.size
    amps = [amplitude(prob.reduce(c)) for c in br.coefficients]
    assert amps[-1] > 1.0 and max(amps[:-1]) <= 1.0
