"""hbtool: frequency-domain prediction of transmission gear rattle.

Layers (data flows one way): :mod:`hbtool.model` (physical descriptions and laws) ->
:mod:`hbtool.eom` (equations of motion: a generic mechanical system, the driveline built on
it) -> :mod:`hbtool.solvers` -> :mod:`hbtool.results` (xarray) -> :mod:`hbtool.plots` and
:mod:`hbtool.cli`.
"""

__version__ = "0.1.0"

from hbtool.config import load_vehicle  # noqa: E402
from hbtool.eom.driveline import driveline_model  # noqa: E402
from hbtool.exceptions import ConfigError, HBToolError, ModelError  # noqa: E402
from hbtool.model.backlash import mesh_force  # noqa: E402
from hbtool.model.clutch import clutch_torque  # noqa: E402

__all__ = [
    "__version__",
    "load_vehicle",
    "driveline_model",
    "clutch_torque",
    "mesh_force",
    "HBToolError",
    "ModelError",
    "ConfigError",
]
