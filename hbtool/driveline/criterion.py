"""The linear rattle criterion on the driveline: a case's criterion inputs, and the studies.

:func:`criterion_inputs` maps a :class:`~hbtool.model.vehicle.DrivelineCase` onto the named
6DOF parameters of the generic criterion (:mod:`hbtool.solvers.criterion`); the studies return
Datasets (files are written by the CLI and the study layer).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
import xarray as xr

from hbtool.exceptions import ModelError
from hbtool.model.vehicle import DrivelineCase, Vehicle
from hbtool.solvers.criterion.derivation import SIX_DOF_PARAMETERS
from hbtool.solvers.criterion.evaluation import (
    STUDY_PARAMETERS,
    CriterionInputs,
    CriterionOptions,
    check_parameter,
    criterion_boundaries,
    evaluate_criterion,
    margin_function,
    rattle_regions,
    with_parameter,
)
from hbtool.solvers.criterion.functions import criterion_functions

#: Ranges of the five studies run by :func:`criterion_studies` (see docs/criterion.md).
STUDY_RANGES: Mapping[str, tuple[float, float]] = MappingProxyType(
    {
        "rpm": (600.0, 6000.0),
        "clutch_stiffness": (10.0, 10000.0),
        "drag_ratio": (0.0, 60.0),
        "unloaded_inertia_ratio": (0.02, 2.0),
        "flywheel_inertia_ratio": (0.1, 20.0),
    }
)


def case_parameters(case: DrivelineCase) -> dict[str, float]:
    """The 6DOF parameters of a case (k_C: the driveline's linear clutch stiffness).

    Parameters
    ----------
    case : DrivelineCase

    Returns
    -------
    dict
        Keys :data:`SIX_DOF_PARAMETERS`, SI values.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.solvers.criterion.derivation import SIX_DOF_PARAMETERS
    >>> from hbtool.driveline.criterion import case_parameters
    >>> p = case_parameters(load_vehicle().case("A", "wot", 1800.0))
    >>> tuple(p) == SIX_DOF_PARAMETERS, p["T_M"], p["k_C"]
    (True, 168.9, 1838.0)
    """
    dl = case.driveline
    i, r, dr = dl.inertia, dl.radius, case.drags
    return {
        "I_f": i.flywheel,
        "I_h": i.clutch_hub,
        "I_ie": i.input_shaft,
        "I_ou": i.unloaded_gear,
        "I_OG": i.output_shaft,
        "I_VE2": i.vehicle,
        "R_ie": r.engaged_input,
        "R_oe": r.engaged_output,
        "R_iu": r.unloaded_input,
        "R_ou": r.unloaded_gear,
        "k_C": dl.clutch_stiffness,
        "k_i": dl.input_shaft_stiffness,
        "k_g": dl.mesh.stiffness,
        "k_VE2": dl.axle_stiffness,
        "T_M": case.torque.mean,
        "T_Di": dr.input_shaft,
        "T_Du": dr.unloaded_gear,
        "T_Do": dr.output_shaft,
        "T_DVE2": dr.vehicle,
    }


def mean_clutch_torque(case: DrivelineCase) -> float:
    """Mean torque carried by the clutch in the 5DOF model.

    Parameters
    ----------
    case : DrivelineCase

    Returns
    -------
    float
        [N m]: T_M less the flywheel's share of any net acceleration (exactly T_M when the
        drags balance the engine). It does not depend on the clutch stiffness.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.criterion import mean_clutch_torque
    >>> round(mean_clutch_torque(load_vehicle().case("A", "wot", 1800.0)), 6)
    168.9
    """
    p = case_parameters(case)
    return float(criterion_functions().clutch_torque_mean(*(p[n] for n in SIX_DOF_PARAMETERS)))


def effective_clutch_stiffness(case: DrivelineCase) -> tuple[float, str]:
    """Default effective clutch stiffness: the stage that the mean clutch torque sits in.

    Parameters
    ----------
    case : DrivelineCase

    Returns
    -------
    stiffness : float
        [N m/rad], from :meth:`ClutchDamper.mean_stage_stiffness`.
    source : str
        A sentence stating how it was obtained.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.criterion import effective_clutch_stiffness
    >>> effective_clutch_stiffness(load_vehicle().case("A", "wot", 1800.0))
    (1838.0, 'stage stiffness of clutch A at the mean clutch torque 168.90 N m (wot)')
    """
    t = mean_clutch_torque(case)
    k = case.clutch.mean_stage_stiffness(t)
    return k, (
        f"stage stiffness of clutch {case.clutch.name} at the mean clutch torque "
        f"{t:.2f} N m ({case.operating.condition})"
    )


def criterion_inputs(case: DrivelineCase, clutch_stiffness: float | None = None) -> CriterionInputs:
    """Criterion inputs of a case at its engine speed.

    Parameters
    ----------
    case : DrivelineCase
        Torque and drags are the condition's reference values (held across engine speed).
    clutch_stiffness : float, optional
        Effective clutch stiffness k_C [N m/rad], > 0; default :func:`effective_clutch_stiffness`.

    Returns
    -------
    CriterionInputs

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.criterion import criterion_inputs
    >>> case = load_vehicle().case("A", "wot", 1800.0)
    >>> criterion_inputs(case).clutch_stiffness_source
    'stage stiffness of clutch A at the mean clutch torque 168.90 N m (wot)'
    >>> inputs = criterion_inputs(case, clutch_stiffness=500.0)
    >>> inputs.values["k_C"], inputs.clutch_stiffness_source, round(float(inputs.firing_omega), 4)
    (500.0, 'given by the caller', 376.9911)
    """
    p = case_parameters(case)
    if clutch_stiffness is None:
        k, source = effective_clutch_stiffness(case)
    else:
        k = float(clutch_stiffness)
        if not (math.isfinite(k) and k > 0):
            raise ModelError(f"clutch stiffness must be > 0 N m/rad, got {clutch_stiffness!r}")
        source = "given by the caller"
    p["k_C"] = k
    return CriterionInputs(
        p,
        case.operating.firing_omega,
        case.torque.complex_amplitudes(),
        0.5 * case.driveline.mesh.backlash,
        source,
        case.operating.firing_order,
    )


def criterion_study(
    case: DrivelineCase,
    parameter: str,
    lo: float,
    hi: float,
    *,
    points: int = 801,
    clutch_stiffness: float | None = None,
    options: CriterionOptions = CriterionOptions(),
) -> xr.Dataset:
    """One parameter study: the criterion over [lo, hi] and its boundaries.

    Parameters
    ----------
    case : DrivelineCase
        Clutch, condition and the engine speed used when ``parameter`` is not ``"rpm"``.
    parameter : str
        A key of :data:`STUDY_PARAMETERS`.
    lo, hi : float
        Range (lo < hi), in the parameter's units (r/min, N m/rad or a multiple).
    points : int
        Grid points (linear spacing) for bracketing; boundaries are refined with brentq.
    clutch_stiffness : float, optional
        Effective clutch stiffness [N m/rad] for the studies that do not vary it; default
        :func:`effective_clutch_stiffness`.
    options : CriterionOptions

    Returns
    -------
    xarray.Dataset
        Along the parameter: ``d53_mean`` (d_M53t), ``d53_max``, ``d53_min``, ``d53_alt``
        (half the peak-to-peak of the alternating part), ``margin``, ``rattle`` (1/0); attrs:
        the boundaries, the rattle / no-rattle intervals (JSON lists of ``{"from", "to"}``), b/2, the
        clutch stiffness and its source, and the options.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.criterion import criterion_study
    >>> ds = criterion_study(load_vehicle().case("A", "wot", 1800.0), "rpm", 600.0, 6000.0, points=101)
    >>> ds.sizes["rpm"], sorted(ds.data_vars)[:4], ds.attrs["n_boundaries"]
    (101, ['clutch_torque_mean', 'd53_alt', 'd53_max', 'd53_mean'], 2)
    >>> ds.attrs["clutch_stiffness_N_m_per_rad"], int(ds["rattle"].sel(rpm=1800.0, method="nearest"))
    (1838.0, 1)
    """
    t0 = time.perf_counter()
    check_parameter(parameter, [lo, hi])
    if not lo < hi:
        raise ModelError(f"{parameter} range needs LO < HI, got {lo!r}:{hi!r}")
    if not isinstance(points, (int, np.integer)) or points < 3:
        raise ModelError(f"points must be an integer >= 3, got {points!r}")
    inputs = criterion_inputs(case, clutch_stiffness)
    grid = np.linspace(lo, hi, int(points))
    res = evaluate_criterion(with_parameter(inputs, parameter, grid), options)
    bounds, _ = criterion_boundaries(inputs, parameter, grid, options)
    margin_fn = margin_function(inputs, parameter, options)
    rattle, quiet = rattle_regions(lo, hi, bounds, lambda v: bool(margin_fn(v) <= 0))
    long_name, units = STUDY_PARAMETERS[parameter]
    ds = xr.Dataset(
        {
            "d53_mean": (
                parameter,
                res.d53_mean,
                {"long_name": "mean unloaded-mesh deflection from the backlash centre d_M53t", "units": "m"},
            ),
            "d53_max": (parameter, res.d53_max, {"long_name": "|d53|max", "units": "m"}),
            "d53_min": (parameter, res.d53_min, {"long_name": "|d53|min", "units": "m"}),
            "d53_alt": (
                parameter,
                0.5 * (res.d53_max - res.d53_min),
                {"long_name": "alternating amplitude of d53 (|d~_P53| for one harmonic)", "units": "m"},
            ),
            "margin": (parameter, res.margin, {"long_name": "|d53|min - b/2 (> 0: no impact predicted)", "units": "m"}),
            "rattle": (
                parameter,
                res.rattle.astype(np.int8),
                {"long_name": "impact predicted (1) or not (0)", "units": "1"},
            ),
            "clutch_torque_mean": (
                parameter,
                res.clutch_torque_mean,
                {"long_name": "mean clutch torque", "units": "N m"},
            ),
        },
        coords={parameter: (parameter, grid, {"long_name": long_name, "units": units})},
    )
    clutch_k = float(inputs.values["k_C"])
    ds.attrs.update(_study_attrs(case, parameter, bounds, rattle, quiet, inputs, clutch_k, options))
    ds.attrs["wall_time_s"] = time.perf_counter() - t0
    return ds


def _study_attrs(case, parameter, bounds, rattle, quiet, inputs, clutch_k, options) -> dict:
    def iv(items):
        return json.dumps([{"from": float(r["from"]), "to": float(r["to"])} for r in items])

    return {
        "title": f"5DOF linear rattle criterion vs {STUDY_PARAMETERS[parameter][0]}",
        "parameter": parameter,
        "boundaries": np.asarray(bounds, float) if bounds else "none",
        "n_boundaries": len(bounds),
        "rattle_intervals": iv(rattle),
        "no_rattle_intervals": iv(quiet),
        "half_backlash_m": float(inputs.half_backlash),
        "clutch": case.clutch.name,
        "condition": case.operating.condition,
        "rpm": float(case.operating.rpm) if parameter != "rpm" else "varied",
        "reference_rpm": float(case.operating.rpm),
        "clutch_stiffness_N_m_per_rad": clutch_k,
        "clutch_stiffness_source": inputs.clutch_stiffness_source
        if parameter != "clutch_stiffness"
        else f"varied (reference: {clutch_k:g} N m/rad, {inputs.clutch_stiffness_source})",
        "harmonics": int(options.harmonics),
        "damping_ratio": float(options.damping_ratio),
        "torque": "condition reference harmonics held across engine speed (first harmonic unless harmonics > 1)",
    }


def study_summary(ds: xr.Dataset) -> dict:
    """The CLI/JSON summary of a study Dataset.

    Parameters
    ----------
    ds : xarray.Dataset
        From :func:`criterion_study` (or read back from its NetCDF file).

    Returns
    -------
    dict
        ``{"parameter", "boundaries", "rattle", "no_rattle", "clutch_stiffness", "wall_time_s"}``.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.criterion import criterion_study, study_summary
    >>> ds = criterion_study(load_vehicle().case("A", "wot", 1800.0), "rpm", 600.0, 6000.0, points=101)
    >>> s = study_summary(ds)
    >>> s["parameter"], [round(b, 1) for b in s["boundaries"]], len(s["rattle"]), len(s["no_rattle"])
    ('rpm', [962.6, 2400.8], 1, 2)
    """

    b = ds.attrs["boundaries"]
    return {
        "parameter": ds.attrs["parameter"],
        "boundaries": [] if isinstance(b, str) else [float(x) for x in np.atleast_1d(b)],
        "rattle": json.loads(ds.attrs["rattle_intervals"]),
        "no_rattle": json.loads(ds.attrs["no_rattle_intervals"]),
        "clutch_stiffness": float(ds.attrs["clutch_stiffness_N_m_per_rad"]),
        "wall_time_s": float(ds.attrs["wall_time_s"]),
    }


def criterion_time_history(
    case: DrivelineCase,
    parameter: str,
    value: float,
    *,
    clutch_stiffness: float | None = None,
    options: CriterionOptions = CriterionOptions(),
    periods: float = 2.0,
    samples: int = 400,
) -> xr.Dataset:
    """The criterion's d53(t) at one parameter value (the paper's panels b and c).

    d53(t) = d_M53t + Re sum_i d~_P53,i exp(i i w_p t) over ``periods`` firing periods.

    Parameters
    ----------
    case : DrivelineCase
    parameter : str
        A key of :data:`STUDY_PARAMETERS`.
    value : float
        The parameter value.
    clutch_stiffness : float, optional
        As for :func:`criterion_study`.
    options : CriterionOptions
    periods : float
        Length in firing periods.
    samples : int
        Time samples.

    Returns
    -------
    xarray.Dataset
        ``d53`` [m] vs ``time`` [s]; attrs: b/2, margin, rattle, the parameter and its value.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.criterion import criterion_time_history
    >>> hist = criterion_time_history(load_vehicle().case("A", "wot", 1800.0), "rpm", 1800.0, samples=100)
    >>> hist["d53"].shape, hist.attrs["rattle"], round(hist.attrs["firing_frequency_hz"], 6)
    ((100,), 1, 60.0)
    """
    inp = with_parameter(criterion_inputs(case, clutch_stiffness), parameter, np.asarray(float(value)))
    res = evaluate_criterion(inp, options)
    w = float(np.asarray(inp.firing_omega))
    t = np.linspace(0.0, periods * 2.0 * np.pi / w, int(samples))
    k = np.arange(1, options.harmonics + 1)
    alt = (res.d_alt[..., :, 2][..., None] * np.exp(1j * np.outer(k, w * t))).real.sum(axis=-2)
    d53 = float(res.d53_mean) + alt
    long_name, units = STUDY_PARAMETERS[parameter]
    ds = xr.Dataset(
        {"d53": ("time", d53, {"long_name": "unloaded-mesh deflection d53 from the backlash centre", "units": "m"})},
        coords={"time": ("time", t, {"long_name": "time", "units": "s"})},
    )
    ds.attrs.update(
        {
            "parameter": parameter,
            "parameter_long_name": long_name,
            "parameter_units": units,
            "value": float(value),
            "half_backlash_m": res.half_backlash,
            "d53_mean_m": float(res.d53_mean),
            "d53_max_m": float(res.d53_max),
            "d53_min_m": float(res.d53_min),
            "margin_m": float(res.margin),
            "rattle": int(bool(res.rattle)),
            "firing_frequency_hz": w / (2 * np.pi),
            "clutch_stiffness_N_m_per_rad": float(inp.values["k_C"])
            if parameter != "clutch_stiffness"
            else float(value),
        }
    )
    return ds


def study_reference(ds: xr.Dataset) -> float:
    """The design point of a study.

    Parameters
    ----------
    ds : xarray.Dataset
        From :func:`criterion_study`.

    Returns
    -------
    float
        The case's engine speed [r/min], the effective clutch stiffness of the case
        [N m/rad], or 1 for the multiples.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.criterion import criterion_study, study_reference
    >>> case = load_vehicle().case("A", "wot", 1800.0)
    >>> study_reference(criterion_study(case, "rpm", 600.0, 6000.0, points=21))
    1800.0
    >>> study_reference(criterion_study(case, "drag_ratio", 0.0, 60.0, points=21))
    1.0
    """
    par = ds.attrs["parameter"]
    if par == "rpm":
        return float(ds.attrs["reference_rpm"])
    if par == "clutch_stiffness":
        return float(ds.attrs["clutch_stiffness_N_m_per_rad"])
    return 1.0


def default_time_history_values(ds: xr.Dataset) -> list[float]:
    """Two parameter values to show as time histories.

    Parameters
    ----------
    ds : xarray.Dataset
        From :func:`criterion_study`.

    Returns
    -------
    list of float
        The middles of the widest rattle and the widest no-rattle interval, ascending (an end
        of the range stands in for a kind that is absent).

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.criterion import criterion_study, default_time_history_values
    >>> ds = criterion_study(load_vehicle().case("A", "wot", 1800.0), "rpm", 600.0, 6000.0, points=101)
    >>> [round(v, 1) for v in default_time_history_values(ds)]   # mid rattle band, mid of 2400-6000 r/min
    [1681.7, 4200.4]
    """
    s = study_summary(ds)
    out = []
    for kind in ("rattle", "no_rattle"):
        if s[kind]:
            r = max(s[kind], key=lambda r: r["to"] - r["from"])
            out.append(0.5 * (r["from"] + r["to"]))
    x = ds[ds.attrs["parameter"]].values
    for v in (float(x[0]), float(x[-1])):
        if len(out) < 2:
            out.append(v)
    return sorted(out)


@dataclass(frozen=True, eq=False)
class CriterionStudy:
    """One study of :func:`criterion_studies`: the criterion along a parameter and the time
    histories of its figure.

    Attributes
    ----------
    parameter : str
    dataset : xarray.Dataset
        :func:`criterion_study`.
    time_histories : tuple of xarray.Dataset
        :func:`criterion_time_history` at ``time_history_values``.
    time_history_values : tuple of float
    reference : float
        The design point (:func:`study_reference`).
    """

    parameter: str
    dataset: xr.Dataset
    time_histories: tuple[xr.Dataset, ...]
    time_history_values: tuple[float, ...]
    reference: float

    @property
    def summary(self) -> dict:
        """:func:`study_summary` of the dataset."""
        return study_summary(self.dataset)


def criterion_studies(
    vehicle: Vehicle,
    *,
    clutch: str = "A",
    condition: str = "wot",
    rpm: float = 1800.0,
    clutch_stiffness: float | None = None,
    options: CriterionOptions = CriterionOptions(),
    ranges: Mapping[str, tuple[float, float]] = STUDY_RANGES,
    points: int = 801,
) -> list[CriterionStudy]:
    """Run the parameter studies of the main study (default: the five of :data:`STUDY_RANGES`).

    Parameters
    ----------
    vehicle : Vehicle
    clutch, condition : str
        The case (default: clutch A under WOT).
    rpm : float
        Engine speed [r/min] of the studies that do not vary it.
    clutch_stiffness : float, optional
        Effective clutch stiffness [N m/rad]; default the stage of the mean clutch torque.
    options : CriterionOptions
    ranges : mapping
        Parameter -> (lo, hi); default :data:`STUDY_RANGES`.
    points : int
        Grid points per study.

    Returns
    -------
    list of CriterionStudy

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.criterion import criterion_studies
    >>> [st] = criterion_studies(load_vehicle(), ranges={"rpm": (600.0, 6000.0)}, points=21)
    >>> st.parameter, [round(b, 1) for b in st.summary["boundaries"]], len(st.time_histories)
    ('rpm', [962.6, 2400.8], 2)
    """
    case = vehicle.case(clutch, condition, rpm)
    out = []
    for parameter, (lo, hi) in ranges.items():
        ds = criterion_study(case, parameter, lo, hi, points=points, clutch_stiffness=clutch_stiffness, options=options)
        at = tuple(default_time_history_values(ds))
        hist = tuple(
            criterion_time_history(case, parameter, v, clutch_stiffness=clutch_stiffness, options=options) for v in at
        )
        out.append(CriterionStudy(parameter, ds, hist, at, study_reference(ds)))
    return out
