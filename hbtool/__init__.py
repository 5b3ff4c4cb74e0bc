"""hbtool: frequency-domain prediction of transmission gear rattle.

Layers (data flows one way): :mod:`hbtool.model` (physical descriptions and laws) ->
:mod:`hbtool.eom` (equations of motion: a generic mechanical system, the driveline built on
it) -> :mod:`hbtool.solvers` (generic: harmonic balance, continuation, stability, time
domain, linear analysis, the linear rattle criterion) -> :mod:`hbtool.driveline` (the
solvers applied to the driveline) -> :mod:`hbtool.analysis` (sweeps, maps, frequency
responses) -> :mod:`hbtool.results` (xarray) -> :mod:`hbtool.plots`, :mod:`hbtool.study`
and :mod:`hbtool.cli` (the only layers that write files). Every result has ``success``,
``status`` (:class:`hbtool.status.Status`) and ``message``.

The main entry points are exported here (imported on first use, so ``import hbtool`` and
the command line stay fast)::

    import hbtool
    vehicle = hbtool.load_vehicle()                                  # the paper's vehicle
    res = hbtool.solve_case(vehicle.case("B", "wot", 1800.0))        # HB of one case
    sweep = hbtool.sweep_case(vehicle.case("B", "wot"), 1000, 4000)  # over engine speed
    run = hbtool.simulate_steady_state(system, omega)                # time-domain validator
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

#: Public name -> the module that defines it.
_EXPORTS = {
    # description and model
    "load_vehicle": "hbtool.config",
    "load_config": "hbtool.config",
    "load_problem": "hbtool.config.problem",
    "driveline_model": "hbtool.eom.driveline",
    "MechanicalSystem": "hbtool.eom.system",
    "HarmonicExcitation": "hbtool.eom.system",
    "clutch_torque": "hbtool.model.clutch",
    "mesh_force": "hbtool.model.backlash",
    # solve
    "HBOptions": "hbtool.solvers.hb.solve",
    "solve_periodic": "hbtool.solvers.hb.solve",
    "converge_harmonics": "hbtool.solvers.hb.convergence",
    "solve_case": "hbtool.driveline.hb",
    # continue
    "ContinuationOptions": "hbtool.solvers.continuation",
    "continue_branch": "hbtool.solvers.continuation",
    "FrequencyParameter": "hbtool.solvers.hb.continuation",
    "continue_periodic": "hbtool.solvers.hb.continuation",
    "frequency_response": "hbtool.analysis.frc",
    # sweep
    "SweepOptions": "hbtool.analysis.sweep",
    "sweep_case": "hbtool.analysis.sweep",
    "sweep_summary": "hbtool.analysis.sweep",
    # simulate
    "simulate_steady_state": "hbtool.solvers.timedomain",
    "validate_orbit": "hbtool.solvers.timedomain",
    # criterion
    "CriterionOptions": "hbtool.solvers.criterion.evaluation",
    "evaluate_criterion": "hbtool.solvers.criterion.evaluation",
    "criterion_inputs": "hbtool.driveline.criterion",
    "criterion_study": "hbtool.driveline.criterion",
    # study
    "load_study": "hbtool.study.spec",
    "run_study": "hbtool.study.run",
    "run_design_study": "hbtool.study.run",
    # outcomes and errors
    "Status": "hbtool.status",
    "HBToolError": "hbtool.exceptions",
    "ModelError": "hbtool.exceptions",
    "ConfigError": "hbtool.exceptions",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'hbtool' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # resolved once
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
