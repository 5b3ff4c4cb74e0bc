"""The sweep as an xarray Dataset: per-point metrics, the truncation residual, the check in H and
the time-domain spot checks.

Only converged points are stored (continuation and direct solves keep a point only when its
corrector converged); the attempts that failed are listed in the ``failed_attempts``
attribute, and every point carries its residual and truncation residual.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import xarray as xr

from hbtool.analysis.sweep.attractors import attractor_bands
from hbtool.analysis.sweep.doubled import DoubledTrace, doubled_variables
from hbtool.analysis.sweep.laws import samples_at, sweep_system
from hbtool.analysis.sweep.options import HARMONICS_OUTPUTS, SweepOptions
from hbtool.analysis.sweep.trace import Trace
from hbtool.driveline.metrics import MESHES, clutch_torque_range, mesh_metrics, window_metrics
from hbtool.eom.driveline import DrivelineModel
from hbtool.provenance import stamp
from hbtool.results.branch import IMPACT_CODES, IMPACT_FLAG_ATTRS, bands, branch_dataset
from hbtool.solvers.hb.basis import HarmonicBasis
from hbtool.solvers.hb.check import orbit_check
from hbtool.solvers.hb.convergence import converge_levels, output_changes, truncation_residual
from hbtool.solvers.hb.floquet import floquet_of
from hbtool.solvers.hb.post import orbit
from hbtool.solvers.hb.residual import HBProblem
from hbtool.solvers.hb.solve import solve_periodic
from hbtool.solvers.timedomain import simulate_steady_state
from hbtool.status import Status


@dataclass(frozen=True, eq=False)
class SweepResult:
    """An engine-speed sweep.

    Attributes
    ----------
    dataset : xarray.Dataset
        Dims ``point`` (sweep order) and ``mesh``; see :func:`sweep_dataset`.
    status : Status
        ``complete`` (``success``: the whole range, possibly with bridged gaps), ``partial``
        (stopped early: see message), ``timeout`` (the wall-time budget ran out),
        ``interrupted`` or ``failed`` (no point at all). Every point computed is kept.
    message : str
    wall_time_s : float

    Examples
    --------
    A short sweep of clutch B at WOT (H = 12 only, to keep the example fast; the default
    H = 128 is what the impact types need):

    >>> from hbtool.analysis.sweep import SweepOptions, rattle_bands, sweep_case, sweep_summary
    >>> from hbtool.config import load_vehicle
    >>> res = sweep_case(load_vehicle().case("B", "wot"), 1800.0, 1850.0,
    ...                  SweepOptions(harmonics=12, stability=False, check_points=0))
    >>> res.status, res.success, res.dataset.sizes["point"] > 2, res.dataset["impact"].dims
    ('complete', True, True, ('point', 'mesh'))
    """

    dataset: xr.Dataset
    status: Status
    message: str
    wall_time_s: float
    #: the traced points with their HB coefficients (not stored in the dataset): where a
    #: boundary continuation starts from a located grazing
    trace: Trace | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", Status(self.status))

    @property
    def success(self) -> bool:
        """True when the whole range was covered."""
        return self.status.success


@dataclass(frozen=True, eq=False)
class SweepRun:
    """Everything the post-processing of a traced sweep needs."""

    case: Any
    opt: SweepOptions
    model: DrivelineModel
    factor: float  # firing angular frequency per r/min
    trace: Trace
    status: Status
    message: str
    t0: float
    labels: dict | None = None
    workers: int = 1  # processes of the post-processing
    stretches: list | None = None  # per stretch: span, status, seconds, points
    joins: list | None = None  # per cut between stretches: rpm, orbit distance, action
    doubled: list | None = None  # DoubledTrace per period-doubled branch
    doubled_skipped: list | None = None  # speeds of the period doublings not switched at (out of time)

    def seconds_left(self) -> float:
        """What is left of the sweep's wall-time budget [s] (inf without one)."""
        return self.opt.max_wall_time - (time.perf_counter() - self.t0)


def point_metrics(system, coefficients, omega: float, samples: int, subharmonic: int = 1) -> dict[str, Any]:
    """Mesh metrics of both pairs on an orbit (EOM accelerations; impacts per excitation period
    on an orbit of ``subharmonic`` periods), and the clutch torque range."""
    o = orbit(system, coefficients, omega, subharmonic, samples)
    met = mesh_metrics(system, o.q, o.qddot, periods=float(subharmonic), periodic=True)
    met["clutch_torque"] = clutch_torque_range(system, o)
    return met


