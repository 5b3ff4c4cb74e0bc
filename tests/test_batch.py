"""Batches of independent cases: cache reuse, failures as data, local pool and dask give the same."""

import numpy as np
import pytest

from hbtool.config import apply_override, default_config
from hbtool.study.batch import Task, combine, run_batch
from hbtool.study.tasks import modes_task


def variant_tasks(n=4, failing=()):
    tasks = []
    for i in range(n):
        cfg = apply_override(default_config(), f"driveline.stiffness.clutch={1000.0 + 500.0 * i}")
        tasks.append(Task(f"k{i}", modes_task, {"config": cfg, "fail": i in failing}))
    return tasks


def test_local_pool_results_equal_serial_and_failures_are_data(tmp_path):
    tasks = variant_tasks(4, failing=(2,))
    serial = run_batch(tasks, workers=1)
    pooled = run_batch(tasks, workers=2)
    assert [r.ok for r in serial] == [True, True, False, True]
    assert "failing on purpose" in serial[2].error
    for a, b in zip(serial, pooled):
        assert a.ok == b.ok
        if a.ok:
            np.testing.assert_array_equal(a.dataset["natural_frequency"], b.dataset["natural_frequency"])
    ds = combine(pooled)
    assert list(ds["case"].values) == ["k0", "k1", "k2", "k3"]
    np.testing.assert_array_equal(ds["case_ok"].values, [1, 1, 0, 1])
    assert np.isnan(ds["natural_frequency"].sel(case="k2")).all()
    # the clutch mode rises with the clutch stiffness
    f2 = ds["natural_frequency"].sel(mode=2).values
    assert f2[0] < f2[1] < f2[3]


def test_cache_is_reused(tmp_path):
    tasks = variant_tasks(3)
    first = run_batch(tasks, cache_dir=tmp_path, workers=1)
    assert not any(r.cached for r in first)
    assert len(list(tmp_path.glob("*.nc"))) == 3
    again = run_batch(tasks, cache_dir=tmp_path, workers=1)
    assert all(r.cached for r in again)
    np.testing.assert_allclose(again[1].dataset["natural_frequency"], first[1].dataset["natural_frequency"])
    # a changed case has another key and is computed
    changed = variant_tasks(4)
    third = run_batch(changed, cache_dir=tmp_path, workers=1)
    assert [r.cached for r in third] == [True, True, True, False]


def test_dask_local_cluster_gives_the_same_results():
    distributed = pytest.importorskip("dask.distributed")
    tasks = variant_tasks(3, failing=(1,))
    local = run_batch(tasks, workers=1)
    with distributed.Client(processes=False, n_workers=1, threads_per_worker=2, dashboard_address=None) as client:
        remote = run_batch(tasks, scheduler=client)
    assert [r.ok for r in remote] == [True, False, True]
    for a, b in zip(local, remote):
        if a.ok:
            np.testing.assert_array_equal(a.dataset["natural_frequency"], b.dataset["natural_frequency"])


def test_duplicate_tasks_rejected():
    from hbtool.exceptions import ModelError

    t = variant_tasks(1)
    with pytest.raises(ModelError, match="same key"):
        run_batch(t + t)
