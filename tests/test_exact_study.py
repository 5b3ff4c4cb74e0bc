"""Studies on the exact solver (``[sweep] solver = "exact"``, the built-in study's): its options,
its time-domain spot checks, band edges located in what reads points (the attractor map, the
report), and the period-2 branch read up to its doublings."""

import json

import numpy as np
import pytest

from hbtool.analysis.sweep import SweepOptions, sweep_summary
from hbtool.analysis.sweep.attractors import attractor_bands
from hbtool.config import load_vehicle
from hbtool.exceptions import ModelError


def test_solver_options_are_checked_and_the_friction_default_follows_the_solver():
    assert SweepOptions().friction_rate == 0.1 and SweepOptions(solver="exact").friction_rate == 1.0
    assert SweepOptions(solver="exact", friction_rate=0.5).friction_rate == 0.5
    assert SweepOptions.from_table({"solver": "exact", "knots": "fine"}).knots == "fine"
    with pytest.raises(ModelError, match="solver must be one of hb, exact"):
        SweepOptions(solver="shooting")
    with pytest.raises(ModelError, match="knots must be one of"):
        SweepOptions(solver="exact", knots="many")
    with pytest.raises(ModelError, match="harmonics, stretches: not options of solver = 'exact'"):
        SweepOptions(solver="exact", harmonics=64, stretches=2)
    with pytest.raises(ModelError, match="knots: not options of solver = 'hb'"):
        SweepOptions(knots="fine")


@pytest.fixture(scope="module")
def bwot_edge():
    """B-WOT 1150-1250 r/min on the exact solver with spot checks, by the study's task."""
    from hbtool.config import default_config
    from hbtool.study.tasks import sweep_task

    return sweep_task(default_config(), "B", "wot", 1150.0, 1250.0, {"solver": "exact", "spot_checks": 2})


def test_study_task_runs_the_exact_solver_with_its_spot_checks(bwot_edge):
    ds = bwot_edge
    assert ds.attrs["solver"] == "exact piecewise-linear shooting" and ds.attrs["clutch"] == "B"
    opts = json.loads(ds.attrs["provenance_options"])
    assert opts["spot_checks"] == 2 and opts["friction_rate"] == 1.0
    # the band's middle and 2 spread points, each a time-domain run on the paper's laws
    assert ds.sizes["check"] == 3 and ds.attrs["spot_checks_agree"] == "3 of 3"
    assert "started on the exact orbit" in ds.attrs["spot_check_method"]
    assert ds["check_hb_impact"].attrs["long_name"] == "impact type, exact"
    mid = ds["check_rpm"].values[0]
    assert 1196 < mid < 1250 and ds["check_td_impact"].values[0].tolist() == [0, 1]
    td = ds["check_td_pp_disp"].values[0]
    i = int(ds["check_point"].values[0])
    np.testing.assert_allclose(ds["pp_disp"].values[i], td, rtol=0.05)


def test_attractor_map_edges_are_the_located_grazings_whatever_the_step(bwot_edge):
    """The dataset holds the orbits at both ends of every located bracket, so the summary's
    rattle band (the attractor map, as the report reads it) starts at the located edge."""
    from hbtool.analysis.sweep.exact import exact_sweep

    coarse = exact_sweep(load_vehicle().case("B", "wot"), 1150.0, 1250.0, max_step=50.0)
    for ds in (bwot_edge, coarse):
        kinds = [str(k) for k in ds["special_kind"].values]
        edge = float(ds["special_value"].values[kinds.index("graze:unloaded_mesh:leaves-upper")])
        band = sweep_summary(ds)["rattle"]["unloaded"]
        assert len(band) == 1 and band[0]["impact"] == "single-sided"
        assert abs(band[0]["rpm_from"] - edge) <= 1e-2
        # the special point's index is the point before the edge, next to it
        j = int(ds["special_point"].values[kinds.index("graze:unloaded_mesh:leaves-upper")])
        assert (
            ds["rpm"].values[j] <= edge <= ds["rpm"].values[j + 1]
            and ds["rpm"].values[j + 1] - ds["rpm"].values[j] <= 1e-2
        )
    assert (
        abs(
            sweep_summary(coarse)["rattle"]["unloaded"][0]["rpm_from"]
            - sweep_summary(bwot_edge)["rattle"]["unloaded"][0]["rpm_from"]
        )
        < 0.02
    )


def test_exact_spot_check_catches_an_orbit_that_is_not_one():
    """The exact orbit inside the band agrees with the time domain; the same state with its
    rates halved does not (the check is not a formality)."""
    from dataclasses import replace

    from hbtool.analysis.sweep.exact import start_state
    from hbtool.analysis.sweep.exact_checks import exact_spot_check
    from hbtool.analysis.sweep.laws import sweep_system
    from hbtool.driveline.piecewise import driveline_laws
    from hbtool.eom.driveline import driveline_model
    from hbtool.solvers.piecewise import PiecewiseLinearFlow, shoot

    case = load_vehicle().case("B", "wot")
    model = driveline_model(case.at_rpm(1220.0))
    system = sweep_system(model, SweepOptions(solver="exact"))
    flow = PiecewiseLinearFlow(system, model.firing_omega, laws=driveline_laws(system))
    y0, _ = start_state(system, flow, case.at_rpm(1220.0), SweepOptions(solver="exact"))
    point, _ = shoot(flow, y0, 1220.0)
    assert point is not None and point.stable
    good = exact_spot_check(model.system, system, point, model.firing_omega, 0)
    assert good["agree"] and good["impact_agree"] and good["drift"] < 0.05 and good["td_impact"] == [0, 1]
    n = system.n_dof
    bad_state = point.state.copy()
    bad_state[n:] *= 0.5
    rec = exact_spot_check(model.system, system, replace(point, state=bad_state), model.firing_omega, 0)
    assert not rec["agree"] and "period-map drift" in rec["problems"]