class _Systems:
    """The sweep's system per (contact width [m], H), and its 2H problem, built once."""

    def __init__(self, model: DrivelineModel, opt: SweepOptions) -> None:
        self.model, self.opt, self.cache = model, opt, {}

    def at(self, width: float, harmonics: int) -> tuple[Any, HBProblem]:
        key = (float(width), int(harmonics))
        if key not in self.cache:
            sw = sweep_system(self.model, self.opt, key[0])
            p2 = HBProblem(sw, harmonics=2 * key[1], samples=2 * samples_at(self.opt, key[1]))
            self.cache[key] = (sw, p2)
        return self.cache[key]


def point_outputs(model: DrivelineModel, opt: SweepOptions, factor: float, points: list[tuple]) -> list[tuple]:
    """(metrics, truncation residual) of sweep points given as (width, H, rpm, coefficients);
    a pure function of its arguments, so that chunks of points can go to worker processes."""
    systems, out = _Systems(model, opt), []
    for width, h, rpm, coef in points:
        sw, problem2 = systems.at(width, h)
        om = factor * rpm
        out.append((point_metrics(sw, coef, om, samples_at(opt, h)), truncation_residual(problem2, coef, om)))
    return out


class _Mapper:
    """``map(func, argument tuples)`` serially, or on a process pool of ``workers``."""

    def __init__(self, workers: int) -> None:
        self.workers, self.pool = int(workers), None

    def __enter__(self) -> _Mapper:
        if self.workers > 1:
            from concurrent.futures import ProcessPoolExecutor

            from hbtool.runtime import limit_worker_threads

            self.pool = ProcessPoolExecutor(max_workers=self.workers, initializer=limit_worker_threads)
        return self

    def __exit__(self, *exc) -> None:
        if self.pool is not None:
            self.pool.shutdown(cancel_futures=True)

    def map(self, func, args: list[tuple]) -> list:
        if self.pool is None or len(args) <= 1:
            return [func(*a) for a in args]
        return [f.result() for f in [self.pool.submit(func, *a) for a in args]]


def finish(run: SweepRun) -> SweepResult:
    """Metrics of every point, the check in H, the spot checks, and the dataset (on
    ``run.workers`` processes: the same numbers on one or several)."""
    opt, pts = run.opt, run.trace.concatenated()
    status, message = run.status, run.message
    mets, trunc = [], []
    n_pts = int(pts["rpm"].size) if pts else 0
    points = [
        (float(pts["width"][i]), int(h), float(pts["rpm"][i]), pts["coefficients"][i][:, : 2 * int(h) + 1])
        for i, h in enumerate(pts["harmonics"][:n_pts] if pts else [])
    ]
    with _Mapper(run.workers) as mapper:
        try:
            # one chunk on one process: the systems and 2H problems are then built once
            size = POINT_CHUNK if run.workers > 1 else max(n_pts, 1)
            chunks = [points[i : i + size] for i in range(0, n_pts, size)]
            for part in mapper.map(point_outputs, [(run.model, opt, run.factor, c) for c in chunks]):
                mets += [m for m, _ in part]
                trunc += [t for _, t in part]
        except KeyboardInterrupt:
            status = Status.INTERRUPTED
            pts = {k: v[: len(mets)] for k, v in pts.items()}
        interrupted = status == Status.INTERRUPTED
        n_pts = len(mets)
        checks = check_in_h(run, pts, mets, mapper) if (n_pts and opt.check_points and not interrupted) else []
        spots = spot_checks(run, pts, mets, mapper) if (n_pts and opt.spot_checks and not interrupted) else []
    ds = sweep_dataset(run, pts, mets, np.asarray(trunc, float), checks, status, message)
    ds = with_spot_checks(ds, spots)
    try:
        if run.doubled is not None:
            ds = with_doubled(ds, run, checks=not interrupted)
        if opt.non_periodic_periods and not interrupted:
            ds.attrs["non_periodic_checks"] = json.dumps(non_periodic_checks(run, ds, pts), default=float)
    except KeyboardInterrupt:
        # the T-branch is kept; what the doubled branches or the time-domain checks had not
        # finished is left out, and the status says so
        status, message = Status.INTERRUPTED, "interrupted while post-processing the period-doubled branches"
        ds.attrs.update(status=str(status), message=message, success=status.success)
    return SweepResult(ds, status, message, time.perf_counter() - run.t0, run.trace)


