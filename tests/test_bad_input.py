"""Bad input, files and resources (issue 19): every case gets the documented exit code and a
message naming the culprit, with no traceback and no lost work.

Exit codes (README): 0 ok, 1 a solver ran but did not succeed (status and message say why),
2 usage error, 3 model or input error. The cases are the ones a new user tried; each test
names the case it covers.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import hbtool.cli.commands.frc as frc_command
import hbtool.cli.commands.hb as hb_command
import hbtool.cli.commands.map as map_command
import hbtool.cli.commands.run as run_command
import hbtool.cli.commands.simulate as simulate_command
import hbtool.cli.commands.study as study_command
import hbtool.cli.commands.sweep as sweep_command
from hbtool.cli import EXIT_CODES

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

PROBLEM = """
[system]
mass = {mass}
damping = [[0.04, -0.02], [-0.02, 0.02]]
stiffness = [[1.2, -0.2], [-0.2, 0.2]]
{dof_names}

[[nonlinearity]]
type = "backlash"
direction = [1.0, -1.0]
stiffness = 5.0
gap = 0.5

[forcing]
cos = [0.3, 0.0]

[continuation]
omega_start = 0.2
omega_end = 2.0
{harmonics}
"""


def problem_file(tmp_path: Path, mass="[[1.0, 0.0], [0.0, 0.5]]", dof_names="", harmonics="") -> Path:
    path = tmp_path / "problem.toml"
    path.write_text(PROBLEM.format(mass=mass, dof_names=dof_names, harmonics=harmonics))
    return path


def input_error(run_cli, *argv, needle: str) -> str:
    """Exit 3 with one line on stderr containing ``needle`` and no traceback."""
    code, out, err = run_cli(*argv)
    assert code == 3, (code, out, err)
    assert needle in err, err
    assert "Traceback" not in err
    assert len([line for line in err.splitlines() if "error:" in line]) == 1, err
    return err


# ------------------------------------------------------------------ wrong results with exit 0


def test_frc_refuses_a_mass_matrix_with_one_triangle(run_cli, tmp_path):
    path = problem_file(tmp_path, mass="[[1.0, 0.5], [0.0, 1.0]]")
    input_error(run_cli, "frc", str(path), needle="symmetric")


def test_a_very_stiff_clutch_keeps_its_five_flexible_modes_with_their_damping(run_cli):
    code, out, _ = run_cli("modes", "--json", "--set", "driveline.stiffness.clutch=1e14")
    assert code == 0
    data = json.loads(out)
    assert len(data["natural_frequencies_hz"]) == 5
    # as given, to the eigensolver's precision at this stiffness spread: eps lambda_max /
    # lambda_1 = 1.5e-3 (hbtool.solvers.linear.EIGENVALUE_RTOL refuses spreads beyond 1e-2)
    assert data["damping_ratios"] == pytest.approx([0.05] * 5, rel=1.5e-3)


def test_a_clutch_too_stiff_for_double_precision_is_refused(run_cli):
    input_error(run_cli, "modes", "--set", "driveline.stiffness.clutch=1e20", needle="not resolved in double precision")


def test_a_damping_ratio_above_one_is_refused(run_cli):
    input_error(run_cli, "modes", "--set", "damping.ratio=5", needle="damping.ratio")


def test_simulate_without_a_steady_state_exits_1_and_labels_the_transient(run_cli):
    code, out, _ = run_cli("simulate", "--max-periods", "2", "--json")
    assert code == 1
    data = json.loads(out)
    assert data["status"] == "not_periodic" and data["periodic"] is False
    assert data["window"] == "transient"


@pytest.mark.parametrize("ratio", ["3.2", "6.0"])
def test_a_front_axle_share_above_one_is_named(run_cli, ratio):
    input_error(
        run_cli,
        "modes",
        "--set",
        "drag.front_axle_share=1.1",
        "--set",
        f"drag.final_drive_ratio={ratio}",
        needle="drag.front_axle_share",
    )


def test_criterion_at_outside_the_range_is_refused(run_cli):
    input_error(
        run_cli, "criterion", "--vary", "clutch_stiffness", "--range", "100:1000", "--at", "5000", needle="--at 5000"
    )


def test_dof_names_must_be_a_list(run_cli, tmp_path):
    path = problem_file(tmp_path, dof_names='dof_names = "ab"')
    input_error(run_cli, "frc", str(path), needle="dof_names")


# ------------------------------------------------------------------ memory and time


@pytest.mark.parametrize(
    "argv",
    [["hb", "--harmonics", "100000000"], ["sweep", "--harmonics", "1000000"]],
)
def test_harmonics_that_cannot_fit_in_memory_are_refused(run_cli, argv):
    err = input_error(run_cli, *argv, needle="of memory")
    assert "harmonics" in err and "available" in err


def test_a_billion_harmonics_are_refused_before_anything_is_allocated():
    """The estimate comes from the sizes alone: under a 2 GiB address-space limit the refusal
    still comes (the harmonic basis of 1e9 harmonics alone would take 15 GiB)."""
    import subprocess
    import sys

    limit = "import resource; resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30)); "
    code = limit + "import sys; from hbtool.cli import main; sys.exit(main(['hb', '--harmonics', '1000000000']))"
    env = {"PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1", "PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 3, r.stderr[-2000:]
    assert "needs about" in r.stderr and "ran out of memory" not in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize(
    "argv, option",
    [
        (["frf", "--points", "10000000000"], "--points"),
        (["criterion", "--vary", "rpm", "--range", "600:3000", "--points", "10000000000"], "--points"),
        (["map", "--vary", "drag.unloaded_drag_share", "--range", "0.1:0.5", "--values", "10000000000"], "--values"),
        (["simulate", "--samples-per-period", "10000000000"], "--samples-per-period"),
    ],
)
def test_sizes_that_cannot_fit_in_memory_are_refused_naming_the_option(run_cli, argv, option):
    err = input_error(run_cli, *argv, needle=f"{option} 10000000000 needs about")
    assert "available" in err


def test_a_memory_error_the_checks_did_not_foresee_is_an_input_error(run_cli, monkeypatch):
    def huge(args):
        raise MemoryError

    monkeypatch.setattr(hb_command, "run", huge)
    code, out, err = run_cli("hb", "--json")
    assert code == 3 and "ran out of memory" in err and "Traceback" not in err
    assert json.loads(out)["error"] == "memory"


def test_an_internal_error_json_object(capsys, monkeypatch):
    from hbtool.cli import main

    monkeypatch.setattr(hb_command, "run", lambda args: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        main(["hb", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert data["status"] == "error" and data["error"] == "internal" and "ZeroDivisionError" in data["message"]


def test_a_problem_file_with_a_million_harmonics_is_refused(run_cli, tmp_path):
    path = problem_file(tmp_path, harmonics="harmonics = 1000000")
    input_error(run_cli, "frc", str(path), needle="of memory")


def test_hb_on_a_hopelessly_stiff_clutch_ends_at_its_wall_time_budget(run_cli):
    code, out, _ = run_cli("hb", "--set", "clutch.A.stiffness[3]=1e30", "--max-wall-time", "3", "--json")
    assert code == 1
    data = json.loads(out)
    assert data["status"] == "timeout" and "wall-time budget" in data["message"]
    assert data["wall_time_s"] < 30.0  # the budget is checked inside the integrator and Newton


def test_simulate_ends_at_its_wall_time_budget(run_cli):
    code, out, _ = run_cli("simulate", "--max-wall-time", "2", "--json")
    assert code == 1
    data = json.loads(out)
    assert data["status"] == "timeout" and data["window"] in ("transient", None)


def test_a_sweep_out_of_time_keeps_and_writes_what_it_computed(run_cli, tmp_path):
    nc = tmp_path / "sweep.nc"
    code, out, err = run_cli(
        "sweep", "--clutch", "B", "--rpm", "1800:3000", "--harmonics", "64", "--check-points", "0",
        "--no-stability", "--max-wall-time", "3", "--out", str(nc), "--json",
    )  # fmt: skip
    # 3 s: the budget ends the sweep near 2100 r/min on an idle machine (earlier under load), well
    # before the corrector's own stop at the rattle onset near 2130 r/min (status partial, ~18 s)
    assert code == 1, err
    data = json.loads(out)
    assert data["status"] == "timeout"
    import xarray as xr

    with xr.open_dataset(nc) as ds:
        assert ds.attrs["status"] == "timeout"
        assert ds.sizes["point"] == data["points"] > 0  # the points computed are kept
    assert f"wrote {nc}" in err


def test_a_map_out_of_time_keeps_the_values_it_swept(run_cli, tmp_path):
    nc = tmp_path / "map.nc"
    code, out, _ = run_cli(
        "map", "--clutch", "B", "--rpm", "1800:1900", "--vary", "drag.unloaded_drag_share", "--range", "0.1:0.5",
        "--values", "24", "--harmonics", "12", "--no-stability", "--max-wall-time", "4", "--out", str(nc), "--json",
    )  # fmt: skip
    assert code == 1
    data = json.loads(out)
    assert data["map_status"] == "timeout" and not data["complete"]
    import xarray as xr

    with xr.open_dataset(nc) as ds:
        assert ds.attrs["status"] == "timeout" and ds.sizes["value"] == len(data["values"]) < 24


def test_frc_ends_at_its_wall_time_budget_with_its_points(run_cli, tmp_path):
    path = problem_file(tmp_path, harmonics="harmonics = 64")
    code, out, _ = run_cli("frc", str(path), "--max-wall-time", "1", "--json")
    assert code == 1
    data = json.loads(out)
    assert data["status"] == "timeout" and data["points"] >= 1


# ------------------------------------------------------------------ output paths, before any work


@pytest.fixture
def no_work(monkeypatch):
    """Every long command's handler fails the test if it is reached: the paths must be refused
    before any work starts."""

    def reached(args):
        raise AssertionError("the command ran before its output paths were checked")

    for module in (sweep_command, simulate_command, map_command, frc_command, hb_command, run_command, study_command):
        monkeypatch.setattr(module, "run", reached)


def _blocker(tmp_path: Path) -> Path:
    f = tmp_path / "a_file"
    f.write_text("not a folder")
    return f


COMMANDS = {
    "sweep": ["sweep"],
    "simulate": ["simulate"],
    "map": ["map", "--vary", "drag.unloaded_drag_share", "--range", "0.1:0.5"],
    "frc": ["frc", str(EXAMPLES / "duffing.toml")],
    "hb": ["hb"],
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_a_plot_under_a_file_is_refused_before_any_work(run_cli, tmp_path, no_work, command):
    target = _blocker(tmp_path) / "fig.png"
    input_error(run_cli, *COMMANDS[command], "--plot", str(target), needle="--plot")


@pytest.mark.parametrize("command", ["sweep", "simulate", "map", "frc"])
def test_an_out_file_under_a_file_is_refused_before_any_work(run_cli, tmp_path, no_work, command):
    target = _blocker(tmp_path) / "result.nc"
    input_error(run_cli, *COMMANDS[command], "--out", str(target), needle="--out")


def test_a_plot_onto_a_folder_or_with_an_unknown_format_is_refused(run_cli, tmp_path, no_work):
    input_error(run_cli, "sweep", "--plot", str(tmp_path), needle="--plot")
    input_error(run_cli, "sweep", "--plot", str(tmp_path / "fig.txt"), needle="--plot")


UNWRITABLE = Path("/sys")  # root may write almost anywhere, but not a new file in sysfs


@pytest.mark.skipif(not UNWRITABLE.is_dir(), reason="needs /sys (Linux)")
@pytest.mark.parametrize(
    "argv",
    [
        ["frf", "--plot", str(UNWRITABLE / "hbtool-test.png")],
        ["simulate", "--out", str(UNWRITABLE / "hbtool-test.nc")],
        ["study", str(EXAMPLES / "designs.toml"), "--out", str(UNWRITABLE / "hbtool-test")],
    ],
)
def test_an_unwritable_folder_is_refused_before_any_work(run_cli, no_work, argv):
    """A real unwritable place, for root too (os.access says yes to root): a file is created
    there to find out."""
    input_error(run_cli, *argv, needle="is not writable")


@pytest.mark.parametrize("command", ["run", "study"])
def test_a_study_out_folder_onto_a_file_is_refused(run_cli, tmp_path, no_work, command):
    argv = ["run"] if command == "run" else ["study", str(EXAMPLES / "designs.toml")]
    input_error(run_cli, *argv, "--out", str(_blocker(tmp_path)), needle="--out")


# ------------------------------------------------------------------ files the CLI reads


@pytest.fixture
def bad_files(tmp_path):
    binary = tmp_path / "binary.toml"
    binary.write_bytes(bytes(range(256)))
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    return {"binary": binary, "folder": folder}


@pytest.mark.parametrize("kind", ["binary", "folder"])
def test_a_config_that_is_binary_or_a_folder_names_the_file(run_cli, bad_files, kind):
    input_error(run_cli, "modes", "--config", str(bad_files[kind]), needle=str(bad_files[kind]))


@pytest.mark.parametrize("kind", ["binary", "folder"])
def test_a_study_file_that_is_binary_or_a_folder_names_the_file(run_cli, bad_files, kind):
    input_error(run_cli, "study", str(bad_files[kind]), "--check", needle=str(bad_files[kind]))


@pytest.mark.parametrize("kind", ["binary", "folder"])
def test_a_problem_file_that_is_binary_or_a_folder_names_the_file(run_cli, bad_files, kind):
    input_error(run_cli, "frc", str(bad_files[kind]), needle=str(bad_files[kind]))


def test_a_problem_file_whose_system_is_not_a_table(run_cli, tmp_path):
    path = tmp_path / "p.toml"
    path.write_text((EXAMPLES / "duffing.toml").read_text().replace("[system]\n", "system = 5\n[system_]\n"))
    input_error(run_cli, "frc", str(path), needle="system")


def test_a_single_nonlinearity_table_instead_of_an_array_of_tables(run_cli, tmp_path):
    path = tmp_path / "p.toml"
    path.write_text((EXAMPLES / "duffing.toml").read_text().replace("[[nonlinearity]]", "[nonlinearity]"))
    input_error(run_cli, "frc", str(path), needle="[[nonlinearity]]")


def test_a_utf8_bom_is_accepted(run_cli, tmp_path):
    _, shown, _ = run_cli("config", "show")
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + shown.encode())
    code, out, err = run_cli("modes", "--json", "--config", str(path))
    assert code == 0, err
    assert len(json.loads(out)["natural_frequencies_hz"]) == 5


# ------------------------------------------------------------------ messages that name the culprit


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["sweep", "--rpm", "-100:100"], "--rpm must be an engine speed"),
        (["hb", "--rpm", "1e308"], "--rpm must be an engine speed"),
        (["sweep", "--rpm", "1000:inf"], "--rpm bounds must be finite"),
        (["sweep", "--check-points", "-3"], "check_points"),
        (["hb", "--set", "clutch.A.stiffness=[0, 0, 0, 0]"], "clutch A cannot carry the mean clutch torque"),
        (["sweep", "--max-wall-time", "0"], "--max-wall-time"),
        (["sweep", "--rpm", "-inf:1000"], "--rpm bounds must be finite"),
        (["criterion", "--vary", "rpm", "--range", "600:3000", "--rpm", "1e308"], "--rpm must be an engine speed"),
        (["modes", "--set", "drag.unloaded_drag_share=1.5"], "drag.unloaded_drag_share"),
    ],
)
def test_messages_name_the_option(run_cli, argv, needle):
    err = input_error(run_cli, *argv, needle=needle)
    if "--check-points" in argv:
        assert "--harmonics" not in err and "stability" not in err  # the one option, not four


def test_errors_inside_a_config_or_problem_file_name_the_file(run_cli, tmp_path):
    config = tmp_path / "vehicle.toml"
    config.write_text("[driveline]\ninertia = 5\n")
    err = input_error(run_cli, "modes", "--config", str(config), needle="driveline.inertia must be a table")
    assert err.count(str(config)) == 1
    config.write_text("[driveline\n")  # the TOML reader names the file itself: once, not twice
    err = input_error(run_cli, "modes", "--config", str(config), needle="TOML")
    assert err.count(str(config)) == 1
    # an override that is the culprit is named as such, not the (valid) file
    config.write_text("[driveline.inertia]\nflywheel = 0.2\n")
    err = input_error(
        run_cli, "modes", "--config", str(config), "--set", "driveline.inertia.flywheel=-1", needle="flywheel"
    )
    assert str(config) not in err
    problem = problem_file(tmp_path, mass='"x"')
    err = input_error(run_cli, "frc", str(problem), needle="system.mass")
    assert str(problem) in err


@pytest.mark.parametrize(
    "argv, code, error",
    [
        (["modes", "--set", "driveline.inertia.flywheel=-1", "--json"], 3, "input"),
        (["sweep", "--rpm", "--json"], 2, "usage"),
        (["modes", "--bogus", "--json"], 2, "usage"),
    ],
)
def test_json_errors_are_one_object_on_stdout(run_cli, argv, code, error):
    got, out, err = run_cli(*argv)
    assert got == code
    data = json.loads(out)
    assert data["status"] == "error" and data["error"] == error and data["message"]
    assert "Traceback" not in err


# ------------------------------------------------------------------ newcomer friction


@pytest.mark.parametrize("command", [["frf"], ["clutch"], ["hb", "--harmonics", "16"]])
def test_plot_commands_say_which_file_they_wrote(run_cli, tmp_path, command):
    png = tmp_path / "fig.png"
    code, _, err = run_cli(*command, "--plot", str(png))
    assert code == 0 and png.stat().st_size > 10_000
    assert f"wrote {png}" in err


def test_help_and_readme_list_every_exit_code(run_cli):
    code, out, _ = run_cli("--help")
    assert code == 0
    readme = (ROOT / "README.md").read_text()
    for text in (out, readme):
        for exit_code in ("0", "1", "2", "3", "130"):
            assert f"{exit_code} " in text, (exit_code, text[:200])
    assert "130 interrupted" in readme
    for command in ("sweep", "hb", "criterion"):
        code, out, _ = run_cli(command, "--help")
        assert code == 0 and out.rstrip().splitlines()[-1] == EXIT_CODES, command


def test_study_check_lists_its_cases(run_cli):
    code, out, _ = run_cli("study", str(EXAMPLES / "designs.toml"), "--check")
    assert code == 0
    lines = out.strip().splitlines()
    assert len(lines) == 1 + 50 and lines[1].strip() == "C/wot"


def test_the_docs_describe_the_example_study_and_every_mesh_law():
    from hbtool.model.backlash import MESH_LAWS

    studies = (ROOT / "docs" / "studies.md").read_text()
    assert "50-variant study of clutch C" in studies
    assert 'clutch = "C"' in (EXAMPLES / "designs.toml").read_text()
    guide = (ROOT / "docs" / "user-guide.md").read_text()
    row = next(line for line in guide.splitlines() if line.startswith("| `driveline.mesh."))
    assert all(f'"{law}"' in row for law in MESH_LAWS)


def test_the_map_figure_ends_at_its_cells():
    import matplotlib.pyplot as plt

    from hbtool.plots.sweep import rattle_map_plot

    ax = rattle_map_plot(np.linspace(2000, 2600, 121), np.linspace(400, 850, 4), np.zeros((4, 121)), "k")
    assert ax.get_ylim() == pytest.approx((325.0, 925.0)) and ax.get_xlim() == pytest.approx((1997.5, 2602.5))
    plt.close("all")


def test_simulate_reports_progress_per_chunk():
    from hbtool.config import load_vehicle
    from hbtool.eom.driveline import driveline_model
    from hbtool.solvers.timedomain import simulate_steady_state

    model = driveline_model(load_vehicle().case("B", "wot", 1800.0))
    seen: list[int] = []
    res = simulate_steady_state(model.system, model.firing_omega, max_periods=6, chunk_periods=2, progress=seen.append)
    assert seen == [2, 4, 6] and res.periods_simulated == 6
