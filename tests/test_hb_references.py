"""Harmonic balance of impacting driveline cases against the time domain from rest.

The references are time-domain steady states from the static equilibrium (the validator with
its default settings), computed independently of any HB result by
``validation/td_references.py`` and stored with their provenance in
``validation/results/td_references.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import hbtool
from hbtool.analysis.sweep import SweepOptions, sweep_case, sweep_summary
from hbtool.results.branch import IMPACT_CODES

REFERENCES = Path(__file__).resolve().parents[1] / "validation" / "results" / "td_references.json"


def _reference(case: str, rpm: float) -> dict:
    data = json.loads(REFERENCES.read_text())
    assert data["provenance"]["commit"]  # a stored result says which code made it
    ref = next(r for r in data["references"] if r["case"] == case and r["rpm"] == rpm)
    assert ref["status"] == "periodic" and ref["period_multiple"] == 1, ref["message"]
    return ref["metrics"]


def test_hb_of_a_wot_matches_the_time_domain_from_rest():
    """A-WOT at 1800 r/min: double-sided impacts of the unloaded pair (the paper's Table 4). HB
    from a cold start at H = 256 (its converged level, benchmarks/results/hb.md) against the
    time-domain steady state from rest: the same impact types, P-P deflections within 2 % and
    P-P accelerations within 10 % (the accuracy the HB benchmark asks for)."""
    td = _reference("A-wot", 1800.0)
    res = hbtool.solve_case(hbtool.load_vehicle().case("A", "wot", 1800.0), harmonics=256, validate=True)
    assert res.success, res.message
    hb = res.metrics
    assert hb["unloaded"]["impact"] == td["unloaded"]["impact"] == "double-sided"
    assert hb["engaged"]["impact"] == td["engaged"]["impact"]
    for k in ("engaged", "unloaded"):
        assert hb[k]["pp_disp"] == pytest.approx(td[k]["pp_disp"], rel=0.02), k
        assert hb[k]["pp_accel"] == pytest.approx(td[k]["pp_accel"], rel=0.10), k


@pytest.fixture(scope="module")
def c_wot_sweep():
    """C-WOT 2190-2440 r/min at the default H = 128: the unloaded pair's rattle onset
    (~2269 r/min) and the switch from the exact to the smoothed impact law where the pair
    clearly rattles (~2408 r/min)."""
    opt = SweepOptions(harmonics=128, stability=False, check_points=0)
    return opt, sweep_case(hbtool.load_vehicle().case("C", "wot"), 2190.0, 2440.0, opt)


def test_a_sweep_across_a_rattle_onset_and_a_law_switch_matches_the_time_domain(c_wot_sweep):
    opt, res = c_wot_sweep
    assert res.success, res.message
    ds = res.dataset
    s = sweep_summary(ds)
    # one rattle band of the unloaded pair, starting inside the range
    [band] = s["rattle"]["unloaded"]
    assert band["impact"] == "single-sided" and 2200.0 < band["rpm_from"] < 2300.0 and s["rattle"]["engaged"] == []
    switches = json.loads(ds.attrs["law_switches"])
    assert [sw["to"] for sw in switches] == ["smoothed"] and 2300.0 < switches[0]["rpm"] < 2430.0
    widths = ds["contact_width"].values
    assert widths[0] == 0.0 and widths[-1] > 0.0  # exact law before the switch, smoothed after
    # at three speeds (before the onset; after it, on the exact law; after the law switch) the
    # sweep points within 15 r/min have the time domain's impact types, and the P-P deflections
    # (interpolated at the speed) agree with it: within 1 % where nothing impacts (measured
    # 0.2 %), within 2 % at 2300 r/min, where the unloaded pair has just begun to separate
    # (0.5 um P-P; measured -1.4 %; 4.7 % at H = 64, so the onset needs the default H), and on
    # the smoothed law above the time domain by less than 5 % (measured +3.4 %: the smoothed
    # contact's bias documented in docs/sweeps.md, not the truncation). Not at the onset itself:
    # there the pair separates by nanometres and the two methods' onsets differ by ~15 r/min
    # (the grazing verdict of validation/results/sweep_checks.md).
    rpm = ds["rpm"].values
    assert np.all(np.diff(rpm) > 0)  # no fold on this stretch: the points are in speed order
    for target, law in ((2200.0, 0.0), (2300.0, 0.0), (2430.0, widths[-1])):
        td = _reference("C-wot", target)
        near = np.abs(rpm - target) <= 15.0
        assert near.sum() >= 2 and np.all(ds["contact_width"].values[near] == law)
        for j, k in enumerate(("engaged", "unloaded")):
            assert np.all(ds["impact"].values[near, j] == IMPACT_CODES[td[k]["impact"]]), (target, k)
            error = float(np.interp(target, rpm, ds["pp_disp"].values[:, j])) / td[k]["pp_disp"] - 1.0
            if td[k]["impact"] == "none":
                assert abs(error) < 0.01, (target, k, error)
            elif law == 0.0:
                assert abs(error) < 0.02, (target, k, error)
            else:
                assert 0.0 < error < 0.05, (target, k, error)