def doubled_points(model, opt: SweepOptions, factor: float, doubled: list[DoubledTrace]) -> dict[str, np.ndarray]:
    """Per point of every doubled branch (in branch order, then continuation order): branch
    number (1, 2, ...), period multiple, speed, H, stability, largest multiplier and the mesh
    metrics over the doubled period (impacts counted per excitation period)."""
    systems = _Systems(model, opt)
    cols: dict[str, list] = {
        k: [] for k in ("branch", "period_multiple", "rpm", "harmonics", "stable", "max_multiplier")
    }
    mets = []
    for k, d in enumerate(doubled, start=1):
        sw = systems.at(d.width, d.harmonics)[0]
        n = 2 * samples_at(opt, d.harmonics)
        for br, j in d.points():
            cols["branch"].append(k)
            cols["period_multiple"].append(int(br.subharmonic))
            cols["rpm"].append(float(br.lam[j]))
            cols["harmonics"].append(int(br.harmonics))
            fl = br.floquet[j]
            cols["stable"].append(bool(br.stable[j]))
            cols["max_multiplier"].append(fl.max_multiplier if fl is not None else np.nan)
            mets.append(point_metrics(sw, br.coefficients[j], factor * float(br.lam[j]), n, int(br.subharmonic)))
    out = {k: np.asarray(v) for k, v in cols.items()}
    for q in ("pp_disp", "pp_accel"):
        out[q] = np.array([[m[mesh][q] for mesh in MESHES] for m in mets], float).reshape(len(mets), len(MESHES))
    out["impact"] = np.array([[IMPACT_CODES[m[mesh]["impact"]] for mesh in MESHES] for m in mets], np.int8).reshape(
        len(mets), len(MESHES)
    )
    return out


#: Points per post-processing task (a few seconds of work each).
POINT_CHUNK = 64


class _Point:
    """A sweep point as the first level of a check in H."""

    status, message, success = Status.CONVERGED, "sweep point", True

    def __init__(self, coefficients: np.ndarray) -> None:
        self.coefficients = coefficients


def check_in_h(run: SweepRun, pts: dict, mets: list, mapper: _Mapper | None = None) -> list[dict[str, Any]]:
    """Re-solve ``check_points`` points spread over the sweep at twice their H (the generic
    level loop with the point as its first level); compare P-P deflections and impact types,
    and the sweep's stability verdict with Hill's method (the check of the sampled monodromy)."""
    opt = run.opt
    n_pts = len(mets)
    idx = np.unique(np.linspace(0, n_pts - 1, min(opt.check_points, n_pts)).round().astype(int))
    args = [
        (
            run.model,
            opt,
            run.factor,
            float(pts["width"][i]),
            int(pts["harmonics"][i]),
            float(pts["rpm"][i]),
            pts["coefficients"][i][:, : 2 * int(pts["harmonics"][i]) + 1],
            mets[i],
            bool(pts["stable"][i]),
            float(pts["max_multiplier"][i]),
        )
        for i in idx
    ]
    return (mapper or _Mapper(1)).map(check_point_in_h, args)


def check_point_in_h(model, opt: SweepOptions, factor: float, width, h, rpm, coef, met, stable, max_mu) -> dict:
    """The check in H of one sweep point (see :func:`check_in_h`)."""
    h2, n2 = 2 * h, 2 * samples_at(opt, h)
    om = factor * rpm
    sysw = _Systems(model, opt).at(width, h)[0]

    def solve(hh: int, prev):
        tol = opt.continuation.newton_tol
        return solve_periodic(sysw, om, harmonics=hh, samples=n2, initial=prev.coefficients, tol=tol)

    def outputs(res):
        return met if isinstance(res, _Point) else point_metrics(sysw, res.coefficients, om, n2)

    study = converge_levels(
        (h, h2), solve, outputs, lambda new, old: (False, math.nan), first=_Point(coef), roles=("level", "check")
    )
    top = study.levels[-1]
    rec: dict[str, Any] = {"rpm": float(rpm), "harmonics": h2, "converged": top.success}
    if top.success:
        for k in MESHES:
            _, ch = output_changes({"pp_disp": top.outputs[k]["pp_disp"]}, {"pp_disp": met[k]["pp_disp"]}, math.inf)
            rec[f"{k}_pp_disp_change"] = ch
            rec[f"{k}_impact_same"] = met[k]["impact"] == top.outputs[k]["impact"]
    if opt.stability:
        rec.update(_hill_check(sysw, coef, stable, max_mu, h, samples_at(opt, h), om, opt.stability_harmonics))
    return rec


def _hill_check(system, coef, stable: bool, max_mu: float, h: int, samples: int, omega: float, hill_harmonics: int):
    """Hill's method at a sweep point beside the point's own multiplier."""
    problem = HBProblem(system, harmonics=h, samples=samples)
    hill = floquet_of(problem, coef, omega, hill_harmonics, "hill")
    return {
        "max_multiplier": float(max_mu),
        "hill_max_multiplier": hill.max_multiplier,
        "stability_same": bool(hill.stable) == bool(stable),
    }


