"""Closed-form propagation of a system with piecewise-linear element laws over one period.

In a *mode* (one cell of every element's law, :mod:`hbtool.solvers.piecewise.laws`) the
equations of motion are linear with harmonic forcing. With the forcing's harmonics carried as
extra states (x = [q, qdot, 1, cos(k omega t), sin(k omega t)]) they are autonomous, x' = A x,
so one step is x -> expm(A h) x, exact to rounding. The period 2 pi / omega is cut into
``steps`` equal steps; the states up to ``chunk`` steps ahead come from the precomputed powers of
expm(A h), and the first step that leaves the cell is searched there.
Inside that step the crossing instant is located on the Taylor series of x(tau) (bisection and
Newton on a polynomial), the mode switched, and the step finished in the new mode, so the
samples stay on the uniform grid.

The monodromy matrix is the product of the steps' propagators (the 2n x 2n block) and, at each
crossing, the saltation matrix I + (f+ - f-) n^T / (n^T f-) (the identity where the force is
continuous across the border, as for contacts and the friction ramp; not where a hysteresis
level steps at a stage transition). A crossing that starts and ends inside one step (a contact
shorter than 2 pi / (omega steps)) is not seen, as an AFT sample grid does not see it.

The period loop and the per-omega build of a mode's propagators are compiled
(:mod:`hbtool.solvers.piecewise.kernel`); this module keeps what is built once per system (the
omega-independent table of the modes met, shared by the flows at every speed) and the checks.
"""

from __future__ import annotations

import math
import numbers
import time
import weakref
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import types
from numba.typed import Dict
from numpy.typing import NDArray

from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.solvers.piecewise.kernel import (
    CHATTER,
    DONE,
    FULL,
    MAX_STEP_RADIUS,
    MAX_SUBSTEPS,
    MISS,
    STIFF,
    TAYLOR_ORDER,
    accelerations,
    mode_code,
    period_kernel,
)
from hbtool.solvers.piecewise.laws import PiecewiseLinearLaw, piecewise_linear_law

#: Points of the sign search for a crossing inside one step (the polynomial's values there).
_ORDERS = np.arange(TAYLOR_ORDER + 1)
_SEARCH = np.linspace(0.0, 1.0, 9)[:, None] ** _ORDERS[None, :]
#: Crossings inside one step past which the propagation stops (chattering on a border).
MAX_CROSSINGS_PER_STEP = 16
#: A flow's first tables: modes built at its omega, and sub-step powers (doubled when full; the
#: A-coast orbit at 2000 r/min meets 115 modes in a period).
INITIAL_SLOTS, INITIAL_POOL = 128, 256
#: Released tables kept for the next flows, and the most slots of one kept (memory: measured on
#: the A-coast sweep, 10 spares and a corrector keeping the flows of 9 speeds peaked at 1.12 GB
#: resident, 4 and 4 at 0.83 GB, in the same time).
MAX_SPARE, MAX_SPARE_SLOTS = 4, 512


class PropagationError(RuntimeError):
    """The propagation could not finish the period (chattering, a time budget, a bad state)."""


@dataclass(frozen=True, eq=False)
class PeriodResult:
    """One period propagated from a state at t = 0.

    Attributes
    ----------
    state : ndarray, shape (2 n,)
        [q, qdot] at t = 2 pi / omega.
    monodromy : ndarray, shape (2 n, 2 n)
        d state / d start.
    crossings : int
        Cell-border crossings over the period.
    modes : int
        Distinct modes the flow has built so far (over all its periods).
    samples : ndarray or None, shape (steps + 1, 2 n)
        The states on the uniform grid t_k = k 2 pi / (omega steps) (when recorded).
    accelerations : ndarray or None, shape (steps + 1, n)
        qddot at those samples (when recorded).
    """

    state: NDArray[np.float64]
    monodromy: NDArray[np.float64]
    crossings: int
    modes: int
    samples: NDArray[np.float64] | None = None
    accelerations: NDArray[np.float64] | None = None


