"""Closed-form propagation of a system with piecewise-linear element laws over one period.

In a *mode* (one cell of every element's law, :mod:`hbtool.solvers.piecewise.laws`) the
equations of motion are linear with harmonic forcing. With the forcing's harmonics carried as
extra states (x = [q, qdot, 1, cos(k omega t), sin(k omega t)]) they are autonomous, x' = A x,
so one step is x -> expm(A h) x, exact to rounding. The period 2 pi / omega is cut into
``steps`` equal steps; the states of ``chunk`` steps ahead come from the precomputed powers of
expm(A h) in one batched product and the first step that leaves the cell is searched there.
Inside that step the crossing instant is located on the Taylor series of x(tau) (bisection and
Newton on a polynomial), the mode switched, and the step finished in the new mode, so the
samples stay on the uniform grid.

The monodromy matrix is the product of the steps' propagators (the 2n x 2n block) and, at each
crossing, the saltation matrix I + (f+ - f-) n^T / (n^T f-) (the identity where the force is
continuous across the border, as for contacts and the friction ramp; not where a hysteresis
level steps at a stage transition). A crossing that starts and ends inside one step (a contact
shorter than 2 pi / (omega steps)) is not seen, as an AFT sample grid does not see it.
"""

from __future__ import annotations

import math
import numbers
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hbtool.eom.system import MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.solvers.piecewise.laws import PiecewiseLinearLaw, piecewise_linear_law

