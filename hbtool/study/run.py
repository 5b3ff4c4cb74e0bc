"""Running studies: the main study (``hbtool run`` / ``make run``) and design studies
(``hbtool study``), writing their files and reports into an output folder."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from hbtool.provenance import provenance, provenance_line
from hbtool.study.steps import VEHICLE_STEPS, StepResult, step_sweeps


def _cached_step(name: str, config: dict, out: Path, run: Callable[[], StepResult]) -> tuple[StepResult, bool]:
    """Run a step, or reuse its last result when the configuration is the same and every
    file it wrote is still there (``out/cache/step-<name>-<key>.json``)."""
    from hbtool.study.batch import case_key

    path = out / "cache" / f"step-{name}-{case_key([name, config])}.json"
    if path.exists():
        try:
            d = json.loads(path.read_text())
            res = StepResult(d["title"], tuple(d["lines"]), tuple(d["files"]), float(d["wall_time_s"]))
            if all((out / f).exists() for f in res.files):
                return res, True
        except (ValueError, KeyError, TypeError):
            pass  # a damaged cache entry is recomputed
    res = run()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        json.dumps(
            {"title": res.title, "lines": list(res.lines), "files": list(res.files), "wall_time_s": res.wall_time_s}
        )
    )
    return res, False


def run_study(
    study,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler=None,
    progress: Callable[[str], None] | None = None,
    case_progress: Callable | None = None,
) -> list[StepResult]:
    """Run the main study and write ``report.md`` into ``out_dir``.

    Parameters
    ----------
    study : hbtool.study.spec.Study
        Its ``steps`` run in order on its base vehicle; the sweeps on its cases.
    out_dir : str or Path
    workers, scheduler
        Where the sweeps run (see :func:`run_design_study`).
    progress : callable, optional
        Called with each step's name before it runs.
    case_progress : callable, optional
        Called with each finished sweep (a TaskResult).

    Returns
    -------
    list of StepResult
        Steps whose configuration and files are unchanged since the last run in ``out_dir``
        are reused (``out/cache``), and so are finished sweeps.

    Examples
    --------
    >>> import tempfile
    >>> from hbtool.study.spec import parse_study
    >>> tiny = parse_study({"study": {"conditions": ["wot"], "rpm": [1800.0, 1850.0], "rpm_points": 6,
    ...                               "steps": ["linear", "sweeps"]},
    ...                     "sweep": {"harmonics": 12, "stability": False, "check_points": 0},
    ...                     "variant": [{"name": "B", "clutch": "B"}]})
    >>> from pathlib import Path
    >>> from hbtool.study.run import run_study
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     steps = run_study(tiny, tmp, workers=1)
    ...     report = (Path(tmp) / "report.md").read_text()
    >>> [r.title for r in steps], "| B/wot | complete |" in report
    (['Linear model: natural frequencies', 'Engine-speed sweeps'], True)
    """
    from hbtool.config import vehicle_from_config

    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    vehicle = vehicle_from_config(study.base)
    results = []
    reused = []
    for name in study.steps:
        if progress is not None:
            progress(name)
        if name == "sweeps":
            design = run_design_study(study, out, workers=workers, scheduler=scheduler, progress=case_progress)
            results.append(step_sweeps(study, design, out))
            continue
        res, hit = _cached_step(name, study.base, out, lambda name=name: VEHICLE_STEPS[name](vehicle, out))
        results.append(res)
        if hit:
            reused.append(name)
    lines = [
        "# hbtool study report",
        "",
        f"Study: {study.name}. Variants: {', '.join(study.variants)}; conditions: "
        f"{', '.join(study.conditions)}. Written by `hbtool run` in {time.perf_counter() - t0:.1f} s"
        + (f" (reused from the cache: {', '.join(reused)})" if reused else "")
        + ".",
        "",
        provenance_line({"study": study.name, "sweep": study.sweep}),
        "",
    ]
    for r in results:
        lines += [
            f"## {r.title}",
            "",
            *r.lines,
            "",
            f"Files: {', '.join(r.files)} (computed in {r.wall_time_s:.2f} s)",
            "",
        ]
    (out / "report.md").write_text("\n".join(lines))
    return results


@dataclass(frozen=True)
class DesignStudyResult:
    """What :func:`run_design_study` produced.

    Attributes
    ----------
    dataset : xarray.Dataset
        The sweeps combined along ``case`` (:func:`hbtool.study.ranking.study_dataset`).
    results : list of TaskResult
        One per case (the sweep dataset, or the error of a failed case).
    ranking : list of dict
    files : tuple of str
        Files written into the output folder.
    wall_time_s : float

    Examples
    --------
    >>> import tempfile
    >>> from hbtool.study.spec import parse_study
    >>> tiny = parse_study({"study": {"conditions": ["wot"], "rpm": [1800.0, 1850.0], "rpm_points": 6,
    ...                               "steps": ["linear", "sweeps"]},
    ...                     "sweep": {"harmonics": 12, "stability": False, "check_points": 0},
    ...                     "variant": [{"name": "B", "clutch": "B"}]})
    >>> from hbtool.study.run import run_design_study
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     res = run_design_study(tiny, tmp, workers=1)
    >>> res.files, res.ranking[0]["variant"], str(res.dataset["sweep_status"].values[0])
    (('study.nc', 'ranking.md', 'ranking.json', 'comparison.png'), 'B', 'complete')
    """

    dataset: object
    results: list
    ranking: list
    files: tuple[str, ...]
    wall_time_s: float


def run_design_study(
    study, out_dir: str | Path, *, workers: int | None = None, scheduler=None, progress: Callable | None = None
) -> DesignStudyResult:
    """Run every sweep of ``study`` (cached per case in ``out_dir/cache``) and write the results.

    Parameters
    ----------
    study : hbtool.study.spec.Study
    out_dir : str or Path
        Receives ``study.nc``, ``ranking.md``, ``ranking.json``, ``comparison.png`` and the
        per-case cache ``cache/<key>.nc`` (a re-run computes only the missing cases).
    workers : int, optional
        Local process-pool size (default: one per core).
    scheduler : str or dask Client, optional
        Run on this dask.distributed cluster instead.
    progress : callable, optional
        Called with each finished :class:`~hbtool.study.batch.TaskResult`.

    Returns
    -------
    DesignStudyResult
        A failed case is data (its error in the dataset), never an exception.

    Examples
    --------
    >>> import tempfile
    >>> from hbtool.study.spec import parse_study
    >>> tiny = parse_study({"study": {"conditions": ["wot"], "rpm": [1800.0, 1850.0], "rpm_points": 6,
    ...                               "steps": ["linear", "sweeps"]},
    ...                     "sweep": {"harmonics": 12, "stability": False, "check_points": 0},
    ...                     "variant": [{"name": "B", "clutch": "B"}]})
    >>> from hbtool.study.run import run_design_study
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     first = run_design_study(tiny, tmp, workers=1)
    ...     again = run_design_study(tiny, tmp, workers=1)   # from the cache
    >>> [r.cached for r in first.results], [r.cached for r in again.results]
    ([False], [True])
    """
    from hbtool.plots.designs import design_comparison_plot
    from hbtool.plots.style import save_figure
    from hbtool.results.timeseries import write_netcdf
    from hbtool.study.batch import run_batch
    from hbtool.study.ranking import ranking, ranking_markdown, study_dataset
    from hbtool.study.tasks import study_tasks

    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = run_batch(
        study_tasks(study), cache_dir=out / "cache", workers=workers, scheduler=scheduler, progress=progress
    )
    ds = study_dataset(study, results)
    write_netcdf(ds, out / "study.nc")
    rows = ranking(ds)
    record = {"provenance": provenance({"study": study.name, "sweep": study.sweep}), "ranking": rows}
    (out / "ranking.json").write_text(json.dumps(record, indent=2, default=float))
    (out / "ranking.md").write_text(
        f"# {study.name}: design ranking\n\n" + provenance_line({"study": study.name, "sweep": study.sweep}) + "\n\n"
        "Best first: longest engine-speed range without impacts on either gear pair "
        "(summed over the conditions, on the study's grid of "
        f"{study.rpm_points} speeds), then the mildest worst impact.\n\n"
        + ranking_markdown(rows, study.conditions)
        + "\n"
    )
    save_figure(design_comparison_plot(ds), out / "comparison.png")
    return DesignStudyResult(
        ds, results, rows, ("study.nc", "ranking.md", "ranking.json", "comparison.png"), time.perf_counter() - t0
    )
