"""Rattle boundaries of the driveline (hbtool.analysis.boundary, ``hbtool boundary``): a curve
continued from the start sweep's band edge passes through the band edge that a sweep at another
parameter value locates; the CLI's output and bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

from hbtool.analysis.boundary import rattle_boundaries
from hbtool.analysis.sweep import SweepOptions, sweep_case
from hbtool.config import load_vehicle, vehicle_builder

KEY = "clutch.C.stiffness[3]"
#: H = 32 keeps the test short; the boundary and the sweep use the same laws and H
OPT = SweepOptions(harmonics=32)


_VEHICLE_AT = vehicle_builder(KEY)


def _case(value: float):
    return _VEHICLE_AT(value).case("C", "wot", 2200.0)


def test_the_continued_onset_is_where_a_sweep_at_another_stiffness_finds_it():
    """C-WOT, the unloaded pair's onset of single-sided rattle near 2304 r/min at a last-stage
    stiffness of 400: continued to 560, the curve ends where the sweep at 560 locates its
    onset (both on the exact laws at H = 32; the sweep's edge is located to ~2e-3 r/min)."""
    res = rattle_boundaries(_case, KEY, (400.0, 560.0), (2200.0, 2400.0), OPT)
    assert res["status"] == "complete" and res["sweep"]["status"] == "complete"
    (curve,) = res["curves"]
    assert (curve["kind"], curve["pair"], curve["flank"], curve["held"]) == (
        "grazing-single",
        "unloaded",
        "upper",
        "contact",
    )
    assert curve["points"][0]["value"] == 400.0 and 2300.0 < curve["start_rpm"] < 2310.0
    end = curve["points"][-1]
    assert end["value"] == pytest.approx(560.0, abs=1e-9)
    sweep = sweep_case(_case(560.0), 2200.0, 2400.0, SweepOptions(harmonics=32, stability=False, check_points=0))
    ds = sweep.dataset
    edges = [float(v) for k, v in zip(ds["special_kind"].values, ds["special_value"].values) if "unloaded" in str(k)]
    assert len(edges) == 1
    assert end["rpm"] == pytest.approx(edges[0], abs=0.05)
    assert abs(end["rpm"] - curve["start_rpm"]) > 20.0  # the stiffness moved the onset


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "hbtool", *args], capture_output=True, text=True, timeout=600)


def test_cli_boundary_json_netcdf_plot(tmp_path):
    out, png = tmp_path / "b.nc", tmp_path / "b.png"
    r = run_cli("boundary", "--clutch", "C", "--condition", "wot", "--rpm", "2200:2400", "--vary", KEY,
                "--range", "400:450", "--harmonics", "32", "--json", "--out", str(out), "--plot", str(png),
                "--at", "420,999")  # fmt: skip
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["status"] == "complete" and s["parameter"] == KEY and s["wall_time_s"] > 0
    (c,) = s["curves"]
    assert c["kind"] == "grazing-single" and c["pair"] == "unloaded" and c["status"] == "complete"
    assert {"rpm", "value"} == set(c["points"][0]) and c["points"][-1]["value"] == pytest.approx(450.0)
    assert (c["below"], c["above"]) == ("none", "single-sided")
    # solved exactly at 420 (between traced points); 999 is outside the curve: left out
    (a,) = c["at_values"]
    assert a["value"] == 420.0 and a["converged"]
    near = sorted(c["points"], key=lambda p: abs(p["value"] - 420.0))[:2]
    assert min(p["rpm"] for p in near) - 1.0 < a["rpm"] < max(p["rpm"] for p in near) + 1.0
    ds = xr.load_dataset(out, engine="scipy")
    assert ds["rpm"].attrs["units"] == "r/min" and ds.sizes["boundary_point"] == len(c["points"])
    assert json.loads(ds.attrs["curves"])[0]["kind"] == "grazing-single"
    assert png.stat().st_size > 0


def test_cli_boundary_without_a_grazing_exits_1_with_a_status():
    r = run_cli("boundary", "--clutch", "C", "--condition", "wot", "--rpm", "3000:3100", "--vary", KEY,
                "--range", "400:450", "--harmonics", "16", "--json")  # fmt: skip
    assert r.returncode == 1, r.stderr
    s = json.loads(r.stdout)
    assert s["status"] == "no grazing" and s["curves"] == [] and "locates no grazing" in s["message"]