#: Taylor order of expm(A tau), tau <= h, inside one step: with the spectral radius of A h at
#: most ``MAX_STEP_RADIUS`` the truncation is below 1e-20 of the largest term.
TAYLOR_ORDER = 20
MAX_STEP_RADIUS = 0.8
#: Sub-steps per step past which a mode is too stiff for the grid (the samples would alias it).
MAX_SUBSTEPS = 256
#: Points of the sign search for a crossing inside one step (the polynomial's values there).
_ORDERS = np.arange(TAYLOR_ORDER + 1)
_SEARCH = np.linspace(0.0, 1.0, 9)[:, None] ** _ORDERS[None, :]
#: Crossings inside one step past which the propagation stops (chattering on a border).
MAX_CROSSINGS_PER_STEP = 16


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
        Steps checked in one batched product.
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
        self._force0, self._fcos, self._fsin = exc.mean, exc.cos, exc.sin
        self.period_s = 2.0 * math.pi / self.omega
        self.steps, self.chunk = int(steps), min(int(chunk), int(steps))
        self.h = self.period_s / self.steps
        self.dim = 2 * n + 1 + 2 * self.n_harmonics
        self._modes: dict[tuple, _Mode] = {}
        self._table = _table if _table is not None else _ModeTable(self)
        scale = np.concatenate([system.dof_scale, system.dof_scale * self.omega])
        self.state_scale = scale
        # the generator's entries common to every mode: the forcing harmonics and their rotation
        template = np.zeros((self.dim, self.dim))
        template[:n, n : 2 * n] = np.eye(n)
        for k in range(self.n_harmonics):
            ic = 2 * n + 1 + 2 * k
            template[n : 2 * n, ic] = self.minv @ self._fcos[k]
            template[n : 2 * n, ic + 1] = self.minv @ self._fsin[k]
            template[ic, ic + 1], template[ic + 1, ic] = -(k + 1) * self.omega, (k + 1) * self.omega
        self._template, self._mean = template, self.minv @ self._force0
        self._forcing: NDArray | None = None

    def at(self, omega: float) -> PiecewiseLinearFlow:
        """The flow of the same system and laws at another ``omega``. It shares this flow's table
        of the modes' omega-independent parts: a sweep meets the same modes at every speed."""
        return PiecewiseLinearFlow(self.system, omega, self.steps, self.chunk, self.laws, _table=self._table)

    # -- modes ---------------------------------------------------------------------------
    def mode_of(self, y: NDArray) -> tuple:
        """The mode (cell of every law) holding the state y = [q, qdot]."""
        z = self.directions @ y[: self.n]
        zd = self.directions @ y[self.n : 2 * self.n]
        return tuple(law.cell(a, b) for law, a, b in zip(self.laws, z, zd))

    def _mode(self, mode: tuple) -> _Mode:
        data = self._modes.get(mode)
        if data is None:
            mech = self._table.get(mode)
            n, n2 = self.n, 2 * self.n
            a = self._template.copy()
            a[n:n2, :n2] = mech.rows
            a[n:n2, n2] = self._mean + mech.bias
            g = np.zeros((mech.borders.shape[0], self.dim))
            g[:, : n2 + 1] = mech.borders
            # a border is crossed when its row is below -tol: the row's size on the state's scale
            tol = 1e-12 * (np.abs(mech.borders) @ np.append(self.state_scale, 1.0))
            # the harmonics' rotation counts too: on a coarse grid k omega h is not small
            data = _Mode(a, g, tol, max(mech.radius, self.n_harmonics * self.omega) * self.h, self)
            self._modes[mode] = data
        return data

    @staticmethod
    def _expm(taylor: tuple, tau: float) -> NDArray:
        """expm(A tau), 0 <= tau <= h: whole sub-steps from their powers, the rest by Taylor."""
        terms, sub, subpowers = taylor
        whole = min(int(tau / sub), len(subpowers))
        rest = tau - whole * sub
        part = _taylor_sum(terms, max(rest, 0.0) / sub)
        return part @ subpowers[whole - 1] if whole else part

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
        """Propagate one period from y0 = [q, qdot] at t = 0 (raises PropagationError)."""
        n2 = 2 * self.n
        y0 = np.asarray(y0, float)
        if y0.shape != (n2,) or not np.all(np.isfinite(y0)):
            raise PropagationError(f"the start must be {n2} finite numbers")
        x = self._augmented(y0)
        mode = self.mode_of(y0)
        phi = np.eye(n2)
        if record:
            samples = np.empty((self.steps + 1, n2))
            samples[0] = y0
            runs = [(0, mode)]  # (first sample, its mode): the mode changes only at crossings
        k, crossings = 0, 0
        while k < self.steps:
            if time.perf_counter() > deadline:
                raise PropagationError("time budget exceeded")
            data = self._mode(mode)
            g, tol = data.g, data.tol
            m = min(data.lookahead, self.steps - k)
            powers = data.powers(m)
            ahead = powers[:m] @ x
            out = np.any(ahead @ g.T < -tol, axis=1)
            first = int(np.argmax(out)) if out.any() else m
            if first:
                phi = powers[first - 1][:n2, :n2] @ phi
                x = ahead[first - 1]
                k += first
                if record:
                    samples[k - first + 1 : k + 1] = ahead[:first, :n2]
            if first == m:
                data.lookahead = min(2 * data.lookahead, self.chunk)  # a long stay: look further ahead
                continue
            x, phi, mode, c = self._step_with_crossings(x, phi, mode)
            crossings += c
            k += 1
            if record:
                samples[k] = x[:n2]
                if mode != runs[-1][1]:
                    runs.append((k, mode))
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(phi))):
            raise PropagationError("the state became non-finite")
        if not record:
            return PeriodResult(x[:n2].copy(), phi, crossings, len(self._modes))
        acc = self._accelerations(samples, runs)
        return PeriodResult(x[:n2].copy(), phi, crossings, len(self._modes), samples, acc)

    def _accelerations(self, samples: NDArray, runs: list[tuple[int, tuple]]) -> NDArray:
        """qddot at the recorded samples, each from the generator of the mode it lies in."""
        n, n2 = self.n, 2 * self.n
        if self._forcing is None:  # [1, cos(k omega t), sin(k omega t)] on the sample grid
            t = np.arange(self.steps + 1) * self.h
            hk = self.omega * np.arange(1, self.n_harmonics + 1)
            forcing = np.ones((self.steps + 1, 1 + 2 * self.n_harmonics))
            forcing[:, 1::2] = np.cos(np.outer(t, hk))
            forcing[:, 2::2] = np.sin(np.outer(t, hk))
            self._forcing = forcing
        acc = np.empty((self.steps + 1, n))
        for (i0, md), (i1, _) in zip(runs, [*runs[1:], (self.steps + 1, None)]):
            a = self._mode(md).a[n:n2]
            acc[i0:i1] = samples[i0:i1] @ a[:, :n2].T + self._forcing[i0:i1] @ a[:, n2:].T
        return acc

    def _step_with_crossings(self, x: NDArray, phi: NDArray, mode: tuple) -> tuple[NDArray, NDArray, tuple, int]:
        """One grid step of length h from x (whose end leaves the cell), switching modes at every
        crossing inside it. After a crossing the rest of the step is searched again only when
        its end leaves the new cell (as at the grid: a crossing pair inside one step is unseen)."""
        n2 = 2 * self.n
        left, count = self.h, 0
        while True:
            data = self._mode(mode)
            a, g, tol, taylor = data.a, data.g, data.tol, data.series()
            tau = self._first_crossing(taylor, g, tol, x, left)
            e = self._expm(taylor, left if tau is None else tau)
            if tau is None:
                return e @ x, e[:n2, :n2] @ phi, mode, count
            x = e @ x
            phi = e[:n2, :n2] @ phi
            f_before = a @ x
            new = self.mode_of(x[:n2] + 1e-9 * self.h * f_before[:n2])
            if new == mode:  # numerically on the border: leave it along the field
                new = self.mode_of(x[:n2] + 1e-6 * self.h * f_before[:n2])
            new_data = self._mode(new)
            a_new, g_new, tol_new, taylor_new = new_data.a, new_data.g, new_data.tol, new_data.series()
            # saltation on the crossed border (the row closest to zero), its force step taken on
            # the border itself: x is up to tol past it, where a continuous law's fields differ
            r = int(np.argmin(np.abs(g @ x)))
            speed = g[r] @ f_before
            if speed != 0.0:
                on = x - (g[r] @ x) / speed * f_before  # back along the field onto g_r x = 0
                jump = ((a_new - a) @ on)[:n2]
                if np.max(np.abs(jump)) > 1e-9 * np.max(np.abs(f_before[self.n : n2])):
                    phi = (np.eye(n2) + np.outer(jump, g[r][:n2]) / speed) @ phi
            mode, left, count = new, left - tau, count + 1
            if left <= 0.0:
                return x, phi, mode, count
            e_rest = self._expm(taylor_new, left)
            end = e_rest @ x
            if not np.any(g_new @ end < -tol_new):
                return end, e_rest[:n2, :n2] @ phi, mode, count
            if count > MAX_CROSSINGS_PER_STEP:
                raise PropagationError(f"{count} crossings inside one step (chattering on a cell border)")

    def _first_crossing(self, taylor: tuple, g: NDArray, tol: NDArray, x: NDArray, tmax: float) -> float | None:
        """Earliest tau in (0, tmax] at which a border row falls below -tol (None: none).

        Stiff modes have several sub-steps per step: their ends are checked in one batched
        product, and the Taylor search runs in the first sub-step whose end leaves the cell."""
        terms, sub, subpowers = taylor
        done = 0.0
        whole = min(int(tmax / sub * (1.0 + 1e-12)), len(subpowers))
        if len(subpowers) > 1 and whole:
            ends = subpowers[:whole] @ x
            out = np.any(ends @ g.T < -tol, axis=1)
            j = int(np.argmax(out)) if out.any() else whole
            if j:
                x, done = ends[j - 1], j * sub
        while done < tmax:
            span = min(sub, tmax - done)
            u = terms @ x  # x(done + s span) = sum_k u_k (s span / sub)^k
            coef = (u @ g.T) * ((span / sub) ** _ORDERS)[:, None]
            coef[0] += tol
            vals = _SEARCH @ coef
            best = None
            for r in np.nonzero(np.any(vals[1:] < 0.0, axis=0))[0]:
                i = int(np.argmax(vals[1:, r] < 0.0))
                lo, hi = i / 8.0, (i + 1) / 8.0
                if best is not None and lo >= best:
                    continue
                root = _root(coef[::-1, r].tolist(), lo, hi, 1e-14 * self.period_s / span)
                best = root if best is None else min(best, root)
            if best is not None:
                return done + best * span
            x = ((span / sub) ** _ORDERS) @ u
            done += span
        return None