def spot_indices(rpm: np.ndarray, impact: np.ndarray, spread: int) -> list[int]:
    """Point indices: the middle of every rattle band of either mesh, then the points nearest
    to ``spread`` engine speeds evenly over the sweep's range, without repeats."""
    order = np.argsort(rpm, kind="stable")
    out: list[int] = []
    for j in range(impact.shape[1]):
        for b in bands(rpm[order], impact[order, j]):
            out.append(int(np.argmin(np.abs(rpm - 0.5 * (b["from"] + b["to"])))))
    # spread in engine speed, not in point index: the points crowd where the branch is hard
    for target in np.linspace(rpm.min(), rpm.max(), min(spread, rpm.size)) if spread else ():
        out.append(int(np.argmin(np.abs(rpm - target))))
    return list(dict.fromkeys(out))


def _impact_codes(mets: list) -> np.ndarray:
    return np.array([[IMPACT_CODES[m[k]["impact"]] for k in MESHES] for m in mets], dtype=np.int8).reshape(
        len(mets), len(MESHES)
    )


def spot_checks(run: SweepRun, pts: dict, mets: list, mapper: _Mapper | None = None) -> list[dict[str, Any]]:
    """Short time-domain runs on the paper's laws from the HB orbits of a few points."""
    impact = _impact_codes(mets)
    rpm, coef = pts["rpm"], pts["coefficients"]
    args = [
        (run.model.system, coef[i], run.factor * float(rpm[i]), run.opt.spot_check_periods, int(i), float(rpm[i]))
        + ([int(c) for c in impact[i]],)
        for i in spot_indices(rpm, impact, run.opt.spot_checks)
    ]
    return (mapper or _Mapper(1)).map(spot_check, args)


def spot_check(
    system, coef, omega: float, periods: int, i: int, rpm: float, hb_codes: list[int], subharmonic: int = 1
) -> dict[str, Any]:
    """One time-domain spot check (see :func:`spot_checks`), of an orbit of ``subharmonic``
    excitation periods (``periods`` of them per response period)."""
    t0 = time.perf_counter()
    chk = orbit_check(system, coef, omega, subharmonic, periods=periods)
    td = {k: chk.time_domain.get(f"{k}_mesh", {}) for k in MESHES}
    td_codes = [IMPACT_CODES.get(td[k].get("impact"), -1) for k in MESHES]
    return {
        "rpm": rpm,
        "point": i,
        "agree": chk.agree,
        "drift": chk.drift,
        "impact_agree": td_codes == hb_codes,
        "hb_impact": hb_codes,
        "td_impact": td_codes,
        "td_pp_disp": [float(td[k].get("pp_disp", math.nan)) for k in MESHES],
        "problems": "; ".join(chk.problems),
        "periods": periods,
        "wall_time_s": time.perf_counter() - t0,
    }


def with_doubled(ds: xr.Dataset, run: SweepRun, checks: bool = True) -> xr.Dataset:
    """The sweep dataset with its period-doubled branches (``pd_*`` variables on dim
    ``pd_point``, the attribute ``period_doubled_branches``)."""
    pts = doubled_points(run.model, run.opt, run.factor, run.doubled)
    out = ds.assign({k: xr.Variable(dims, data, attrs) for k, (dims, data, attrs) in doubled_variables(pts).items()})
    out.attrs["period_doubled_branches"] = json.dumps([d.record() for d in run.doubled], default=float)
    # doublings located on the T-branch but not switched at: the budget ran out before them
    out.attrs["period_doubled_skipped"] = json.dumps(
        [{"rpm": r, "reason": "wall-time budget used up"} for r in run.doubled_skipped or []]
    )
    if run.opt.spot_checks and checks:
        out.attrs["period_doubled_checks"] = json.dumps(doubled_spot_checks(run, pts), default=float)
    return out


#: A periodicity tolerance no run meets: the warm-up of a non-periodic check is never judged.
NEVER_PERIODIC = 1e-300
#: Largest stretch [r/min] of a non-periodic band one time-domain check answers for: the rattle
#: can change inside a wide band (B-coast 3256-3654 r/min: single-sided at 3300 r/min from rest,
#: no impacts at 3400-3700), so a band gets one check per stretch of at most this width.
NON_PERIODIC_SPACING = 100.0


def _check_stretches(bands: list[dict[str, Any]]) -> list[tuple[dict[str, Any], tuple[float, float]]]:
    """The non-periodic bands cut into equal stretches of at most NON_PERIODIC_SPACING r/min."""
    out = []
    for b in bands:
        if not b["non_periodic"]:
            continue
        lo, hi = b["rpm_from"], b["rpm_to"]
        n = max(1, math.ceil((hi - lo) / NON_PERIODIC_SPACING - 1e-9))
        edges = np.linspace(lo, hi, n + 1)
        out += [(b, (float(edges[k]), float(edges[k + 1]))) for k in range(n)]
    return out


