"""Many independent cases, cached and run in parallel (local process pool or dask.distributed).

A task is a picklable top-level function and its keyword arguments; its result must be an
xarray Dataset. Each task has a key, the SHA-256 of its canonical JSON description (the full
configuration and options of the case plus the hbtool version), so that a re-run reuses
every case already finished: results are cached as ``<cache_dir>/<key>.nc``.

Failures are data, not crashes: a task that raises becomes a :class:`TaskResult` with
``error`` set, and the batch goes on. Locally the tasks run in a process pool (one worker per
core by default, BLAS threads limited to one per worker to avoid oversubscription); with
``scheduler`` they run as one dask future per task on that cluster (``pip install
hbtool[dask]``), with the same results.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import xarray as xr

from hbtool import __version__
from hbtool.exceptions import ModelError
from hbtool.provenance import source_hash
from hbtool.runtime import limit_worker_threads, single_threaded_blas
from hbtool.status import Status


def case_key(description: Any) -> str:
    """SHA-256 (hex, 16 chars) of the canonical JSON of ``description``, the hbtool version and
    the hash of the package source (:func:`hbtool.provenance.source_hash`).

    Examples
    --------
    >>> from hbtool.study.batch import case_key
    >>> key = case_key({"clutch": "A", "rpm": 1800.0})
    >>> len(key), key == case_key({"rpm": 1800.0, "clutch": "A"}), key == case_key({"clutch": "B", "rpm": 1800.0})
    (16, True, False)
    """
    # the source hash: a cached result of older code is never reused
    key = {"hbtool": __version__, "source": source_hash(), "case": description}
    text = json.dumps(key, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Task:
    """One case: ``func(**kwargs)`` returns an xarray Dataset.

    Attributes
    ----------
    name : str
        Label of the case (the ``case`` coordinate when combined).
    func : callable
        A module-level (picklable) function.
    kwargs : dict
        Its arguments (picklable).
    key : str
        Cache key; default: :func:`case_key` of (name, func name, kwargs).

    Examples
    --------
    >>> from hbtool.study.batch import Task, case_key
    >>> from hbtool.study.tasks import modes_task
    >>> from hbtool.config import default_config
    >>> task = Task("base", modes_task, {"config": default_config()})
    >>> task.name, task.key == case_key(["base", "hbtool.study.tasks.modes_task", task.kwargs])
    ('base', True)
    >>> Task("mine", modes_task, key="my-key").key
    'my-key'
    """

    name: str
    func: Callable[..., xr.Dataset]
    kwargs: dict = field(default_factory=dict)
    key: str = ""

    def __post_init__(self) -> None:
        if not self.key:
            object.__setattr__(
                self, "key", case_key([self.name, f"{self.func.__module__}.{self.func.__qualname__}", self.kwargs])
            )


@dataclass(frozen=True)
class TaskResult:
    """Outcome of one task.

    Attributes
    ----------
    name, key : str
    dataset : xarray.Dataset or None
        None when the task failed.
    error : str
        Empty on success, else the exception and its last traceback lines.
    cached : bool
        Loaded from the cache instead of computed.
    wall_time_s : float
    status : Status
        ``complete`` (``success``: the task produced its dataset) or ``failed``; the dataset's
        own ``status`` attribute says how its computation ended (a sweep may be ``partial``).
    message : str
        The error, or what was loaded or computed.

    Examples
    --------
    >>> import tempfile
    >>> from hbtool.study.batch import Task, run_batch
    >>> from hbtool.study.tasks import modes_task
    >>> from hbtool.config import default_config
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     res, = run_batch([Task("broken", modes_task, {"config": default_config(), "fail": True})],
    ...                      cache_dir=tmp, workers=1)
    >>> res.ok, res.dataset is None, res.cached, res.error.split(" | ")[0]
    (False, True, False, 'RuntimeError: failing on purpose')
    """

    name: str
    key: str
    dataset: xr.Dataset | None
    error: str
    cached: bool
    wall_time_s: float

    @property
    def ok(self) -> bool:
        """True if the task produced a dataset."""
        return self.dataset is not None

    @property
    def status(self) -> Status:
        """``complete`` when the task produced its dataset, else ``failed``."""
        return Status.COMPLETE if self.ok else Status.FAILED

    @property
    def success(self) -> bool:
        """True if the task produced a dataset."""
        return self.status.success

    @property
    def message(self) -> str:
        """The error of a failed task, else where the dataset came from."""
        return self.error if not self.ok else ("read from the cache" if self.cached else "computed")


def execute(func: Callable[..., xr.Dataset], kwargs: dict) -> tuple[xr.Dataset | None, str, float]:
    """Run one task, catching every exception (failures are data). Returns (dataset, error, seconds).

    Examples
    --------
    >>> from hbtool.study.batch import execute
    >>> from hbtool.study.tasks import modes_task
    >>> from hbtool.config import default_config
    >>> ds, error, seconds = execute(modes_task, {"config": default_config()})
    >>> ds.sizes["mode"], error, seconds > 0
    (5, '', True)
    >>> ds, error, _ = execute(modes_task, {"config": default_config(), "fail": True})   # failures are data
    >>> ds, error.split(" | ")[0]
    (None, 'RuntimeError: failing on purpose')
    """
    t0 = time.perf_counter()
    try:
        with single_threaded_blas():  # also on a dask worker (the local pool's workers already are)
            ds = func(**kwargs)
        if not isinstance(ds, xr.Dataset):
            raise TypeError(f"task returned {type(ds).__name__}, not an xarray Dataset")
        return ds.load(), "", time.perf_counter() - t0
    except Exception as exc:  # noqa: BLE001 - a failed case is recorded, the batch goes on
        tb = traceback.format_exc().strip().splitlines()[-3:]
        return None, f"{type(exc).__name__}: {exc} | " + " / ".join(tb), time.perf_counter() - t0


def _cache_path(cache_dir: Path | None, key: str) -> Path | None:
    return None if cache_dir is None else cache_dir / f"{key}.nc"


def run_batch(
    tasks: Sequence[Task],
    *,
    cache_dir: str | Path | None = None,
    workers: int | None = None,
    scheduler: str | Any | None = None,
    progress: Callable[[TaskResult], None] | None = None,
) -> list[TaskResult]:
    """Run tasks (cached ones are loaded), in parallel; results in the order of ``tasks``.

    Parameters
    ----------
    tasks : sequence of Task
    cache_dir : str or Path, optional
        Where finished cases are stored and looked up.
    workers : int, optional
        Local process-pool size (default: the number of cores; 1 runs in this process).
    scheduler : str or dask Client, optional
        A dask.distributed scheduler address (or Client) to run on instead of the local pool.
    progress : callable, optional
        Called with each TaskResult as it completes.

    Returns
    -------
    list of TaskResult

    Examples
    --------
    >>> import os, tempfile
    >>> from hbtool.study.batch import Task, run_batch
    >>> from hbtool.study.tasks import modes_task
    >>> from hbtool.config import default_config
    >>> cfg = default_config()
    >>> tasks = [Task("base", modes_task, {"config": cfg}), Task("broken", modes_task, {"config": cfg, "fail": True})]
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     first = run_batch(tasks, cache_dir=tmp, workers=1)
    ...     again = run_batch(tasks, cache_dir=tmp, workers=1)       # the finished case is loaded
    ...     n_files = len(os.listdir(tmp))
    >>> [(r.name, r.ok, r.cached) for r in first], [(r.name, r.ok, r.cached) for r in again], n_files
    ([('base', True, False), ('broken', False, False)], [('base', True, True), ('broken', False, False)], 1)
    """
    from hbtool.results.timeseries import write_netcdf

    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):
        raise ModelError("two tasks of the batch have the same key (identical cases)")
    cdir = Path(cache_dir) if cache_dir is not None else None
    if cdir is not None:
        cdir.mkdir(parents=True, exist_ok=True)
    results: dict[str, TaskResult] = {}
    todo = []
    for t in tasks:
        path = _cache_path(cdir, t.key)
        if path is not None and path.exists():
            try:
                res = TaskResult(t.name, t.key, xr.load_dataset(path, engine="scipy"), "", True, 0.0)
            except (OSError, ValueError):
                todo.append(t)  # a damaged cache file is recomputed
                continue
            results[t.key] = res
            if progress:
                progress(res)
        else:
            todo.append(t)

    def finish(t: Task, out: tuple[xr.Dataset | None, str, float]) -> None:
        ds, err, wall = out
        res = TaskResult(t.name, t.key, ds, err, False, wall)
        path = _cache_path(cdir, t.key)
        if ds is not None and path is not None:
            write_netcdf(ds, path)
        results[t.key] = res
        if progress:
            progress(res)

    if scheduler is not None:
        _run_dask(todo, scheduler, finish)
    else:
        n = (os.cpu_count() or 1) if workers is None else int(workers)
        if n < 1:
            raise ModelError(f"workers must be >= 1, got {workers!r}")
        if n == 1 or len(todo) <= 1:
            for t in todo:
                finish(t, execute(t.func, t.kwargs))
        else:
            with ProcessPoolExecutor(max_workers=min(n, len(todo)), initializer=limit_worker_threads) as pool:
                futs = {pool.submit(execute, t.func, t.kwargs): t for t in todo}
                try:
                    for fut in as_completed(futs):
                        finish(futs[fut], fut.result())
                except KeyboardInterrupt:
                    for f in futs:
                        f.cancel()
                    raise
    return [results[k] for k in keys if k in results]


def _run_dask(todo: Sequence[Task], scheduler: Any, finish: Callable) -> None:
    try:
        from dask.distributed import Client
        from dask.distributed import as_completed as dask_completed
    except ImportError:
        raise ModelError("running on a dask cluster needs dask.distributed: pip install 'hbtool[dask]'") from None
    own = not isinstance(scheduler, Client)
    client = Client(scheduler) if own else scheduler
    try:
        futs = {client.submit(execute, t.func, t.kwargs, key=f"hbtool-{t.key}", pure=False): t for t in todo}
        for fut in dask_completed(list(futs)):
            finish(futs[fut], fut.result())
    finally:
        if own:
            client.close()


def combine(results: Sequence[TaskResult], dim: str = "case") -> xr.Dataset:
    """Concatenate the successful datasets along ``dim``; every case's status is kept as data.

    The combined dataset has ``case`` (names), ``case_ok`` (int8), ``case_error`` (str) and
    ``case_key`` for every task, failed ones included (their variables are NaN-padded).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.study.batch import Task, combine, run_batch
    >>> from hbtool.study.tasks import modes_task
    >>> from hbtool.config import default_config
    >>> cfg = default_config()
    >>> results = run_batch([Task("base", modes_task, {"config": cfg}),
    ...                      Task("broken", modes_task, {"config": cfg, "fail": True})], workers=1)
    >>> ds = combine(results)
    >>> ds["case"].values.tolist(), ds["case_ok"].values.tolist(), dict(ds.sizes)
    (['base', 'broken'], [1, 0], {'mode': 5, 'case': 2})
    >>> bool(np.isnan(ds["natural_frequency"].sel(case="broken")).all())        # NaN-padded
    True
    """
    ok = [r for r in results if r.ok]
    if ok:
        combined = xr.concat(
            [r.dataset.assign_coords({dim: r.name}) for r in ok],
            dim=dim,
            join="outer",
            combine_attrs="drop_conflicts",
            data_vars="all",
            coords="minimal",
            compat="override",
        )
        combined = combined.reindex({dim: [r.name for r in results]})
    else:
        combined = xr.Dataset(coords={dim: [r.name for r in results]})
    combined[f"{dim}_ok"] = ((dim,), [int(r.ok) for r in results], {"long_name": "case finished", "units": "1"})
    combined[f"{dim}_error"] = (
        (dim,),
        [r.error for r in results],
        {"long_name": "error of a failed case", "units": "1"},
    )
    combined[f"{dim}_key"] = ((dim,), [r.key for r in results], {"long_name": "cache key", "units": "1"})
    return combined