class _ModeTable:
    """The omega-independent part of every mode met by the flows of one system and its laws:
    the rows -M^-1 [K C] and -M^-1 f0 of the generator, the border rows on [q, qdot, 1] and the
    spectral radius of the mechanical block (for the sub-steps)."""

    def __init__(self, flow: PiecewiseLinearFlow) -> None:
        self.system, self.laws, self.directions, self.minv = flow.system, flow.laws, flow.directions, flow.minv
        self._entries: dict[tuple, _Mechanical] = {}

    def get(self, mode: tuple) -> _Mechanical:
        entry = self._entries.get(mode)
        if entry is None:
            n = self.system.n_dof
            kk, cc = self.system.stiffness.copy(), self.system.damping.copy()
            f0 = np.zeros(n)
            rows = []
            for law, cell, wi in zip(self.laws, mode, self.directions):
                k, c, f = law.affine(cell)
                ww = np.outer(wi, wi)
                kk += k * ww
                cc += c * ww
                f0 += f * wi
                rows.extend(np.concatenate([az * wi, azd * wi, [a0]]) for az, azd, a0 in law.borders(cell))
            mech = -self.minv @ np.hstack([kk, cc])
            block = np.zeros((2 * n, 2 * n))
            block[:n, n:] = np.eye(n)
            block[n:] = mech
            radius = float(np.max(np.abs(np.linalg.eigvals(block))))
            borders = np.array(rows, float).reshape(len(rows), 2 * n + 1)
            entry = _Mechanical(mech, -self.minv @ f0, borders, radius)
            self._entries[mode] = entry
        return entry


