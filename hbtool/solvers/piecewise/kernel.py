"""The period loop of :class:`~hbtool.solvers.piecewise.flow.PiecewiseLinearFlow`, compiled
(numba): the look-ahead over the grid, the crossing search on the Taylor series, the switch of
mode with its saltation, the samples, the monodromy product, and the build of a mode's
propagators at the flow's step length the first time the flow meets it.

Every function here works on arrays only. Two sets of tables:

* ``table`` (one per system and laws, shared by its flows at every speed, indexed by a mode's
  id; grown by Python when a mode is met for the first time at any speed, status
  :data:`MISS`): ``rows`` -M^-1 [K C] (n x 2 n), ``bias`` -M^-1 f0 (n), ``borders`` the border
  rows on [q, qdot, 1] (padded), ``nrows`` and ``radius``, the spectral radius of the
  mechanical block [1/s];
* ``tables`` (one per flow, at its omega): ``slot`` (per mode id: where its entries are, -1
  where the mode is not built at this omega), and per slot the generator ``a``, the border
  rows ``g`` on the augmented state with their tolerances ``tol`` (+inf where padded), the
  Taylor terms of a sub-step up to its ``order``, the sub-step, the number of sub-steps ``q``,
  their propagator's powers (in one pool, from ``off``), the grid step's powers (up to
  ``chunk``, as far as the look-ahead reached: ``built``), the look-ahead, and ``used`` (slots
  and pool rows taken). A flow's tables hold the modes it meets, not the table's (a sweep
  meets far more modes than one speed does); when they are full the kernel returns
  :data:`FULL` and Python grows them.

Why compiled: the double-sided coast orbits cross cell borders many times in a period, and a
flow at a new speed meets every mode again; in Python each crossing and each mode built cost
interpreter work around a few small matrix products (docs/sweeps.md, "The exact solver").
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Statuses of :func:`period_kernel`: the period done, a mode never met before (Python adds it
#: to the shared table; the kernel is called again from the step's start), more crossings in
#: one step than allowed (chattering), a mode too stiff for the grid, the flow's tables full.
DONE, MISS, CHATTER, STIFF, FULL = 0, 1, 2, 3, 4

#: Highest Taylor order of expm(A tau), tau <= h, inside one step: with the spectral radius of
#: a sub-step's A h / q at most ``MAX_STEP_RADIUS`` the first neglected term is below
#: ``TRUNCATION`` (a mode of smaller |lambda| h / q takes the lowest order that is).
TAYLOR_ORDER = 20
MAX_STEP_RADIUS = 0.8
TRUNCATION = 1e-20
#: Sub-steps per step past which a mode is too stiff for the grid (the samples would alias it).
MAX_SUBSTEPS = 256


@njit(cache=True)
def _root(p, lo, hi, xtol):
    """The sign change of the polynomial p (highest power first) in (lo, hi], p(lo) >= 0 >
    p(hi): safeguarded Newton; returns a point at or just past the root (p <= 0 there)."""
    n = p.size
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
        for i in range(n - 1):
            df = df * tau + p[i] * (n - 1 - i)
        step = tau - f / df if df != 0.0 else lo - 1.0
        if lo < step < hi and abs(step - tau) < 0.5 * xtol:
            # Newton converges from one side: a probe just across the root closes the bracket
            if f >= 0.0:
                step = min(step + 0.5 * xtol, 0.5 * (step + hi))
            else:
                step = max(step - 0.5 * xtol, 0.5 * (step + lo))
        tau = step if lo < step < hi else 0.5 * (lo + hi)
    return hi


@njit(cache=True)
def _taylor_sum(terms, order, s):
    """sum_k terms[k] s^k, k <= order (a sub-step's propagator over the fraction s of it)."""
    out = np.zeros(terms.shape[1:])
    pw = 1.0
    for k in range(order + 1):
        out += pw * terms[k]
        pw *= s
    return out


@njit(cache=True)
def _expm(terms, order, sub, subpowers, q, tau):
    """expm(A tau), 0 <= tau <= h: whole sub-steps from their powers, the rest by Taylor."""
    whole = min(int(tau / sub), q)
    rest = tau - whole * sub
    part = _taylor_sum(terms, order, max(rest, 0.0) / sub)
    return part @ subpowers[whole - 1] if whole else part


@njit(cache=True)
def _leaves(g, tol, nrows, x):
    """Whether the augmented state x is past a border row (below -tol)."""
    for r in range(nrows):
        if g[r] @ x < -tol[r]:
            return True
    return False


@njit(cache=True)
def _first_crossing(terms, order, sub, subpowers, q, g, tol, nrows, x, tmax, period_s, search):
    """Earliest tau in (0, tmax] at which a border row falls below -tol (-1: none). Stiff
    modes have several sub-steps per step: their ends are checked first, and the Taylor search
    runs in the first sub-step whose end leaves the cell."""
    orders, dim = order + 1, x.size
    done = 0.0
    whole = min(int(tmax / sub * (1.0 + 1e-12)), q)
    if q > 1 and whole:
        j = whole
        for s in range(whole):
            if _leaves(g, tol, nrows, subpowers[s] @ x):
                j = s
                break
        if j:
            x = subpowers[j - 1] @ x
            done = j * sub
    while done < tmax:
        span = min(sub, tmax - done)
        u = np.empty((orders, dim))
        for k in range(orders):
            u[k] = terms[k] @ x
        ratio = span / sub
        coef = u @ g[:nrows].T  # the border rows along x(done + s span) = sum_k u_k (s ratio)^k
        pw = 1.0
        for k in range(orders):
            coef[k] *= pw
            pw *= ratio
        coef[0] += tol[:nrows]
        vals = np.zeros((search.shape[0], nrows))  # the polynomials at the search points
        for j in range(search.shape[0]):
            for k in range(orders):
                vals[j] += search[j, k] * coef[k]
        best = -1.0
        for r in range(nrows):
            i = -1
            for s in range(1, vals.shape[0]):
                if vals[s, r] < 0.0:
                    i = s - 1
                    break
            if i < 0:
                continue
            cells = vals.shape[0] - 1
            lo, hi = i / cells, (i + 1) / cells
            if best >= 0.0 and lo >= best:
                continue
            root = _root(coef[::-1, r].copy(), lo, hi, 1e-14 * period_s / span)
            best = root if best < 0.0 else min(best, root)
        if best >= 0.0:
            return done + best * span
        xn = np.zeros(dim)
        pw = 1.0
        for k in range(orders):
            xn += pw * u[k]
            pw *= ratio
        x = xn
        done += span
    return -1.0


@njit(cache=True)
def mode_code(y, n, directions, z_breaks, z_offsets, rate_breaks, rate_offsets, radix):
    """The mode holding y = [q, qdot] as one integer: the cell (i, j) of every law, each law's
    cells numbered i (rate cells) + j, mixed radix over the laws (as the table's ``code``)."""
    code = 0
    for law in range(directions.shape[0]):
        z = directions[law] @ y[:n]
        zd = directions[law] @ y[n : 2 * n]
        i = np.searchsorted(z_breaks[z_offsets[law] : z_offsets[law + 1]], z, side="left")
        j = np.searchsorted(rate_breaks[rate_offsets[law] : rate_offsets[law + 1]], zd, side="left")
        code = code * radix[law] + i * (rate_offsets[law + 1] - rate_offsets[law] + 1) + j
    return code


@njit(cache=True)
def _build(mode, tables, table, grid):
    """Build mode ``mode`` at the flow's step length in the next free slot: its generator,
    borders and propagators (DONE; STIFF: too stiff for the grid; FULL: no free slot)."""
    slot, a_all, g_all, tol_all, terms_all, sub_all, q_all, off_all, pool, pow_all = tables[:10]
    look, built, order_all, used = tables[10:]
    rows, bias, borders, nrows_all, radius_all = table
    h, n, chunk, template, mean, scale1, rotation = grid[1], grid[2], grid[3], grid[7], grid[8], grid[9], grid[10]
    # the harmonics' rotation counts too: on a coarse grid k omega h is not small
    radius = max(radius_all[mode], rotation) * h
    if not radius <= MAX_SUBSTEPS * MAX_STEP_RADIUS:  # before the int: a huge or NaN radius is no count
        return STIFF
    q = max(1, int(np.ceil(radius / MAX_STEP_RADIUS)))
    if used[0] >= a_all.shape[0] or used[1] + q > pool.shape[0]:
        return FULL
    i, off = used[0], used[1]
    r = radius / q
    order, bound = 1, 0.5 * r * r  # the first neglected term r^(K+1) / (K+1)!
    while bound >= TRUNCATION and order < TAYLOR_ORDER:
        order += 1
        bound *= r / (order + 1)
    n2 = 2 * n
    a = template.copy()
    a[n:n2, :n2] = rows[mode]
    a[n:n2, n2] = mean + bias[mode]
    a_all[i] = a
    g_all[i] = 0.0
    tol_all[i] = np.inf
    for row in range(nrows_all[mode]):
        g_all[i, row, : n2 + 1] = borders[mode, row]
        # a border is crossed when its row is below -tol: the row's size on the state's scale
        tol_all[i, row] = 1e-12 * (np.abs(borders[mode, row]) @ scale1)
    sub = h / q
    terms = terms_all[i]
    terms[0] = np.eye(a.shape[0])
    a_sub = a * sub
    total = terms[0].copy()
    for k in range(1, order + 1):
        np.dot(a_sub, terms[k - 1], terms[k])
        terms[k] *= 1.0 / k
        total += terms[k]
    pool[off] = total  # the series' sum: |A h / q| <= MAX_STEP_RADIUS
    for j in range(1, q):
        pool[off + j] = pool[off] @ pool[off + j - 1]
    sub_all[i], q_all[i], off_all[i], order_all[i] = sub, q, off, order
    pow_all[i, 0] = pool[off + q - 1]
    built[i], look[i] = 1, min(4, chunk)
    used[0] += 1
    used[1] += q
    slot[mode] = i
    return DONE


@njit(cache=True)
def _expm_of(i, tables, tau):
    """expm(A tau), 0 <= tau <= h, of the mode in slot i."""
    q, off = tables[6][i], tables[7][i]
    return _expm(tables[4][i], tables[12][i], tables[5][i], tables[8][off : off + q], q, tau)


@njit(cache=True)
def _crossing_step(x, phi, mode, tables, table, grid, laws, ids):
    """One grid step of length h from x (whose end leaves the cell), switching modes at every
    crossing inside it; after a crossing the rest of the step is searched again only when its
    end leaves the new cell (as at the grid: a crossing pair inside one step is unseen).
    Returns (x, phi, mode, crossings, status, probe); at a MISS, STIFF or FULL the step is to be
    redone from its start, and ``probe`` holds [q, qdot] in the mode concerned."""
    slot, a_all, g_all, tol_all, terms_all, sub_all, q_all, off_all, pool = tables[:9]
    nrows_all = table[3]
    h, n, period_s, search, max_crossings = grid[1], grid[2], grid[4], grid[5], grid[6]
    directions, z_breaks, z_offsets, rate_breaks, rate_offsets, radix = laws
    n2 = 2 * n
    left, count = h, 0
    while True:
        i = slot[mode]
        q, off, nrows = q_all[i], off_all[i], nrows_all[mode]
        g, tol = g_all[i], tol_all[i]
        tau = _first_crossing(terms_all[i], tables[12][i], sub_all[i], pool[off : off + q], q, g, tol, nrows, x, left,
                              period_s, search)  # fmt: skip
        e = _expm_of(i, tables, left if tau < 0.0 else tau)
        x = e @ x
        phi = np.ascontiguousarray(e[:n2, :n2]) @ phi
        if tau < 0.0:
            return x, phi, mode, count, DONE, x[:n2].copy()
        a = a_all[i]
        f_before = a @ x
        probe = x[:n2] + 1e-9 * h * f_before[:n2]
        code = mode_code(probe, n, directions, z_breaks, z_offsets, rate_breaks, rate_offsets, radix)
        new = ids[code] if code in ids else -1
        if new == mode:  # numerically on the border: leave it along the field
            probe = x[:n2] + 1e-6 * h * f_before[:n2]
            code = mode_code(probe, n, directions, z_breaks, z_offsets, rate_breaks, rate_offsets, radix)
            new = ids[code] if code in ids else -1
        if new < 0:
            return x, phi, mode, count, MISS, probe
        if slot[new] < 0:
            status = _build(new, tables, table, grid)
            if status != DONE:
                return x, phi, mode, count, status, probe
        j = slot[new]
        # saltation on the crossed border (the row closest to zero), its force step taken on the
        # border itself: x is up to tol past it, where a continuous law's fields differ
        r, best = 0, np.inf
        for rr in range(nrows):
            v = abs(g[rr] @ x)
            if v < best:
                best, r = v, rr
        speed = g[r] @ f_before
        if speed != 0.0:
            on = x - (g[r] @ x) / speed * f_before  # back along the field onto g_r x = 0
            jump = ((a_all[j] - a) @ on)[:n2]
            if np.max(np.abs(jump)) > 1e-9 * np.max(np.abs(f_before[n:n2])):
                phi = (np.eye(n2) + np.outer(jump, g[r][:n2]) / speed) @ phi
        mode, left, count = new, left - tau, count + 1
        if left <= 0.0:
            return x, phi, mode, count, DONE, probe
        e_rest = _expm_of(j, tables, left)
        end = e_rest @ x
        if not _leaves(g_all[j], tol_all[j], nrows_all[mode], end):
            return end, np.ascontiguousarray(e_rest[:n2, :n2]) @ phi, mode, count, DONE, probe
        if count > max_crossings:
            return x, phi, mode, count, CHATTER, probe


@njit(cache=True)
def period_kernel(x, phi, k, mode, crossings, grid, tables, table, laws, ids, record, samples, runs, nruns):
    """Propagate from step ``k`` (augmented state ``x``, monodromy so far ``phi``, in ``mode``)
    to the period's end.

    ``grid`` = (steps, h, n, chunk, period_s, search, max_crossings, template, mean, scale1,
    rotation): the generator's entries common to every mode at this omega, -M^-1 times the mean
    force, the state's scale with a 1 appended, and the highest forcing harmonic's omega;
    ``tables``, ``table`` (module docstring); ``laws`` = (directions, z_breaks, z_offsets,
    rate_breaks, rate_offsets, radix); ``ids`` maps mode codes to ids. With ``record``, the
    grid states go to ``samples`` and every change of mode to ``runs`` (rows [first sample, mode
    id], ``nruns`` of them so far).

    Returns (x, phi, k, mode, crossings, nruns, status, probe): at a MISS, STIFF or FULL the
    state is the one at the start of step k and ``probe`` holds [q, qdot] in the mode concerned.
    """
    steps, n, chunk = grid[0], grid[2], grid[3]
    slot, g_all, tol_all, pow_all, look, built = tables[0], tables[2], tables[3], tables[9], tables[10], tables[11]
    nrows_all = table[3]
    n2 = 2 * n
    if slot[mode] < 0:
        status = _build(mode, tables, table, grid)
        if status != DONE:
            return x, phi, k, mode, crossings, nruns, status, x[:n2].copy()
    while k < steps:
        i = slot[mode]
        m = min(look[i], steps - k)
        while built[i] < m:  # the grid step's powers, as far as the look-ahead has reached
            pow_all[i, built[i]] = pow_all[i, 0] @ pow_all[i, built[i] - 1]
            built[i] += 1
        first = m
        xk = x
        for s in range(m):
            xs = pow_all[i, s] @ x
            if _leaves(g_all[i], tol_all[i], nrows_all[mode], xs):
                first = s
                break
            xk = xs
            if record:
                samples[k + s + 1] = xs[:n2]
        if first:
            phi = np.ascontiguousarray(pow_all[i, first - 1][:n2, :n2]) @ phi
            x = xk
            k += first
        if first == m:
            look[i] = min(2 * look[i], chunk)  # a long stay: look further ahead
            continue
        xe, phie, new, count, status, probe = _crossing_step(x, phi, mode, tables, table, grid, laws, ids)
        if status == CHATTER:
            return xe, phie, k, new, crossings + count, nruns, status, probe
        if status != DONE:
            return x, phi, k, mode, crossings, nruns, status, probe
        x, phi, mode = xe, phie, new
        crossings += count
        k += 1
        if record:
            samples[k] = x[:n2]
            if mode != runs[nruns - 1, 1]:
                runs[nruns, 0], runs[nruns, 1] = k, mode
                nruns += 1
    return x, phi, k, mode, crossings, nruns, DONE, x[:n2].copy()


@njit(cache=True)
def accelerations(samples, runs, tables, forcing, n):
    """qddot at the recorded samples, each from the generator of the mode it lies in (``runs``:
    rows [first sample, mode id]; ``forcing`` [1, cos(k omega t), sin(k omega t)] per sample)."""
    n2 = 2 * n
    acc = np.empty((samples.shape[0], n))
    for r in range(runs.shape[0]):
        end = runs[r + 1, 0] if r + 1 < runs.shape[0] else samples.shape[0]
        a = tables[1][tables[0][runs[r, 1]]]
        for i in range(runs[r, 0], end):
            for j in range(n):
                v = 0.0
                for c in range(n2):
                    v += a[n + j, c] * samples[i, c]
                for c in range(forcing.shape[1]):
                    v += a[n + j, n2 + c] * forcing[i, c]
                acc[i, j] = v
    return acc
