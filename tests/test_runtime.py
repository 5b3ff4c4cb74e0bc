"""One BLAS thread for the solvers unless the user chose a thread count."""

from __future__ import annotations

import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from hbtool.runtime import THREAD_VARIABLES, single_threaded_blas


def _blas_threads() -> list[int]:
    return [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]


def test_single_threaded_blas_limits_and_restores(monkeypatch):
    for v in THREAD_VARIABLES:
        monkeypatch.delenv(v, raising=False)
    # start from two threads (the test command itself runs with OPENBLAS_NUM_THREADS=1)
    with threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()
        if not before or min(before) < 2:
            pytest.skip("no BLAS visible to threadpoolctl, or it cannot run two threads here")
        with single_threaded_blas() as limited:
            assert limited
            assert _blas_threads() == [1] * len(before)
        assert _blas_threads() == before


def test_a_thread_count_chosen_by_the_user_is_left_alone(monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    before = _blas_threads()
    with single_threaded_blas() as limited:
        assert not limited
        assert _blas_threads() == before
