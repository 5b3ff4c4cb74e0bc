"""The headline numbers the docs quote, read back from the stored result files.

Each test finds a sentence of the docs by a pattern, takes the numbers it quotes and compares
them, at the precision quoted, with the same quantity computed from the stored table or
dataset under ``validation/results`` or ``benchmarks/results``. A regenerated table that
moves a number, or a docs edit that changes one, fails here until the two agree again.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
VALIDATION = ROOT / "validation" / "results"
BENCHMARKS = ROOT / "benchmarks" / "results"


# --------------------------------------------------------------------------- helpers
def doc_text(name: str) -> str:
    """A docs page with its line breaks folded to single spaces (sentences wrap)."""
    return re.sub(r"\s+", " ", (ROOT / name).read_text())


def quoted(name: str, pattern: str) -> tuple[str, ...]:
    """The groups of ``pattern`` in docs page ``name`` (which must quote it exactly once)."""
    hits = re.findall(pattern, doc_text(name))
    assert len(hits) == 1, f"{name}: expected one sentence matching {pattern!r}, found {len(hits)}"
    return hits[0] if isinstance(hits[0], tuple) else (hits[0],)


def step(text: str) -> float:
    """The unit of the last digit of a quoted number: 0.01 for ``1.17``, 1e-17 for ``2.4e-16``."""
    return float(10 ** Decimal(text).as_tuple().exponent)


def assert_rounds_to(text: str, value: float, what: str) -> None:
    """``text`` is ``value`` rounded to the quoted digits: within half a last-digit unit (with a
    margin of 1e-9 of it, since the file's value may itself be rounded, e.g. 1.1785 -> 1.178)."""
    assert abs(value - float(text)) <= 0.5 * step(text) * (1 + 1e-9), f"{what}: docs {text}, file {value:.6g}"


def assert_bound(text: str, values, what: str) -> None:
    """``text`` is the smallest bound at its precision: every value within it, and the largest
    value would not fit a bound one step lower."""
    top = float(np.max(np.abs(values)))
    assert top <= float(text) * (1 + 1e-12), f"{what}: {top:.4g} exceeds the quoted {text}"
    assert top > float(text) - step(text), f"{what}: {top:.4g} is well within the quoted {text}"


def markdown_table(path: Path, first_header: str, index: int = 0) -> list[dict[str, str]]:
    """Rows of the ``index``-th Markdown table in ``path`` whose first header cell is
    ``first_header``; a repeated header cell gets a suffix (``ratio``, ``ratio (2)``)."""
    lines = path.read_text().splitlines()
    starts = [i for i, ln in enumerate(lines) if ln.startswith(f"| {first_header} |")]
    assert len(starts) > index, f"{path.name}: no table {index} headed {first_header!r}"
    i = starts[index]
    header: list[str] = []
    seen: Counter[str] = Counter()
    for cell in (c.strip() for c in lines[i].strip("|").split("|")):
        seen[cell] += 1
        header.append(cell if seen[cell] == 1 else f"{cell} ({seen[cell]})")
    rows = []
    for ln in lines[i + 2 :]:
        if not ln.startswith("|"):
            break
        cells = [c.strip() for c in ln.strip("|").split("|")]
        rows.append(dict(zip(header, cells, strict=True)))
    return rows


def percent(cell: str) -> float:
    """The signed percentage in a cell such as ``1.6e-06 / 1.6e-06 (-0.07 %)`` or ``+6.24 %``."""
    m = re.findall(r"(?<![\w.])([+-]?\d+(?:\.\d+)?(?:e[+-]?\d+)?) %", cell)
    assert m, f"no percentage in {cell!r}"
    return float(m[-1])


# --------------------------------------------------------------------------- validation index
def test_table4_ratios_to_the_paper():
    rows = markdown_table(VALIDATION / "table4.md", "case")
    ratios = {r["case"]: (float(r["ratio"]), float(r["ratio (2)"])) for r in rows}
    quiet = [k for k, r in zip(ratios, rows, strict=True) if r["unloaded impact ours"] == "none"]
    double = [k for k, r in zip(ratios, rows, strict=True) if r["unloaded impact ours"] == "double-sided"]
    lo, hi, n_quiet, lo_a, hi_a = quoted(
        "docs/validation.md",
        r"P-P accelerations are ([\d.]+)-([\d.]+) times the paper's on the (\w+) cases without impacts "
        r"of the unloaded pair and ([\d.]+)-([\d.]+) times on clutch A's double-sided cases",
    )
    words = {"two": 2, "three": 3, "four": 4, "five": 5}
    assert words[n_quiet] == len(quiet)
    quiet_r = [x for k in quiet for x in ratios[k]]
    double_r = [x for k in double for x in ratios[k]]
    assert_rounds_to(lo, min(quiet_r), "lowest ratio without impacts")
    assert_rounds_to(hi, max(quiet_r), "highest ratio without impacts")
    assert_rounds_to(lo_a, min(double_r), "lowest ratio, double-sided")
    assert_rounds_to(hi_a, max(double_r), "highest ratio, double-sided")
    eng, unl = quoted("docs/validation.md", r"two to three orders above ours \(([\d.]+) / ([\d.]+) m/s\^2")
    b = next(r for r in rows if r["case"] == "B COAST 3000")
    assert_rounds_to(eng, float(b["engaged ours"]), "B-coast engaged P-P accel")
    assert_rounds_to(unl, float(b["unloaded ours"]), "B-coast unloaded P-P accel")


def test_hb_against_time_domain():
    rows = markdown_table(VALIDATION / "hb_vs_td.md", "case")
    assert len(rows) == 6 and all(r["all impact types equal"] == "yes" for r in rows)
    (bound,) = quoted(
        "docs/validation.md", r"impact types agree on all six cases and P-P deflections within ([\d.]+) %"
    )
    disp = [percent(r[k]) for r in rows for k in ("engaged P-P disp [m] TD / HB", "unloaded P-P disp [m] TD / HB")]
    assert_bound(bound, disp, "HB vs TD P-P deflections")
    b = next(r for r in rows if r["case"] == "B-coast")
    (excess,) = quoted("docs/validation.md", r"Its unloaded P-P acceleration is (\d+) % above the validator's")
    assert_rounds_to(excess, percent(b["unloaded P-P accel [m/s^2] TD / HB"]), "B-coast unloaded P-P accel")
    (periods,) = quoted("docs/validation.md", r"the one the time domain settles on after (\d+) periods")
    notes = (VALIDATION / "hb_vs_td.md").read_text()
    td = re.search(r"\*\*B-coast\*\*.*?TD: periodic with 2 x T after (\d+) periods", notes)
    assert td and td.group(1) == periods


def test_b_coast_multipliers():
    row = next(r for r in markdown_table(VALIDATION / "hb_stability.md", "case") if r["case"] == "B-coast")
    mono, hill = quoted(
        "docs/validation.md", r"multiplier (-[\d.]+) from the monodromy matrix, (-[\d.]+) from Hill on 16 harmonics"
    )

    def real_negative(cell: str) -> float:
        mod, arg = re.match(r"([\d.]+) \(arg ([+-][\d.]+)\)", cell).groups()
        assert abs(abs(float(arg)) - math.pi) < 0.01, f"not a real negative multiplier: {cell}"
        return -float(mod)

    assert_rounds_to(mono, real_negative(row["monodromy"]), "B-coast monodromy multiplier")
    assert_rounds_to(hill, real_negative(row["Hill 16"]), "B-coast Hill multiplier")
    mono_hb, hill_hb = quoted(
        "docs/harmonic-balance.md", r"mu = (-[\d.]+) \(monodromy matrix; Hill on 16 harmonics (-[\d.]+),"
    )
    assert_rounds_to(mono_hb, real_negative(row["monodromy"]), "B-coast monodromy multiplier (HB page)")
    assert hill_hb == hill


def test_sweep_spot_checks():
    rows = markdown_table(VALIDATION / "sweep_checks.md", "case")
    assert sorted(r["case"] for r in rows) == sorted(["A-wot", "B-wot", "C-wot", "A-coast", "B-coast", "C-coast"])
    assert "all six sweeps 1000-4000 r/min are complete" in doc_text("docs/validation.md")
    assert all(r["sweep status"] == "complete" for r in rows), [r["sweep status"] for r in rows]
    agree, total = quoted("docs/validation.md", r"agrees on the impact types at (\d+) of (\d+) spot checks")
    counts = [re.match(r"(\d+) of (\d+)", r["impact types agree"]).groups() for r in rows]
    assert int(agree) == sum(int(a) for a, _ in counts)
    assert int(total) == sum(int(t) for _, t in counts)
    (whole,) = quoted(
        "docs/validation.md",
        r"the whole orbit check \(also period-map drift and P-P deflections\) passes at (\d+) of them",
    )
    assert int(whole) == sum(int(r["whole check agrees"]) for r in rows)


# --------------------------------------------------------------------------- HB page
def test_hb_linear_case_at_rounding_level():
    (bound,) = quoted("docs/harmonic-balance.md", r"analytic FRF at most ([\d.e+-]+) \(rounding\)")
    rows = markdown_table(VALIDATION / "hb_academic.md", "w")
    errors = [float(r["max relative error"]) for r in rows]
    assert max(errors) == pytest.approx(float(bound), rel=0.05), (bound, errors)


# --------------------------------------------------------------------------- stored sweeps
def stored_sweep(case: str):
    import xarray as xr

    return xr.load_dataset(VALIDATION / "sweeps" / f"{case}.nc")


def test_b_coast_double_sided_stretch_is_weakly_unstable():
    from hbtool.analysis.sweep import unstable_bands

    ds = stored_sweep("B-coast")
    lo, hi, share, median, top, near = quoted(
        "docs/sweeps.md",
        r"B-coast's double-sided stretch \((\d+)-(\d+) r/min in the stored sweep .*?\): ([\d.]+) % of its points are "
        r"unstable, with a largest multiplier of median \|mu\| ([\d.]+) and at most ([\d.]+); only (\d+) % are "
        r"within 0.01 of the unit circle",
    )
    band = next(b for b in unstable_bands(ds) if b["marginal"])
    assert_rounds_to(lo, band["rpm_from"], "start of B-coast's unstable double-sided band")
    assert_rounds_to(hi, band["rpm_to"], "end of B-coast's unstable double-sided band")
    rpm = ds["rpm"].values
    # the band's points along the branch (not by speed: past a fold speeds repeat)
    ends = sorted(int(np.argmin(np.abs(rpm - band[k]))) for k in ("rpm_from", "rpm_to"))
    mu = ds["max_multiplier"].values[ends[0] : ends[1] + 1]
    stable = ds["stable"].values[ends[0] : ends[1] + 1]
    assert np.all(np.isfinite(mu)), "every point of the band has its multipliers"
    assert_rounds_to(share, 100 * (1 - stable.mean()), "unstable share")
    assert_rounds_to(median, float(np.median(mu)), "median |mu|")
    assert_bound(top, mu, "largest |mu|")
    assert_rounds_to(near, 100 * float(np.mean(np.abs(mu - 1) <= 0.01)), "share within 0.01")
    assert quoted("docs/validation.md", r"Its double-sided stretch \((\d+)-(\d+) r/min\)") == (lo, hi)
    assert quoted("docs/validation.md", r"\(median \|mu\| ([\d.]+), at most ([\d.]+)\)") == (median, top)


def test_unstable_bands_of_the_stored_sweeps():
    from hbtool.analysis.sweep import unstable_bands

    bands = {c: unstable_bands(stored_sweep(c)) for c in ("A-wot", "B-wot", "C-wot", "A-coast", "B-coast", "C-coast")}
    text = quoted("docs/sweeps.md", r"On the stored sweeps: (B-coast .*? none on A-WOT, B-WOT, C-coast)\.")[0]
    assert not bands["A-wot"] and not bands["B-wot"] and not bands["C-coast"]
    b1, b2 = bands["B-coast"]
    m = re.match(
        r"B-coast (\d+)-(\d+) r/min \((\d+) stretches, \|mu\| <= ([\d.]+), marginal\) and (\d+)-(\d+) r/min "
        r"\(period doubling, \|mu\| <= ([\d.]+)\); C-WOT one point at (\d+) r/min; A-coast (\d+) bands between "
        r"(\d+) and (\d+) r/min",
        text,
    )
    assert m, text
    g = m.groups()
    assert b1["marginal"] and not b2["marginal"]
    for quoted_value, value in zip(
        (g[0], g[1], g[4], g[5]), (b1["rpm_from"], b1["rpm_to"], b2["rpm_from"], b2["rpm_to"]), strict=True
    ):
        assert_rounds_to(quoted_value, value, "B-coast unstable bands")
    assert int(g[2]) == b1["stretches"]
    assert_bound(g[3], [b1["max_multiplier"]], "B-coast marginal band |mu|")
    assert_bound(g[6], [b2["max_multiplier"]], "B-coast period-doubling band |mu|")
    (c,) = bands["C-wot"]
    assert round(c["rpm_from"]) == round(c["rpm_to"]) == int(g[7])
    a = bands["A-coast"]
    assert len(a) == int(g[8])
    assert_rounds_to(g[9], min(b["rpm_from"] for b in a), "A-coast first unstable speed")
    assert_rounds_to(g[10], max(b["rpm_to"] for b in a), "A-coast last unstable speed")


def test_coast_sweeps_escalate_to_twice_the_harmonics_at_low_speed():
    c_end, c_points, a_end, a_points = quoted(
        "docs/sweeps.md",
        r"C-coast escalates at 1000 r/min and traces back to (\d+) r/min at H = 256 \((\d+) points\), A-coast at "
        r"(\d+) r/min after a 50 r/min bridge \((\d+) points at H = 256",
    )
    for case, end, points in (("C-coast", c_end, c_points), ("A-coast", a_end, a_points)):
        ds = stored_sweep(case)
        high = ds["harmonics"].values == 256
        assert int(points) == int(high.sum()), case
        assert_rounds_to(end, float(ds["rpm"].values[high].max()), f"{case} last speed at H = 256")
        assert float(ds["rpm"].values[high].min()) == 1000.0


# --------------------------------------------------------------------------- benchmarks
def test_sweep_benchmark():
    rows = {int(r["H"]): r for r in markdown_table(BENCHMARKS / "sweep.md", "H")}
    wall, points, gaps, per_point, td_each, td_total, ratio = quoted(
        "docs/sweeps.md",
        r"B-WOT 1000-4000 r/min at H = 128 takes (\d+) s for (\d+) points \((\d+) bridged gaps\), ([\d.]+) s per "
        r"point; the time domain on the same grid, scaled from 4 speeds measured in the same run \(([\d.]+) s per "
        r"speed\), would take (\d+) s: (\d+)x",
    )
    r = rows[128]
    assert_rounds_to(wall, float(r["sweep wall [s]"]), "H = 128 sweep wall time")
    assert int(points) == int(r["points"]) and int(gaps) == int(r["bridged gaps"])
    assert_rounds_to(per_point, float(r["wall per point [s]"]), "wall per point")
    assert int(td_total) == int(r["TD on the same grid [s] (scaled)"]) and f"{ratio}x" == r["speed-up"]
    mean = re.search(r"Mean time-domain cost per speed: ([\d.]+) s", (BENCHMARKS / "sweep.md").read_text())
    assert mean and mean.group(1) == td_each
    # against the time domain on a 100 r/min grid, what a user would run instead of the sweep
    n_grid, grid_total, grid_ratio = quoted(
        "docs/sweeps.md",
        r"the time domain on a 100 r/min grid \((\d+) speeds, (\d+) s scaled from the same mean\), the sweep is\s+"
        r"only ([\d.]+)x faster",
    )
    assert int(n_grid) == 31
    assert_rounds_to(grid_total, int(n_grid) * float(td_each), "time domain on the 100 r/min grid")
    assert_rounds_to(grid_ratio, int(n_grid) * float(td_each) / float(r["sweep wall [s]"]), "ratio on that grid")
    wall64, points64, per64 = quoted(
        "docs/sweeps.md", r"At H = 64 the sweep is complete in (\d+) s \((\d+) points, ([\d.]+) s per point"
    )
    assert rows[64]["status"] == "complete" and int(points64) == int(rows[64]["points"])
    assert_rounds_to(wall64, float(rows[64]["sweep wall [s]"]), "H = 64 wall")
    assert_rounds_to(per64, float(rows[64]["wall per point [s]"]), "H = 64 per point")
    (wall32,) = quoted("docs/sweeps.md", r"at H = 32 it stops part-way \(status partial\) after (\d+) s")
    assert rows[32]["status"] == "partial"
    assert_rounds_to(wall32, float(rows[32]["sweep wall [s]"]), "H = 32 wall")


def test_hb_page_against_time_domain():
    rows = [r for r in markdown_table(VALIDATION / "hb_vs_td.md", "case") if r["case"] != "B-coast"]
    disp, accel = quoted(
        "docs/harmonic-balance.md",
        r"P-P deflections within ([\d.]+) % and P-P accelerations within ([\d.]+) % on the five T-periodic cases",
    )
    assert_bound(
        disp,
        [percent(r[k]) for r in rows for k in ("engaged P-P disp [m] TD / HB", "unloaded P-P disp [m] TD / HB")],
        "disp",
    )
    assert_bound(
        accel,
        [
            percent(r[k])
            for r in rows
            for k in ("engaged P-P accel [m/s^2] TD / HB", "unloaded P-P accel [m/s^2] TD / HB")
        ],
        "accel",
    )


def test_hb_benchmark():
    direct = {r["case"]: r for r in markdown_table(BENCHMARKS / "hb.md", "case", 0)}
    warm = [r for r in markdown_table(BENCHMARKS / "hb.md", "case", 1) if r["case"] != "B-coast"]
    lo, hi, lo_hill, hi_hill, a_wot, cold_lo, cold_hi = quoted(
        "docs/harmonic-balance.md",
        r"(\d+)-(\d+)x faster than the time domain for the solutions alone and (\d+)-(\d+)x with Hill stability "
        r"at every point, at the issue's accuracy; A-WOT's direct warm solve on the paper's laws is (\d+)x "
        r"\(cold starts: ([\d.]+)-([\d.]+)x, B-coast included\)",
    )
    assert all(r["impact types as TD"] == "yes" for r in warm)
    solutions = [float(r["TD / solutions only"]) for r in warm]
    with_hill = [float(r["TD / with Hill"]) for r in warm]
    assert (int(lo), int(hi)) == (min(solutions), max(solutions))
    assert (int(lo_hill), int(hi_hill)) == (min(with_hill), max(with_hill))
    assert_rounds_to(a_wot, float(direct["A-wot"]["TD / warm"]), "A-WOT direct warm ratio")
    cold = [float(r["TD / cold"]) for r in direct.values()]
    assert_rounds_to(cold_lo, min(cold), "lowest cold ratio")
    assert_rounds_to(cold_hi, max(cold), "highest cold ratio")


def test_tight_time_domain_reference():
    rows = [r for r in markdown_table(VALIDATION / "hb_vs_td.md", "case", 2) if r["case"] != "B-coast"]
    assert rows and all("HB unloaded P-P accel vs tight" in r for r in rows), "the tight-reference table"
    moved = [
        percent(r[k])
        for r in rows
        for k in ("engaged P-P disp", "unloaded P-P disp", "engaged P-P accel", "unloaded P-P accel")
    ]
    (bound,) = quoted("docs/timedomain.md", r"the other Table-4 cases move by at most ([\d.]+) %")
    assert_bound(bound, moved, "tight reference against the default time domain")
    (bound_hb,) = quoted("docs/harmonic-balance.md", r"the tight reference moves nothing by more than ([\d.]+) %")
    assert bound_hb == bound


def test_study_benchmark():
    rows = {r["run"]: r for r in markdown_table(BENCHMARKS / "study.md", "run")}
    pool, dask = quoted("docs/studies.md", r"(\d+) s on the process pool\s+and (\d+) s on the dask cluster")
    assert_rounds_to(pool, float(rows["local process pool"]["wall [s]"]), "study on the process pool")
    assert_rounds_to(dask, float(rows["dask LocalCluster"]["wall [s]"]), "study on dask")
    assert (
        "Local and dask results identical: impact codes on the grid yes, sweep statuses yes"
        in (BENCHMARKS / "study.md").read_text()
    )


def test_sampled_monodromy_against_the_monodromy_matrix_on_the_table4_orbits():
    rows = markdown_table(VALIDATION / "hb_stability.md", "case")

    def largest(cell: str) -> float:
        return float(re.match(r"([\d.]+)", cell).group(1))

    stable = [r for r in rows if r["monodromy"][0].isdigit() and r["orbit"] == "stable"]
    assert len(stable) == 4
    bound_sampled, bound_hill, s_lo, s_hi, h_lo, h_hi = quoted(
        "docs/theory.md",
        r"within ([\d.e-]+) of the monodromy matrix's on the four stable cases it integrates,\s+"
        r"where Hill on 16 harmonics is within ([\d.e-]+); it took ([\d.]+)-([\d.]+) s per orbit, Hill on the\s+"
        r"two bases \(16 and 32 harmonics\) ([\d.]+)-([\d.]+) s",
    )
    assert_bound(bound_sampled, [abs(largest(r["sampled"]) - largest(r["monodromy"])) for r in stable], "sampled")
    assert_bound(bound_hill, [abs(largest(r["Hill 16"]) - largest(r["monodromy"])) for r in stable], "Hill 16")
    walls = np.array([[float(x) for x in r["Hill (both) / sampled / monodromy wall [s]"].split("/")] for r in rows])
    assert (float(s_lo), float(s_hi)) == (walls[:, 1].min(), walls[:, 1].max())
    assert (float(h_lo), float(h_hi)) == (walls[:, 0].min(), walls[:, 0].max())
    b = next(r for r in rows if r["case"] == "B-coast")
    sampled_b, mono_b = quoted(
        "docs/theory.md", r"On B-coast it is\s+(-[\d.]+) against the monodromy matrix's (-[\d.]+)"
    )
    assert float(sampled_b) == -largest(b["sampled"]) and float(mono_b) == -largest(b["monodromy"])


def test_sweep_benchmark_before_and_after():
    path = BENCHMARKS / "sweep.md"
    whole = {r["settings"]: r for r in markdown_table(path, "settings", 0)}
    split = {r["settings"]: r for r in markdown_table(path, "settings", 1)}
    before, after = whole["before: Hill at every point, no events"], whole["after: the defaults"]
    wall_b, points_b, speedup = quoted(
        "docs/sweeps.md",
        r"\(Hill at every point, no events\) took ([\d.]+) s for (\d+) points: the new defaults\s+"
        r"are ([\d.]+)x faster",
    )
    assert wall_b == before["sweep wall [s]"] and points_b == before["points"]
    assert_rounds_to(speedup, float(before["sweep wall [s]"]) / float(after["sweep wall [s]"]), "whole-sweep speed-up")
    old_band, new_band = quoted("docs/sweeps.md", r"second rattle band from\s+([\d.-]+) to ([\d.-]+) r/min")
    assert old_band in before["unloaded rattle bands"] and new_band in after["unloaded rattle bands"]
    sb = split["before: Hill at every point, no events"]
    sa = split["after: sampled monodromy, events located"]
    per_b, hill, per_a, sampled, lin, lin_pct, aft, post = quoted(
        "docs/sweeps.md",
        r"before (\d+) ms, of which Hill's method (\d+) ms; after (\d+) ms, of which the\s+sampled monodromy (\d+) ms, "
        r"the corrector's LU factorisations and solves (\d+) ms \((\d+) %\), the\s+AFT (\d+) ms; the post-processing "
        r"\(metrics and the truncation residual at 2H\) (\d+) ms",
    )

    def ms(cell: str) -> str:
        return cell.split()[0]

    assert per_b == sb["per point [ms]"] and hill == ms(sb["stability [ms/point]"])
    assert per_a == sa["per point [ms]"] and sampled == ms(sa["stability [ms/point]"])
    assert lin == ms(sa["linear solves [ms/point]"]) and f"({lin_pct} %)" in sa["linear solves [ms/point]"]
    assert aft == ms(sa["AFT [ms/point]"]) and post == ms(sa["post-processing [ms/point]"])
    bands = quoted(
        "docs/sweeps.md",
        r"B-WOT bands are\s+([\d.-]+) and ([\d.-]+) r/min with events, ([\d.-]+) and ([\d.-]+) without",
    )
    assert all(b in after["unloaded rattle bands"] for b in bands[:2])
    assert all(b in before["unloaded rattle bands"] for b in bands[2:])


def test_b_coast_finite_difference_monodromy():
    rows = {r["method"]: r["multipliers"] for r in markdown_table(VALIDATION / "fd_monodromy.md", "method")}
    fd = rows["finite differences of the flow"].split(", ")
    sampled = rows["sampled monodromy, 16384 intervals"].split(", ")
    (fd_real,) = quoted(
        "docs/theory.md", r"over one period from the HB state \(`validation/results/fd_monodromy.md`\) give\s+(-[\d.]+)"
    )
    assert fd[0].startswith(fd_real + "+0.0000j")
    stab = next(r for r in markdown_table(VALIDATION / "hb_stability.md", "case") if r["case"] == "B-coast")
    assert stab["monodromy"].startswith(fd_real.lstrip("-"))  # the integrated monodromy agrees
    pair_fd, pair_s, at16384 = quoted(
        "docs/theory.md",
        r"\(([\d.]+) \+- [\d.]+i against ([\d.]+) \+- [\d.]+i\).*?intervals \((-[\d.]+) at 16384\)",
    )
    assert fd[1].startswith("+" + pair_fd) and sampled[1].startswith("+" + pair_s)
    assert sampled[0].startswith(at16384)


def test_sweep_benchmark_stretches_and_escalation_in_place():
    path = BENCHMARKS / "sweep.md"
    sweeps = {r["sweep"]: r for r in markdown_table(path, "sweep")}
    serial, split = sweeps["1 stretch, 1 process"], sweeps["8 stretches, 2 processes"]
    wall, points, speedup = quoted(
        "docs/sweeps.md",
        r"cut into 8 stretches on 2 processes, the same B-WOT sweep takes\s+([\d.]+) s \((\d+) points, the same "
        r"rattle bands to 0.1 r/min\), ([\d.]+)x the one-stretch sweep",
    )
    assert wall == split["sweep wall [s]"] and points == split["points"] and f"{speedup}x" == split["speed-up"]
    assert split["status"] == serial["status"] == "complete"

    def edges(cell: str) -> list[float]:
        return [float(x) for band in cell.split(", ") for x in band.split()[0].split("-")]

    assert np.allclose(edges(split["unloaded rattle bands"]), edges(serial["unloaded rattle bands"]), atol=0.1)
    stretch = {r["r/min"]: r for r in markdown_table(path, "r/min", 0)}["1000-1375"]
    s_wall, s_points = quoted(
        "docs/sweeps.md",
        r"the stretch 1000-1375 r/min, with the rattle onset\s+near 1198 r/min.*?alone takes "
        r"([\d.]+) s\s+and (\d+) points",
    )
    assert s_wall == stretch["wall [s]"] and s_points == stretch["points"]
    coast = {r["settings"]: r for r in markdown_table(path, "settings", 2)}
    before, after = coast["before: cold restart (time domain) at 2H"], coast["after: escalation in place"]
    td = "time domain (start guard, warm-ups) [ms/point]"
    pct, wall_b, td_b, wall_a, pts_a, td_a, aft_a, aft_b = quoted(
        "docs/sweeps.md",
        r"200-period time-domain run, made (\d+) % of\s+the time: ([\d.]+) s in all, (\d+) ms per point in the time "
        r"domain\. With the stop re-solved at\s+2H in place the same stretch takes ([\d.]+) s \((\d+) points, "
        r"complete\), of which (\d+) ms per\s+point in the time domain.*?\(AFT (\d+) ms instead of (\d+)\)",
    )
    assert f"{td_b} ({pct} %)" == before[td] and wall_b == before["wall [s]"]
    assert wall_a == after["wall [s]"] and pts_a == after["points"] and after["status"] == "complete"
    assert td_a == after[td].split()[0]
    assert aft_a == after["AFT [ms/point]"].split()[0] and aft_b == before["AFT [ms/point]"].split()[0]
    hb_b, hb_a, hb_speedup = quoted(
        "docs/harmonic-balance.md", r"C-coast\s+1000-1600 r/min ([\d.]+) s -> ([\d.]+) s\);.*?\(B-WOT ([\d.]+)x on 2\)"
    )
    assert hb_b == wall_b and hb_a == wall_a and f"{hb_speedup}x" == split["speed-up"]
    per, lu, aft, stab, post = quoted(
        "docs/harmonic-balance.md",
        r"at H = 128, (\d+) ms: the dense LU\s+factorisations and solves of the bordered corrector (\d+) ms, the AFT "
        r"(\d+) ms, the stability \(the\s+sampled monodromy\) (\d+) ms, the metrics and truncation residual (\d+) ms",
    )
    splits = {r["settings"]: r for r in markdown_table(path, "settings", 1)}
    profile = splits["after: sampled monodromy, events located"]
    assert per == profile["per point [ms]"]
    for text, col in ((lu, "linear solves"), (aft, "AFT"), (stab, "stability"), (post, "post-processing")):
        assert text == profile[f"{col} [ms/point]"].split()[0], col


def test_h_per_stretch_benchmark():
    path = BENCHMARKS / "harmonics.md"
    rows = {(r["case"], r["sweep"]): r for r in markdown_table(path, "case", 0)}
    dev = {r["case"]: r for r in markdown_table(path, "case", 1)}
    b_u, b_a = rows[("B-wot:1000:4000", "uniform")], rows[("B-wot:1000:4000", "adaptive")]
    c_u, c_a = rows[("C-coast:1600:4000", "uniform")], rows[("C-coast:1600:4000", "adaptive")]
    (b_wall_a, b_wall_u, b_ratio, s16, s32, s128, c_wall_a, c_wall_u, c_ratio) = quoted(
        "docs/sweeps.md",
        r"B-WOT 1000-4000 r/min takes ([\d.]+) s against\s+([\d.]+) s at a uniform H = 128 \(([\d.]+)x; (\d+) % of "
        r"the\s+range at H = 16, (\d+) % at 32, (\d+) % at 128, the\s+same rattle bands to 0.1 r/min\), C-coast "
        r"1600-4000 r/min ([\d.]+) s against ([\d.]+) s \(([\d.]+)x\)",
    )
    assert (b_wall_a, b_wall_u, b_ratio) == (b_a["sweep wall [s]"], b_u["sweep wall [s]"], b_a["ratio to uniform"])
    assert b_a["share of the range per H"] == f"16: {s16} %, 32: {s32} %, 128: {s128} %"
    assert (c_wall_a, c_wall_u, c_ratio) == (c_a["sweep wall [s]"], c_u["sweep wall [s]"], c_a["ratio to uniform"])
    assert all(r["status"] == "complete" for r in rows.values())

    def edges(cell: str) -> list[float]:
        return [float(x) for band in cell.split(", ") for x in band.split()[0].split("-")]

    assert np.allclose(edges(b_a["unloaded rattle bands"]), edges(b_u["unloaded rattle bands"]), atol=0.1)
    disp, accel = quoted(
        "docs/sweeps.md",
        r"re-solved at H = 128, the P-P deflections are within ([\d.]+) %.*?accelerations there are up to (\d+) % off",
    )
    cells = [dev[c][f"{m} pp_disp"] for c in dev for m in ("engaged", "unloaded")]
    assert max(percent(x) for x in cells) == float(disp)
    acc = [dev[c][f"{m} pp_accel"] for c in dev for m in ("engaged", "unloaded")]
    assert round(max(percent(x) for x in acc)) == int(accel)
    assert all(dev[c]["impact types same"] == "True" and dev[c]["re-solves failed"] == "0" for c in dev)
    c_end_a, c_end_u = quoted(
        "docs/sweeps.md", r"C-coast's first band ends at ([\d.]+) r/min in the\s+adaptive sweep and ([\d.]+) in the"
    )
    assert edges(c_a["unloaded rattle bands"])[1] == float(c_end_a)
    assert edges(c_u["unloaded rattle bands"])[1] == float(c_end_u)


def attractor_impacts(cell: str) -> set[str]:
    """The unloaded impact types of an attractor table's "HB attractor(s)" cell ("periodic: none,
    period-2: none"; "none stable; the sweep's time-domain verdict: double-sided")."""
    return {part.split(": ")[-1] for part in cell.split(", ")}


def test_attractor_checks_quoted_in_the_sweep_docs():
    """docs/sweeps.md quotes validation/results/attractor_checks_B-coast.md (every 100 r/min,
    1000-4000 r/min), the stored sweep's non-periodic checks, and, for 3800 r/min,
    validation/results/stability_methods_B-coast.md."""
    path = VALIDATION / "attractor_checks_B-coast.md"
    text = path.read_text()
    rows = {r["r/min"]: r for r in markdown_table(path, "r/min", 0)}
    ok, total, imp_ok, imp_total = quoted(
        "docs/sweeps.md",
        r"every 100 r/min from 1000 to 4000 r/min: agree at (\d+)\s+of (\d+) speeds, the unloaded impact type at "
        r"(\d+) of (\d+)\. The period-2",
    )
    assert len(rows) == int(total) == int(imp_total) == 31
    assert sum(r["agree"].startswith("yes") for r in rows.values()) == int(ok)

    def verdict_impact(cell: str) -> str:
        """The time domain's verdict in a "TD unloaded impact" cell: the continued run's where
        there is one, else the run from rest's (not the runs from the neighbouring speeds)."""
        parts = [p.strip() for p in cell.split(";")]
        cont = [p for p in parts if p.startswith("continued: ")]
        return cont[0].removeprefix("continued: ") if cont else parts[0]

    same = [
        k for k, r in rows.items() if verdict_impact(r["TD unloaded impact"]) in attractor_impacts(r["HB attractor(s)"])
    ]
    assert len(same) == int(imp_ok)
    pd, lo, hi, rattle = quoted(
        "docs/sweeps.md",
        r"period-2 branch from the doubling at\s+([\d.]+) r/min is stable from ([\d.]+) to ([\d.]+) r/min with "
        r"single-sided rattle from ([\d.]+) r/min",
    )
    m = re.search(r"Period-doubled branch 1: from the period doubling at ([\d.]+) r/min.*?unloaded rattle "
                  r"([\d.]+)-[\d.]+ single-sided; stable ([\d.]+)-([\d.]+),", text)  # fmt: skip
    assert m and m.groups() == (pd, rattle, lo, hi)
    for rpm in ("3000", "3100", "3200"):
        assert rows[rpm]["HB attractor(s)"] == "period-2: single-sided" and rows[rpm]["TD period multiple"][0] == "2"
    ns1, ns2 = quoted("docs/sweeps.md", r"Neimark-Sacker points at ([\d.]+) and ([\d.]+) r/min")
    assert f"neimark-sacker at {ns1}" in text and f"neimark-sacker at {ns2}" in text
    torus = [str(r) for r in range(1700, 2300, 100)]
    high = [str(r) for r in range(3300, 3800, 100)]
    for rpm in torus:
        assert rows[rpm]["HB attractor(s)"] == "none stable; the sweep's time-domain verdict: double-sided"
        assert rows[rpm]["TD period multiple"].startswith("not periodic") and rows[rpm]["agree"] == "yes"
    assert rows["3300"]["HB attractor(s)"] == "none stable; the sweep's time-domain verdict: single-sided"
    for rpm in high[1:]:
        assert rows[rpm]["HB attractor(s)"] == "none stable; the sweep's time-domain verdict: none"
    for rpm in high:
        assert rows[rpm]["TD period multiple"].startswith("not periodic") and rows[rpm]["agree"] == "yes"
    assert rows["3300"]["TD unloaded impact"] == "single-sided"
    assert all(rows[r]["TD unloaded impact"] == "none" for r in high[1:])
    import json

    import xarray as xr

    with xr.open_dataset(VALIDATION / "sweeps" / "B-coast_period_doubling_1000_4000.nc", engine="scipy") as ds:
        checks = sorted(json.loads(ds.attrs["non_periodic_checks"]), key=lambda c: c["rpm"])
        branch_rpm = ds["rpm"].values
    (n1, b1lo, b1hi, b2lo, s_hi, mid, start, b2hi) = quoted(
        "docs/sweeps.md",
        r"in all (\d+) stretches of the band ([\d.]+)-([\d.]+) r/min, as\s+from rest at all six speeds\. In the band "
        r"([\d.]+)-[\d.]+ r/min the rattle changes: its first\s+stretch, [\d.]+-([\d.]+) r/min, has no point of the "
        r"traced branch.*?its check runs at the stretch's middle, ([\d.]+) r/min, from the\s+orbit at the nearest "
        r"point \(([\d.]+) r/min\)",
    ) + quoted("docs/sweeps.md", r"In the band [\d.]+-([\d.]+) r/min the rattle changes")
    torus_checks = [c for c in checks if float(b1lo) <= c["rpm"] <= float(b1hi)]
    assert len(torus_checks) == int(n1) == 6
    assert all((c["status"], c["impact"]["unloaded"]) == ("not_periodic", "double-sided") for c in torus_checks)
    assert f"{torus_checks[0]['band'][0]:.1f}" == b1lo and f"{torus_checks[-1]['band'][1]:.1f}" == b1hi
    high_checks = [c for c in checks if float(b2lo) <= c["rpm"] <= float(b2hi)]
    first, rest = high_checks[0], high_checks[1:]
    assert f"{first['band'][0]:.1f}" == b2lo and f"{first['band'][1]:.1f}" == s_hi
    assert f"{high_checks[-1]['band'][1]:.1f}" == b2hi and len(rest) == 3
    # the first stretch has no point of the branch: its check ran at its middle from the nearest point
    assert not np.any((branch_rpm >= first["band"][0]) & (branch_rpm <= first["band"][1]))
    assert_rounds_to(mid, first["rpm"], "the first stretch's check speed")
    assert_rounds_to(mid, 0.5 * sum(first["band"]), "the first stretch's middle")
    assert_rounds_to(start, first["start_rpm"], "the orbit the first stretch's check starts from")
    assert (first["status"], first["impact"]["unloaded"]) == ("not_periodic", "single-sided")
    assert all((c["status"], c["impact"]["unloaded"]) == ("not_periodic", "none") for c in rest)
    # 3800 r/min: periodic to 1e-3 with the T-period, period 2 when continued to 1e-6
    periods, more = quoted(
        "docs/sweeps.md",
        r"At 3800 r/min the run from rest is periodic to the tolerance 1e-3\s+after (\d+) periods with the T-period.*?"
        r"the run is period 2 after (\d+) more periods",
    )
    r38 = rows["3800"]
    assert r38["TD period multiple"] == "1; continued to 1e-6: 2" and r38["TD periods"] == f"{periods} + {more}"
    assert r38["HB attractor(s)"] == "period-2: none" and r38["agree"] == "yes"
    # the speeds continued: near a located period doubling of the T-branch
    doublings = [float(x) for x in re.findall(r"period-doubling at (\d+\.\d)", text.split("Period-doubled")[0])]
    continued = [k for k, r in rows.items() if "continued to 1e-6" in r["TD period multiple"]]
    assert continued == [k for k in rows if any(abs(float(k) - d) <= 100 for d in doublings) and
                         not rows[k]["TD period multiple"].startswith("not periodic")]  # fmt: skip
    unreached = quoted(
        "docs/sweeps.md", r"that tolerance is not reached in 1200 periods at\s+([\d, and]+) r/min \(at 3000 r/min"
    )[0]
    assert [x for x in re.split(r",\s*|\s+and\s+", unreached) if x] == [
        k for k in continued if "not periodic in 1200" in rows[k]["TD period multiple"]
    ]
    conf = json.loads(next((VALIDATION / "cache").glob("td_confirm_B-coast_3000.00_*.json")).read_text())
    e2 = quoted("docs/sweeps.md", r"at 3000 r/min e_2 is still ([\d.e-]+);")[0]
    assert float(re.search(r"e_1\.\.e_4 = ([^;]+);", conf["message"]).group(1).split(", ")[1]) == float(e2)
    methods = {r["r/min"]: r for r in markdown_table(VALIDATION / "stability_methods_B-coast.md", "r/min", 0)}
    flow38, flow40, mono38, mono40, hill38, hill40 = quoted(
        "docs/sweeps.md",
        r"The flow gives ([-\d.]+) at 3800 r/min \(unstable\s+by period doubling.*?a complex pair of modulus "
        r"([\d.]+) at 4000\s+r/min \(stable\); the sampled monodromy has the flow's verdict at all six speeds "
        r"\(\|mu\| ([\d.]+)\s+and ([\d.]+) there\), Hill's method misjudges both speeds \(([\d.]+) and ([\d.]+)\)",
    )
    assert methods["3800"]["flow: largest mu"] == flow38 and float(flow38) < -1.0
    assert methods["4000"]["flow: largest mu"] == f"abs {flow40} (complex)" and float(flow40) < 1.0
    assert (methods["3800"]["sampled monodromy max abs(mu)"], methods["4000"]["sampled monodromy max abs(mu)"]) == (
        mono38,
        mono40,
    )
    assert (methods["3800"]["Hill max abs(mu)"], methods["4000"]["Hill max abs(mu)"]) == (hill38, hill40)
    assert methods["3800"]["continued to 1e-6: period multiple"] == "2"

    def flow_abs(cell: str) -> float:
        return float(cell.split()[1]) if cell.startswith("abs") else abs(float(cell))

    assert len(methods) == 6
    for rpm, r in methods.items():
        flow_unstable = flow_abs(r["flow: largest mu"]) > 1.0
        assert (float(r["sampled monodromy max abs(mu)"]) > 1.0) == flow_unstable
        hill_right = (float(r["Hill max abs(mu)"]) > 1.0) == flow_unstable
        assert hill_right == (rpm not in ("3800", "4000"))
        # the flow's verdict is the time domain's: period 1 exactly where the T-orbit is stable
        nu = r["continued to 1e-6: period multiple"]
        nu = nu if nu not in ("-", "not periodic") else r["TD period multiple (tol 1e-3)"]
        assert (nu == "1") == (not flow_unstable)
    real_lo, real_hi, hill_off, complex_off = quoted(
        "docs/sweeps.md",
        r"the sampled monodromy is ([\d.]+)-([\d.]+) % above the flow's in\s+modulus at 3000-3800 r/min \(Hill's "
        r"method up to (\d+) % off\); on the complex pair at 3900 and\s+4000 r/min it is within ([\d.e-]+) ",
    )
    real = [k for k in methods if not methods[k]["flow: largest mu"].startswith("abs")]
    assert real == ["3000", "3500", "3700", "3800"]
    excess = [100 * (float(methods[k]["sampled monodromy max abs(mu)"]) / flow_abs(methods[k]["flow: largest mu"]) - 1)
              for k in real]  # fmt: skip
    assert all(x > 0 for x in excess)
    assert_rounds_to(real_lo, min(excess), "the sampled monodromy's smallest excess")
    assert_rounds_to(real_hi, max(excess), "the sampled monodromy's largest excess")
    hill_err = max(abs(float(r["Hill max abs(mu)"]) / flow_abs(r["flow: largest mu"]) - 1) for r in methods.values())
    assert round(100 * hill_err) == int(hill_off)
    for k in ("3900", "4000"):
        off = abs(float(methods[k]["sampled monodromy max abs(mu)"]) - flow_abs(methods[k]["flow: largest mu"]))
        assert off <= float(complex_off) + 1e-12
    for rpm in ("3900", "4000"):
        assert "time domain reached 1 of 2" in rows[rpm]["agree"]


def test_b_wot_attractor_checks_quoted_in_the_sweep_docs():
    path = ROOT / "validation" / "results" / "attractor_checks_B-wot.md"
    rows = markdown_table(path, "r/min", 0)
    agree, total = quoted("docs/sweeps.md", r"domain from rest agree at (\d+) of (\d+) speeds, period multiple")
    assert len(rows) == int(total) == 31
    assert sum(r["agree"] == "yes" for r in rows) == int(agree)
    assert [float(r["r/min"]) for r in rows] == [1000.0 + 100.0 * k for k in range(31)]


def test_a_wot_attractor_checks_quoted_in_the_sweep_docs():
    path = ROOT / "validation" / "results" / "attractor_checks_A-wot.md"
    rows = markdown_table(path, "r/min", 0)
    agree, total = quoted("docs/sweeps.md", r"On A-WOT .*?domain from rest\s+agree at (\d+) of (\d+) speeds")
    assert len(rows) == int(total) == 31
    assert sum(r["agree"] == "yes" for r in rows) == int(agree)
    assert [float(r["r/min"]) for r in rows] == [1000.0 + 100.0 * k for k in range(31)]
    # the bands it passes through: none, single-, double-, single-sided, none
    kinds = [r["TD unloaded impact"] for r in rows]
    assert [k for i, k in enumerate(kinds) if i == 0 or k != kinds[i - 1]] == [
        "none", "single-sided", "double-sided", "single-sided", "none"]  # fmt: skip


def test_boundary_numbers_quoted_in_the_boundary_docs():
    """docs/boundaries.md quotes validation/results/boundary_checks.md and benchmarks/results/boundary.md."""
    val = (ROOT / "validation" / "results" / "boundary_checks.md").read_text()
    bench = (ROOT / "benchmarks" / "results" / "boundary.md").read_text()
    n, worst, onset, ok, total = quoted(
        "docs/boundaries.md",
        r"map needs (\d+) stiffness values.*?At those\s+\d+ values the curves are within ([\d.]+) r/min.*?"
        r"at most ([\d.]+)\s+r/min on the onset curve.*?expected impact type at (\d+)\s+of (\d+) speeds",
    )
    m = re.search(r"band edge: ([\d.]+) r/min over (\d+) stiffness values; the time domain shows the expected "
                  r"impact type at (\d+) of (\d+) speeds", val)  # fmt: skip
    assert m and m.groups() == (worst, n, ok, total)
    rows = markdown_table(ROOT / "validation" / "results" / "boundary_checks.md", "stiffness [N m/rad]", 0)
    onset_rows = [r for r in rows if "from 2301" in r["curve (kind, start)"]]
    assert len(onset_rows) == int(n) and max(float(r["difference [r/min]"]) for r in onset_rows) == float(onset)
    cont, brute, ratio, start = quoted(
        "docs/boundaries.md",
        r"([\d.]+) s for the start sweep and both curves against ([\d.]+) s for the 11 sweeps of the map,\s+"
        r"([\d.]+)x\..*?the start sweep \(([\d.]+) s",
    )
    assert f"| continuation (start sweep + 2 curves) | 1 sweep, 2 curves | {cont} |" in bench
    assert f"| brute-force map | {n} sweeps | {brute} |" in bench
    assert f"Speed-up: {ratio}x (start sweep {start} s" in bench
    one, ratio1 = quoted("docs/boundaries.md", r"one curve\s+took ([\d.]+) s, ([\d.]+)x the map")
    assert f"| one curve from a stored sweep (the slower of the 2) | 1 curve | {one} |" in bench
    assert f"one curve {ratio1}x." in bench
    curves_only, ratio2 = quoted("docs/boundaries.md", r"both curves alone took\s+([\d.]+) s, ([\d.]+)x the map")
    row = "| continuation from a stored sweep (`--from-sweep`: the curves alone) | 2 curves |"
    assert f"{row} {curves_only} |" in bench
    assert f"from a stored sweep {ratio2}x (its curves the same points as the continuation's own)" in bench
    lo, hi = quoted("docs/boundaries.md", r"load average ([\d.]+) at the start and ([\d.]+)\s+after the sweeps\)")
    assert f"load average {lo} at the start and {hi} after the sweeps" in bench


def test_the_criterion_comparison_quoted_in_the_boundary_docs():
    """docs/boundaries.md: at every stiffness and in each of its three forms the criterion
    predicts no rattle in 1800-3400 r/min, where the nonlinear model has its band."""
    path = ROOT / "validation" / "results" / "boundary_vs_criterion.md"
    rows = markdown_table(path, "stiffness [N m/rad]", 0)
    assert len(rows) == 11
    crit = [k for k in rows[0] if k.startswith("criterion, ")]
    assert len(crit) == 3 and all(r[k] == "none" for r in rows for k in crit)
    assert all(r["nonlinear rattle [r/min]"] != "none" for r in rows)
    assert all(r["criterion's clutch stiffness [N m/rad]"] == f"{float(r['stiffness [N m/rad]']):.1f}" for r in rows)


def test_c_wot_attractor_checks_quoted_in_the_sweep_docs():
    """31 of 31 agree, the range end included: the sweep's last point falls short of 4000 r/min
    by rounding, and the attractor map reads its stable T-orbit there, the time domain's verdict."""
    import xarray as xr

    from hbtool.analysis.sweep.attractors import attractors_at

    path = ROOT / "validation" / "results" / "attractor_checks_C-wot.md"
    rows = {r["r/min"]: r for r in markdown_table(path, "r/min", 0)}
    agree, total = quoted(
        "docs/sweeps.md", r"\(`attractor_checks_C-wot.md`\) they agree at (\d+) of (\d+), the range end"
    )
    assert len(rows) == int(total) == 31 and sum(r["agree"] == "yes" for r in rows.values()) == int(agree)
    assert rows["4000"]["HB attractor(s)"] == "periodic: none" and rows["4000"]["TD unloaded impact"] == "none"
    (end,) = quoted("docs/sweeps.md", r"the sweep's\s+last point is at ([\d.]+) r/min")
    with xr.open_dataset(ROOT / "validation" / "results" / "sweeps" / "C-wot_period_doubling_1000_4000.nc") as ds:
        assert repr(float(ds["rpm"].values.max())) == end and float(end) < 4000.0
        resp, kind = attractors_at(ds, 4000.0)
    assert kind == "stable" and [(r["period_multiple"], r["impact"]["unloaded"]) for r in resp] == [(1, "none")]


def test_doubling_boundary_numbers_quoted_in_the_boundary_docs():
    """docs/boundaries.md, "Period doubling": the curve's ends, its distance to the sweeps'
    doublings and the time-domain count come from validation/results/doubling_boundary_checks.md,
    the multiplier comparison from validation/results/fd_monodromy.md."""
    path = ROOT / "validation" / "results" / "doubling_boundary_checks.md"
    rows = markdown_table(path, "damping ratio", 0)
    first, last, lo, hi, ok, total = quoted(
        "docs/boundaries.md",
        r"the curve moves from ([\d.]+) to ([\d.]+) r/min.*?doublings \+([\d.]+) to \+([\d.]+) r/min below the "
        r"curve.*?period 1 and period 2 at (\d+) of (\d+) speeds",
    )
    assert (rows[0]["curve [r/min]"], rows[-1]["curve [r/min]"]) == (first, last)
    diffs = [float(r["curve - sweep [r/min]"]) for r in rows]
    assert (f"{min(diffs):.2f}", f"{max(diffs):.2f}") == (lo, hi)
    assert f"the time domain shows the expected period multiple at {ok} of {total} speeds" in path.read_text()
    assert int(total) == 2 * len(rows)
    (pct,) = quoted("docs/boundaries.md", r"put the multiplier ([\d.]+) %\s+inside\s+the sampled monodromy's")
    mono = markdown_table(ROOT / "validation" / "results" / "fd_monodromy.md", "method", 0)
    fd = abs(complex(mono[0]["multipliers"].split(",")[0]))
    sampled = abs(complex(mono[1]["multipliers"].split(",")[0]))
    assert_rounds_to(pct, 100 * (sampled - fd) / sampled, "the multiplier's difference")


def test_load_boundary_numbers_quoted_in_the_boundary_docs():
    """docs/boundaries.md, "Engine load": the curves' ends, the largest difference to the
    brute-force edges and the time-domain count come from validation/results/boundary_checks_load.md."""
    path = ROOT / "validation" / "results" / "boundary_checks_load.md"
    rows = markdown_table(path, "load [1]", 0)
    on0, on1, end0, end1, worst, ok, total = quoted(
        "docs/boundaries.md",
        r"the onset from ([\d.]+) to ([\d.]+) r/min and the end from\s+([\d.]+) to ([\d.]+) r/min.*?curves are within "
        r"([\d.]+) r/min of the\s+sweeps' located band edges, and the time domain from rest shows the expected impact "
        r"type at (\d+)\s+of (\d+) speeds",
    )
    onset = [r for r in rows if "from 2262" in r["curve (kind, start)"]]
    end = [r for r in rows if "from 2783" in r["curve (kind, start)"]]
    assert len(onset) == len(end) == 6
    assert (onset[0]["continued [r/min]"], onset[-1]["continued [r/min]"]) == (on0, on1)
    assert (end[0]["continued [r/min]"], end[-1]["continued [r/min]"]) == (end0, end1)
    assert f"{max(float(r['difference [r/min]']) for r in rows):.3f}" == worst
    text = path.read_text()
    assert f"band edge: {worst} r/min over 6 load values; the time domain shows the expected impact type at {ok} of " \
           f"{total} speeds" in text  # fmt: skip


def test_coast_attractor_checks_quoted_in_the_sweep_docs():
    """docs/sweeps.md quotes the A-coast and C-coast attractor tables, and the numbers behind
    A-coast's two exceptions come from its stored sweep and time-domain runs."""
    import json

    import xarray as xr

    c_rows = markdown_table(VALIDATION / "attractor_checks_C-coast.md", "r/min", 0)
    (c_ok, c_total) = quoted("docs/sweeps.md", r"On C-coast .*? they agree at (\d+) of (\d+) speeds")
    assert len(c_rows) == int(c_total) == 31 and sum(r["agree"] == "yes" for r in c_rows) == int(c_ok)
    kinds = [r["TD unloaded impact"] for r in c_rows]
    runs = [k for i, k in enumerate(kinds) if i == 0 or k != kinds[i - 1]]
    assert runs == ["double-sided", "single-sided", "none", "single-sided", "none"]
    assert [r["r/min"] for r in c_rows if r["TD unloaded impact"] == "single-sided"][-2:] == ["2500", "2600"]

    rows = {r["r/min"]: r for r in markdown_table(VALIDATION / "attractor_checks_A-coast.md", "r/min", 0)}
    ok, total, imp_ok, imp_total = quoted(
        "docs/sweeps.md",
        r"On A-coast .*? they agree at (\d+) of\s+(\d+) speeds, the unloaded impact type at (\d+) of (\d+)",
    )
    assert len(rows) == int(total) == int(imp_total) == 31
    assert sum(r["agree"].startswith("yes") for r in rows.values()) == int(ok)
    same_impact = [
        k for k, r in rows.items() if r["TD unloaded impact"].split(";")[0] in attractor_impacts(r["HB attractor(s)"])
    ]
    assert len(same_impact) == int(imp_ok)
    assert [k for k, r in rows.items() if not r["agree"].startswith("yes")] == ["2500", "3100"]
    assert "time domain reached 2 of 2" in rows["1900"]["agree"]
    for rpm in ("2100", "2200", "2300", "2400"):
        assert rows[rpm]["HB attractor(s)"] == "none stable; the sweep's time-domain verdict: double-sided"
        assert rows[rpm]["TD period multiple"].startswith("not periodic") and rows[rpm]["agree"] == "yes"
    assert rows["2500"]["TD period multiple"].startswith("not periodic")
    assert rows["2500"]["TD unloaded impact"] == "double-sided"
    assert rows["3100"]["TD unloaded impact"] == "single-sided"
    assert rows["3100"]["HB attractor(s)"] == "periodic: double-sided"
    mu, ns, past, edge, short = quoted(
        "docs/sweeps.md",
        r"\|mu\| ([\d.]+) at the nearest point, just above the Neimark-Sacker point at ([\d.]+) r/min.*?"
        r"passes the coast flank by ([\d.]+) um \(its double- to single-sided edge is at ([\d.]+) r/min.*?"
        r"the time domain's stops ([\d.]+) um",
    )
    assert f"neimark-sacker at {ns}" in (VALIDATION / "attractor_checks_A-coast.md").read_text()
    half = 0.5e-4
    with xr.open_dataset(VALIDATION / "sweeps" / "A-coast_period_doubling_1000_4000.nc", engine="scipy") as ds:
        rpm = ds["rpm"].values
        i = int(np.argmin(np.abs(rpm - 2500.0)))
        assert ds["stable"].values[i] and 2500.0 < rpm[i] < 2510.0
        assert_rounds_to(mu, float(ds["max_multiplier"].values[i]), "|mu| near 2500 r/min")
        j = int(np.argmin(np.abs(rpm - 3100.0)))
        assert ds["impact"].values[j, 1] == 2
        assert_rounds_to(past, (-float(ds["min_disp"].values[j, 1]) - half) * 1e6, "overlap at 3100 r/min [um]")
        order = np.argsort(rpm)
        r, imp = rpm[order], ds["impact"].values[order, 1]
        k = int(np.flatnonzero((r > 3100.0) & (imp == 1))[0])
        assert imp[k - 1] == 2
        assert_rounds_to(edge, float(r[k]), "double- to single-sided edge")
    td = json.loads((VALIDATION / "cache" / "td_attractor_A-coast_3100.00_616b609c1cf90723.json").read_text())
    assert_rounds_to(short, (half + float(td["metrics"]["unloaded"]["min_disp"])) * 1e6, "TD gap at 3100 r/min [um]")


def test_time_domain_cost_per_right_hand_side_quoted_in_the_docs():
    lo, hi = quoted("docs/timedomain.md", r"One right-hand side costs (\d+)-(\d+) us")
    rows = markdown_table(BENCHMARKS / "timedomain.md", "case", 1)
    us = [int(r["us per RHS"]) for r in rows]
    assert len(rows) == 6 and (min(us), max(us)) == (int(lo), int(hi))


def test_attractor_summary_in_the_validation_index_reads_the_six_tables():
    """docs/validation.md's summary of the six attractor tables: each case's count of speeds
    where the attractor map and the time domain from rest agree."""

    def agree(case: str) -> tuple[int, int]:
        text = (VALIDATION / f"attractor_checks_{case}.md").read_text()
        m = re.search(r"Agree at (\d+) of (\d+) speeds", text)
        assert m, case
        return int(m.group(1)), int(m.group(2))

    ok, total, cases, a_ok, a_total = quoted(
        "docs/validation.md",
        r"attractor map and the time domain from rest agree at (\d+) of (\d+) speeds on ([A-Z, a-z-]+?)\s*;\s+on "
        r"A-coast at (\d+) of (\d+)",
    )
    names = [x for x in re.split(r",\s*|\s+and\s+", cases.replace("\n", " ")) if x]
    assert sorted(names) == ["A-WOT", "B-WOT", "B-coast", "C-WOT", "C-coast"]
    for name in names:
        assert agree(name.replace("WOT", "wot")) == (int(ok), int(total))
    assert agree("A-coast") == (int(a_ok), int(a_total))


# --------------------------------------------------------------------------- the exact solver
def exact_rows() -> dict[str, dict[str, str]]:
    """The summary table of validation/results/exact_checks.md, by case."""
    return {r["case"]: r for r in markdown_table(VALIDATION / "exact_checks.md", "case")}


def exact_detail(case: str) -> list[dict[str, str]]:
    """The per-speed table of one case in validation/results/exact_checks.md."""
    names = ["A-wot", "B-wot", "C-wot", "A-coast", "B-coast", "C-coast"]
    return markdown_table(VALIDATION / "exact_checks.md", "r/min", names.index(case))


def test_exact_solver_against_the_time_domain_quoted_in_the_sweeps_page():
    import json

    rows = exact_rows()
    (agree,) = quoted("docs/sweeps.md", r"and no stable T-orbit where it is not, at (\d+) of 186 speeds")
    counts = [tuple(int(x) for x in r["agree with the time domain"].split("/")) for r in rows.values()]
    assert sum(c[1] for c in counts) == 186 and sum(c[0] for c in counts) == int(agree)
    # the exceptions the page names are the table's
    noes = sorted((case, float(d["r/min"])) for case in rows for d in exact_detail(case) if d["agree"] == "**no**")
    named = quoted("docs/sweeps.md", r"The (\w+) exceptions? (?:is|are)")[0]
    assert {"one": 1, "two": 2}[named] == len(noes)
    assert ("A-coast", 2500.0) in noes
    mu, ns = quoted(
        "docs/sweeps.md", r"stable by a hair, \|mu\| ([\d.]+), just above its Neimark-Sacker point at ([\d.]+) r/min"
    )
    row = next(d for d in exact_detail("A-coast") if d["r/min"] == "2500")
    assert f"({mu})" in row["exact orbits (stability, unloaded impact)"]
    summary = re.search(r"## A-coast\s+(Exact sweep: [^\n]*)", (VALIDATION / "exact_checks.md").read_text())
    assert summary and any(
        abs(float(x) - float(ns)) <= 0.05 for x in re.findall(r"neimark-sacker ([\d.]+)", summary.group(0))
    )
    wot_disp, wot_acc, c_coast, a_coast, b_coast, b_rpm = quoted(
        "docs/sweeps.md",
        r"P-P deflections differ by at most ([\d.]+) % and the P-P accelerations by at most ([\d.]+) % on the WOT "
        r"cases .*? at most ([\d.]+) % on C-coast and ([\d.]+) % on A-coast; on B-coast at most ([\d.]+) %, "
        r"at (\d+) r/min",
    )
    assert_bound(
        wot_disp, [percent(rows[c]["max P-P deflection difference"]) for c in ("A-wot", "B-wot", "C-wot")], "WOT disp"
    )
    assert_bound(
        wot_acc, [percent(rows[c]["max P-P acceleration difference"]) for c in ("A-wot", "B-wot", "C-wot")], "WOT acc"
    )
    for case, text in (("C-coast", c_coast), ("A-coast", a_coast), ("B-coast", b_coast)):
        both = [
            percent(rows[case]["max P-P deflection difference"]),
            percent(rows[case]["max P-P acceleration difference"]),
        ]
        assert_bound(text, both, case)
    worst = max(
        (
            d
            for d in exact_detail("B-coast")
            if d["agree"] == "yes" and "%" in d["P-P disp / accel difference (engaged / unloaded)"]
        ),
        key=lambda d: max(
            abs(float(x)) for x in re.findall(r"([+-][\d.]+) %", d["P-P disp / accel difference (engaged / unloaded)"])
        ),
    )
    assert worst["r/min"] == b_rpm
    (e1,) = quoted("docs/sweeps.md", r"its window closed at the tolerance e_1 = ([\d.e-]+)\)")
    td = json.loads(
        next((VALIDATION / "cache").glob(f"td_attractor_B-coast_{float(b_rpm):.2f}_616b609c1cf90723.json")).read_text()
    )
    m = re.search(r"e_1 = ([\d.e+-]+)\)", td["message"])
    assert m and td["periodic"]
    assert_rounds_to(e1.replace("e-4", "e-04"), float(m.group(1)), "e_1 of the run from rest")


def test_hb_converges_to_the_exact_orbit_quoted_in_the_docs():
    rows = {r["solution"]: r for r in markdown_table(VALIDATION / "exact_checks.md", "solution", 0)}
    for page in ("docs/sweeps.md", "docs/harmonic-balance.md"):
        d128, d256, d512 = quoted(page, r"([\d.]+) % at\s+H = 128, ([\d.]+) % at H = 256 and\s+([\d.]+) % at H = 512")
        for text, h in ((d128, 128), (d256, 256), (d512, 512)):
            row = next(r for k, r in rows.items() if k.startswith(f"HB, H = {h} "))
            assert row["status"] == "converged"
            assert_rounds_to(text, percent(row["largest difference to the reference"]), f"HB at H = {h}")


def test_knot_study_quoted_in_the_theory_page():
    rows = {r["solution"]: r for r in markdown_table(VALIDATION / "exact_checks.md", "solution", 1)}
    sharp_pct, knots_pct = quoted(
        "docs/theory.md",
        r"the sharp switches put the unloaded\s+P-P deflection (\d+) % above HB .*? "
        r"the 13 default knots within (\d+) %",
    )

    def pp(row: str) -> float:
        return float(rows[row]["B-coast 2800 r/min"].split("/")[0])

    hb = pp("HB on the paper's laws, H = 256")
    assert_rounds_to(sharp_pct, 100 * (pp("exact, sharp switches") / hb - 1), "sharp switches vs HB")
    assert 100 * abs(pp("exact, 13 knots (the default)") / hb - 1) <= float(knots_pct)


def test_exact_sweep_benchmark_quoted_in_the_sweeps_page():
    rows = {r["case"]: r for r in markdown_table(BENCHMARKS / "exact_sweep.md", "case")}
    text = quoted("docs/sweeps.md", r"the six sweeps 1000-4000 r/min take (.*?) \(all complete")[0]
    got = dict(re.findall(r"([ABC]-(?:WOT|coast)) ([\d.]+) s", text))
    assert sorted(got) == sorted(c.replace("wot", "WOT") for c in rows)
    for case, wall in got.items():
        r = rows[case.replace("WOT", "wot")]
        assert r["status"] == "complete"
        assert_rounds_to(wall, float(r["exact sweep [s]"]), f"{case} exact sweep wall")
    lo, hi = quoted("docs/sweeps.md", r"the time domain on the 100 r/min grid \(31 speeds[^)]*\), (\d+)-(\d+)x faster")
    ratios = [int(r["speed-up"].rstrip("x")) for r in rows.values()]
    assert (min(ratios), max(ratios)) == (int(lo), int(hi))
    hb_wall, ratio = quoted("docs/sweeps.md", r"the HB sweep of B-WOT takes ([\d.]+) s in the same run: (\d+)x")
    hb = markdown_table(BENCHMARKS / "exact_sweep.md", "sweep")[0]
    assert_rounds_to(hb_wall, float(hb["wall [s]"]), "HB sweep wall")
    assert f"{ratio}x" == hb["exact sweep faster by"]
    targets = (
        r"The issue's targets \(5 s per WOT\s+sweep, 15 s per coast sweep, 50x the time domain\) are met on all six\."
    )
    quoted("docs/sweeps.md", targets)
    assert all(r["time target"] == "met" and r["speed-up target"] == "met" for r in rows.values())
    compile_s, load_s = quoted(
        "docs/sweeps.md",
        r"The compiled loop takes ([\d.]+) s to\s+compile once per environment .*? and ([\d.]+) s to load",
    )
    text = (BENCHMARKS / "exact_sweep.md").read_text()
    got = re.search(r"numba\): ([\d.]+) s to compile in a fresh environment.*?and ([\d.]+) s to load it", text)
    assert_rounds_to(compile_s, float(got.group(1)), "kernel compile")
    assert_rounds_to(load_s, float(got.group(2)), "kernel load")
    a_ms, lo_ms, hi_ms, a_points = quoted(
        "docs/sweeps.md",
        r"A-coast's period costs ([\d.]+) ms against ([\d.]+)-([\d.]+) ms on the WOT cases, over its (\d+) points",
    )
    assert_rounds_to(a_ms, float(rows["A-coast"]["ms per period"]), "A-coast ms per period")
    wot = [float(rows[c]["ms per period"]) for c in ("A-wot", "B-wot", "C-wot")]
    assert (float(lo_ms), float(hi_ms)) == (min(wot), max(wot)) and rows["A-coast"]["points"] == a_points
    pd_wall, pd_ratio = quoted("docs/sweeps.md", r"B-coast takes ([\d.]+) s, (\d+)x\.")
    pd = {r["case"]: r for r in markdown_table(BENCHMARKS / "exact_sweep.md", "case", 1)}["B-coast"]
    assert_rounds_to(pd_wall, float(pd["wall [s]"]), "B-coast with its period-2 branch")
    assert pd["speed-up"] == f"{pd_ratio}x" and pd["time target"] == "met"


def test_exact_period_2_orbit_quoted_in_the_sweeps_page():
    """The paragraph on B-coast's period-2 orbit at 3000 r/min: validation/results/exact_period2.md."""
    path = VALIDATION / "exact_period2.md"
    td = {r["run"]: r for r in markdown_table(path, "run")}
    rest = next(r for k, r in td.items() if k.startswith("from rest"))
    tight = next(r for k, r in td.items() if k.startswith("tight"))
    rows = {r["knots (in 1/s_C)"]: r for r in markdown_table(path, "knots (in 1/s_C)")}
    default, fine = rows["default: 13 within 3.5"], rows["fine: 89 within 5.5"]
    d_pct, f_pct, nm, warm, ratio, tight_s, rest_s = quoted(
        "docs/sweeps.md",
        r"unloaded P-P acceleration is ([+-][\d.]+) % off with the default knots and ([+-][\d.]+) % with the fine "
        r"ones, the minimum deflection ([\d.]+) nm from the time domain's; the warm step .*? takes ([\d.]+) s, "
        r"(\d+)x less than that time domain \((\d+) s, from the end state of a run from rest that took (\d+) s\)",
    )
    assert_rounds_to(d_pct, percent(default["unloaded P-P accel"]), "default knots")
    assert_rounds_to(f_pct, percent(fine["unloaded P-P accel"]), "fine knots")
    gap = abs(float(fine["unloaded min deflection [m]"]) - float(tight["unloaded min deflection [m]"]))
    assert_rounds_to(nm, gap / 1e-9, "minimum deflection apart [nm]")
    assert_rounds_to(warm, float(fine["warm step [s]"]), "warm step")
    assert f"{ratio}x" == fine["tight TD / warm step"]
    assert_rounds_to(tight_s, float(tight["wall [s]"]), "tight time domain wall")
    assert_rounds_to(rest_s, float(rest["wall [s]"]), "time domain from rest wall")
    assert "2 x T" in tight["status"] and "2 x T" in rest["status"]
    assert abs(float(f_pct)) < 10.0  # the target: 10 % on the unloaded P-P acceleration
    h, hb_pct = quoted("docs/sweeps.md", r"HB needs H = (\d+) to come within ([\d.]+) % there")
    study = {r["H"]: r for r in markdown_table(VALIDATION / "hb_vs_td.md", "case", 3)}
    assert_rounds_to(hb_pct, abs(percent(study[h]["unloaded P-P accel"])), "HB at the highest H")
    assert max(int(k) for k in study) == int(h)


def test_exact_period_2_branch_quoted_in_the_sweeps_page():
    start, rejoin = quoted(
        "docs/sweeps.md", r"On B-coast the branch from ([\d.]+) r/min rejoins at ([\d.]+) r/min \(the record"
    )
    rows = {r["case"]: r for r in markdown_table(BENCHMARKS / "exact_sweep.md", "case", 1)}
    text = rows["B-coast"]["period-2 branches (status, points)"]
    m = re.search(r"from ([\d.]+): complete, \d+, rejoins at ([\d.]+)", text)
    assert m and m.group(1) == start and m.group(2) == rejoin
    summary = re.search(r"## B-coast\s+(Exact sweep: [^\n]*)", (VALIDATION / "exact_checks.md").read_text()).group(1)
    assert f"period-doubling {start}" in summary and f"period-doubling {rejoin}" in summary
    ns = quoted("docs/sweeps.md", r"A-coast's unstable window from ([\d.]+) to ([\d.]+) r/min, between two Neimark")
    a_summary = re.search(r"## A-coast\s+(Exact sweep: [^\n]*)", (VALIDATION / "exact_checks.md").read_text()).group(1)
    assert all(f"neimark-sacker {v}" in a_summary for v in ns)


def test_exact_period_2_branch_against_the_time_domain_quoted_in_the_sweeps_page():
    rows = markdown_table(VALIDATION / "exact_period2.md", "r/min")
    agree, total, disp, rpm, mu = quoted(
        "docs/sweeps.md",
        r"the sweep with its period-2 branch agrees at (\d+) of (\d+) speeds: .*? the P-P deflections of the "
        r"agreeing orbits within ([\d.]+) %\. The exception is (\d+) r/min, where the period-2 orbit is "
        r"stable by a hair \(\|mu\| ([\d.]+)\)",
    )
    assert len(rows) == int(total) and sum(r["agree"] == "yes" for r in rows) == int(agree)
    (no,) = [r for r in rows if r["agree"] == "**no**"]
    assert (
        no["r/min"] == rpm
        and f"2T, stable, {mu}" in no["exact orbits (period, stability, max abs(mu), unloaded impact)"]
    )
    assert no["time domain"] == "not periodic"
    disps = [
        float(x)
        for r in rows
        if r["agree"] == "yes"
        for cell in (r["engaged difference"], r["unloaded difference"])
        if cell
        for x in [re.match(r"([+-][\d.]+) %", cell).group(1)]
    ]
    assert_bound(disp, disps, "P-P deflections of the agreeing orbits")
    period2 = [r["r/min"] for r in rows if r["time domain"].startswith("period 2") and r["agree"] == "yes"]
    assert period2 == ["3000", "3100", "3200", "3800"]


def test_make_run_time_quoted_in_the_readme_and_the_studies_page():
    """`make run`'s wall time (benchmarks/results/run.md): every sweep complete, no budget."""
    path = BENCHMARKS / "run.md"
    runs = {r["run"]: r for r in markdown_table(path, "run")}
    fresh, cached = runs["fresh output folder"], runs["again, from the cache"]
    assert fresh["exit code"] == "0" and fresh["target"] == "met" and cached["target"] == "met"
    assert "Every sweep complete: yes." in path.read_text()
    sweeps = markdown_table(path, "case")
    assert len(sweeps) == 6 and all(r["status"] == "complete" for r in sweeps)
    readme = quoted("README.md", r"the whole study takes ([\d.]+) s on two cores")[0]
    assert_rounds_to(readme, float(fresh["wall [s]"]), "make run wall (README)")
    first, second = quoted("docs/studies.md", r"fresh output folder\s+takes ([\d.]+) s on this .*?and ([\d.]+) s again")
    assert_rounds_to(first, float(fresh["wall [s]"]), "make run wall (studies)")
    assert_rounds_to(second, float(cached["wall [s]"]), "make run from the cache")
    assert float(fresh["wall [s]"]) <= 90.0  # the target


def test_exact_band_edges_against_the_time_domain_quoted_in_the_sweeps_page():
    """validation/results/exact_edges.md: the located edges checked by the time domain 2 r/min
    either side, and the stored HB sweeps' edges beside them."""
    rows = markdown_table(VALIDATION / "exact_edges.md", "case")
    confirmed, total, hb_within, far, far_case, far_rpm, spacing = quoted(
        "docs/sweeps.md",
        r"(\d+) of the (\d+) edges have\s+the time domain's impact type on both sides, .*? are within 2 r/min of "
        r"(\d+) of them; the farthest is ([\d.]+) r/min\s+off \(([ABC]-(?:WOT|coast)) near (\d+) r/min, where two HB "
        r"points are (\d+) r/min apart\)",
    )
    assert len(rows) == int(total)
    assert sum(r["within 2 r/min of the time domain"] == "yes" for r in rows) == int(confirmed)
    hb = [r["HB - exact [r/min]"] for r in rows]
    assert sum("(within 2;" in c for c in hb) == int(hb_within)
    worst = max(rows, key=lambda r: abs(float(r["HB - exact [r/min]"].split()[0])))
    assert_rounds_to(far, abs(float(worst["HB - exact [r/min]"].split()[0])), "farthest HB edge")
    assert worst["case"] == far_case.replace("WOT", "wot")
    assert round(float(worst["exact located edge e [r/min]"])) == int(far_rpm)
    lo, hi = re.search(r"points ([\d.]+)-([\d.]+)", worst["stored HB edge [r/min]"]).groups()
    assert round(float(hi) - float(lo)) == int(spacing)


def test_exact_solver_constants_quoted_in_the_sweeps_page():
    """The look-ahead and the held-state guard as docs/sweeps.md states them."""
    import inspect

    from hbtool.solvers.piecewise import PiecewiseLinearFlow, shooting

    (look,) = quoted("docs/sweeps.md", r"its precomputed powers look ahead \(up to (\d+)\s+steps\)")
    assert inspect.signature(PiecewiseLinearFlow).parameters["chunk"].default == int(look)
    quoted("docs/sweeps.md", r"correction farther from its predictor than twice the predictor's step is refused")
    assert shooting.JUMP == 2.0