def test_study_on_the_exact_solver_reports_located_bands(tmp_path):
    from hbtool.study.run import run_study
    from hbtool.study.spec import parse_study

    study = parse_study({"study": {"conditions": ["wot"], "rpm": [1150.0, 1250.0], "rpm_points": 11,
                                   "steps": ["sweeps"]},
                         "sweep": {"solver": "exact", "spot_checks": 1},
                         "variant": [{"name": "B", "clutch": "B"}]})  # fmt: skip
    first = run_study(study, tmp_path, workers=1)
    report = (tmp_path / "report.md").read_text()
    assert "Exact piecewise-linear shooting in engine speed, 1150-1250 r/min" in report
    row = next(ln for ln in report.splitlines() if ln.startswith("| B/wot |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == "complete" and cells[3] == "1196-1250 single-sided" and cells[7] == "2 / 2 of 2"
    again = run_study(study, tmp_path, workers=1)  # from the cache
    assert again[0].lines == first[0].lines


def test_period_2_branch_is_the_attractor_up_to_both_doublings():
    """B-coast 2900-3900 r/min: every speed the sweep looked at has a stable response except in
    the band where the time domain is not periodic (3300-3600 r/min: exact_period2.md); the
    period-2 branch's traced ends stop short of its doublings, where it is read at its end."""
    from hbtool.analysis.sweep.exact import exact_sweep

    ds = exact_sweep(load_vehicle().case("B", "coast"), 2900.0, 3900.0, period_doubling=True, spot_checks=1)
    none = [b for b in attractor_bands(ds) if b["non_periodic"]]
    assert len(none) == 1 and 3250 < none[0]["rpm_from"] < 3300 and 3650 < none[0]["rpm_to"] < 3700, none
    checks = json.loads(ds.attrs["period_doubled_checks"])
    assert checks and all(c["branch"] == 1 and c["agree"] for c in checks)
    assert 3000 < checks[0]["rpm"] < 3250 and checks[0]["td_impact"] == [0, 1]


def test_a_doubled_branch_is_read_at_one_end_and_only_towards_its_doubling():
    """Between a period-2 branch's end point and the doubling it starts (or rejoins) at, the
    end point says what it is; not beyond the doubling, not at the far end of a short branch."""
    from hbtool.analysis.sweep.attractors import _crossings

    rpm = np.array([3001.0, 3005.0, 3009.0])
    both = (3000.0, 3010.0)
    assert _crossings(rpm, 3000.5, reach=both) == [0] and _crossings(rpm, 3009.5, reach=both) == [2]
    assert _crossings(rpm, 3009.5, reach=(3000.0,)) == []  # no doubling beyond the last point
    assert _crossings(rpm, 2999.0, reach=both) == []  # beyond the doubling
    assert _crossings(rpm, 3003.0, reach=both) == [0]  # inside: the nearer point, as without reach
    assert _crossings(rpm, 2950.0, reach=(2950.0,)) == []  # farther than DOUBLING_REACH


def test_events_sharing_an_interval_point_at_the_interval_holding_them(monkeypatch):
    """Two located events between the same two branch points (one bracket kept wide, one
    narrow): each event's index is the inserted point just before its value."""
    from types import SimpleNamespace

    import hbtool.analysis.sweep.exact as exact

    monkeypatch.setattr(exact, "orbit_metrics", lambda system, q: {"rpm": q.parameter})
    pts = [SimpleNamespace(parameter=p) for p in (0.0, 10.0)]
    wide = (SimpleNamespace(parameter=1.5), SimpleNamespace(parameter=9.0))
    narrow = (SimpleNamespace(parameter=2.0), SimpleNamespace(parameter=2.01))
    events = [
        {"kind": "graze:a", "value": 5.0, "index": 0, "ends": wide},
        {"kind": "graze:b", "value": 2.005, "index": 0, "ends": narrow},
        {"kind": "fold", "value": 10.0, "index": 0, "ends": (pts[0], pts[1])},
    ]
    out, mets, seg, located = exact.with_brackets(None, pts, [{}, {}], np.zeros(2, np.int32), events)
    r = [p.parameter for p in out]
    assert r == [0.0, 1.5, 2.0, 2.01, 9.0, 10.0] and seg.tolist() == [0] * 6 and len(mets) == 6
    for e in located:
        j = e["index"]
        assert r[j] <= e["value"] <= r[j + 1] and "ends" not in e, (e, r)