class PiecewiseLinearFlow:
    """The exact one-period map of ``system`` at ``omega`` (module docstring).

    Parameters
    ----------
    system : MechanicalSystem
        Every element must have a piecewise-linear law (:func:`piecewise_linear_law`).
    omega : float
        Excitation angular frequency [rad/s].
    steps : int
        Uniform steps per period (the sample grid; a contact shorter than one step is missed).
    chunk : int
        Most steps looked ahead from one state with the precomputed powers of the step's propagator.
    laws : sequence of PiecewiseLinearLaw, optional
        The elements' laws (converted from ``system.elements`` when not given).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.piecewise.flow import PiecewiseLinearFlow
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[1.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> res = PiecewiseLinearFlow(osc, 1.0, steps=64).period(np.zeros(2))
    >>> round(float(np.abs(np.linalg.eigvals(res.monodromy)).max()), 4), round(float(np.exp(-0.2 * np.pi)), 4)
    (0.5335, 0.5335)
    """

    def __init__(
        self,
        system: MechanicalSystem,
        omega: float,
        steps: int = 2048,
        chunk: int = 32,
        laws: Sequence[PiecewiseLinearLaw] | None = None,
        _table: _ModeTable | None = None,
    ) -> None:
        if isinstance(omega, bool) or not (isinstance(omega, numbers.Real) and math.isfinite(omega) and omega > 0):
            raise ModelError(f"omega must be a finite number > 0 rad/s, got {omega!r}")
        if int(steps) < 8 or int(chunk) < 1:
            raise ModelError(f"steps must be >= 8 and chunk >= 1, got {steps!r}, {chunk!r}")
        self.system, self.omega = system, float(omega)
        self.laws = tuple(laws) if laws is not None else tuple(piecewise_linear_law(e) for e in system.elements)
        if len(self.laws) != len(system.elements):
            raise ModelError(f"{len(self.laws)} laws for {len(system.elements)} elements")
        n = system.n_dof
        self.n = n
        self.directions = np.asarray(system.directions, float).reshape(len(self.laws), n)
        exc = system.excitation_at(self.omega)
        self.n_harmonics = exc.n_harmonics
        self.minv = np.linalg.inv(system.mass)
        self.period_s = 2.0 * math.pi / self.omega
        self.steps, self.chunk = int(steps), min(int(chunk), int(steps))
        self.h = self.period_s / self.steps
        self.dim = 2 * n + 1 + 2 * self.n_harmonics
        self._table = _table if _table is not None else _ModeTable(system, self.laws, self.directions, self.minv)
        scale = np.concatenate([system.dof_scale, system.dof_scale * self.omega])
        self.state_scale = scale
        # the generator's entries common to every mode: the forcing harmonics and their rotation
        template = np.zeros((self.dim, self.dim))
        template[:n, n : 2 * n] = np.eye(n)
        for k in range(self.n_harmonics):
            ic = 2 * n + 1 + 2 * k
            template[n : 2 * n, ic] = self.minv @ exc.cos[k]
            template[n : 2 * n, ic + 1] = self.minv @ exc.sin[k]
            template[ic, ic + 1], template[ic + 1, ic] = -(k + 1) * self.omega, (k + 1) * self.omega
        self._grid = (self.steps, self.h, n, self.chunk, self.period_s, _SEARCH, MAX_CROSSINGS_PER_STEP, template,
                      self.minv @ exc.mean, np.append(scale, 1.0), self.n_harmonics * self.omega)  # fmt: skip
        self._holder: list = [None]  # this flow's tables (kernel module docstring), released when it goes
        weakref.finalize(self, self._table.release, self._holder)
        self._forcing: NDArray | None = None

    def __reduce__(self):
        # a flow pickles as its description: the unpickled one builds its own table (the
        # compiled lookup in the table does not pickle)
        return (PiecewiseLinearFlow, (self.system, self.omega, self.steps, self.chunk, self.laws))

    def at(self, omega: float) -> PiecewiseLinearFlow:
        """The flow of the same system and laws at another ``omega``. It shares this flow's table
        of the modes' omega-independent parts: a sweep meets the same modes at every speed."""
        return PiecewiseLinearFlow(self.system, omega, self.steps, self.chunk, self.laws, _table=self._table)

    def mode_of(self, y: NDArray) -> tuple:
        """The mode (cell of every law) holding the state y = [q, qdot], by the kernel's own
        cell lookup (so Python and the kernel never place a state within rounding of a border
        differently)."""
        table = self._table
        return table.decode(mode_code(np.ascontiguousarray(y, float), self.n, *table.laws_arrays))

    def _augmented(self, y: NDArray) -> NDArray:
        x = np.zeros(self.dim)
        x[: 2 * self.n] = y
        x[2 * self.n] = 1.0
        x[2 * self.n + 1 :: 2] = 1.0  # cos(0); sin(0) = 0
        return x

    # -- one period -----------------------------------------------------------------------
    def periods(self, y0: NDArray, count: int = 1, record: bool = False, deadline: float = math.inf) -> PeriodResult:
        """Propagate ``count`` periods from y0 (the map of a ``count`` T-periodic orbit): the
        periods' monodromies multiplied, their samples joined on one grid of count * steps + 1."""
        res = self.period(y0, record=record, deadline=deadline)
        for _ in range(int(count) - 1):
            nxt = self.period(res.state, record=record, deadline=deadline)
            joined = {}
            if record:
                joined = {
                    "samples": np.concatenate([res.samples[:-1], nxt.samples]),
                    "accelerations": np.concatenate([res.accelerations[:-1], nxt.accelerations]),
                }
            res = PeriodResult(nxt.state, nxt.monodromy @ res.monodromy, res.crossings + nxt.crossings, nxt.modes,
                               **joined)  # fmt: skip
        return res

    def period(self, y0: NDArray, record: bool = False, deadline: float = math.inf) -> PeriodResult:
        """Propagate one period from y0 = [q, qdot] at t = 0 (raises PropagationError), by the
        compiled loop (:func:`~hbtool.solvers.piecewise.kernel.period_kernel`)."""
        n2 = 2 * self.n
        y0 = np.asarray(y0, float)
        if y0.shape != (n2,) or not np.all(np.isfinite(y0)):
            raise PropagationError(f"the start must be {n2} finite numbers")
        if time.perf_counter() > deadline:
            raise PropagationError("time budget exceeded")
        table = self._table
        mode = self._mode_id(y0)
        tables = self._tables_for(len(table.modes))
        x, phi, k, crossings = self._augmented(y0), np.eye(n2), 0, 0
        samples = np.empty((self.steps + 1 if record else 1, n2))
        samples[0] = y0
        runs = np.zeros((self.steps + 2, 2), np.int64)  # [first sample, mode id] per run of a mode
        runs[0, 1], nruns = mode, 1
        while True:
            x, phi, k, mode, crossings, nruns, status, probe = period_kernel(
                x, phi, k, mode, crossings, self._grid, tables, table.arrays, table.laws_arrays, table.ids, record,
                samples, runs, nruns,
            )  # fmt: skip
            if status == DONE:
                break
            if status == CHATTER:
                raise PropagationError(f"more than {MAX_CROSSINGS_PER_STEP} crossings inside one step (chattering "
                                       "on a cell border)")  # fmt: skip
            if status == STIFF:
                raise ModelError(self._stiff_message(self._mode_id(probe)))
            if status == MISS:  # met for the first time at any speed: into the table, and the step again
                known = len(table.modes)
                self._mode_id(probe)
                if len(table.modes) == known:  # the same code is known: the kernel would miss it again
                    raise PropagationError("the kernel missed a mode the table holds")
                tables = self._tables_for(len(table.modes))
            elif status == FULL:
                tables = self._tables_for(len(table.modes), grow=True)
            if time.perf_counter() > deadline:
                raise PropagationError("time budget exceeded")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(phi))):
            raise PropagationError("the state became non-finite")
        built = int(tables[13][0])
        if not record:
            return PeriodResult(x[:n2].copy(), phi, int(crossings), built)
        acc = accelerations(samples, runs[:nruns], tables, self._forcing_samples(), self.n)
        return PeriodResult(x[:n2].copy(), phi, int(crossings), built, samples, acc)

    def _mode_id(self, y: NDArray) -> int:
        """The table id of :meth:`mode_of` (the mode added to the table when new)."""
        if not np.all(np.isfinite(y)):
            raise PropagationError("the state became non-finite")
        return self._table.id_of(self.mode_of(y))

    def _stiff_message(self, mode: int) -> str:
        radius = max(self._table.radius[mode], self._grid[10]) * self.h
        if not math.isfinite(radius):
            return f"a mode's spectral radius is {radius}: the stiffness or damping of a cell is not finite"
        need = math.ceil(self.steps * math.ceil(radius / MAX_STEP_RADIUS) / MAX_SUBSTEPS)
        return (f"{self.steps} steps per period are too few for the stiffest mode (|lambda| h = {radius:.3g}): use "
                f"steps >= {need}")  # fmt: skip

    def _tables_for(self, modes: int, grow: bool = False) -> tuple:
        """This flow's tables with a slot entry for each of the ``modes`` modes of the shared
        table (twice the slots and pool rows with ``grow``; the modes built so far kept): a
        released flow's where one fits, so a sweep reuses the same memory."""
        tables = self._holder[0]
        if tables is None:
            tables = self._table.spare(self.dim, self.chunk)
        if tables is None:
            tables = _allocate_tables(INITIAL_SLOTS, INITIAL_POOL, modes, self._table.rows, self.dim, self.chunk)
        slots, pool = tables[1].shape[0], tables[8].shape[0]
        if grow:  # the dimension that is full: slots, or the sub-step pool
            full = tables[13][0] >= slots
            tables = _allocate_tables(2 * slots if full else slots, pool if full else 2 * pool + MAX_SUBSTEPS, modes,
                                      self._table.rows, self.dim, self.chunk, tables)  # fmt: skip
        elif tables[2].shape[1] < self._table.rows:
            tables = _allocate_tables(slots, pool, modes, self._table.rows, self.dim, self.chunk, tables)
        elif tables[0].size < modes:  # only the slot index: the rest stays
            slot = np.full(max(2 * modes, 64), -1, np.int64)
            slot[: tables[0].size] = tables[0]
            tables = (slot, *tables[1:])
        self._holder[0] = tables
        return tables

    def _forcing_samples(self) -> NDArray:
        """[1, cos(k omega t), sin(k omega t)] on the sample grid."""
        if self._forcing is None:
            t = np.arange(self.steps + 1) * self.h
            hk = self.omega * np.arange(1, self.n_harmonics + 1)
            forcing = np.ones((self.steps + 1, 1 + 2 * self.n_harmonics))
            forcing[:, 1::2] = np.cos(np.outer(t, hk))
            forcing[:, 2::2] = np.sin(np.outer(t, hk))
            self._forcing = forcing
        return self._forcing


