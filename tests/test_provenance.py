"""Provenance: cache keys follow the code, stored results say which code and options made them."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import xarray as xr

import hbtool
from hbtool.provenance import provenance, provenance_line, source_hash, stamp

PACKAGE = Path(hbtool.__file__).resolve().parent

STUDY = """
[study]
name = "cache check"
conditions = ["wot"]
rpm = [1800.0, 1850.0]
rpm_points = 6
steps = ["clutch", "sweeps"]

[sweep]
harmonics = 12
stability = false
check_points = 0

[[variant]]
name = "B"
clutch = "B"
"""

DRIVER = """
import json, sys
import hbtool
from hbtool.study import load_study, run_study
from hbtool.study.run import run_design_study
study = load_study(sys.argv[1])
steps = run_study(study, sys.argv[2], workers=1)
design = run_design_study(study, sys.argv[2], workers=1)
report = open(sys.argv[2] + "/report.md").read()
print(json.dumps({"package": hbtool.__file__, "sweep_cached": [r.cached for r in design.results],
                  "clutch_reused": "reused from the cache: clutch" in report}))
"""


def _copy_package(tmp_path: Path) -> Path:
    root = tmp_path / "pkg"
    shutil.copytree(PACKAGE, root / "hbtool", ignore=shutil.ignore_patterns("__pycache__"))
    return root


def _run(root: Path, study: Path, out: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(root), "MPLBACKEND": "Agg"}
    r = subprocess.run(
        [sys.executable, "-c", DRIVER, str(study), str(out)],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
        cwd=root,
    )
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_a_study_reuses_its_cache_until_the_solver_source_changes(tmp_path):
    root = _copy_package(tmp_path)
    study, out = tmp_path / "study.toml", tmp_path / "out"
    study.write_text(STUDY)
    first = _run(root, study, out)
    assert Path(first["package"]).is_relative_to(root)  # the copy runs, not the installed package
    assert first["sweep_cached"] == [True]  # run_study computed it; run_design_study read it back
    second = _run(root, study, out)
    assert second["sweep_cached"] == [True] and second["clutch_reused"]
    # a comment appended to one solver module is a code change: nothing cached is reused
    basis = root / "hbtool" / "solvers" / "hb" / "basis.py"
    basis.write_text(basis.read_text() + "\n# a comment\n")
    third = _run(root, study, out)
    assert not third["clutch_reused"]
    sweeps = sorted((out / "cache").glob("*.nc"))
    assert len(sweeps) == 2  # one per source hash: the old entry was not reused


def test_the_source_hash_changes_with_every_solver_module(tmp_path):
    root = _copy_package(tmp_path) / "hbtool"
    base = source_hash(root)
    assert base == source_hash(PACKAGE)
    modules = sorted((root / "solvers").rglob("*.py"))
    assert len(modules) > 20
    seen = {base}
    for path in modules:
        text = path.read_text()
        path.write_text(text + "\n# changed\n")
        seen.add(_fresh_hash(root))
        path.write_text(text)
    assert len(seen) == len(modules) + 1  # every change gives a new hash
    assert _fresh_hash(root) == base  # and undoing it restores the old one


LATE_EDIT = """
import json, pathlib, sys
import hbtool.provenance as p
target = pathlib.Path(p.__file__).parent / "solvers" / "stability.py"
target.write_text(target.read_text() + "\\n# edited while the run goes on\\n")
print(json.dumps({"stamped": p.provenance()["source_hash"]}))
"""


def test_a_result_is_stamped_with_the_code_the_run_loaded(tmp_path):
    """A run's results name the code it imported, not the checkout as it is when it ends."""
    root = _copy_package(tmp_path)
    env = {**os.environ, "PYTHONPATH": str(root)}
    r = subprocess.run([sys.executable, "-c", LATE_EDIT], capture_output=True, text=True, env=env, cwd=root)
    assert r.returncode == 0, r.stderr
    stamped = json.loads(r.stdout)["stamped"]
    assert stamped == source_hash(PACKAGE)  # the copy as it was imported
    assert _fresh_hash(root / "hbtool") != stamped  # the edit did change the source


def test_a_cache_key_names_existing_modules_only():
    """The time-domain caches are keyed by code_hash of the modules they depend on: a part that
    names no file (a module renamed since the key was written) is an error, not a key that
    never changes again, and a folder part covers its own files only."""
    from hbtool.provenance import code_hash

    assert code_hash("solvers/timedomain") != code_hash("solvers/timedomain/steady.py")
    assert code_hash("solvers/hb") == code_hash("solvers/hb/")
    with pytest.raises(ValueError, match="solvers/timedomain.py"):
        code_hash("solvers/timedomain.py")
    with pytest.raises(ValueError, match="solvers/h'"):
        code_hash("solvers/h")  # a prefix of a folder's name is not the folder


def _fresh_hash(root: Path) -> str:
    from hbtool.provenance import _source_hash

    _source_hash.cache_clear()
    return source_hash(root)


def test_stored_results_carry_the_commit_options_and_date(tmp_path):
    from hbtool.results.timeseries import write_netcdf

    path = write_netcdf(stamp(xr.Dataset({"x": ("t", [1.0])}), {"harmonics": 7}), tmp_path / "a.nc")
    back = xr.load_dataset(path, engine="scipy")
    assert back.attrs["provenance_source_hash"] == source_hash()
    assert json.loads(back.attrs["provenance_options"]) == {"harmonics": 7}
    assert back.attrs["provenance_commit"] == provenance()["commit"]
    assert back.attrs["provenance_created"].endswith("Z")
    line = provenance_line({"points": 3})
    assert source_hash() in line and '{"points": 3}' in line


@pytest.mark.parametrize("name", ["validation", "benchmarks"])
def test_every_stored_table_names_its_commit_and_options(name):
    """Each Markdown table and JSON record under ``validation/results`` and ``benchmarks/results``
    carries a provenance record (the scripts that write them add it)."""
    results = Path(__file__).resolve().parents[1] / name / "results"
    files = sorted(results.glob("*.md")) + sorted(results.glob("*.json"))
    assert files
    missing = [
        f.name for f in files if "Provenance: hbtool" not in f.read_text() and '"provenance"' not in f.read_text()
    ]
    assert not missing, f"no provenance in {missing}"
    nc = sorted(results.rglob("*.nc"))
    unstamped = [
        str(p.relative_to(results)) for p in nc if "provenance_commit" not in xr.open_dataset(p, engine="scipy").attrs
    ]
    assert not unstamped, f"no provenance in {unstamped}"
