"""Frequency-response curves of a generic MDOF system by HB continuation in the excitation frequency.

The exact contact laws (backlash, unilateral spring) are replaced for the continuation by
their softplus forms of width ``contact_smoothing`` (relative to each element's gap; see
:func:`hbtool.eom.elements.smoothed_contacts`): the AFT-sampled exact law gives a residual
that is only piecewise smooth (a kink whenever a contact instant crosses a sample), and near
folds the branch then breaks into a staircase of spurious tiny folds (measured on the
unilateral-spring example: 26 folds instead of 2 at N = 1024; the paper's tanh form at
3e-3 x gap still gave 8). The width is stated in every result;
``validation/frc_examples.py`` shows how the folds move with it.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace

import numpy as np
import xarray as xr

from hbtool.config.problem import FrequencySweep
from hbtool.eom.elements import Backlash, UnilateralSpring, smoothed_contacts
from hbtool.eom.system import MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.results.branch import branch_dataset
from hbtool.solvers.continuation import ContinuationOptions
from hbtool.solvers.hb.basis import HarmonicBasis
from hbtool.solvers.hb.continuation import FrequencyParameter, HBBranch, continue_periodic
from hbtool.solvers.hb.convergence import ConvergenceResult, converge_levels, truncation_residual
from hbtool.solvers.hb.guess import linear_guess
from hbtool.solvers.hb.residual import HBProblem

DEFAULT_HARMONICS = 21
DEFAULT_CONTACT_SMOOTHING = 3e-3

#: Continuation settings of a frequency response (steps in the excitation frequency, rad/s).
DEFAULT_CONTINUATION = ContinuationOptions(ds=0.02, ds_max=0.1, max_steps=3000)
#: Harmonic levels of the convergence control (used when the problem does not fix H).
HARMONIC_LEVELS = (5, 9, 17, 33, 65)
#: A level is accepted when every point of its branch, padded with zero harmonics, satisfies
#: the HB equations of the next level to this scaled residual (the neglected harmonics'
#: force imbalance relative to the equations' force scales).
H_RTOL = 1e-3


@dataclass(frozen=True, eq=False)
class FrequencyResponse:
    """A traced frequency-response curve.

    Attributes
    ----------
    branch : HBBranch
    dataset : xarray.Dataset
    contact_smoothing : float
        Relative tanh width used for the contact laws (0: none were present).
    wall_time_s : float
    problem : HBProblem
        The HB problem traced (its ``elements`` are the laws actually used).

    Examples
    --------
    >>> from hbtool.analysis.frc import frequency_response
    >>> from hbtool.config.problem import FrequencySweep
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 0.5),),
    ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
    >>> frc = frequency_response(duffing, FrequencySweep(0.5, 0.7, harmonics=3), stability=False)
    >>> frc.branch.success, frc.contact_smoothing, frc.problem.harmonics, frc.dataset.attrs["harmonics"]
    (True, 0.0, 3, 3)
    """

    branch: HBBranch
    dataset: xr.Dataset
    contact_smoothing: float
    wall_time_s: float
    problem: HBProblem


def _smoothing_width(system: MechanicalSystem, relative: float) -> float | None:
    gaps = [
        abs(e.gap) for e in system.elements if isinstance(e, (Backlash, UnilateralSpring)) and e.law_type == "exact"
    ]
    if not gaps:
        return None
    return relative * max(max(gaps), 1e-12)


def frequency_response(
    system: MechanicalSystem,
    sweep: FrequencySweep,
    *,
    contact_smoothing: float = DEFAULT_CONTACT_SMOOTHING,
    options: ContinuationOptions | None = None,
    stability: bool = True,
    progress=None,
) -> FrequencyResponse:
    """Trace the periodic response of ``system`` from ``sweep.omega_start`` to ``sweep.omega_end``.

    Parameters
    ----------
    system : MechanicalSystem
    sweep : FrequencySweep
        Range [rad/s], H and N (default: the sampling rule). Without H, the branch is traced
        at H = 5, 9, 17, 33 in turn (without stability) until every point of it, padded with
        zero harmonics, satisfies the HB equations of the next level to a scaled residual of
        1e-3; the accepted level is traced again with stability, and the levels and their
        truncation residuals are stated in the dataset's attributes (65 is used, with
        ``converged_in_h = 0``, when no level passes).
    contact_smoothing : float
        softplus width of exact contact laws relative to their gap (> 0).
    options : ContinuationOptions, optional
    stability : bool
        Hill's method at every point and period-doubling / Neimark-Sacker detection.
    progress : callable, optional
        ``progress(index, omega)`` per accepted point; True stops the run.

    Returns
    -------
    FrequencyResponse

    Examples
    --------
    >>> from hbtool.analysis.frc import frequency_response
    >>> from hbtool.config.problem import FrequencySweep
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> # hardening Duffing q'' + 0.1 q' + q + 0.5 q^3 = 0.2 cos(omega t)
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 0.5),),
    ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
    >>> ds = frequency_response(duffing, FrequencySweep(0.8, 1.4, harmonics=3)).dataset
    >>> ds.attrs["message"], ds["special_kind"].values.tolist(), ds["special_value"].values.round(3).tolist()
    ('reached the end of the parameter range', ['fold', 'fold'], [1.354, 1.201])
    >>> # without H: convergence control over H = 5, 9, ... (here without stability, to be quick)
    >>> auto = frequency_response(duffing, FrequencySweep(0.8, 1.4), stability=False).dataset
    >>> auto.attrs["harmonics"], auto.attrs["harmonic_levels"], auto.attrs["converged_in_h"]
    (5, '[5]', 1)
    """
    t0 = time.perf_counter()
    if not contact_smoothing > 0:
        raise ModelError(f"contact_smoothing must be > 0, got {contact_smoothing!r}")
    width = _smoothing_width(system, contact_smoothing)
    elements = smoothed_contacts(system.elements, width) if width else None
    opt = options or DEFAULT_CONTINUATION
    # one budget for the whole call: the traces at each H level and the final one share it
    deadline = t0 + opt.max_wall_time

    def trace(h: int, with_stability: bool, callback=None) -> tuple[HBProblem, HBBranch]:
        problem = HBProblem(system, h, sweep.time_samples, elements=elements)
        x0 = linear_guess(problem, sweep.omega_start)
        return problem, continue_periodic(
            FrequencyParameter(problem),
            x0,
            sweep.omega_start,
            sweep.omega_end,
            replace(opt, max_wall_time=max(deadline - time.perf_counter(), 1e-3)),
            stability=with_stability,
            callback=callback,
        )

    control: dict = {}
    if sweep.harmonics is not None:
        problem, branch = trace(sweep.harmonics, stability, progress)
    else:
        study = _converge_harmonics(system, elements, sweep.time_samples, trace)
        control = {
            "harmonic_levels": [lv.harmonics for lv in study.levels],
            "truncation_residuals": [lv.outputs.get("truncation_residual", float("nan")) for lv in study.levels],
            "converged_in_h": int(study.success),
            "h_rtol": H_RTOL,
        }
        h = study.levels[-1].harmonics if study.success else HARMONIC_LEVELS[-1]
        problem, branch = trace(h, stability, progress)
    ds = frc_dataset(system, branch, problem.basis.samples, width or 0.0)
    ds.attrs.update({k: (json.dumps(v) if isinstance(v, list) else v) for k, v in control.items()})
    return FrequencyResponse(branch, ds, contact_smoothing if width else 0.0, time.perf_counter() - t0, problem)


def branch_truncation_residual(system: MechanicalSystem, elements, samples, branch: HBBranch, harmonics: int) -> float:
    """Largest scaled HB residual, at ``harmonics``, of the branch's solutions padded with zero
    harmonics: how far the neglected harmonics are from balance anywhere along the branch
    (:func:`hbtool.solvers.hb.convergence.truncation_residual` at every point).

    Examples
    --------
    >>> from hbtool.analysis.frc import branch_truncation_residual
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> from hbtool.solvers.hb.continuation import FrequencyParameter, continue_periodic
    >>> from hbtool.solvers.hb.guess import linear_guess
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 0.5),),
    ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
    >>> def branch_at(h):
    ...     problem = HBProblem(duffing, harmonics=h)
    ...     return continue_periodic(FrequencyParameter(problem), linear_guess(problem, 0.5), 0.5, 0.7,
    ...                              stability=False)
    >>> # H = 1 leaves the third harmonic out of balance; H = 3 passes the 1e-3 test at H = 5
    >>> f"{branch_truncation_residual(duffing, None, None, branch_at(1), 3):.1e}"
    '1.0e-02'
    >>> f"{branch_truncation_residual(duffing, None, None, branch_at(3), 5):.1e}"
    '1.3e-04'
    """
    finer = HBProblem(system, harmonics, samples, elements=elements)
    return max((truncation_residual(finer, c, w) for c, w in zip(branch.coefficients, branch.omega)), default=0.0)


def _converge_harmonics(system: MechanicalSystem, elements, samples, trace) -> ConvergenceResult:
    """Trace at the levels of :data:`HARMONIC_LEVELS` (without stability) until a level's branch
    satisfies the next level's equations to :data:`H_RTOL` at every point (the generic level
    loop of :func:`hbtool.solvers.hb.convergence.converge_levels`; the accepted level is the
    last one of a settled study)."""
    following = dict(zip(HARMONIC_LEVELS[:-1], HARMONIC_LEVELS[1:]))

    def solve(h: int, previous) -> HBBranch:
        return trace(h, False)[1]

    def outputs(branch: HBBranch) -> dict[str, float]:
        h = branch.harmonics
        return {"truncation_residual": branch_truncation_residual(system, elements, samples, branch, following[h])}

    def settled(new: dict, old) -> tuple[bool, float]:
        return new["truncation_residual"] < H_RTOL, new["truncation_residual"]

    return converge_levels(HARMONIC_LEVELS[:-1], solve, outputs, settled)


def dof_statistics(branch: HBBranch, samples: int) -> dict[str, np.ndarray]:
    """First-harmonic amplitude, max, min and mean of every coordinate, shapes (n_points, n).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.analysis.frc import dof_statistics
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> from hbtool.solvers.hb.continuation import FrequencyParameter, continue_periodic
    >>> from hbtool.solvers.hb.guess import linear_guess
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[4.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.5], [[1.0]], [[0.0]]))
    >>> problem = HBProblem(osc, harmonics=1)
    >>> branch = continue_periodic(FrequencyParameter(problem), linear_guess(problem, 1.0), 1.0, 1.2, stability=False)
    >>> st = dof_statistics(branch, 64)
    >>> st["amplitude_h1"].shape, round(float(st["amplitude_h1"][0, 0]), 4), round(1 / abs(3 + 0.2j), 4)
    ((..., 1), 0.3326, 0.3326)
    >>> # mean 0.5 / 4; (max - min) / 2 from 64 samples of the orbit
    >>> round(float(st["mean"][0, 0]), 6), round(float(st["max"][0, 0] - st["min"][0, 0]) / 2, 4)
    (0.125, 0.3324)
    """
    basis = HarmonicBasis(branch.harmonics, max(samples, 2 * branch.harmonics + 1))
    c = branch.coefficients
    if c.shape[0] == 0:
        z = np.zeros((0, c.shape[1]))
        return {"amplitude_h1": z, "max": z, "min": z, "mean": z}
    # the fundamental of a period-nu orbit is harmonic nu of the basis
    k = branch.subharmonic
    amp = np.hypot(c[:, :, 2 * k - 1], c[:, :, 2 * k])
    x = basis.synthesize(c)
    return {"amplitude_h1": amp, "max": x.max(axis=-1), "min": x.min(axis=-1), "mean": c[:, :, 0]}


def frc_dataset(system: MechanicalSystem, branch: HBBranch, samples: int, smoothing_width: float) -> xr.Dataset:
    """The branch as a Dataset with dims (point, dof).

    Examples
    --------
    >>> from hbtool.analysis.frc import frc_dataset
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> from hbtool.solvers.hb.continuation import FrequencyParameter, continue_periodic
    >>> from hbtool.solvers.hb.guess import linear_guess
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 0.5),),
    ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
    >>> problem = HBProblem(duffing, harmonics=3)
    >>> branch = continue_periodic(FrequencyParameter(problem), linear_guess(problem, 0.5), 0.5, 0.7)
    >>> ds = frc_dataset(duffing, branch, problem.samples, 0.0)
    >>> ds["dof"].values.tolist(), ds.attrs["harmonics"], ds.attrs["success"], bool(ds["stable"].all())
    (['q1'], 3, 1, True)
    >>> sorted(ds.data_vars)[:5]
    ['amplitude_h1', 'max', 'max_multiplier', 'mean', 'min']
    """
    st = dof_statistics(branch, samples)
    units = system.dof_units
    unit = units[0] if len(set(units)) == 1 else "coordinate units"
    res = branch.result
    variables = {
        name: (("point", "dof"), st[name], {"units": unit, "long_name": ln})
        for name, ln in (
            ("amplitude_h1", "amplitude of the excitation-frequency harmonic"),
            ("max", "maximum over one period"),
            ("min", "minimum over one period"),
            ("mean", "mean over one period"),
        )
    }
    variables["stable"] = (("point",), branch.stable, {"units": "1", "long_name": "stable (Hill's method)"})
    variables["max_multiplier"] = (
        ("point",),
        np.array([f.max_multiplier if f else np.nan for f in branch.floquet]),
        {"units": "1", "long_name": "largest Floquet multiplier modulus"},
    )
    variables["residual"] = (("point",), res.residual_norm, {"units": "1", "long_name": "scaled residual max-norm"})
    variables["newton_iterations"] = (
        ("point",),
        res.newton_iterations.astype(np.int32),
        {"units": "1", "long_name": "corrector iterations"},
    )
    specials = [
        {"kind": p.kind, "value": p.lam, "lo": p.bracket[0], "hi": p.bracket[1], "index": p.index}
        for p in branch.special_points
    ]
    return branch_dataset(
        "omega",
        branch.lam,
        "rad/s",
        "excitation angular frequency",
        res.arclength,
        variables,
        specials,
        coords={"dof": ("dof", list(system.dof_names), {"units": "1", "long_name": "coordinate"})},
        attrs={
            "status": res.status,
            "message": res.message,
            "success": res.success,
            "harmonics": branch.harmonics,
            "time_samples": branch.samples,
            "contact_smoothing_width": smoothing_width,
            "stability_method": "hill",
            "n_rejected_steps": res.n_rejected,
            "wall_time_s": res.wall_time_s,
        },
    )