def compile_kernel() -> float:
    """Compile the period loop now (numba keeps it on disk beside its source, so this is done once
    per environment; ``make`` calls it when it creates the environment). Returns the seconds it
    took: about 25 s to compile on this 2-core machine, about 1 s to load it once compiled."""
    from hbtool.eom.elements import Backlash

    t0 = time.perf_counter()
    osc = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]], elements=(Backlash([1.0], 4.0, 0.5),),
                           excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))  # fmt: skip
    PiecewiseLinearFlow(osc, 1.2, steps=64).period(np.array([1.0, 0.0]), record=True)
    return time.perf_counter() - t0


def _allocate_tables(
    slots: int, pool: int, modes: int, rows: int, dim: int, chunk: int, old: tuple | None = None
) -> tuple:
    """A flow's tables (:mod:`hbtool.solvers.piecewise.kernel`) with ``slots`` slots, ``pool``
    rows of sub-step powers and a slot entry for ``modes`` modes (room for twice as many), the
    used part of ``old`` copied."""
    rows = max(rows, 1)
    new = (np.full(max(2 * modes, 64), -1, np.int64), np.empty((slots, dim, dim)), np.zeros((slots, rows, dim)),
           np.full((slots, rows), np.inf), np.empty((slots, TAYLOR_ORDER + 1, dim, dim)), np.zeros(slots),
           np.zeros(slots, np.int64), np.zeros(slots, np.int64), np.empty((pool, dim, dim)),
           np.empty((slots, chunk, dim, dim)), np.zeros(slots, np.int64), np.zeros(slots, np.int64),
           np.zeros(slots, np.int64), np.zeros(2, np.int64))  # fmt: skip
    if old is not None:
        used, taken = int(old[13][0]), int(old[13][1])
        new[0][: old[0].size] = old[0]
        for j in (1, 4, 5, 6, 7, 10, 11, 12):
            new[j][:used] = old[j][:used]
        r0 = old[2].shape[1]
        new[2][:used, :r0], new[3][:used, :r0] = old[2][:used], old[3][:used]
        new[8][:taken] = old[8][:taken]
        for i in range(used):
            new[9][i, : old[11][i]] = old[9][i, : old[11][i]]
        new[13][:] = old[13]
    return new


