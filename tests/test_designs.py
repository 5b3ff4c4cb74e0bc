"""Design studies: the study file is checked whole, cases run as a cached batch (locally or on
dask) and combine along ``case``; the main study (`hbtool run STUDY.toml`) reuses its cache."""

import json
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from hbtool.exceptions import ConfigError
from hbtool.study.ranking import _free_length, ranking
from hbtool.study.spec import default_study, load_study, parse_study

DATA = Path(__file__).parent / "data"


def test_grid_expands_to_the_cartesian_product_with_full_configs():
    study = parse_study(
        {
            "study": {"conditions": ["wot", "coast"], "rpm": [1000.0, 2000.0]},
            "variant": [{"name": "A", "clutch": "A"}],
            "grid": [
                {
                    "name": "Ak",
                    "clutch": "A",
                    "vary": {
                        "clutch.A.stiffness[3]": [900.0, 1800.0],
                        "clutch.A.hysteresis[3]": {"range": [20.0, 30.0], "count": 3},
                    },
                }
            ],
        }
    )
    assert study.variants[0] == "A" and len(study.variants) == 1 + 2 * 3
    assert len(study.cases) == 2 * len(study.variants)
    c = next(c for c in study.cases if c.parameters == {"clutch.A.stiffness[3]": 900.0, "clutch.A.hysteresis[3]": 25.0})
    assert c.config["clutch"]["A"]["stiffness"][3] == 900.0 and c.config["clutch"]["A"]["hysteresis"][3] == 25.0
    assert c.name.endswith("/wot") or c.name.endswith("/coast")
    # the base variant keeps the built-in values
    a = study.cases[0]
    assert a.config["clutch"]["A"]["stiffness"][3] == 1838.0 and a.parameters == {}


def test_bad_study_file_lists_every_problem_before_any_work():
    with pytest.raises(ConfigError) as err:
        load_study(DATA / "bad_study.toml")
    msg = str(err.value)
    assert "8 problems" in msg
    for needle in (
        "unknown key 'colour'",
        "rpm must be [lo, hi]",
        "harmonics must be an integer >= 1",
        "unknown key 'typo'",
        "count must be an integer >= 1",
        "positive_angles must be non-decreasing",
        "unknown clutch 'Z'",
        "duplicate variant name 'A-bad-stages'",
    ):
        assert needle in msg, needle


def test_cli_study_rejects_a_bad_file_with_exit_3(run_cli, tmp_path):
    code, out, err = run_cli("study", str(DATA / "bad_study.toml"), "--out", str(tmp_path))
    assert code == 3
    assert "8 problems" in err and "unknown clutch 'Z'" in err
    assert not any(tmp_path.iterdir())  # nothing ran, nothing written


def test_cli_study_check_lists_cases(run_cli):
    code, out, _ = run_cli("study", str(DATA / "tiny_study.toml"), "--check", "--json")
    assert code == 0
    assert json.loads(out)["cases"] == ["B/wot", "Bk[stiffness[1]=800]/wot"]


def test_default_study_is_the_papers_three_clutches_under_both_conditions():
    s = default_study()
    assert s.variants == ("A", "B", "C") and s.conditions == ("wot", "coast") and s.rpm == (1000.0, 4000.0)
    assert s.steps == ("linear", "clutch", "criterion", "table4", "sweeps")


def test_free_length_counts_only_intervals_rattle_free_on_both_meshes():
    grid = np.array([0.0, 10.0, 20.0, 30.0, 40.0])
    codes = np.array([[0, 0], [0, 0], [0, 1], [0, 0], [-1, 0]])
    assert _free_length(codes, grid) == 10.0


@pytest.fixture(scope="module")
def tiny_local(tmp_path_factory):
    from hbtool.study.run import run_design_study

    out = tmp_path_factory.mktemp("tiny_local")
    return out, run_design_study(load_study(DATA / "tiny_study.toml"), out, workers=1)


def test_study_combines_cases_and_ranks_them(tiny_local):
    out, res = tiny_local
    ds = xr.load_dataset(out / "study.nc", engine="scipy")
    assert list(ds["case"].values) == ["B/wot", "Bk[stiffness[1]=800]/wot"]
    assert ds["impact"].dims == ("case", "rpm", "mesh") and ds["rpm"].attrs["units"] == "r/min"
    assert all(s == "complete" for s in ds["sweep_status"].values)
    # B-WOT 1750-1800 r/min has no impacts on either pair (both variants): a complete
    # rattle-free sweep covers the whole grid
    assert (ds["impact"].values == 0).all()
    np.testing.assert_allclose(ds["rattle_free_rpm"].values, [50.0, 50.0])
    rows = ranking(ds)
    assert {r["variant"] for r in rows} == {"B", "Bk[stiffness[1]=800]"}
    totals = [r["rattle_free_total"] for r in rows]
    assert totals == sorted(totals, reverse=True)
    assert (out / "comparison.png").stat().st_size > 0 and "| rank | variant |" in (out / "ranking.md").read_text()
    # every sweep carries its time-domain spot check
    for r in res.results:
        assert "check_agree" in r.dataset and r.dataset["check_agree"].size >= 1