@dataclass(frozen=True, eq=False)
class _Mechanical:
    rows: NDArray  # -M^-1 [K C], shape (n, 2 n)
    bias: NDArray  # -M^-1 f0, shape (n,)
    borders: NDArray  # border rows on [q, qdot, 1]
    radius: float  # spectral radius of [[0, I], -M^-1 [K C]] [1/s]


class _Mode:
    """One mode's generator, borders and propagators at one omega, the latter built when first
    needed: the Taylor terms of a sub-step and the powers of its propagator, and the powers of
    expm(A h) up to the look-ahead reached (a mode visited for a few steps between two knots
    needs few)."""

    def __init__(self, a: NDArray, g: NDArray, tol: NDArray, radius: float, flow: PiecewiseLinearFlow) -> None:
        self.a, self.g, self.tol, self.radius, self.flow = a, g, tol, radius, flow
        self._powers: NDArray | None = None
        self._count = 0
        self.lookahead = min(4, flow.chunk)
        self._series: tuple | None = None

    def powers(self, m: int) -> NDArray:
        """expm(A h)^j for j = 1..m (rows 0..m-1)."""
        if self._powers is None:
            self._powers = np.empty((self.flow.chunk, self.flow.dim, self.flow.dim))
            self._powers[0] = self.series()[2][-1]
            self._count = 1
        while self._count < m:
            self._powers[self._count] = self._powers[0] @ self._powers[self._count - 1]
            self._count += 1
        return self._powers

    def series(self) -> tuple[NDArray, float, NDArray]:
        """(Taylor terms of a sub-step, the sub-step, powers of its propagator)."""
        if self._series is None:
            fl = self.flow
            # Taylor terms of a sub-step h / q short enough for the series (stiff friction ramps)
            q = max(1, math.ceil(self.radius / MAX_STEP_RADIUS))
            if q > MAX_SUBSTEPS:
                need = math.ceil(fl.steps * q / MAX_SUBSTEPS)
                raise ModelError(f"{fl.steps} steps per period are too few for the stiffest mode (|lambda| h = "
                                 f"{self.radius:.3g}): use steps >= {need}")  # fmt: skip
            terms = np.empty((TAYLOR_ORDER + 1, fl.dim, fl.dim))  # (A h / q)^k / k!
            terms[0] = np.eye(fl.dim)
            ahq = self.a * (fl.h / q)
            for k in range(1, TAYLOR_ORDER + 1):
                terms[k] = (ahq @ terms[k - 1]) / k
            subpowers = np.empty((q, fl.dim, fl.dim))  # expm(A h / q)^j, j = 1..q
            subpowers[0] = terms.sum(axis=0)  # the series' sum: |A h / q| <= MAX_STEP_RADIUS
            for j in range(1, q):
                subpowers[j] = subpowers[0] @ subpowers[j - 1]
            self._series = (terms, fl.h / q, subpowers)
        return self._series


def _taylor_sum(terms: NDArray, s: float) -> NDArray:
    """sum_k terms[k] s^k (a sub-step's propagator over the fraction s of it)."""
    return ((s**_ORDERS) @ terms.reshape(TAYLOR_ORDER + 1, -1)).reshape(terms.shape[1:])


def _root(p: list[float], lo: float, hi: float, xtol: float) -> float:
    """The sign change of the polynomial p (highest power first) in (lo, hi], p(lo) >= 0 >
    p(hi): safeguarded Newton; returns a point at or just past the root (p <= 0 there)."""
    dp = [c * (len(p) - 1 - i) for i, c in enumerate(p[:-1])]
    tau = 0.5 * (lo + hi)
    for _ in range(60):
        f = 0.0
        for c in p:
            f = f * tau + c
        if f < 0.0:
            hi = tau
        else:
            lo = tau
        if hi - lo < xtol:
            break
        df = 0.0
        for c in dp:
            df = df * tau + c
        step = tau - f / df if df else lo - 1.0
        if lo < step < hi and abs(step - tau) < 0.5 * xtol:
            # Newton converges from one side: a probe just across the root closes the bracket
            step = min(step + 0.5 * xtol, 0.5 * (step + hi)) if f >= 0.0 else max(step - 0.5 * xtol, 0.5 * (step + lo))
        tau = step if lo < step < hi else 0.5 * (lo + hi)
    return hi
