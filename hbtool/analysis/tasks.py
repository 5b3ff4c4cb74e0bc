"""Module-level task functions for :mod:`hbtool.analysis.batch` (picklable by reference).

Each takes a configuration dictionary (so that the case's full description is its cache key)
and returns an xarray Dataset.
"""

from __future__ import annotations

import numpy as np
import xarray as xr


def modes_task(config: dict, fail: bool = False) -> xr.Dataset:
    """Natural frequencies and damping ratios of the linear driveline of ``config``.

    Parameters
    ----------
    config : dict
        A full configuration dictionary (see :func:`hbtool.config.load_config`).
    fail : bool
        Raise on purpose (to exercise failure handling).
    """
    from hbtool.config import vehicle_from_config
    from hbtool.solvers.linear import driveline_modes

    if fail:
        raise RuntimeError("failing on purpose")
    v = vehicle_from_config(config)
    res = driveline_modes(v.driveline, v.damping)
    mode = np.arange(1, res.frequencies_hz.size + 1)
    return xr.Dataset(
        {"natural_frequency": (("mode",), res.frequencies_hz, {"units": "Hz", "long_name": "natural frequency"}),
         "damping_ratio": (("mode",), res.damping_ratios, {"units": "1", "long_name": "modal damping ratio"})},
        coords={"mode": ("mode", mode, {"units": "1", "long_name": "flexible mode number"})},
    )