def test_study_on_a_local_dask_cluster_gives_the_local_results(tiny_local, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    from hbtool.study.run import run_design_study

    _, local = tiny_local
    with distributed.Client(processes=False, n_workers=1, threads_per_worker=2, dashboard_address=None) as client:
        remote = run_design_study(load_study(DATA / "tiny_study.toml"), tmp_path, scheduler=client)
    np.testing.assert_array_equal(remote.dataset["impact"].values, local.dataset["impact"].values)
    np.testing.assert_allclose(remote.dataset["pp_disp_max"].values, local.dataset["pp_disp_max"].values, rtol=1e-12)
    assert [r["variant"] for r in remote.ranking] == [r["variant"] for r in local.ranking]


def test_run_with_a_study_file_writes_the_report_and_reuses_its_cache(run_cli, tmp_path):
    code, out, _ = run_cli("run", str(DATA / "tiny_study.toml"), "--out", str(tmp_path), "--workers", "1", "--json")
    assert code == 0
    report = (tmp_path / "report.md").read_text()
    assert "## Engine-speed sweeps" in report and "| B/wot | complete |" in report
    for name in ("sweep_B-wot.nc", "sweep_B-wot.png", "study.nc", "comparison.png", "frf.png"):
        assert (tmp_path / name).exists(), name
    ds = xr.load_dataset(tmp_path / "sweep_B-wot.nc", engine="scipy")
    assert ds.attrs["status"] == "complete" and ds["check_rpm"].attrs["units"] == "r/min"
    first = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "cache").glob("*")}
    code, out, _ = run_cli("run", str(DATA / "tiny_study.toml"), "--out", str(tmp_path), "--workers", "1")
    assert code == 0
    assert {p.name: p.stat().st_mtime_ns for p in (tmp_path / "cache").glob("*")} == first  # nothing recomputed
    assert "reused from the cache: linear" in (tmp_path / "report.md").read_text()


def _sweep(impact, stable, pd=None):
    """A hand-made sweep at 1000, 1500, 2000 r/min (unloaded impact codes, stability), with a
    period-2 branch ``pd`` = (rpm, unloaded impact codes), stable, when given."""
    data = {
        "impact": (("point", "mesh"), np.array([[0, c] for c in impact], np.int8)),
        "stable": ("point", np.array(stable, bool)),
        "max_multiplier": ("point", np.where(stable, 0.5, 1.5)),
        "pp_accel": (("point", "mesh"), np.array([[1.0, 10.0 + 100.0 * c] for c in impact])),
        "pp_disp": (("point", "mesh"), np.full((3, 2), 1e-6)),
        "segment": (("point",), np.zeros(3, np.int32)),
    }
    if pd is not None:
        data |= {
            "pd_rpm": ("pd_point", np.array(pd[0], float)),
            "pd_branch": ("pd_point", np.ones(len(pd[0]), int)),
            "pd_period_multiple": ("pd_point", np.full(len(pd[0]), 2)),
            "pd_stable": ("pd_point", np.ones(len(pd[0]), bool)),
            "pd_impact": (("pd_point", "mesh"), np.array([[0, c] for c in pd[1]], np.int8)),
            "pd_pp_accel": (("pd_point", "mesh"), np.full((len(pd[0]), 2), 2.0)),
        }
    return xr.Dataset(
        data,
        coords={"rpm": ("point", [1000.0, 1500.0, 2000.0])},
        attrs={"status": "complete", "stability_method": "sampled-monodromy"},
    )


def test_the_ranking_reads_the_attractor_map():
    """Three designs with the same T-branch impacts: on one the impacts are on an unstable orbit
    and the vehicle settles on a quiet period-2 one (rattle-free), on one they are stable
    (rattles), on one the quiet T-orbit is unstable with no other response traced (undecided:
    not rattle-free). The worst P-P acceleration is that of the stable responses."""
    from hbtool.study.batch import TaskResult
    from hbtool.study.ranking import study_dataset

    s = parse_study(
        {
            "study": {"conditions": ["wot"], "rpm": [1000.0, 2000.0], "rpm_points": 3},
            "variant": [{"name": n, "clutch": "A"} for n in ("doubles", "rattles", "undecided")],
        }
    )
    sweeps = {
        "doubles": _sweep([0, 1, 1], [1, 0, 0], pd=([1400.0, 2000.0], [0, 0])),
        "rattles": _sweep([0, 1, 1], [1, 1, 1]),
        "undecided": _sweep([0, 0, 0], [1, 0, 0]),
    }
    res = [TaskResult(f"{n}/wot", n, ds, "", False, 1.0) for n, ds in sweeps.items()]
    ds = study_dataset(s, res)
    assert ds["impact"].sel(mesh="unloaded").values.tolist() == [[0, 0, 0], [0, 1, 1], [0, -2, -2]]
    rows = {r["variant"]: r for r in ranking(ds)}
    assert [r["variant"] for r in ranking(ds)][0] == "doubles"
    assert rows["doubles"]["rattle_free_total"] == 1000.0 and rows["doubles"]["worst_impact"] == "none"
    assert rows["doubles"]["worst_pp_accel"] == 10.0  # the unstable orbits' 110 m/s^2 is not reached
    assert rows["rattles"]["rattle_free_total"] == 0.0 and rows["rattles"]["worst_impact"] == "single-sided"
    assert rows["undecided"]["rattle_free_total"] == 0.0 and rows["undecided"]["undecided_points"] == 2