def non_periodic_checks(run: SweepRun, ds: xr.Dataset, pts: dict) -> list[dict[str, Any]]:
    """Where no traced response is stable (``non_periodic`` attractor bands), the time domain on
    the paper's laws for ``non_periodic_periods`` periods from the unstable T-orbit nearest the middle
    of each stretch of at most NON_PERIODIC_SPACING r/min of the band (``band``: the stretch it
    answers for; ``rpm``: where it ran; a stretch without a point of the branch of its own is
    checked at its middle from the nearest point's orbit, ``start_rpm``). The first
    half is a warm-up that is not tested for periodicity (``warm_up_periods``; a run that fails
    or runs out of time there is the record; ``periods`` counts both). Each record: the period
    multiple (None: not periodic), the impact types and P-P deflections over its last window,
    and the spread of the unloaded pair's P-P deflection from period to period over that window
    ((max - min) / mean). An instability too weak to grow in half the periods (ln|mu| below
    ~2/N) still reads as periodic. Within what is left of the sweep's wall-time budget: a run
    cut short has status ``timeout``, one not started ``skipped``; neither is a verdict."""
    n_periods = run.opt.non_periodic_periods
    if not n_periods or not pts:
        return []
    out = []
    rpm = np.asarray(pts["rpm"], float)
    for band, (lo, hi) in _check_stretches(attractor_bands(ds)):
        mid = 0.5 * (lo + hi)
        inside = np.flatnonzero((rpm >= band["rpm_from"]) & (rpm <= band["rpm_to"]))
        if not inside.size:
            continue
        # the point nearest the middle; it lies in the stretch if any point does
        i = int(inside[np.argmin(np.abs(rpm[inside] - mid))])
        # a stretch without a point of its own (a branch traced in long steps) is checked at its
        # middle, from the nearest orbit: the warm-up forgets the start, and a neighbour's check
        # would answer for a part of the band where the rattle can differ (B-coast 3300 r/min)
        speed = float(rpm[i]) if lo <= rpm[i] <= hi else mid
        if any(r["rpm"] == speed for r in out):
            continue
        left = run.seconds_left()
        if left <= 0:
            out.append({"rpm": speed, "start_rpm": float(rpm[i]), "band": [lo, hi], "status": "skipped",
                        "message": "wall-time budget used up", "period_multiple": None,
                        "impact": {k: "" for k in MESHES}})  # fmt: skip
            continue
        h = int(pts["harmonics"][i])
        coef = pts["coefficients"][i][:, : 2 * h + 1]
        basis = HarmonicBasis(h, 2 * h + 1)
        om = run.factor * speed
        q0 = basis.synthesize(coef)[:, 0]
        v0 = basis.synthesize(basis.derivative(coef, run.factor * float(rpm[i])))[:, 0]
        # started on the unstable orbit, the run is periodic to the tolerance for many periods
        # before the instability shows (A-coast's band 2055-2324 r/min: the check at 2190 r/min
        # was "periodic" after 16 periods, while from rest at 2100 r/min the run is not periodic
        # in 2400): the first half is a warm-up, not judged
        budget = left if math.isfinite(left) else math.inf
        t_start = time.perf_counter()
        warm = simulate_steady_state(
            run.model.system,
            om,
            q0=q0,
            qdot0=v0,
            max_periods=max(n_periods // 2, 2),
            max_period_multiple=1,
            periodicity_tol=NEVER_PERIODIC,
            max_wall_time=budget,
        )
        res, periods = warm, warm.periods_simulated
        if warm.status == Status.NOT_PERIODIC and warm.q.shape[1]:
            budget = budget - (time.perf_counter() - t_start)
            # from the state one period before the warm-up's end (the start of its one-period
            # window, a period boundary): that period is integrated again
            res = simulate_steady_state(
                run.model.system,
                om,
                q0=warm.q[:, 0],
                qdot0=warm.qdot[:, 0],
                max_periods=max(n_periods - warm.periods_simulated + 1, 2),
                max_period_multiple=4,
                max_wall_time=budget if budget > 0 else 1e-3,
            )
            periods = warm.periods_simulated - 1 + res.periods_simulated
        met = window_metrics(run.model.system, res)
        spread = math.nan  # also for a warm-up cut short: its one-period window shows no spread
        if res.q.shape[1] and res.window_periods and res is not warm:
            mesh = next(e for e in run.model.system.elements if e.name == "unloaded_mesh")
            z = np.asarray(mesh.direction) @ res.q
            per = z[: (z.size // res.window_periods) * res.window_periods].reshape(res.window_periods, -1)
            pp = per.max(axis=1) - per.min(axis=1)
            spread = float((pp.max() - pp.min()) / max(pp.mean(), 1e-300))
        out.append(
            {
                "rpm": speed,
                "start_rpm": float(rpm[i]),
                "band": [lo, hi],
                "status": str(res.status),
                "period_multiple": res.period_multiple,
                "periods": int(periods),
                "warm_up_periods": int(warm.periods_simulated),
                "impact": {k: met.get(k, {}).get("impact", "") for k in MESHES},
                "pp_disp": {k: float(met.get(k, {}).get("pp_disp", math.nan)) for k in MESHES},
                "unloaded_pp_disp_spread": spread,
                "wall_time_s": float(time.perf_counter() - t_start),
            }
        )
    return out


def doubled_spot_indices(rpm: np.ndarray, branch: np.ndarray, impact: np.ndarray) -> list[tuple[int, int]]:
    """(branch, index) of the point nearest the middle of every rattle band of either pair on
    every period-doubled branch (``branch`` numbers from 1; ``impact`` codes per pair)."""
    out = []
    for k in range(1, int(branch.max(initial=0)) + 1):
        idx = np.flatnonzero(branch == k)
        idx = idx[np.argsort(rpm[idx], kind="stable")]
        for m in range(impact.shape[1]):
            for b in bands(rpm[idx], impact[idx, m]):
                inside = [i for i in idx if impact[i, m] != 0 and b["from"] <= rpm[i] <= b["to"]]
                if inside:
                    mid = 0.5 * (b["from"] + b["to"])
                    out.append((k, int(min(inside, key=lambda q: abs(rpm[q] - mid)))))
    return out


def doubled_spot_checks(run: SweepRun, pts: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    """The short time-domain validator at the middle of every rattle band of either pair on
    every period-doubled branch (``spot_checks`` > 0), over whole response periods."""
    out = []
    order = [(k, br, j) for k, d in enumerate(run.doubled, start=1) for br, j in d.points()]
    for k, i in doubled_spot_indices(pts["rpm"], pts["branch"], pts["impact"]):
        _, br, j = order[i]
        rec = spot_check(
            run.model.system,  # the paper's laws, as the sweep's own spot checks
            br.coefficients[j],
            run.factor * float(pts["rpm"][i]),
            run.opt.spot_check_periods,
            int(i),
            float(pts["rpm"][i]),
            [int(c) for c in pts["impact"][i]],
            int(pts["period_multiple"][i]),
        )
        out.append({"branch": k, **rec})
    return out


def with_spot_checks(ds: xr.Dataset, spots: list[dict[str, Any]], solver: str = "HB") -> xr.Dataset:
    """The dataset with the spot checks along a ``check`` dimension (unchanged without any);
    ``solver`` names the sweep's orbits (the ``check_hb_*`` variables hold theirs)."""
    if not spots:
        return ds
    flags = {
        "flag_values": np.array([-1, 0, 1, 2], np.int8),
        "flag_meanings": "no_result none single-sided double-sided",
    }

    def col(key, dtype=None):
        return np.array([c[key] for c in spots], dtype=dtype)

    ds = ds.assign(
        {
            "check_rpm": (("check",), col("rpm"), {"units": "r/min", "long_name": "spot-check engine speed"}),
            "check_point": (
                ("check",),
                col("point", np.int32),
                {"units": "1", "long_name": "sweep point of the spot check"},
            ),
            "check_agree": (
                ("check",),
                col("agree", np.int8),
                {"units": "1", "long_name": "time domain agrees (drift, impact types, P-P deflections)"},
            ),
            "check_impact_agree": (
                ("check",),
                col("impact_agree", np.int8),
                {"units": "1", "long_name": "time domain has the same impact types on both pairs"},
            ),
            "check_drift": (
                ("check",),
                col("drift"),
                {"units": "1", "long_name": "scaled period-map drift of the time-domain run"},
            ),
            "check_hb_impact": (
                ("check", "mesh"),
                col("hb_impact", np.int8),
                {"units": "1", "long_name": f"impact type, {solver}", **flags},
            ),
            "check_td_impact": (
                ("check", "mesh"),
                col("td_impact", np.int8),
                {"units": "1", "long_name": "impact type, time domain", **flags},
            ),
            "check_td_pp_disp": (
                ("check", "mesh"),
                col("td_pp_disp"),
                {"units": "m", "long_name": "peak-to-peak mesh deflection, time domain"},
            ),
            "check_problems": (
                ("check",),
                col("problems", str),
                {"units": "1", "long_name": "what the time domain disagrees on"},
            ),
        }
    )
    ds.attrs["spot_checks_agree"] = f"{sum(c['agree'] for c in spots)} of {len(spots)}"
    ds.attrs["spot_checks_impact_agree"] = f"{sum(c['impact_agree'] for c in spots)} of {len(spots)}"
    ds.attrs["spot_check_method"] = (
        f"time-domain validator (paper's laws) started on the {solver} orbit, {spots[0]['periods']} periods"
    )
    return ds


def _point_variables(pts: dict, mets: list, trunc: np.ndarray) -> dict[str, tuple]:
    n_pts = len(mets)

    def per_mesh(key):
        return np.array([[m[k][key] for k in MESHES] for m in mets], dtype=float).reshape(n_pts, len(MESHES))

    def per_point(name, dtype=float):
        return np.asarray(pts[name], dtype) if pts else np.zeros(0, dtype)

    ct = np.array([m["clutch_torque"] for m in mets], dtype=float).reshape(n_pts, 2)
    pm = ("point", "mesh")
    return {
        "pp_disp": (pm, per_mesh("pp_disp"), {"units": "m", "long_name": "peak-to-peak mesh deflection"}),
        "pp_accel": (
            pm,
            per_mesh("pp_accel"),
            {"units": "m s-2", "long_name": "peak-to-peak mesh acceleration (equation of motion on the orbit)"},
        ),
        "min_disp": (pm, per_mesh("min_disp"), {"units": "m", "long_name": "minimum mesh deflection"}),
        "max_disp": (pm, per_mesh("max_disp"), {"units": "m", "long_name": "maximum mesh deflection"}),
        "impact": (pm, _impact_codes(mets), {"units": "1", "long_name": "impact type", **IMPACT_FLAG_ATTRS}),
        "impacts_per_period": (
            pm,
            per_mesh("impacts_per_period"),
            {"units": "1", "long_name": "impacts per firing period"},
        ),
        "clutch_torque_min": (("point",), ct[:, 0], {"units": "N m", "long_name": "minimum clutch torque"}),
        "clutch_torque_max": (("point",), ct[:, 1], {"units": "N m", "long_name": "maximum clutch torque"}),
        "stable": (
            ("point",),
            per_point("stable", bool),
            {"units": "1", "long_name": "stable (Floquet multipliers, attribute stability_method)"},
        ),
        "max_multiplier": (
            ("point",),
            per_point("max_multiplier"),
            {"units": "1", "long_name": "largest Floquet multiplier modulus"},
        ),
        "residual": (("point",), per_point("residual"), {"units": "1", "long_name": "scaled HB residual max-norm"}),
        "truncation_residual": (
            ("point",),
            trunc,
            {"units": "1", "long_name": "scaled residual of the solution padded to 2H in the 2H equations"},
        ),
        "segment": (("point",), per_point("segment", np.int32), {"units": "1", "long_name": "continuation segment"}),
        "harmonics": (("point",), per_point("harmonics", np.int32), {"units": "1", "long_name": "harmonics H"}),
        "contact_width": (
            ("point",),
            per_point("width"),
            {"units": "m", "long_name": "softplus width of the contact laws at this point (0: the exact law)"},
        ),
    }


def _laws_text(opt: SweepOptions) -> str:
    smooth = (
        f" (softplus of width {opt.impact_width:g} b/2 where a pair clearly rattles)"
        if opt.contact_width == 0 and opt.impact_width > 0
        else ""
    )
    contact = "exact" if opt.contact_width == 0 else f"softplus of width {opt.contact_width:g} b/2"
    return f"clutch friction switches at rate scale {opt.friction_rate:g}; contact laws {contact}{smooth}"


def _h_check_attrs(checks: list[dict]) -> dict[str, Any]:
    if not checks:
        return {}
    ok = [c for c in checks if c["converged"]]
    worst = [max(c[f"{k}_pp_disp_change"] for k in MESHES) for c in ok]
    same = all(all(c[f"{k}_impact_same"] for k in MESHES) for c in ok) and len(ok) == len(checks)
    out = {"h_check_max_pp_disp_change": max(worst, default=math.nan), "h_check_impacts_same": same}
    if all("stability_same" in c for c in checks):
        out["h_check_stability_same_as_hill"] = all(c["stability_same"] for c in checks)
    return out


def sweep_dataset(run: SweepRun, pts: dict, mets: list, trunc, checks, status: Status, message: str) -> xr.Dataset:
    """The sweep as a Dataset (dims ``point``, ``mesh``); called by :func:`sweep_case`.

    Examples
    --------
    >>> from hbtool.analysis.sweep import SweepOptions, sweep_case
    >>> from hbtool.config import load_vehicle
    >>> ds = sweep_case(load_vehicle().case("B", "wot"), 1800.0, 1850.0,
    ...                 SweepOptions(harmonics=12, stability=False, check_points=0)).dataset
    >>> ds["pp_disp"].attrs["units"], ds["impact"].attrs["flag_meanings"], ds.attrs["status"]
    ('m', 'none single-sided double-sided', 'complete')
    >>> ds.attrs["points_stored"], ds.attrs["failed_attempts"]
    ('converged points only (failed attempts: failed_attempts)', '[]')
    """
    opt, trace = run.opt, run.trace
    sp = [
        {"kind": p.kind, "value": p.lam, "lo": p.bracket[0], "hi": p.bracket[1], "index": p.index}
        for p in trace.specials
    ]
    attrs = {
        "status": str(status),
        "message": message,
        "success": status.success,
        **(run.labels or {}),
        "condition": run.case.operating.condition,
        "harmonics": opt.harmonics,
        "time_samples": opt.time_samples,
        "friction_rate": opt.friction_rate,
        "contact_width_rel": opt.contact_width,
        "laws": _laws_text(opt),
        "stability_method": _stability_text(opt),
        "gaps_rpm": [list(g) for g in trace.gaps],
        "segments": trace.messages,
        "points_stored": "converged points only (failed attempts: failed_attempts)",
        "failed_attempts": json.dumps(trace.failed, default=float),
        "law_switches": json.dumps(trace.law_switches, default=float),
        "harmonics_choice": _harmonics_text(opt),
        "harmonics_checks": json.dumps(trace.harmonics_checks, default=float),
        "stretches": json.dumps(run.stretches or [], default=float),
        "stretch_joins": json.dumps(run.joins or [], default=float),
        "h_checks": checks,
        **_h_check_attrs(checks),
        "options": {k: v for k, v in asdict(opt).items() if k != "continuation"},
        "continuation_options": asdict(opt.continuation),
        "wall_time_s": time.perf_counter() - run.t0,
        "case": repr(run.case),
    }
    rpm = np.asarray(pts["rpm"], float) if pts else np.zeros(0)
    arc = np.asarray(pts["arc"], float) if pts else np.zeros(0)
    ds = branch_dataset(
        "rpm",
        rpm,
        "r/min",
        "engine speed",
        arc,
        _point_variables(pts, mets, trunc),
        sp,
        coords={"mesh": ("mesh", list(MESHES), {"units": "1", "long_name": "gear pair"})},
        attrs=attrs,
    )
    ds = _with_special_orbits(ds, pts, trace.specials)
    if opt.adapts_harmonics:
        for name in HARMONICS_OUTPUTS:
            ds[name].attrs["convergence_in_h"] = (
                f"within {opt.harmonics_rtol:g} of the next level of H at the checks (harmonics_checks)"
                if name in opt.harmonics_outputs
                else f"not compared between levels of H: at points below H = {opt.harmonics} (harmonics variable) "
                "it may be far from converged"
            )
    return stamp(ds, opt)


def _with_special_orbits(ds: xr.Dataset, pts: dict, specials) -> xr.Dataset:
    """The orbit at every located grazing, fold and period doubling (the first point of its
    bracket, HB coefficients of every coordinate, NaN for other special points):
    ``special_orbit`` on dims (special, orbit_dof, orbit_coefficient), so that a boundary
    continuation can start from a stored sweep (:func:`hbtool.analysis.boundary.rattle_boundaries`)."""
    if not pts or not any(_continued(p.kind) for p in specials):
        return ds
    coef = np.asarray(pts["coefficients"], float)
    out = np.full((len(specials), coef.shape[1], coef.shape[2]), np.nan)
    for k, p in enumerate(specials):
        i = int(p.index) + 1
        if _continued(p.kind) and 0 <= i < coef.shape[0]:
            out[k] = coef[i]
    attrs = {"units": "model units", "long_name": "HB coefficients (a0, a1, b1, ...) at the special point"}
    return ds.assign(special_orbit=(("special", "orbit_dof", "orbit_coefficient"), out, attrs))


def _continued(kind: str) -> bool:
    """A special point a boundary curve can start from."""
    return str(kind).startswith("graze:") or str(kind) in ("fold", "period-doubling")


def _harmonics_text(opt: SweepOptions) -> str:
    if not opt.adapts_harmonics:
        return f"H = {opt.harmonics} throughout (2H only where no solve converged at H: law_switches)"
    ladder = ", ".join(str(h) for h in opt.harmonics_ladder())
    outs = ", ".join(opt.harmonics_outputs)
    return (
        f"chosen per stretch of {opt.harmonics_span:g} r/min among H = {ladder}: the lowest whose {outs} "
        f"and impact types agree with the next level's within {opt.harmonics_rtol:g} (harmonics_checks); "
        "other outputs are at that H"
    )


def _stability_text(opt: SweepOptions) -> str:
    if not opt.stability:
        return "none"
    if opt.stability_method == "hill":
        return f"hill (perturbation basis of {opt.stability_harmonics} harmonics)"
    return f"{opt.stability_method} ({opt.stability_samples_at(opt.harmonics)} sample intervals at H = {opt.harmonics})"
