"""Engine-speed sweeps of the driveline: continuation, dataset, summary, CLI, bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
import xarray as xr

from hbtool.analysis.sweep import SweepOptions, sweep_case, sweep_summary, sweep_system
from hbtool.config import load_vehicle
from hbtool.driveline.metrics import orbit_mesh_metrics
from hbtool.eom.driveline import driveline_model
from hbtool.exceptions import ModelError
from hbtool.results.branch import IMPACT_CODES
from hbtool.solvers.hb.solve import solve_periodic

FAST = SweepOptions(harmonics=32, stability=True, stability_harmonics=8, check_points=2)


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="module")
def short_sweep(vehicle):
    """B-WOT 1700 -> 1800 r/min at H = 32: no impacts, both meshes in contact."""
    return sweep_case(vehicle.case("B", "wot"), 1700.0, 1800.0, FAST, labels={"clutch": "B"})


def test_short_sweep_reaches_the_end_and_matches_direct_solves(vehicle, short_sweep):
    ds = short_sweep.dataset
    assert short_sweep.success, short_sweep.message
    rpm = ds["rpm"].values
    assert rpm[0] == pytest.approx(1700.0) and rpm[-1] == pytest.approx(1800.0)
    assert ds.sizes["point"] >= 3
    # an independent direct HB solve (cold start) at an interior point of the sweep lands on
    # the same orbit: same metrics to the corrector tolerance
    i = ds.sizes["point"] // 2
    case = vehicle.case("B", "wot").at_rpm(float(rpm[i]))
    m = driveline_model(case)
    sysw = sweep_system(m, FAST)
    sol = solve_periodic(sysw, m.firing_omega, harmonics=32, samples=FAST.time_samples)
    assert sol.success
    met = orbit_mesh_metrics(sysw, sol.coefficients, m.firing_omega)
    for j, k in enumerate(("engaged", "unloaded")):
        assert ds["pp_disp"].values[i, j] == pytest.approx(met[k]["pp_disp"], rel=1e-4)
        assert ds["impact"].values[i, j] == IMPACT_CODES[met[k]["impact"]]


def test_sweep_dataset_schema_and_netcdf_round_trip(short_sweep, tmp_path):
    ds = short_sweep.dataset
    for name in ("pp_disp", "pp_accel", "min_disp", "max_disp", "impact", "impacts_per_period"):
        assert ds[name].dims == ("point", "mesh")
        assert "units" in ds[name].attrs and "long_name" in ds[name].attrs
    for name in (
        "contact_width",
        "stable",
        "residual",
        "truncation_residual",
        "clutch_torque_min",
        "clutch_torque_max",
    ):
        assert ds[name].dims == ("point",)
    # only converged points are stored, each to the corrector's tolerance; nothing failed here
    assert np.all(ds["residual"].values <= SweepOptions().continuation.newton_tol)
    assert json.loads(ds.attrs["failed_attempts"]) == [] and "converged points only" in ds.attrs["points_stored"]
    assert list(ds["mesh"].values) == ["engaged", "unloaded"]
    assert ds["rpm"].attrs["units"] == "r/min"
    assert np.all(ds["clutch_torque_max"].values > ds["clutch_torque_min"].values)
    assert np.all(np.isfinite(ds["truncation_residual"].values))
    path = tmp_path / "s.nc"
    ds.to_netcdf(path, engine="scipy")
    back = xr.load_dataset(path, engine="scipy")
    np.testing.assert_array_equal(back["impact"].values, ds["impact"].values)
    assert back.attrs["status"] == "complete"
    checks = json.loads(back.attrs["h_checks"])
    assert len(checks) == 2 and all(c["converged"] for c in checks)


def test_summary_keys(short_sweep):
    s = sweep_summary(short_sweep.dataset)
    for key in (
        "points",
        "rpm_min",
        "rpm_max",
        "failed_attempts",
        "status",
        "message",
        "bifurcations",
        "rattle",
        "wall_time_s",
    ):
        assert key in s
    assert set(s["rattle"]) == {"engaged", "unloaded"}
    assert s["rpm_min"] == pytest.approx(1700.0) and s["rpm_max"] == pytest.approx(1800.0)
    assert s["harmonics"] == 32 and s["harmonics_used"] == [32]
    assert s["unstable"] == []  # stable everywhere on this stretch


def test_unstable_bands_follow_the_branch_past_a_fold():
    """Past a fold the branch runs back over the same speeds: the unstable middle branch is
    one band, not one per point of a speed-sorted interleaving with the stable branch."""
    from hbtool.analysis.sweep import unstable_bands

    up = np.linspace(1000.0, 1100.0, 6)
    rpm = np.concatenate([up, up[::-1][1:] + 0.5])  # out on the stable branch, back on the unstable one
    mu = np.concatenate([np.full(6, 0.8), np.full(5, 1.3)])
    mu[5] = 1.0  # the fold itself
    ds = xr.Dataset(
        {
            "max_multiplier": ("point", mu),
            "stable": ("point", mu < 1.0 + 1e-6),
        },
        coords={"rpm": ("point", rpm)},
    )
    bands = unstable_bands(ds)
    assert len(bands) == 1
    assert bands[0]["rpm_from"] == pytest.approx(1000.5) and bands[0]["rpm_to"] == pytest.approx(1080.5)
    assert bands[0]["max_multiplier"] == pytest.approx(1.3) and not bands[0]["marginal"]
    # no stability computed: no bands claimed
    assert unstable_bands(ds.assign(max_multiplier=("point", np.full(mu.size, np.nan)))) == []


def test_interrupt_keeps_the_points(vehicle):
    calls = []

    def progress(rpm):
        calls.append(rpm)
        if len(calls) == 3:
            raise KeyboardInterrupt

    res = sweep_case(
        vehicle.case("B", "wot"),
        1700.0,
        1800.0,
        SweepOptions(harmonics=32, stability=False, check_points=0),
        progress=progress,
    )
    assert res.status == "interrupted"
    assert res.dataset.sizes["point"] >= 2
    assert res.dataset["rpm"].values[0] == pytest.approx(1700.0)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(harmonics=0), "harmonics"),
        (dict(harmonics=16, samples=10), "samples"),
        (dict(friction_rate=0.0), "friction_rate"),
        (dict(contact_width=-1.0), "contact_width"),
        (dict(bridge_steps=()), "bridge_steps"),
        (dict(stretches=0), "stretches"),
        (dict(stretches=2.5), "stretches"),
        (dict(harmonics=64, harmonics_min=128), "harmonics_min"),
        (dict(harmonics_min=0), "harmonics_min"),
        (dict(harmonics_rtol=0.0), "harmonics_rtol"),
        (dict(harmonics_outputs=("pp_speed",)), "harmonics_outputs"),
        (dict(harmonics_outputs="pp_disp"), "harmonics_outputs"),
        (dict(harmonics_span=-10.0), "harmonics_span"),
    ],
)
def test_bad_options(kw, match):
    with pytest.raises(ModelError, match=match):
        SweepOptions(**kw)


@pytest.mark.parametrize("lo, hi", [(0.0, 1000.0), (1000.0, 1000.0), (-5.0, 100.0), (float("nan"), 1000.0)])
def test_bad_speed_range(vehicle, lo, hi):
    with pytest.raises(ModelError):
        sweep_case(vehicle.case("B", "wot"), lo, hi, FAST)


@pytest.mark.parametrize("workers", [0, 1.5, True])
def test_bad_workers(vehicle, workers):
    with pytest.raises(ModelError, match="workers"):
        sweep_case(vehicle.case("B", "wot"), 1000.0, 1100.0, FAST, workers=workers)


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "hbtool", *args], capture_output=True, text=True, timeout=600)


def test_cli_sweep_json_plot_and_netcdf(tmp_path):
    out, png = tmp_path / "s.nc", tmp_path / "s.png"
    r = run_cli(
        "sweep",
        "--clutch",
        "C",
        "--condition",
        "wot",
        "--rpm",
        "1750:1800",
        "--harmonics",
        "32",
        "--check-points",
        "0",
        "--stretches",
        "2",
        "--json",
        "--out",
        str(out),
        "--plot",
        str(png),
    )
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["status"] == "complete" and s["points"] >= 2 and s["failed_attempts"] == 0
    assert [j["action"] for j in s["stretch_joins"]] == ["same orbit"] and len(s["stretches"]) == 2
    # C-WOT 1750-1800 r/min: no impacts on either pair (table4.md: C-WOT at 1800 r/min, none/none)
    assert s["rattle"] == {"engaged": [], "unloaded": []}
    assert out.stat().st_size > 0 and png.stat().st_size > 0


def test_cli_sweep_with_hill_and_without_events(tmp_path):
    out = tmp_path / "s.nc"
    args = ("--clutch", "C", "--rpm", "1750:1800", "--harmonics", "32", "--check-points", "0")
    r = run_cli("sweep", *args, "--stability-method", "hill", "--no-events", "--out", str(out), "--json")
    assert r.returncode == 0, r.stderr
    ds = xr.open_dataset(out)
    assert ds.attrs["stability_method"].startswith("hill")
    options = json.loads(ds.attrs["options"])
    assert options["stability_method"] == "hill" and options["locate_events"] is False
    bad = run_cli("sweep", "--stability-method", "floquet")
    assert bad.returncode == 2 and "invalid choice: 'floquet'" in bad.stderr  # a usage error


@pytest.mark.parametrize(
    "args",
    [
        ("--rpm", "0:1000"),
        ("--rpm", "2000:1000"),
        ("--rpm", "abc"),
        ("--harmonics", "0"),
        ("--clutch", "Z"),
        ("--stretches", "0"),
        ("--workers", "0"),
        ("--harmonics-min", "256"),
        ("--harmonics-rtol", "2"),
    ],
)
def test_cli_sweep_bad_input(args):
    r = run_cli("sweep", *args)
    assert r.returncode == 3, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr


def test_sweep_that_stops_early_keeps_and_saves_its_points(vehicle, tmp_path):
    from dataclasses import replace

    from hbtool.analysis.sweep import SWEEP_CONTINUATION

    opt = SweepOptions(
        harmonics=32,
        stability=False,
        check_points=0,
        max_segments=1,
        continuation=replace(SWEEP_CONTINUATION, max_steps=2),
    )
    res = sweep_case(vehicle.case("B", "wot"), 1700.0, 1800.0, opt)
    assert res.status == "partial" and not res.success
    assert "segments used up" in res.message
    ds = res.dataset
    assert ds.sizes["point"] == 3 and ds["rpm"].values.max() < 1800.0
    assert np.all(ds["residual"].values <= opt.continuation.newton_tol)
    path = tmp_path / "partial.nc"
    ds.to_netcdf(path, engine="scipy")
    back = xr.load_dataset(path, engine="scipy")
    assert back.attrs["status"] == "partial" and back.sizes["point"] == 3


def test_grid_codes_follow_segments_and_mark_gaps():
    from hbtool.analysis.rattle_map import NO_SOLUTION, grid_codes

    ds = xr.Dataset(
        {
            "impact": (("point", "mesh"), np.array([[0, 0], [0, 1], [0, 1], [0, 2]], np.int8)),
            "segment": (("point",), np.array([0, 0, 1, 1])),
        },
        coords={"rpm": ("point", [1000.0, 1100.0, 1200.0, 1300.0])},
    )
    c = grid_codes(ds, np.array([990.0, 1040.0, 1060.0, 1150.0, 1240.0, 1290.0, 1400.0]))
    assert list(c[:, 1]) == [NO_SOLUTION, 0, 1, NO_SOLUTION, 1, 2, NO_SOLUTION]


def test_cli_map_json_netcdf_plot(tmp_path):
    out, png = tmp_path / "m.nc", tmp_path / "m.png"
    r = run_cli(
        "map",
        "--clutch",
        "C",
        "--rpm",
        "1750:1800",
        "--vary",
        "driveline.inertia.flywheel",
        "--range",
        "0.15:0.2",
        "--values",
        "2",
        "--harmonics",
        "32",
        "--no-stability",
        "--json",
        "--out",
        str(out),
        "--plot",
        str(png),
    )
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["values"] == [0.15, 0.2] and s["status"] == ["complete", "complete"]
    ds = xr.load_dataset(out, engine="scipy")
    assert ds["impact"].dims == ("value", "rpm", "mesh")
    assert np.all(ds["impact"].values >= 0)  # the short sweeps cover the whole grid
    assert ds["coexisting"].dims == ("value", "rpm") and s["coexisting_points"] == 0
    assert s["no_stable_response_points"] == 0
    assert png.stat().st_size > 0


def _fold_and_doubling_sweep(shift: float) -> xr.Dataset:
    """A synthetic sweep shifted by ``shift`` r/min: the T-branch rattles single-sided only on an
    unstable stretch (1100-1200 r/min, where a stable period-2 branch rattles double-sided), and
    past 1300 r/min two stable T-orbits coexist, one quiet, one single-sided."""
    rpm = np.array([1000.0, 1100.0, 1200.0, 1300.0, 1400.0, 1350.0, 1300.0, 1400.0, 1500.0]) + shift
    impact = [0, 1, 1, 0, 0, 0, 1, 1, 1]
    return xr.Dataset(
        {
            "impact": (("point", "mesh"), np.array([[0, c] for c in impact], np.int8)),
            "stable": ("point", [1, 0, 0, 1, 1, 0, 1, 1, 1]),
            "max_multiplier": ("point", [0.5, 1.2, 1.2, 0.5, 0.9, 1.1, 0.9, 0.5, 0.5]),
            "segment": ("point", np.zeros(rpm.size, int)),
            "pd_rpm": ("pd_point", np.array([1100.0, 1200.0, 1280.0]) + shift),
            "pd_branch": ("pd_point", [1, 1, 1]),
            "pd_period_multiple": ("pd_point", [2, 2, 2]),
            "pd_stable": ("pd_point", [1, 1, 1]),
            "pd_impact": (("pd_point", "mesh"), np.array([[0, 2], [0, 2], [0, 2]], np.int8)),
        },
        coords={"rpm": ("point", rpm)},
        attrs={"stability_method": "sampled-monodromy", "status": "complete"},
    )


def test_rattle_map_reads_the_attractor_map(monkeypatch):
    """The map's impact codes are the attractors': the period-2 orbit's double-sided rattle where
    the T-orbit is unstable (not the unstable orbit's single-sided impacts), the worst of two
    coexisting responses past the fold, flagged as coexisting."""
    import types

    import hbtool.analysis.rattle_map as rm

    def fake_sweep(case, lo, hi, opt):
        return types.SimpleNamespace(dataset=_fold_and_doubling_sweep(case), status="complete", wall_time_s=0.0)

    monkeypatch.setattr(rm, "sweep_case", fake_sweep)
    ds = rm.rattle_map(lambda v: v, "shift", [0.0, 50.0], (1000.0, 1500.0), rpm_points=11)
    unl = ds["impact"].sel(mesh="unloaded").values
    assert unl[0].tolist() == [0, 0, 2, 2, 2, 2, 1, 1, 1, 1, 1]
    assert ds["coexisting"].values[0].tolist() == [False] * 6 + [True, True, True, False, False]
    assert unl[1, :3].tolist() == [-1, 0, 0]  # shifted by 50 r/min: 1000 is not reached
    assert ds["impact"].attrs["flag_meanings"].split()[0] == "no_stable_response"


def test_cli_map_period_doubling_needs_stability():
    r = run_cli("map", "--rpm", "1750:1800", "--vary", "driveline.inertia.flywheel", "--range", "0.15:0.2",
                "--period-doubling", "--no-stability")  # fmt: skip
    assert r.returncode == 3 and "--period-doubling" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize(
    "args",
    [
        ("--vary", "driveline.inertia.flywheel", "--range=-1:0.2"),
        ("--vary", "no.such.key", "--range", "1:2"),
        ("--vary", "driveline.inertia.flywheel", "--range", "0.2:0.1"),
    ],
)
def test_cli_map_bad_input_before_any_sweep(args):
    r = run_cli("map", "--rpm", "1750:1800", *args)
    assert r.returncode == 3, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr


def test_impacting_regime_test_separates_rattle_from_drag_loaded_contact():
    """Only orbits that leave a flank they touch by more than the clearance count as rattling
    (where the smoothed impact law is harmless); drag-loaded and grazing orbits do not."""
    from hbtool.analysis.sweep.laws import impacting as _impacting
    from hbtool.analysis.sweep.options import IMPACT_LAW_CLEARANCE
    from hbtool.eom.elements import Backlash
    from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    from hbtool.solvers.hb.residual import HBProblem

    g = 5e-5
    sysm = MechanicalSystem(
        np.eye(1),
        np.zeros((1, 1)),
        np.eye(1),
        (Backlash(np.ones(1), 1e3, g),),
        HarmonicExcitation(np.zeros(1), np.zeros((1, 1)), np.zeros((1, 1))),
    )
    prob = HBProblem(sysm, harmonics=4, samples=64)

    def orbit(mean, amp):
        c = np.zeros((1, prob.basis.n_coef))
        c[0, 0], c[0, 1] = mean, amp
        return prob.reduce(c)

    c = IMPACT_LAW_CLEARANCE * g
    assert not _impacting(prob, orbit(g + 1e-7, 5e-8), IMPACT_LAW_CLEARANCE)  # pressed on the drive flank
    assert not _impacting(prob, orbit(g, 0.5 * c), IMPACT_LAW_CLEARANCE)  # grazing
    assert _impacting(prob, orbit(g, 2 * c), IMPACT_LAW_CLEARANCE)  # single-sided rattle
    assert _impacting(prob, orbit(0.0, 1.2 * g), IMPACT_LAW_CLEARANCE)  # double-sided
    assert _impacting(prob, orbit(-g, 2 * c), IMPACT_LAW_CLEARANCE)  # coast flank
    assert not _impacting(prob, orbit(0.0, 0.5 * g), IMPACT_LAW_CLEARANCE)  # free flight


def test_spot_checks_spread_over_engine_speed_not_over_points():
    from hbtool.analysis.sweep.dataset import spot_indices as _spot_indices

    rpm = np.concatenate([np.linspace(1000.0, 1100.0, 90), np.linspace(1200.0, 4000.0, 10)])
    impact = np.zeros((rpm.size, 2), np.int8)
    impact[95:98, 1] = 1  # one rattle band
    idx = _spot_indices(rpm, impact, 4)
    assert idx[0] == 96  # the band's middle (3067 r/min) first, then 1000, 2000, 3000, 4000 r/min
    # 90 of the 100 points lie in 1000-1100 r/min, yet only one check goes there; the target
    # 3000 r/min lands on the band's middle again and is not repeated
    np.testing.assert_allclose(sorted(rpm[idx]), [1000.0, 2133.3, 3066.7, 4000.0], atol=1.0)
    assert len(idx) == len(set(idx)) == 4


def test_sweep_escalates_to_2h_where_no_start_converges_at_h(vehicle, monkeypatch):
    """When no cold start converges at H, the sweep starts from a long time-domain run at 2H and
    runs there; every point says its H and its metrics are those of a direct 2H solve."""
    from dataclasses import replace

    from hbtool.analysis.sweep import dataset, stretches, tracer

    real = tracer.solve_periodic

    def fails_at_16(system, omega, **kw):
        sol = real(system, omega, **kw)
        if kw.get("harmonics") == 16:
            return replace(sol, status="failed", message="H = 16 made to fail")
        return sol

    for module in (stretches, tracer, dataset):  # every place a sweep solves directly
        monkeypatch.setattr(module, "solve_periodic", fails_at_16)
    monkeypatch.setattr(tracer, "LONG_WARMUP_PERIODS", 40)
    opt = SweepOptions(harmonics=16, stability=False, check_points=1)
    res = sweep_case(vehicle.case("B", "wot"), 1700.0, 1750.0, opt)
    assert res.success, res.message
    ds = res.dataset
    assert np.all(ds["harmonics"].values == 32) and sweep_summary(ds)["harmonics_used"] == [32]
    assert json.loads(ds.attrs["h_checks"])[0]["harmonics"] == 64  # the check in H doubles the point's H
    i = ds.sizes["point"] // 2
    case = vehicle.case("B", "wot").at_rpm(float(ds["rpm"].values[i]))
    m = driveline_model(case)
    sysw = sweep_system(m, opt)
    sol = real(sysw, m.firing_omega, harmonics=32, samples=2 * opt.time_samples)
    met = orbit_mesh_metrics(sysw, sol.coefficients, m.firing_omega)
    for j, k in enumerate(("engaged", "unloaded")):
        assert ds["pp_disp"].values[i, j] == pytest.approx(met[k]["pp_disp"], rel=1e-4)


def _stopping_once(real, at: float, calls: list):
    """``continue_periodic`` whose first segment is made to stop early at ``at`` r/min; every
    call's (start, end) speeds are appended to ``calls``."""
    from dataclasses import replace

    def continuation(param, x0, lam_start, lam_end, *args, **kw):
        calls.append((lam_start, lam_end))
        if len(calls) == 1:
            br = real(param, x0, lam_start, at, *args, **kw)
            return replace(br, result=replace(br.result, status="step_too_small", message="made to stop"))
        return real(param, x0, lam_start, lam_end, *args, **kw)

    return continuation


def test_where_no_bridge_converges_the_stop_is_escalated_to_2h_in_place_and_back(vehicle, monkeypatch):
    """A segment stops at 1720 r/min and no bridge converges at H: the stop is re-solved at 2H
    from its own orbit and traced on at 2H, without a gap, for ESCALATED_SPAN r/min; there the
    sweep returns to H."""
    from dataclasses import replace

    from hbtool.analysis.sweep import tracer

    real_solve = tracer.solve_periodic
    calls = []

    def bridges_fail(system, omega, **kw):
        sol = real_solve(system, omega, **kw)
        if "initial_omega" in kw:  # a bridge
            return replace(sol, status="failed", message="bridge made to fail")
        return sol

    monkeypatch.setattr(tracer, "continue_periodic", _stopping_once(tracer.continue_periodic, 1720.0, calls))
    monkeypatch.setattr(tracer, "solve_periodic", bridges_fail)
    opt = SweepOptions(harmonics=16, stability=False, check_points=0)
    res = sweep_case(vehicle.case("B", "wot"), 1700.0, 1760.0, opt)
    assert res.success, res.message
    ds = res.dataset
    rpm, hs = ds["rpm"].values, ds["harmonics"].values
    assert np.all(np.diff(rpm) > 0) and json.loads(ds.attrs["gaps_rpm"]) == []
    back = 1720.0 + tracer.ESCALATED_SPAN
    assert calls[1] == (pytest.approx(1720.0), pytest.approx(back))  # the span at 2H
    assert np.all(hs[rpm <= 1720.0 + 1e-9] == 16)
    assert np.all(hs[(rpm > 1720.0 + 1e-9) & (rpm <= back + 1e-9)] == 32)
    assert np.all(hs[rpm > back + 1e-9] == 16) and rpm[-1] == pytest.approx(1760.0)
    switches = [(round(s["rpm"], 6), s["to"]) for s in json.loads(ds.attrs["law_switches"])]
    assert switches == [(1720.0, "H = 32"), (back, "H = 16")]


def test_bridge_onto_the_range_end_is_traced_back_over_the_gap(vehicle, monkeypatch):
    """A segment that stops early and a bridge that lands on the end of the range: the sweep
    traces back from the end to where the segment stopped, so no gap and no repeated point
    remain."""

    from hbtool.analysis.sweep import tracer

    calls = []
    monkeypatch.setattr(tracer, "continue_periodic", _stopping_once(tracer.continue_periodic, 1730.0, calls))
    opt = SweepOptions(harmonics=16, stability=False, check_points=0, bridge_steps=(50.0,))
    res = sweep_case(vehicle.case("B", "wot"), 1700.0, 1750.0, opt)
    assert res.success, res.message
    ds = res.dataset
    assert calls[1] == (1750.0, pytest.approx(1730.0))  # the back-trace from the range end
    rpm = ds["rpm"].values
    assert rpm[0] == pytest.approx(1700.0) and rpm[-1] == pytest.approx(1750.0)
    assert np.all(np.diff(rpm) > 0)  # in sweep order, 1730 r/min once
    assert json.loads(ds.attrs["gaps_rpm"]) == []  # the bridge's gap is covered


def _fake_branch(lam, arc, specials=()):
    from types import SimpleNamespace

    lam = np.asarray(lam, float)
    return SimpleNamespace(
        lam=lam,
        coefficients=np.zeros((lam.size, 6, 3)),
        stable=np.ones(lam.size, bool),
        floquet=(None,) * lam.size,
        message="m",
        special_points=tuple(specials),
        result=SimpleNamespace(residual_norm=np.zeros(lam.size), arclength=np.asarray(arc, float)),
    )


def test_a_segment_starting_at_the_last_speed_held_does_not_repeat_it():
    """A law switch starts the next segment at the speed where the last one stopped: the
    sweep holds that speed once, the arc length runs on over the new segment's first step,
    and the new segment's special points keep pointing at the right points."""
    from hbtool.analysis.sweep.trace import Trace
    from hbtool.solvers.continuation import SpecialPoint

    acc = Trace()
    acc.add_branch(_fake_branch([1000.0, 1010.0, 1020.0], [0.0, 1.0, 2.0]), 0.0, "first")
    sp = SpecialPoint("fold", 1025.0, (1020.0, 1030.0), 0, np.zeros(1), True, ())
    acc.add_branch(_fake_branch([1020.0, 1030.0, 1040.0], [5.0, 5.5, 6.0], [sp]), 1e-8, "second")
    pts = acc.concatenated()
    assert pts["rpm"].tolist() == [1000.0, 1010.0, 1020.0, 1030.0, 1040.0]
    assert pts["arc"].tolist() == [0.0, 1.0, 2.0, 2.5, 3.0]
    assert pts["width"].tolist() == [0.0, 0.0, 0.0, 1e-8, 1e-8] and pts["segment"].tolist() == [0, 0, 0, 1, 1]
    assert acc.specials[0].index == 2 and pts["rpm"][acc.specials[0].index] == 1020.0  # bracket 1020-1030
    # a bridge's new segment (a different speed) keeps its first point
    acc.add_branch(_fake_branch([1050.0, 1060.0], [0.0, 1.0]), 0.0, "third")
    assert acc.concatenated()["rpm"].tolist()[-2:] == [1050.0, 1060.0] and acc.messages == ["first", "second", "third"]


def test_a_trace_extended_in_reverse_keeps_its_points_and_special_points_in_sweep_order():
    """The back-trace from a start point to the range start is appended reversed: points in
    increasing sweep order, arc lengths increasing, a fold's index mirrored onto its points."""
    from hbtool.analysis.sweep.trace import Trace
    from hbtool.solvers.continuation import SpecialPoint

    back = Trace()
    sp = SpecialPoint("fold", 1015.0, (1010.0, 1020.0), 1, np.zeros(1), True, ())  # between 1020 and 1010
    back.add_branch(_fake_branch([1030.0, 1020.0, 1010.0, 1000.0], [0.0, 1.0, 2.0, 3.0], [sp]), 0.0, "back")
    fwd = Trace()
    fwd.add_branch(_fake_branch([1030.0, 1040.0], [0.0, 1.0]), 0.0, "forward")
    acc = Trace()
    acc.extend(back, reverse=True)
    acc.extend(fwd, skip_first=True)
    pts = acc.concatenated()
    assert pts["rpm"].tolist() == [1000.0, 1010.0, 1020.0, 1030.0, 1040.0]
    assert np.all(np.diff(pts["arc"]) > 0)
    p = acc.specials[0]
    assert pts["rpm"][p.index] == 1010.0 and pts["rpm"][p.index + 1] == 1020.0


def test_unstable_bands_do_not_run_across_gaps_or_dropped_points():
    from hbtool.analysis.sweep import unstable_bands

    rpm = np.array([1000.0, 1005.0, 1010.0, 1050.0, 1055.0, 1060.0, 1065.0])
    mu = np.array([1.2, 1.2, 1.2, 1.2, 1.2, np.nan, 1.2])
    ds = xr.Dataset(
        {
            "max_multiplier": ("point", mu),
            "stable": ("point", np.zeros(7, bool)),
            "converged": ("point", np.ones(7, bool)),
        },
        coords={"rpm": ("point", rpm)},
        attrs={"gaps_rpm": "[[1010.0, 1050.0]]"},
    )
    bands = [(b["rpm_from"], b["rpm_to"]) for b in unstable_bands(ds)]
    # the bridged gap 1010-1050 and the point without a multiplier (1060) break the branch
    assert bands == [(1000.0, 1010.0), (1050.0, 1055.0), (1065.0, 1065.0)]
    # without "stable" the multipliers decide
    assert [(b["rpm_from"], b["rpm_to"]) for b in unstable_bands(ds.drop_vars("stable"))] == bands


def test_a_segment_stuck_at_a_fold_is_bridged_and_the_sweep_goes_on(vehicle, monkeypatch):
    """A continuation that keeps turning back at one speed ends with status ``stuck``; inside a
    sweep that is one more early stop: the sweep bridges past it, says so in the segment's
    message, and reaches the end of the range."""
    from dataclasses import replace

    from hbtool.analysis.sweep import tracer
    from hbtool.status import Status

    real = tracer.continue_periodic
    calls = []

    def stuck_at_1720_once(param, x0, lam_start, lam_end, *args, **kw):
        calls.append((lam_start, lam_end))
        if len(calls) == 1:
            br = real(param, x0, lam_start, 1720.0, *args, **kw)
            msg = "the branch keeps turning back at one parameter value: 8 folds in a row within 1e-06 of lam=1720"
            return replace(br, result=replace(br.result, status=Status.STUCK, message=msg))
        return real(param, x0, lam_start, lam_end, *args, **kw)

    monkeypatch.setattr(tracer, "continue_periodic", stuck_at_1720_once)
    opt = SweepOptions(harmonics=16, stability=False, check_points=0)
    res = sweep_case(vehicle.case("B", "wot"), 1700.0, 1750.0, opt)
    assert res.success, res.message
    ds = res.dataset
    segments = ds.attrs["segments"] if isinstance(ds.attrs["segments"], list) else json.loads(ds.attrs["segments"])
    assert "keeps turning back" in segments[0] and len(segments) >= 2
    gaps = json.loads(ds.attrs["gaps_rpm"])
    assert len(gaps) == 1 and gaps[0][0] == pytest.approx(1720.0) and gaps[0][1] == pytest.approx(1722.0)
    assert ds["rpm"].values.max() == pytest.approx(1750.0)


def _unloaded_edges(ds):
    """(rpm before, rpm after) of every change of the unloaded pair's impact type."""
    rpm, imp = ds["rpm"].values, ds["impact"].sel(mesh="unloaded").values
    return [(float(rpm[i]), float(rpm[i + 1])) for i in np.flatnonzero(np.diff(imp))]


@pytest.fixture(scope="module")
def onset_sweeps(vehicle):
    """B-WOT across the unloaded pair's rattle onset near 1198 r/min: events located at two
    step sizes, and a fine-step reference without events (steps of ~0.2 r/min)."""
    case = vehicle.case("B", "wot")
    base = SweepOptions(check_points=0, stability=False)
    coarse = sweep_case(case, 1150.0, 1250.0, base)
    fine_events = sweep_case(
        case, 1190.0, 1205.0, replace(base, continuation=replace(base.continuation, ds=1e-4, ds_max=2e-4))
    )
    reference = sweep_case(
        case,
        1194.0,
        1201.0,
        replace(base, locate_events=False, continuation=replace(base.continuation, ds=1e-4, ds_max=2e-4)),
    )
    return coarse.dataset, fine_events.dataset, reference.dataset


def test_a_located_rattle_onset_does_not_depend_on_the_step(onset_sweeps):
    coarse, fine, reference = onset_sweeps
    ((ref_lo, ref_hi),) = _unloaded_edges(reference)
    assert ref_hi - ref_lo < 0.5  # the reference brackets the onset closely
    for ds in (coarse, fine):
        ((lo, hi),) = _unloaded_edges(ds)
        # both ends of the located bracket are points: the edge is exact whatever the step
        assert hi - lo < 0.01
        assert ref_lo - 0.01 <= lo <= ref_hi + 0.01
        kinds = [str(k) for k in ds["special_kind"].values]
        assert "graze:unloaded_mesh:leaves-upper" in kinds
    # the default steps near the onset are about 1 r/min, the fine ones 0.2 r/min: the two
    # located edges agree far closer than either step
    assert abs(_unloaded_edges(coarse)[0][0] - _unloaded_edges(fine)[0][0]) < 0.01


def test_sweep_stability_by_sampled_monodromy_is_checked_against_hill(short_sweep):
    ds = short_sweep.dataset
    assert ds.attrs["stability_method"].startswith("sampled-monodromy")
    checks = json.loads(ds.attrs["h_checks"])
    assert checks and all("hill_max_multiplier" in c for c in checks)
    for c in checks:
        # a stable non-impacting orbit: both methods agree on the verdict, and on the
        # largest multiplier to the accuracy of Hill's short basis (8 harmonics here)
        assert c["stability_same"]
        assert abs(c["max_multiplier"] - c["hill_max_multiplier"]) < 5e-3


# ---------------------------------------------------------------------- stretches


def test_stretches_give_the_same_points_on_one_process_or_two(vehicle):
    """The stretches, not the workers, decide the points: serial and concurrent tracing (and
    post-processing) of the same three stretches are identical, the cuts are joined without a
    repeated speed, and the progress relayed from the workers covers the range."""
    case = vehicle.case("B", "wot")
    opt = SweepOptions(harmonics=32, check_points=2, stretches=3)
    serial = sweep_case(case, 1800.0, 1950.0, opt, workers=1).dataset
    seen: list[float] = []
    pool = sweep_case(case, 1800.0, 1950.0, opt, workers=2, progress=seen.append).dataset
    assert serial.attrs["status"] == pool.attrs["status"] == "complete"
    np.testing.assert_array_equal(serial["rpm"].values, pool["rpm"].values)
    # the post-processing on the pool too: the same metrics, truncation residuals and checks at 2H
    for name in ("pp_disp", "pp_accel", "truncation_residual", "max_multiplier"):
        np.testing.assert_array_equal(serial[name].values, pool[name].values)
    assert serial.attrs["h_checks"] == pool.attrs["h_checks"] and len(json.loads(pool.attrs["h_checks"])) == 2
    rpm = serial["rpm"].values
    assert np.all(np.diff(rpm) > 0) and rpm[0] == 1800.0 and abs(rpm[-1] - 1950.0) < 1e-9
    for cut in (1850.0, 1900.0):
        assert np.sum(np.isclose(rpm, cut, rtol=0, atol=1e-6)) == 1
    joins = json.loads(serial.attrs["stretch_joins"])
    assert [j["action"] for j in joins] == ["same orbit", "same orbit"]
    assert all(j["distance"] < 1e-4 for j in joins)
    assert [s["points"] for s in json.loads(serial.attrs["stretches"])] and seen
    assert abs(max(seen) - 1950.0) < 1e-6 and min(seen) >= 1800.0


def test_a_split_sweep_equals_the_serial_one_across_a_rattle_onset(vehicle, onset_sweeps):
    """B-WOT 1150-1260 r/min at H = 128 cut at 1205 r/min, inside the unloaded pair's rattle
    band (the second stretch cold-starts on rattling orbits), on two processes: the same
    located onset and the same P-P deflections as the one-stretch sweep."""
    coarse = onset_sweeps[0]
    opt = SweepOptions(check_points=0, stability=False, stretches=2)
    split = sweep_case(vehicle.case("B", "wot"), 1150.0, 1260.0, opt, workers=2).dataset
    assert split.attrs["status"] == "complete"
    assert [j["action"] for j in json.loads(split.attrs["stretch_joins"])] == ["same orbit"]
    ((lo, hi),) = _unloaded_edges(split)
    ((lo1, hi1),) = _unloaded_edges(coarse)
    assert abs(lo - lo1) < 0.01 and abs(hi - hi1) < 0.01
    inside = (coarse["rpm"].values >= 1150.0) & (coarse["rpm"].values <= 1250.0)
    for m in range(split.sizes["mesh"]):
        ref = coarse["pp_disp"].values[inside, m]
        at = np.interp(coarse["rpm"].values[inside], split["rpm"].values, split["pp_disp"].values[:, m])
        # both are points of one branch; between the split sweep's points the interpolation
        # error of the P-P curve is what remains (the band's P-P changes by 10x in 60 r/min)
        assert np.max(np.abs(at / ref - 1.0)) < 0.02


def _stretch(span, rpm, coef, status="complete"):
    from hbtool.analysis.sweep.stretches import StretchTrace
    from hbtool.analysis.sweep.trace import Segment, Trace
    from hbtool.status import Status

    tr = Trace()
    if len(rpm):
        n = len(rpm)
        tr.add(Segment.of(rpm, coef, [True] * n, [0.5] * n, [0.0] * n, np.arange(n, dtype=float), 0.0, "test"))
    return StretchTrace(span, tr, Status(status), status, 1.0)


def test_join_drops_the_repeated_cut_point_or_traces_again_from_the_earlier_stretch():
    from hbtool.analysis.sweep.stretches import join_stretches

    one = np.ones((5, 3))
    other = 1.3 * one
    calls = []

    def retrace(span, start):
        calls.append((span, start.rpm, start.coefficients.copy()))
        return _stretch(span, [span[0], span[1]], np.stack([start.coefficients, start.coefficients]))

    # same orbit at the cut: one point there
    j = join_stretches(
        [_stretch((1, 2), [1.0, 1.5, 2.0], np.stack([one] * 3)), _stretch((2, 3), [2.0, 3.0], np.stack([one] * 2))],
        retrace,
    )
    assert j.trace.concatenated()["rpm"].tolist() == [1.0, 1.5, 2.0, 3.0] and not calls
    assert j.joins[0]["action"] == "same orbit" and j.status == "complete"
    # another response at the cut (coexisting): traced again from the earlier stretch's end
    j = join_stretches(
        [_stretch((1, 2), [1.0, 2.0], np.stack([one] * 2)), _stretch((2, 3), [2.0, 3.0], np.stack([other] * 2))],
        retrace,
    )
    assert j.joins[0]["action"] == "traced again" and abs(j.joins[0]["distance"] - 0.3 / 1.3) < 1e-12
    assert calls[-1][0] == (2, 3) and calls[-1][1] == 2.0 and np.array_equal(calls[-1][2], one)
    assert np.array_equal(j.trace.concatenated()["coefficients"][-1], one)
    # the later stretch found no start: traced from the earlier one's end as well
    first = _stretch((1, 2), [1.0, 2.0], np.stack([one] * 2))
    j = join_stretches([first, _stretch((2, 3), [], None, "failed")], retrace)
    assert j.joins[0]["action"] == "traced again" and j.status == "complete" and len(calls) == 2
    # the earlier stretch stopped before the cut: nothing to join, the sweep is partial there
    j = join_stretches(
        [
            _stretch((1, 2), [1.0, 1.4], np.stack([one] * 2), "partial"),
            _stretch((2, 3), [2.0, 3.0], np.stack([one] * 2)),
        ],
        retrace,
    )
    assert j.joins[0]["action"] == "not joined" and j.status == "partial" and "1-2 r/min" in j.message
    assert j.trace.concatenated()["rpm"].tolist() == [1.0, 1.4, 2.0, 3.0] and len(calls) == 2


def test_a_grazing_crossed_by_a_long_step_is_still_located(vehicle):
    """C-coast 1750-2500 r/min: the non-impacting branch is traced in long steps, one of them
    (about 70 r/min) across the unloaded pair's rattle onset near 2433 r/min. The bisection
    steps from the bracket end along its own tangent, so the onset is located to 0.01 r/min
    and both bracket ends are points (with the tangent of the step's start extrapolated to
    the middle of the bracket the corrector failed and the edge stayed 70 r/min wide)."""
    ds = sweep_case(vehicle.case("C", "coast"), 1750.0, 2500.0, SweepOptions(check_points=0)).dataset
    ((lo, hi),) = _unloaded_edges(ds)
    assert hi - lo < 0.01 and 2400.0 < lo < 2470.0
    kinds = [str(k) for k in ds["special_kind"].values]
    assert "graze:unloaded_mesh:leaves-upper" in kinds


def test_ctrl_c_on_a_split_sweep_keeps_every_stretch_s_points(tmp_path):
    """Ctrl-C (SIGINT to the process group, as a terminal sends it) during a sweep traced as
    two stretches on two processes: exit 130, status interrupted, and the points both
    stretches traced are written."""
    import os
    import signal
    import time

    out = tmp_path / "int.nc"
    p = subprocess.Popen(
        [sys.executable, "-m", "hbtool", "sweep", "--clutch", "B", "--condition", "wot", "--rpm", "1150:1450",
         "--stretches", "2", "--workers", "2", "--check-points", "0", "--out", str(out), "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    # the starts take ~5 s, each stretch (1150-1300 r/min with the rattle onset, 1300-1450 r/min
    # in the rattle band) ~15 s on this machine, so both are tracing at the signal
    time.sleep(9.0)
    os.killpg(p.pid, signal.SIGINT)
    stdout, stderr = p.communicate(timeout=300)
    assert p.returncode == 130, stderr
    s = json.loads(stdout)
    assert s["status"] == "interrupted" and "Traceback" not in stderr
    # every stretch came back from its worker (none "interrupted before it returned"), and all
    # that they traced is in the file (a stretch still in its start has no points yet)
    assert [st["status"] for st in s["stretches"]] == ["interrupted", "interrupted"]
    assert sum(st["points"] for st in s["stretches"]) == s["points"] > 0
    with xr.open_dataset(out) as ds:
        assert ds.sizes["point"] == s["points"]


# ---------------------------------------------------------------------- H per stretch


def _unloaded_bands(ds):
    return [(b["rpm_from"], b["rpm_to"], b["impact"]) for b in sweep_summary(ds)["rattle"]["unloaded"]]


@pytest.fixture(scope="module")
def h_per_stretch_sweeps(vehicle):
    """B-WOT 2000 -> 2250 r/min (the unloaded pair starts to rattle near 2116 r/min) at a uniform
    H = 128 and with H chosen per stretch between 16 and 128."""
    case = vehicle.case("B", "wot")
    base = SweepOptions(harmonics=128, stability=False, check_points=0)
    uniform = sweep_case(case, 2000.0, 2250.0, base)
    adaptive = sweep_case(case, 2000.0, 2250.0, replace(base, harmonics_min=16))
    return uniform.dataset, adaptive.dataset


def test_h_per_stretch_against_a_uniform_high_h(h_per_stretch_sweeps):
    uniform, adaptive = h_per_stretch_sweeps
    assert adaptive.attrs["status"] == "complete"
    checks = json.loads(adaptive.attrs["harmonics_checks"])
    first = checks[0]
    # before the rattle onset the deflections need far fewer harmonics: the first check goes
    # down, and every level it accepted is within the tolerance of H = 128
    assert first["rpm"] == pytest.approx(2000.0) and first["from"] == 128 and first["to"] < 128
    accepted = [lv for lv in first["levels"] if lv["harmonics"] >= first["to"]]
    assert accepted and all(lv["converged"] and lv["change"] < 0.01 for lv in accepted)
    h = adaptive["harmonics"].values
    assert h[0] == first["to"]
    # the first points at the chosen H against the uniform sweep's at 2000 r/min
    for m in range(2):
        assert abs(adaptive["pp_disp"].values[0, m] / uniform["pp_disp"].values[0, m] - 1) < 0.01
    np.testing.assert_array_equal(adaptive["impact"].values[0], uniform["impact"].values[0])
    # where the contact pattern changes ahead the sweep goes back to H = 128, so the located
    # onset is the uniform sweep's (not the one H = 16 would give, 2093 r/min)
    assert any(c.get("reason") == "the contact pattern changes ahead" and c["to"] == 128 for c in checks)
    (lo_u, _, kind_u), (lo_a, _, kind_a) = _unloaded_bands(uniform)[0], _unloaded_bands(adaptive)[0]
    assert kind_a == kind_u == "single-sided" and abs(lo_a - lo_u) < 0.1
    onset = adaptive["rpm"].values >= lo_a - 1e-9
    assert np.all(h[onset] == 128)
    # impact types at every adaptive point equal the uniform sweep's nearest point (away from the edge)
    ru = uniform["rpm"].values
    for i, r in enumerate(adaptive["rpm"].values):
        j = int(np.argmin(np.abs(ru - r)))
        if abs(r - lo_u) > 1.0:
            np.testing.assert_array_equal(adaptive["impact"].values[i], uniform["impact"].values[j])
    summary = sweep_summary(adaptive)
    assert summary["harmonics_checks"] == checks and min(summary["harmonics_used"]) < 128
    # the outputs not compared between levels say so
    assert adaptive["pp_disp"].attrs["convergence_in_h"].startswith("within 0.01")
    assert adaptive["pp_accel"].attrs["convergence_in_h"].startswith("not compared")
    assert "convergence_in_h" not in uniform["pp_accel"].attrs


def test_h_per_stretch_goes_up_where_the_next_level_changes_the_outputs(vehicle):
    """Inside B-WOT's rattle band at 2200 r/min H = 64 is 8 % off H = 128 in the P-P deflection:
    a check from H = 64 moves the cursor up to 128 and records why."""
    import math

    from hbtool.analysis.sweep.laws import SweepLaws, samples_at
    from hbtool.analysis.sweep.tracer import Tracer
    from hbtool.driveline.hb import solve_case

    case = vehicle.case("B", "wot").at_rpm(2200.0)
    model = driveline_model(case)
    opt = SweepOptions(harmonics=128, harmonics_min=64)
    laws = SweepLaws(model, opt, model.firing_omega / 2200.0)
    top = solve_case(case, harmonics=128).solution
    s64 = solve_periodic(
        laws.at(64)[0].system,
        model.firing_omega,
        harmonics=64,
        samples=samples_at(opt, 64),
        initial=top.coefficients[:, :129],
        tol=1e-7,
    )
    assert s64.success
    tracer = Tracer(laws, opt, 2300.0, math.inf)
    tracer.start(2200.0, s64.coefficients, 64)
    tracer.choose_harmonics()
    (check,) = tracer.trace.harmonics_checks
    assert check["from"] == 64 and check["to"] == 128 and tracer.h == tracer.base_h == 128
    assert check["levels"][0]["harmonics"] == 128 and check["levels"][0]["change"] > 0.01
    assert tracer.coef.shape[1] == 257
    assert tracer.trace.law_switches == [{"rpm": 2200.0, "to": "H = 128", "width_m": 0.0}]
    assert tracer.next_check == pytest.approx(2200.0 + opt.harmonics_span)


def test_cli_sweep_with_h_per_stretch_json():
    r = run_cli(
        "sweep",
        "--clutch",
        "B",
        "--rpm",
        "2000:2050",
        "--harmonics",
        "64",
        "--harmonics-min",
        "16",
        "--check-points",
        "0",
        "--no-stability",
        "--json",
        "--no-progress",
    )
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["status"] == "complete" and s["harmonics"] == 64
    # no impacts here: the deflections settle at far fewer harmonics than 64
    assert s["harmonics_checks"][0]["rpm"] == 2000.0 and s["harmonics_checks"][0]["to"] < 64
    assert max(s["harmonics_used"]) < 64


# ---------------------------------------------------------------------- period-doubled branches


def test_b_coast_rattles_on_the_period_2_branch_where_the_t_orbit_doubles(vehicle, tmp_path):
    """B-coast past ~2930 r/min: the T-periodic branch has no impacts and is unstable by period
    doubling; the branch switched to there has single-sided impacts of the unloaded pair from
    about 2996 r/min (the time domain from rest settles on such an orbit at 3000 r/min,
    validation/results/hb_vs_td.md), and the short time-domain validator run from its orbit
    agrees."""
    opt = SweepOptions(period_doubling=True, check_points=0, spot_checks=1)
    ds = sweep_case(vehicle.case("B", "coast"), 2900.0, 3100.0, opt).dataset
    s = sweep_summary(ds)
    assert s["status"] == "complete"
    pd = [b for b in s["bifurcations"] if b["type"] == "period-doubling"]
    assert len(pd) == 1 and 2900.0 < pd[0]["rpm"] < 2950.0
    assert s["rattle_branch"]["unloaded"] == [] and not ds["stable"].values[-1]  # the T-orbit: no impacts, unstable
    (branch,) = s["period_doubled"]
    assert branch["period_multiple"] == 2 and branch["from_rpm"] == pytest.approx(pd[0]["rpm"])
    assert branch["status"] == "complete" and branch["harmonics"] == 256
    (band,) = branch["rattle"]["unloaded"]
    assert band["impact"] == "single-sided" and 2985.0 < band["rpm_from"] < 3000.0 and band["rpm_to"] == 3100.0
    assert branch["rattle"]["engaged"] == []
    assert branch["stable"][-1]["rpm_to"] == 3100.0 and branch["stable"][-1]["rpm_from"] < 2990.0
    (check,) = branch["spot_checks"]
    assert check["agree"] and check["impact_agree"]
    # the attractor map: the T-orbit without impacts below the doubling, the period-2 orbit's
    # single-sided rattle at the top of the range
    first, last = s["attractor"][0], s["attractor"][-1]
    assert first["rpm_from"] == 2900.0 and first["responses"] == [
        {"source": "periodic", "period_multiple": 1, "impact": {"engaged": "none", "unloaded": "none"}}
    ]
    assert last["rpm_to"] == 3100.0 and last["responses"] == [
        {"source": "period-2", "period_multiple": 2, "impact": {"engaged": "none", "unloaded": "single-sided"}}
    ]
    assert abs(last["rpm_from"] - band["rpm_from"]) < 1.0 and not last["coexisting"]
    # so the sweep's rattle is the period-2 orbit's: single-sided, up to the end of the range
    # (a few r/min past the doubling, where the doubled branch starts, neither branch is stable
    # by the sampled monodromy: that band is "unknown", not rattle-free)
    (rattle,) = [b for b in s["rattle"]["unloaded"] if b["impact"] != "unknown"]
    assert (rattle["impact"], rattle["source"], rattle["period_multiple"]) == ("single-sided", "period-2", 2)
    assert rattle["rpm_from"] == last["rpm_from"] and rattle["rpm_to"] == 3100.0 and rattle["coexisting"] == []
    unknown = [b for b in s["rattle"]["unloaded"] if b["impact"] == "unknown"]
    assert all(pd[0]["rpm"] < b["rpm_from"] <= b["rpm_to"] < pd[0]["rpm"] + 20.0 for b in unknown)
    assert [b["impact"] for b in s["rattle"]["engaged"]] == ["unknown"] * len(unknown)
    assert set(np.unique(ds["pd_period_multiple"].values)) == {2} and ds["pd_pp_disp"].dims == ("pd_point", "mesh")
    from hbtool.plots.sweep import sweep_plot

    fig = sweep_plot(ds)
    labels = fig.axes[0].get_legend_handles_labels()[1]
    assert "unloaded, period 2T" in labels and "unloaded rattle, period 2T: single-sided" in labels
    fig.savefig(tmp_path / "pd.png")
    path = tmp_path / "pd.nc"
    ds.to_netcdf(path)
    with xr.open_dataset(path) as back:
        assert sweep_summary(back)["period_doubled"] == s["period_doubled"]


def _attractor_summary(ds):
    from hbtool.analysis.sweep.attractors import attractor_bands

    bands = attractor_bands(ds)
    return bands, [
        (b["rpm_from"], b["rpm_to"], [(r["source"], r["impact"]["unloaded"]) for r in b["responses"]]) for b in bands
    ]


def test_attractor_bands_merge_stable_responses_and_take_the_time_domain_where_none_is_stable():
    """A synthetic sweep: the T-branch stable without impacts up to a period doubling located at
    1120 r/min, a stable period-2 branch from 1050 r/min (coexisting below the doubling) with
    impacts from 1200, unstable at 1300: there neither is stable and the time domain's verdict
    (non_periodic_checks) is the band's response."""
    ds = xr.Dataset(
        {
            "impact": (("point", "mesh"), np.array([[0, 0], [0, 0], [0, 1], [0, 1], [0, 1]], np.int8)),
            "stable": ("point", [1, 1, 0, 0, 0]),
            "segment": ("point", [0, 0, 0, 0, 0]),
            "special_kind": ("special", ["period-doubling"]),
            "special_value": ("special", [1120.0]),
            "special_point": ("special", [1]),
            "pd_rpm": ("pd_point", [1050.0, 1150.0, 1200.0, 1250.0, 1300.0]),
            "pd_branch": ("pd_point", [1, 1, 1, 1, 1]),
            "pd_period_multiple": ("pd_point", [2, 2, 2, 2, 2]),
            "pd_stable": ("pd_point", [1, 1, 1, 1, 0]),
            "pd_impact": (("pd_point", "mesh"), np.array([[0, 0], [0, 0], [0, 1], [0, 1], [0, 1]], np.int8)),
        },
        coords={"rpm": ("point", [1000.0, 1100.0, 1200.0, 1300.0, 1400.0])},
        attrs={
            "non_periodic_checks": json.dumps(
                [{"rpm": 1400.0, "period_multiple": None, "impact": {"engaged": "none", "unloaded": "double-sided"}}]
            )
        },
    )
    bands, summary = _attractor_summary(ds)
    assert summary == [
        (1000.0, 1000.0, [("periodic", "none")]),
        (1050.0, 1100.0, [("periodic", "none"), ("period-2", "none")]),
        # past the located doubling the T-orbit is unstable, although its nearer point is stable
        (1150.0, 1150.0, [("period-2", "none")]),
        (1200.0, 1250.0, [("period-2", "single-sided")]),
        (1300.0, 1400.0, [("time-domain", "double-sided")]),
    ]
    assert [b["coexisting"] for b in bands] == [False, True, False, False, False]
    assert bands[-1]["non_periodic"] and bands[-1]["time_domain"]["period_multiple"] is None
    # the rattle bands: the period-2 orbit's single-sided impacts, then the time domain's verdict
    from hbtool.analysis.sweep import attractor_bands, attractor_codes, attractor_rattle

    rattle = attractor_rattle(bands)
    assert [
        (b["rpm_from"], b["rpm_to"], b["impact"], b["source"], b["period_multiple"]) for b in rattle["unloaded"]
    ] == [
        (1200.0, 1250.0, "single-sided", "period-2", 2),
        (1300.0, 1400.0, "double-sided", "time-domain", None),
    ]
    assert rattle["engaged"] == []
    codes, both = attractor_codes(ds, np.array([1000.0, 1075.0, 1225.0, 1350.0, 1500.0]))
    assert codes[:, 1].tolist() == [0, 0, 1, 2, -1] and both.tolist() == [False, True, False, False, False]
    # without the time domain's verdict the band is unknown, not rattle-free
    ds.attrs["non_periodic_checks"] = "[]"
    (*_, last) = attractor_rattle(attractor_bands(ds))["unloaded"]
    assert (last["rpm_from"], last["rpm_to"], last["impact"], last["source"]) == (1300.0, 1400.0, "unknown", "none")
    assert attractor_codes(ds, np.array([1350.0]))[0].tolist() == [[-2, -2]]


def test_attractor_rattle_without_stability_is_the_branch_rattle_marked_not_computed():
    """A sweep without stability: every traced response counts, the rattle bands are the
    T-branch's, and each says its stability was not computed."""
    ds = xr.Dataset(
        {
            "impact": (("point", "mesh"), np.array([[0, 0], [0, 1], [0, 1], [0, 0]], np.int8)),
            "stable": ("point", np.zeros(4, bool)),
            "max_multiplier": ("point", np.full(4, np.nan)),
            "segment": ("point", np.zeros(4, int)),
        },
        coords={"rpm": ("point", [1000.0, 1100.0, 1200.0, 1300.0])},
        attrs={"stability_method": "none"},
    )
    s = sweep_summary(ds)
    (band,) = s["rattle"]["unloaded"]
    assert (band["rpm_from"], band["rpm_to"], band["impact"], band["stability"]) == (
        1100.0,
        1200.0,
        "single-sided",
        "not computed",
    )
    assert [(b["rpm_from"], b["rpm_to"]) for b in s["rattle_branch"]["unloaded"]] == [(1100.0, 1200.0)]
    assert all(b["stability"] == "not computed" and not b["non_periodic"] for b in s["attractor"])


def test_attractor_bands_report_the_coexisting_responses_past_a_fold():
    """An S-shaped T-branch: the lower branch (no impacts) folds at 1300 r/min, the unstable
    middle one runs back to a fold at 1100, the upper one (single-sided) goes on: between the
    folds both stable responses are reported, and a run-up and a run-down jump at different
    folds (hysteresis)."""
    rpm = [1000.0, 1100.0, 1200.0, 1300.0, 1250.0, 1150.0, 1100.0, 1200.0, 1300.0, 1400.0]
    impact = [0, 0, 0, 0, 0, 0, 1, 1, 1, 1]
    ds = xr.Dataset(
        {
            "impact": (("point", "mesh"), np.array([[0, c] for c in impact], np.int8)),
            "stable": ("point", [1, 1, 1, 1, 0, 0, 1, 1, 1, 1]),
            "segment": ("point", np.zeros(len(rpm), int)),
        },
        coords={"rpm": ("point", rpm)},
    )
    bands, summary = _attractor_summary(ds)
    assert summary == [
        (1000.0, 1000.0, [("periodic", "none")]),
        (1100.0, 1300.0, [("periodic", "none"), ("periodic", "single-sided")]),
        (1400.0, 1400.0, [("periodic", "single-sided")]),
    ]
    assert [b["coexisting"] for b in bands] == [False, True, False]
    # the rattle: the upper response's single-sided impacts, coexisting with the quiet one between the folds
    from hbtool.analysis.sweep import attractor_rattle

    (with_other, alone) = attractor_rattle(bands)["unloaded"]
    assert (with_other["rpm_from"], with_other["rpm_to"], alone["rpm_from"], alone["rpm_to"]) == (
        1100.0,
        1300.0,
        1400.0,
        1400.0,
    )
    assert [c["impact"]["unloaded"] for c in with_other["coexisting"]] == ["none"] and alone["coexisting"] == []
    # a run-up stays on the lower response up to the upper fold, a run-down on the upper one down to the lower fold
    from hbtool.analysis.sweep.attractors import run_jumps

    jumps = run_jumps(bands)
    ((up,), (down,)) = jumps["run_up"], jumps["run_down"]
    assert (up["rpm_from"], up["rpm_to"]) == (1300.0, 1400.0) and up["to"]["impact"]["unloaded"] == "single-sided"
    assert (down["rpm_from"], down["rpm_to"]) == (1000.0, 1100.0) and down["to"]["impact"]["unloaded"] == "none"


@pytest.mark.slow
def test_b_coast_neimark_sacker_band_is_classified_by_the_time_domain(vehicle):
    """B-coast near 2100 r/min: the T-orbit (double-sided rattle) is unstable by Neimark-Sacker and
    no other branch is traced: the band is non-periodic for HB, and the time domain from that
    orbit (100 periods, 50 of them a warm-up) says double-sided impacts, not periodic. About
    60 s: marked slow."""
    opt = SweepOptions(check_points=0, non_periodic_periods=100)
    s = sweep_summary(sweep_case(vehicle.case("B", "coast"), 2080.0, 2120.0, opt).dataset)
    (band,) = s["attractor"]
    assert band["non_periodic"] and band["rpm_from"] == 2080.0 and band["rpm_to"] == 2120.0
    assert band["responses"] == [
        {"source": "time-domain", "period_multiple": None, "impact": {"engaged": "none", "unloaded": "double-sided"}}
    ]
    assert band["time_domain"]["status"] == "not_periodic"


def test_a_start_found_only_at_the_end_of_the_range_is_traced_back_over_it(vehicle, monkeypatch):
    """When the only start that converges is at the last speed, the back-trace covers the range
    and no empty forward trace is run (it raised a ModelError before)."""
    import hbtool.analysis.sweep.stretches as st

    real = st._start

    def at_the_end(laws, opt, case, span, initial, deadline):
        sol, _, tried = real(laws, opt, case, (span[1], span[0]), initial, deadline)
        return sol, span[1], tried

    monkeypatch.setattr(st, "_start", at_the_end)
    res = sweep_case(
        vehicle.case("B", "wot"), 1750.0, 1800.0, SweepOptions(harmonics=12, stability=False, check_points=0)
    )
    rpm = res.dataset["rpm"].values
    assert res.status == "complete" and rpm[0] == pytest.approx(1750.0) and rpm[-1] == pytest.approx(1800.0)
    assert np.all(np.diff(rpm) > 0)


def test_doublings_past_the_budget_are_listed_as_skipped(monkeypatch):
    """With the wall-time budget used up, trace_doubled switches at no doubling and lists each
    one it left, instead of dropping it silently."""
    import time
    import types

    import hbtool.analysis.sweep.doubled as dbl

    def never(*a, **k):
        raise AssertionError("no branch is traced past the deadline")

    monkeypatch.setattr(dbl, "continue_cascade", never)
    pd = [types.SimpleNamespace(kind="period-doubling", x=np.zeros(3), lam=lam, index=0) for lam in (2927.0, 3640.0)]
    trace = types.SimpleNamespace(concatenated=lambda: {"rpm": np.array([2900.0, 3700.0])}, specials=pd)
    skipped: list[float] = []
    out = dbl.trace_doubled(None, SweepOptions(), 1.0, trace, (2900.0, 3700.0), time.perf_counter() - 1.0, skipped)
    assert out == [] and skipped == [2927.0, 3640.0]


def test_non_periodic_checks_past_the_budget_are_skipped_and_give_no_verdict():
    """A time-domain check the budget has no time left for is recorded as skipped; the band then
    stays without a response (its rattle "unknown"), not "no impacts"."""
    import types

    from hbtool.analysis.sweep.attractors import attractor_bands, attractor_rattle
    from hbtool.analysis.sweep.dataset import non_periodic_checks

    ds = xr.Dataset(
        {
            "impact": (("point", "mesh"), np.array([[0, 0], [0, 2], [0, 2]], np.int8)),
            "stable": ("point", [1, 0, 0]),
            "segment": ("point", [0, 0, 0]),
        },
        coords={"rpm": ("point", [1000.0, 1100.0, 1200.0])},
    )
    run = types.SimpleNamespace(opt=SweepOptions(non_periodic_periods=50), seconds_left=lambda: 0.0)
    (rec,) = non_periodic_checks(run, ds, {"rpm": np.array([1000.0, 1100.0, 1200.0])})
    assert rec["status"] == "skipped" and rec["band"] == [1100.0, 1200.0]
    ds.attrs["non_periodic_checks"] = json.dumps([rec])
    band = attractor_bands(ds)[-1]
    assert band["non_periodic"] and band["responses"] == [] and "time_domain" not in band
    assert attractor_rattle(attractor_bands(ds))["unloaded"][-1]["impact"] == "unknown"


def test_ctrl_c_while_post_processing_the_doubled_branches_keeps_the_sweep(vehicle, monkeypatch):
    """Ctrl-C in the doubled branches' post-processing: the T-branch's points are kept and the
    status says interrupted (the KeyboardInterrupt lost the whole sweep before)."""
    import hbtool.analysis.sweep.dataset as dsm

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(dsm, "with_doubled", interrupted)
    opt = SweepOptions(harmonics=12, check_points=0, period_doubling=True, stability_harmonics=4)
    res = sweep_case(vehicle.case("B", "wot"), 1800.0, 1850.0, opt)
    assert res.status == "interrupted" and res.dataset.sizes["point"] > 2
    assert res.dataset.attrs["status"] == "interrupted" and "period-doubled" in res.dataset.attrs["message"]


def test_a_point_between_two_bridged_gaps_is_a_response_and_the_rattle_band_spans_the_gaps():
    """A direct solve between two bridged gaps (the T-branch broken on both sides of it) is the
    branch at its own speed, and the rattle band on both sides of the gaps is one band."""
    from hbtool.analysis.sweep.attractors import responses_at

    ds = xr.Dataset(
        {
            "impact": (("point", "mesh"), np.array([[0, 1]] * 5, np.int8)),
            "stable": ("point", np.ones(5, bool)),
            "segment": ("point", [0, 0, 1, 2, 2]),
        },
        coords={"rpm": ("point", [1000.0, 1100.0, 1150.0, 1200.0, 1250.0])},
        attrs={"gaps_rpm": json.dumps([[1100.0, 1150.0], [1150.0, 1200.0]])},
    )
    assert [r["rpm_point"] for r in responses_at(ds, 1150.0)] == [1150.0]
    assert responses_at(ds, 1125.0) == []  # inside a gap: not traced
    ((band,),) = [sweep_summary(ds)["rattle"]["unloaded"]]
    assert (band["rpm_from"], band["rpm_to"], band["impact"]) == (1000.0, 1250.0, "single-sided")


def _mesh_oscillators(damping: np.ndarray):
    """Two unit linear oscillators with damping ``damping``, forced by cos(omega t), whose
    elements are named as the driveline's meshes (clearances never reached)."""
    from hbtool.eom.elements import Backlash
    from hbtool.eom.system import HarmonicExcitation, MechanicalSystem

    return MechanicalSystem(
        mass=np.eye(2),
        damping=np.diag(damping),
        stiffness=np.eye(2),
        elements=(
            Backlash([1.0, 0.0], stiffness=1.0, gap=1e3, name="engaged_mesh"),
            Backlash([0.0, 1.0], stiffness=1.0, gap=1e3, name="unloaded_mesh"),
        ),
        excitation=HarmonicExcitation(mean=[0.0, 0.0], cos=[[1.0, 1.0]], sin=[[0.0, 0.0]]),
    )


def test_non_periodic_check_leaves_the_unstable_orbit_before_it_is_judged():
    """Started on an unstable periodic orbit, a run stays periodic to the tolerance for many
    periods: the check's first half is a warm-up, so its verdict is what the run settles on.
    Two forced linear oscillators named as the driveline's meshes (clearances never reached),
    the first with negative damping: its forced orbit is unstable (multiplier exp(pi/omega
    0.05) = 1.37 per period at omega = 0.5), the run from it grows without bound; started 1e-6
    off the orbit it is still within the periodicity tolerance after the first tested chunk."""
    import types

    from hbtool.analysis.sweep.dataset import non_periodic_checks

    omega, c = 0.5, np.array([-0.05, 0.2])
    system = _mesh_oscillators(c)
    x = 1.0 / (1.0 - omega**2 + 1j * omega * c)  # forced orbit q = Re(x e^{i omega t})
    coef = np.stack([[0.0, z.real, -z.imag] for z in x]) + np.array([[0.0, 1e-6, 0.0], [0.0, 0.0, 0.0]])
    ds = xr.Dataset(
        {"impact": (("point", "mesh"), np.zeros((2, 2), np.int8)), "stable": ("point", [0, 0]),
         "segment": ("point", [0, 0])},
        coords={"rpm": ("point", [1000.0, 1001.0])},
    )  # fmt: skip
    pts = {"rpm": np.array([1000.0, 1001.0]), "harmonics": np.array([1, 1]), "coefficients": [coef, coef]}
    run = types.SimpleNamespace(
        opt=SweepOptions(non_periodic_periods=60),
        seconds_left=lambda: float("inf"),
        model=types.SimpleNamespace(system=system),
        factor=omega / 1000.0,
    )
    (rec,) = non_periodic_checks(run, ds, pts)
    assert rec["warm_up_periods"] == 30 and rec["status"] == "not_periodic" and rec["period_multiple"] is None
    # the same start judged from its first chunk on: "periodic" (what the warm-up prevents)
    from hbtool.solvers.hb.basis import HarmonicBasis
    from hbtool.solvers.timedomain import simulate_steady_state

    b = HarmonicBasis(1, 3)
    q0, v0 = b.synthesize(coef)[:, 0], b.synthesize(b.derivative(coef, omega))[:, 0]
    assert simulate_steady_state(system, omega, q0=q0, qdot0=v0, max_periods=60).status == "periodic"


def test_a_wide_non_periodic_band_gets_one_check_per_stretch_and_each_answers_for_its_part():
    """A non-periodic band wider than NON_PERIODIC_SPACING is cut into equal stretches, each
    checked on its own: the rattle may change inside the band (B-coast 3256-3654 r/min), and one
    run at the band's middle would answer for all of it."""
    from hbtool.analysis.sweep.attractors import attractor_bands, attractor_codes
    from hbtool.analysis.sweep.dataset import NON_PERIODIC_SPACING, _check_stretches

    rpm = np.arange(1000.0, 1251.0, 10.0)
    ds = xr.Dataset(
        {"impact": (("point", "mesh"), np.zeros((rpm.size, 2), np.int8)), "stable": ("point", np.zeros(rpm.size, int)),
         "segment": ("point", np.zeros(rpm.size, int))},
        coords={"rpm": ("point", rpm)},
    )  # fmt: skip
    stretches = [s for _, s in _check_stretches(attractor_bands(ds))]
    assert NON_PERIODIC_SPACING == 100.0 and len(stretches) == 3
    assert stretches[0][0] == 1000.0 and stretches[-1][1] == 1250.0
    assert all(abs((hi - lo) - 250.0 / 3) < 1e-9 for lo, hi in stretches)

    def rec(r, band, impact, status="not_periodic"):
        return {"rpm": r, "band": band, "status": status, "period_multiple": None,
                "impact": {"engaged": "none", "unloaded": impact}}  # fmt: skip

    (a, b), (c, d), (e, f) = stretches
    ds.attrs["non_periodic_checks"] = json.dumps(
        [rec(1040.0, [a, b], "single-sided"), rec(1120.0, [c, d], "none"), rec(1210.0, [e, f], "", "skipped")]
    )
    parts = attractor_bands(ds)
    assert [(p["rpm_from"], p["rpm_to"]) for p in parts] == [(1000.0, b), (b, d), (d, 1250.0)]
    assert [p["responses"][0]["impact"]["unloaded"] for p in parts[:2]] == ["single-sided", "none"]
    assert parts[2]["responses"] == [] and "time_domain" not in parts[2]  # skipped: no verdict
    codes, _ = attractor_codes(ds, np.array([1010.0, 1150.0, 1230.0]))
    assert codes[:, 1].tolist() == [1, 0, -2]  # the skipped stretch stays unknown


def test_a_stretch_without_a_point_of_its_own_is_checked_at_its_middle_from_the_nearest_orbit():
    """A non-periodic band traced in long steps leaves a stretch without a point of the branch
    (B-coast 3256-3356 r/min): its check runs at the stretch's middle speed, started from the
    nearest point's orbit, so it answers for its own stretch. Two damped linear oscillators named
    as the meshes (clearances never reached): each run settles on the forced orbit of the speed
    it ran at, whose P-P deflection 2 / |1 - w^2 + i w c| tells which speed that was."""
    import types

    from hbtool.analysis.sweep.dataset import non_periodic_checks

    c = np.array([0.3, 0.3])
    system = _mesh_oscillators(c)
    rpm = np.array([1000.0, 1010.0, 1250.0])
    factor = 0.5 / 1000.0

    def orbit(r):
        x = 1.0 / (1.0 - (factor * r) ** 2 + 1j * factor * r * c)
        return np.stack([[0.0, z.real, -z.imag] for z in x])

    ds = xr.Dataset(
        {"impact": (("point", "mesh"), np.zeros((3, 2), np.int8)), "stable": ("point", [0, 0, 0]),
         "segment": ("point", [0, 0, 0])},
        coords={"rpm": ("point", rpm)},
    )  # fmt: skip
    pts = {"rpm": rpm, "harmonics": np.array([1, 1, 1]), "coefficients": [orbit(r) for r in rpm]}
    run = types.SimpleNamespace(
        opt=SweepOptions(non_periodic_periods=80),
        seconds_left=lambda: float("inf"),
        model=types.SimpleNamespace(system=system),
        factor=factor,
    )
    recs = non_periodic_checks(run, ds, pts)
    # stretches 1000-1083.3 (points 1000, 1010), 1083.3-1166.7 (none), 1166.7-1250 (1250)
    assert [r["rpm"] for r in recs] == pytest.approx([1010.0, 1125.0, 1250.0])
    assert [r["start_rpm"] for r in recs] == [1010.0, 1010.0, 1250.0]
    for r in recs:
        w = factor * r["rpm"]
        assert r["period_multiple"] == 1
        assert r["pp_disp"]["unloaded"] == pytest.approx(2.0 / abs(1.0 - w**2 + 1j * w * c[1]), rel=1e-3)