@pytest.mark.parametrize(
    "args, words",
    [
        (("--vary", "clutch.C.no_such_key", "--range", "1:2"), "no_such_key"),
        (("--vary", KEY, "--range", "400:abc"), "--range"),
        (("--vary", KEY, "--range", "400:400"), "--range"),
        (("--vary", KEY, "--range", "400:-5"), "stiffness"),
        (("--vary", KEY, "--range", "400:900", "--rpm", "0:2000"), "r/min"),
        (("--vary", KEY, "--range", "400:900", "--at", "5x"), "--at"),
        (("--vary", "load", "--range", "1:1.2"), "condition.wot.load"),
        # an engine torque map that does not cover the speed range
        (
            (
                "--vary",
                KEY,
                "--range",
                "400:900",
                "--rpm",
                "1800:3400",
                "--set",
                "condition.wot.torque=map",
                "--set",
                "condition.wot.map.rpm=[1000, 2000]",
                "--set",
                "condition.wot.map.mean=[150, 160]",
                "--set",
                "condition.wot.map.amplitudes=[[250], [260]]",
                "--set",
                "condition.wot.map.phases=[[-1.9], [-1.9]]",
            ),
            "leaves the engine torque map",
        ),
    ],
)
def test_cli_boundary_bad_input_exits_3_before_any_work(args, words):
    r = run_cli("boundary", "--clutch", "C", *args)
    assert r.returncode == 3, (r.returncode, r.stderr)
    assert words in r.stderr and "Traceback" not in r.stderr


