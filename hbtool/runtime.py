"""Process settings the solvers run best with.

The harmonic-balance and continuation solvers spend their time in LAPACK calls on dense
matrices of a few hundred to a few thousand rows (LU factorisations, Hill's eigenproblem).
At these sizes a multi-threaded BLAS costs more in synchronisation than it gains: measured on
this project's 2-core machine, ``hbtool sweep --clutch C --condition wot --rpm 2200:2500
--harmonics 64`` takes 24.9 s with OpenBLAS on two threads and 12.2 s on one.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

#: Environment variables by which a user chooses the BLAS thread count; when any is set,
#: hbtool leaves the thread pools alone.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS")


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[bool]:
    """Run the enclosed block with one BLAS thread, unless the user set a thread count.

    Yields True when the limit is in force (restored on exit), False when a thread-count
    environment variable was set (then nothing is changed).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.runtime import single_threaded_blas
    >>> with single_threaded_blas():
    ...     x = np.linalg.solve(np.eye(3), np.ones(3))
    >>> x.tolist()
    [1.0, 1.0, 1.0]
    """
    if any(os.environ.get(v) for v in THREAD_VARIABLES):
        yield False
        return
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield True


def limit_worker_threads() -> None:
    """In a worker process (one per core): one BLAS thread, through the environment for
    libraries loaded later and threadpoolctl for a BLAS the worker inherited loaded."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1, user_api="blas")


def available_memory() -> int:
    """Bytes of memory the machine can give this process now (MemAvailable on Linux; else the
    physical memory; a large number when neither is known).

    Examples
    --------
    >>> from hbtool.runtime import available_memory
    >>> available_memory() > 0
    True
    """
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 1 << 50


def format_bytes(n: float) -> str:
    """``n`` bytes in a readable unit.

    Examples
    --------
    >>> from hbtool.runtime import format_bytes
    >>> format_bytes(3.2e9), format_bytes(512)
    ('3.0 GiB', '512 B')
    """
    for unit, size in (("TiB", 1 << 40), ("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return f"{n:.0f} B"
