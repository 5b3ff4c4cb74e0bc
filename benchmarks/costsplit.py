"""Wall time of a run split into the parts of a sweep point, by exclusive timers.

Each timed function is wrapped; a part's time excludes the time of timed parts called inside
it (the AFT inside the post-processing's truncation residual counts as AFT), and ``rest`` is
the wall time no timer covered (predictor, step control, tracer, Python). Used by
``bench_sweep.py``; not part of the package.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import time

import scipy.linalg

from hbtool.solvers.hb import aft, check, continuation, floquet, guess

dataset = importlib.import_module("hbtool.analysis.sweep.dataset")
tracer = importlib.import_module("hbtool.analysis.sweep.tracer")
sweep_run = importlib.import_module("hbtool.analysis.sweep.run")
start = importlib.import_module("hbtool.solvers.hb.start")

#: part -> [(module, attribute)] of the functions whose time is the part's
PARTS = {
    "AFT": [(aft, "evaluate"), (aft, "sample_laws")],
    "linear solves": [(scipy.linalg, "lu_factor"), (scipy.linalg, "lu_solve"), (scipy.linalg, "solve")],
    "stability": [
        (floquet, "floquet_of"),
        (continuation, "floquet_of"),
        (tracer, "floquet_of"),
        (dataset, "floquet_of"),
    ],
    "post-processing": [(dataset, "finish"), (sweep_run, "finish")],
    "time domain (start guard, warm-ups)": [
        (check, "validate_orbit"),
        (guess, "simulate_steady_state"),
        (start, "orbit_check"),
    ],
}


class CostSplit:
    """Exclusive time per part over the ``with`` block, and the block's wall time."""

    def __init__(self) -> None:
        self.times = {k: 0.0 for k in PARTS}
        self.stack: list[list[float]] = []
        self.wall = 0.0

    def _wrap(self, part: str, f):
        @functools.wraps(f)
        def timed(*args, **kwargs):
            frame = [time.perf_counter(), 0.0]  # start, time of timed children
            self.stack.append(frame)
            try:
                return f(*args, **kwargs)
            finally:
                self.stack.pop()
                dt = time.perf_counter() - frame[0]
                self.times[part] += dt - frame[1]
                if self.stack:
                    self.stack[-1][1] += dt

        return timed

    @contextlib.contextmanager
    def measure(self):
        saved = []
        for part, targets in PARTS.items():
            for mod, name in targets:
                f = getattr(mod, name)
                saved.append((mod, name, f))
                setattr(mod, name, self._wrap(part, f))
        t0 = time.perf_counter()
        try:
            yield self
        finally:
            self.wall = time.perf_counter() - t0
            for mod, name, f in reversed(saved):
                setattr(mod, name, f)

    def split(self) -> dict[str, float]:
        """Seconds per part, with ``rest``."""
        return {**self.times, "rest": self.wall - sum(self.times.values())}