class _ModeTable:
    """The omega-independent part of every mode met by the flows of one system and its laws, as
    the arrays :func:`~hbtool.solvers.piecewise.kernel.period_kernel` reads (its ``table``):
    the rows -M^-1 [K C] and -M^-1 f0 of the generator, the border rows on [q, qdot, 1], and
    the spectral radius of the mechanical block (for the sub-steps); ``modes[i]`` is the mode
    of id i and ``ids`` maps the kernel's mode codes to ids."""

    def __init__(self, system: MechanicalSystem, laws: Sequence[PiecewiseLinearLaw], directions: NDArray,
                 minv: NDArray) -> None:  # fmt: skip
        self.system, self.laws, self.minv = system, tuple(laws), minv
        self.modes: list[tuple] = []
        self.ids = Dict.empty(key_type=types.int64, value_type=types.int64)
        self._known: dict[tuple, int] = {}
        self._rates = [len(law.rate_breaks) + 1 for law in self.laws]
        self._radix = [(len(law.z_breaks) + 1) * r for law, r in zip(self.laws, self._rates)]
        if math.prod(self._radix) >= 2**62:  # the kernel's mode codes are 64-bit integers
            raise ModelError(f"{math.prod(self._radix):.3g} cell combinations of the {len(self.laws)} laws: too many "
                             "for the exact solver's mode codes (at most 2^62)")  # fmt: skip
        z = [np.asarray(law.z_breaks, float) for law in self.laws]
        r = [np.asarray(law.rate_breaks, float) for law in self.laws]
        self.laws_arrays = (
            np.ascontiguousarray(directions),
            np.concatenate(z) if z else np.zeros(0),
            np.cumsum([0] + [b.size for b in z]).astype(np.int64),
            np.concatenate(r) if r else np.zeros(0),
            np.cumsum([0] + [b.size for b in r]).astype(np.int64),
            np.asarray(self._radix, np.int64),
        )
        n = system.n_dof
        self.rows = 0  # the most border rows of a mode
        self.arrays = (np.zeros((0, n, 2 * n)), np.zeros((0, n)), np.zeros((0, 0, 2 * n + 1)), np.zeros(0, np.int64),
                       np.zeros(0))  # fmt: skip
        self._spare: list[tuple] = []  # the tables of flows gone, for the next flows

    @property
    def radius(self) -> NDArray:
        """Spectral radius of every mode's mechanical block [1/s]."""
        return self.arrays[4]

    def release(self, holder: list) -> None:
        """Keep a flow's tables (``holder[0]``) for the next flow (as many as the corrector
        keeps flows of its last parameters, which it releases at once; not the largest)."""
        tables = holder[0]
        if tables is not None and len(self._spare) < MAX_SPARE and tables[1].shape[0] <= MAX_SPARE_SLOTS:
            self._spare.append(holder[0])
        holder[0] = None

    def spare(self, dim: int, chunk: int) -> tuple | None:
        """A released flow's tables of this shape, emptied (None when there is none)."""
        while self._spare:
            tables = self._spare.pop()
            if tables[1].shape[1] == dim and tables[9].shape[1] == chunk:
                tables[0][:] = -1
                tables[13][:] = 0
                return tables
        return None

    def code(self, mode: tuple) -> int:
        """The integer code of a mode (cells (i, j) per law), as the kernel's ``mode_code``."""
        c = 0
        for (i, j), rates, radix in zip(mode, self._rates, self._radix):
            c = c * radix + i * rates + j
        return c

    def decode(self, code: int) -> tuple:
        """The mode (cells (i, j) per law) of an integer code: :meth:`code` inverted."""
        cells = []
        for rates, radix in zip(reversed(self._rates), reversed(self._radix)):
            code, cell = divmod(int(code), radix)
            cells.append(divmod(cell, rates))
        return tuple(reversed(cells))

    def id_of(self, mode: tuple) -> int:
        """The id of ``mode``, its entry built when new."""
        known = self._known.get(mode)
        if known is not None:
            return known
        n = self.system.n_dof
        kk, cc = self.system.stiffness.copy(), self.system.damping.copy()
        f0 = np.zeros(n)
        borders = []
        for law, cell, wi in zip(self.laws, mode, self.laws_arrays[0]):
            k, c, f = law.affine(cell)
            ww = np.outer(wi, wi)
            kk += k * ww
            cc += c * ww
            f0 += f * wi
            borders.extend(np.concatenate([az * wi, azd * wi, [a0]]) for az, azd, a0 in law.borders(cell))
        mech = -self.minv @ np.hstack([kk, cc])
        block = np.zeros((2 * n, 2 * n))
        block[:n, n:] = np.eye(n)
        block[n:] = mech
        i = len(self.modes)
        self._append(i, mech, -self.minv @ f0, np.array(borders, float).reshape(len(borders), 2 * n + 1),
                     float(np.max(np.abs(np.linalg.eigvals(block)))))  # fmt: skip
        self.modes.append(mode)
        self.ids[self.code(mode)] = i
        self._known[mode] = i
        return i

    def _append(self, i: int, mech: NDArray, bias: NDArray, borders: NDArray, radius: float) -> None:
        rows, bias_all, borders_all, nrows, radius_all = self.arrays
        size = rows.shape[0]
        if i >= size or borders.shape[0] > borders_all.shape[1]:  # room for twice as many
            size = max(2 * size, 16) if i >= size else size
            width = max(borders.shape[0], borders_all.shape[1])
            grown = (np.zeros((size, *rows.shape[1:])), np.zeros((size, bias_all.shape[1])),
                     np.zeros((size, width, borders_all.shape[2])), np.zeros(size, np.int64),
                     np.zeros(size))  # fmt: skip
            for new, old in zip(grown, self.arrays):
                new[(slice(0, i), *(slice(0, w) for w in old.shape[1:]))] = old[:i]
            rows, bias_all, borders_all, nrows, radius_all = self.arrays = grown
        rows[i], bias_all[i], nrows[i] = mech, bias, borders.shape[0]
        borders_all[i, : borders.shape[0]] = borders
        radius_all[i] = radius
        self.rows = max(self.rows, borders.shape[0])
