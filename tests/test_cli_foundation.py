"""CLI smoke tests of the foundation commands: modes, frf, clutch, config, run."""

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_modes_json(run_cli):
    code, out, _ = run_cli("modes", "--json")
    assert code == 0
    data = json.loads(out)
    f = data["natural_frequencies_hz"]
    assert f == sorted(f) and len(f) == 5 == len(data["damping_ratios"])
    for ours, paper in zip(f, (7.6, 60.6, 273.0)):
        assert abs(ours / paper - 1) < 0.005


def test_modes_with_set_clutch_stiffness(run_cli):
    code, out, _ = run_cli("modes", "--json", "--set", "driveline.stiffness.clutch=7352")
    assert code == 0
    assert abs(json.loads(out)["natural_frequencies_hz"][1] - 102.0) < 1.0


def test_frf_plot(run_cli, tmp_path):
    png = tmp_path / "frf.png"
    code, _, _ = run_cli("frf", "--plot", str(png))
    assert code == 0 and png.stat().st_size > 10_000


def test_clutch_plot_and_json(run_cli, tmp_path):
    png = tmp_path / "clutch.png"
    code, out, _ = run_cli("clutch", "--plot", str(png), "--json")
    assert code == 0 and png.stat().st_size > 10_000
    assert set(json.loads(out)) == {"A", "B", "C"}


def test_config_show_is_valid_toml_with_the_override(run_cli):
    code, out, _ = run_cli("config", "show", "--set", "driveline.inertia.flywheel=0.2")
    assert code == 0
    assert tomllib.loads(out)["driveline"]["inertia"]["flywheel"] == 0.2


def test_config_show_output_can_be_passed_back(run_cli, tmp_path):
    _, out, _ = run_cli("config", "show")
    path = tmp_path / "mine.toml"
    path.write_text(out.replace("flywheel = 0.138", "flywheel = 0.3"))
    code, out2, _ = run_cli("modes", "--json", "--config", str(path))
    assert code == 0
    assert json.loads(out2)["natural_frequencies_hz"][0] != pytest.approx(7.606, rel=1e-3)


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["modes", "--set", "driveline.inertia.flywheel=-1"], "driveline.inertia.flywheel must be > 0, got -1"),
        (["modes", "--set", "driveline.inertia.clutch_hub=0"], "driveline.inertia.clutch_hub must be > 0, got 0"),
        (["modes", "--set", "driveline.inertia.flywheel=abc"], "must be a number, got 'abc'"),
        (["modes", "--set", "clutch.A.positive_angles=[0.3, 0.2, 0.1, 0.4]"], "non-decreasing"),
        (["modes", "--set", "clutch.A.stiffness=[1.0, 2.0]"], "has 4 entries but clutch.A.stiffness has 2"),
        (["modes", "--set", "bogus.key=1"], "unknown config key 'bogus'"),
        (["modes", "--config", "/nonexistent/file.toml"], "does not exist"),
        (["frf", "--range", "10:1"], "LO < HI"),
        (["modes", "--set", "condition.wot.rpm=0"], "condition.wot.rpm must be > 0, got 0"),
        (["modes", "--set", "condition.coast.drive.rpm=-3000"], "condition.coast.drive.rpm must be > 0"),
        (["simulate", "--rpm", "0"], "--rpm must be an engine speed in (0, 100000] r/min, got 0.0"),
    ],
)
def test_bad_input_exit_code_3_with_one_line_message(run_cli, argv, needle):
    code, out, err = run_cli(*argv)
    assert code == 3
    assert needle in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_usage_error_exit_code_2(run_cli):
    code, _, _ = run_cli("modes", "--no-such-option")
    assert code == 2


def test_run_writes_report_and_figures(run_cli, tmp_path):
    # the built-in study without its sweeps (those are covered by tests/test_designs.py)
    study = tmp_path / "study.toml"
    study.write_text(
        '[study]\nsteps = ["linear", "clutch", "criterion", "table4"]\n[[variant]]\nname = "A"\nclutch = "A"\n'
    )
    code, _, _ = run_cli("run", str(study), "--out", str(tmp_path))
    assert code == 0
    for name in ("report.md", "frf.png", "clutch.png", "modes.json"):
        assert (tmp_path / name).exists(), name
    report = (tmp_path / "report.md").read_text()
    assert "7.6" in report and "Linear rattle criterion" in report and "Table 4 by harmonic balance" in report
    assert (tmp_path / "criterion_rpm.png").exists()
    assert json.loads((tmp_path / "modes.json").read_text())["natural_frequencies_hz"][0] == pytest.approx(
        7.6, abs=0.05
    )
    # the six Table-4 cases by HB against the time-domain validator from rest (stored table)
    hb = {c["case"]: c for c in json.loads((tmp_path / "table4_hb.json").read_text())["cases"]}
    td = json.loads((ROOT / "validation" / "results" / "table4.json").read_text())["default"]
    assert len(hb) == 6
    for ref in td:
        case = hb[f"{ref['clutch']}-{ref['condition']}"]
        if not ref["periodic"]:
            # B-coast: no periodic state in the time domain from rest; HB finds the T-orbit
            # without impacts, which is unstable by period doubling (hb_stability.md)
            assert case["metrics"]["unloaded"]["impact"] == "none"
            continue
        assert case["status"] == "converged"
        for mesh, rtol in (("engaged", 0.03), ("unloaded", 0.10)):  # H = 128 (benchmarks/results/hb.md)
            ours, theirs = case["metrics"][mesh], ref["metrics"][mesh]
            assert ours["impact"] == theirs["impact"], (case["case"], mesh)
            assert ours["pp_accel"] == pytest.approx(theirs["pp_accel"], rel=rtol), (case["case"], mesh)


def test_console_script_help():
    out = subprocess.run([sys.executable, "-m", "hbtool.cli", "--help"], capture_output=True, text=True)
    assert out.returncode == 0
    for cmd in ("modes", "frf", "clutch", "config", "run"):
        assert cmd in out.stdout