def test_continuation_in_the_stiffness_meets_the_sweep_and_the_boundary():
    """At 2280 r/min, the response continued in the last-stage stiffness from 400: at one of its
    points it is the speed sweep's orbit at that stiffness (P-P within 1e-6); its located onset
    of single-sided rattle is where the boundary curve, solved at that stiffness, crosses
    2280 r/min (three continuations, one grazing)."""
    from hbtool.analysis.vary import vary_parameter, vary_summary

    ds = vary_parameter(_case, KEY, (400.0, 600.0), 2280.0, OPT)
    s = vary_summary(ds)
    assert s["parameter"] == KEY and s["rpm"] == 2280.0 and s["points"] > 3
    assert ds["value"].values[0] == 400.0 and ds["pp_disp"].dims == ("point", "mesh")
    (graze,) = [g for g in s["grazings"] if g["pair"] == "unloaded"]
    assert graze["which"] == "leaves-upper" and 450.0 < graze["value"] < 580.0
    assert s["rattle"]["unloaded"][0]["impact"] == "single-sided"
    j = int(np.flatnonzero(ds["value"].values < graze["value"])[-1] // 2)  # a point before the onset
    v = float(ds["value"].values[j])
    sweep = sweep_case(_case(v), 2280.0, 2282.0, SweepOptions(harmonics=32, stability=False, check_points=0))
    np.testing.assert_allclose(sweep.dataset["pp_disp"].values[0], ds["pp_disp"].values[j], rtol=1e-6)
    res = rattle_boundaries(_case, KEY, (400.0, 600.0), (2200.0, 2400.0), OPT, at_values=(graze["value"],))
    (at,) = res["curves"][0]["at_values"]
    assert at["converged"] and at["rpm"] == pytest.approx(2280.0, abs=0.05)


def test_cli_vary_json_netcdf_plot(tmp_path):
    out, png = tmp_path / "v.nc", tmp_path / "v.png"
    r = run_cli("vary", "--clutch", "C", "--condition", "wot", "--rpm", "2280", "--vary", KEY, "--range", "400:480",
                "--harmonics", "32", "--json", "--out", str(out), "--plot", str(png))  # fmt: skip
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["status"] == "complete" and s["grazings"] == [] and s["rattle"]["unloaded"] == []
    ds = xr.load_dataset(out, engine="scipy")
    assert ds["value"].values[0] == 400.0 and ds["value"].values[-1] == pytest.approx(480.0)
    assert ds.attrs["parameter"] == KEY and "provenance_commit" in ds.attrs
    assert png.stat().st_size > 0


@pytest.mark.parametrize(
    "args, words",
    [
        (("--rpm", "2280", "--vary", KEY, "--range", "400"), "--range"),
        (("--rpm", "0", "--vary", KEY, "--range", "400:500"), "r/min"),
        (("--rpm", "2280", "--vary", "clutch.C.nope", "--range", "400:500"), "nope"),
        (("--rpm", "2280", "--vary", KEY, "--range", "400:-1"), "stiffness"),
    ],
)
def test_cli_vary_bad_input_exits_3(args, words):
    r = run_cli("vary", "--clutch", "C", *args)
    assert r.returncode == 3, (r.returncode, r.stderr)
    assert words in r.stderr and "Traceback" not in r.stderr


def test_a_boundary_from_a_stored_sweep_is_the_same_without_running_one(tmp_path):
    """``hbtool sweep --out`` stores the orbit at every located band edge (``special_orbit``);
    ``hbtool boundary --from-sweep`` starts from it, runs no sweep and traces the same curve. A
    sweep made at another stiffness is caught: its edge is not where the grazing is."""
    out = tmp_path / "s.nc"
    r = run_cli("sweep", "--clutch", "C", "--condition", "wot", "--rpm", "2200:2400", "--harmonics", "32",
                "--set", f"{KEY}=400.0", "--no-stability", "--check-points", "0", "--out", str(out), "--json",
                "--no-progress")  # fmt: skip
    assert r.returncode == 0, r.stderr
    ds = xr.load_dataset(out, engine="scipy")
    assert ds["special_orbit"].dims == ("special", "orbit_dof", "orbit_coefficient")
    stored = rattle_boundaries(_case, KEY, (400.0, 450.0), (2200.0, 2400.0), OPT, start_sweep=ds)
    fresh = rattle_boundaries(_case, KEY, (400.0, 450.0), (2200.0, 2400.0), OPT)
    assert stored["sweep"]["wall_time_s"] == 0.0 and stored["status"] == "complete"
    (a,), (b,) = stored["curves"], fresh["curves"]
    assert a["points"][-1]["rpm"] == pytest.approx(b["points"][-1]["rpm"], abs=1e-6)
    wrong = rattle_boundaries(_case, KEY, (600.0, 650.0), (2200.0, 2400.0), OPT, start_sweep=ds)
    assert (
        wrong["curves"][0]["status"] == "failed" and "was the sweep made at that value" in wrong["curves"][0]["message"]
    )
    r = run_cli("boundary", "--clutch", "C", "--condition", "coast", "--rpm", "2200:2400", "--vary", KEY,
                "--range", "400:450", "--from-sweep", str(out))  # fmt: skip
    assert r.returncode == 3 and "not coast" in r.stderr


def test_part_load_scales_the_torque_and_rebalances_the_drags():
    """condition.wot.load: mean and harmonics scale with it, the drags are rebalanced on the mean;
    a load the steady drag balance cannot carry (the road load alone exceeds the mean torque) and
    a load outside (0, 1] are errors naming their cause."""
    from hbtool.exceptions import ModelError

    full = load_vehicle().case("C", "wot", 1800.0)
    part = load_vehicle(overrides=["condition.wot.load=0.9"]).case("C", "wot", 1800.0)
    assert part.torque.mean == pytest.approx(0.9 * full.torque.mean)
    assert part.torque.amplitudes == pytest.approx(tuple(0.9 * a for a in full.torque.amplitudes))
    assert part.torque.phases == full.torque.phases
    assert part.drags.unloaded_gear < full.drags.unloaded_gear  # less gearbox drag left at part load
    total = lambda c: c.drags.input_shaft + c.drags.unloaded_gear + c.drags.output_shaft  # noqa: E731
    assert total(part) < total(full)
    assert load_vehicle(overrides=["condition.wot.load=0.75"]).case("C", "wot").drags.unloaded_gear > 0.0
    with pytest.raises(ModelError, match="no steady drag balance"):
        load_vehicle(overrides=["condition.wot.load=0.7"])
    with pytest.raises(ModelError, match=r"condition.wot.load must be in \(0, 1\]"):
        load_vehicle(overrides=["condition.wot.load=1.5"])


def test_cli_boundary_over_the_engine_load():
    """``--vary load``: the onset of single-sided rattle moves down in engine speed as the load
    (and with it the unloaded gear's drag) falls; at coast --vary load is refused."""
    r = run_cli("boundary", "--clutch", "C", "--condition", "wot", "--rpm", "2150:2350", "--vary", "load",
                "--range", "1.0:0.99", "--harmonics", "32", "--json")  # fmt: skip
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["parameter"] == "condition.wot.load" and s["status"] == "complete"
    (c,) = s["curves"]
    assert c["kind"] == "grazing-single" and c["points"][0]["value"] == 1.0
    assert c["points"][-1]["value"] == pytest.approx(0.99) and c["points"][-1]["rpm"] < c["points"][0]["rpm"] - 5.0
    r = run_cli("vary", "--clutch", "C", "--condition", "coast", "--rpm", "2280", "--vary", "load", "--range", "1:0.9")
    assert r.returncode == 3 and "applies to the wot condition" in r.stderr


def test_a_period_doubling_curve_meets_the_doubling_a_sweep_at_another_damping_locates():
    """B-coast doubles its period near 2930 r/min. With stability the start sweep at damping
    ratio 0.05 locates it and the doubling is continued in the ratio with the speed free; at
    0.06 the curve (the doubled HB problem's odd block singular) is where the sweep at 0.06
    locates its doubling (the sampled monodromy's multiplier through -1) within 10 r/min, above
    it by about the 4.8 r/min the two test functions differ by at the start
    (validation/results/doubling_boundary_checks.md)."""
    at = vehicle_builder("damping.ratio")

    def case(v):
        return at(v).case("B", "coast", 2850.0)

    opt = SweepOptions(harmonics=128, check_points=0)
    res = rattle_boundaries(case, "damping.ratio", (0.05, 0.06), (2850.0, 3100.0), opt, at_values=(0.06,),
                            stability=True)  # fmt: skip
    assert res["status"] == "complete"
    (curve,) = [c for c in res["curves"] if c["kind"] == "period-doubling"]
    assert curve["pair"] is None and curve["status"] == "complete"
    assert abs(curve["points"][0]["rpm"] - curve["start_rpm"]) < 10.0
    (solved,) = curve["at_values"]
    assert solved["converged"] and solved["value"] == 0.06
    ds = sweep_case(case(0.06), 2850.0, 3100.0, opt).dataset
    (pd,) = [float(v) for k, v in zip(ds["special_kind"].values, ds["special_value"].values) if k == "period-doubling"]
    assert 0.0 < solved["rpm"] - pd < 10.0
    # the curve moved with the damping by more than that difference: the test can tell
    assert solved["rpm"] - curve["points"][0]["rpm"] > 10.0


def test_cli_boundary_with_stability_traces_the_period_doubling(tmp_path):
    """``--stability``: the start sweep's doubling starts a curve; JSON pair null, NetCDF pair ''."""
    out = tmp_path / "pd.nc"
    r = run_cli("boundary", "--clutch", "B", "--condition", "coast", "--rpm", "2900:2960", "--vary", "damping.ratio",
                "--range", "0.05:0.052", "--stability", "--json", "--out", str(out))  # fmt: skip
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    (c,) = s["curves"]
    assert (c["kind"], c["pair"], c["flank"], c["status"]) == ("period-doubling", None, None, "complete")
    assert c["points"][-1]["value"] == pytest.approx(0.052) and c["wall_time_s"] > 0
    ds = xr.load_dataset(out, engine="scipy")
    assert ds["kind"].values.tolist() == ["period-doubling"] and ds["pair"].values.tolist() == [""]


def test_cli_map_with_boundaries_draws_the_continued_curve_over_the_sweeps(tmp_path):
    """``hbtool map --boundaries``: the first sweep's onset continued over the values (no sweep
    more), in the JSON, the NetCDF and over the map's cells; the curve passes within a grid step
    of where the map's cells change from no impacts to single-sided."""
    out, png = tmp_path / "m.nc", tmp_path / "m.png"
    r = run_cli("map", "--clutch", "C", "--condition", "wot", "--rpm", "2200:2400", "--vary", KEY, "--range",
                "400:450", "--values", "3", "--harmonics", "32", "--no-stability", "--boundaries", "--json",
                "--out", str(out), "--plot", str(png), "--no-progress")  # fmt: skip
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    b = s["boundaries"]
    assert b["status"] == "complete"
    (c,) = b["curves"]
    assert (c["kind"], c["pair"]) == ("grazing-single", "unloaded")
    assert c["points"][0]["value"] == 400.0 and c["points"][-1]["value"] == pytest.approx(450.0)
    ds = xr.load_dataset(out, engine="scipy")
    assert ds["boundary_rpm"].attrs["units"] == "r/min" and ds.sizes["boundary_point"] == len(c["points"])
    step = float(ds["rpm"].values[1] - ds["rpm"].values[0])
    curve_v = np.array([p["value"] for p in c["points"]])
    curve_r = np.array([p["rpm"] for p in c["points"]])
    for v, row in zip(ds["value"].values, ds["impact"].sel(mesh="unloaded").values):
        onset = float(ds["rpm"].values[np.argmax(row == 1)])  # the first single-sided cell
        assert abs(float(np.interp(v, curve_v, curve_r)) - onset) <= step + 1e-9
    assert png.stat().st_size > 0
