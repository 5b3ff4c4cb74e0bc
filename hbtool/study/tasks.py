"""Module-level task functions for :mod:`hbtool.study.batch` (picklable by reference).

Each takes a configuration dictionary (so that the case's full description is its cache key)
and returns an xarray Dataset.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from hbtool.study.batch import Task
from hbtool.study.spec import SWEEP_KEYS, Study


def modes_task(config: dict, fail: bool = False) -> xr.Dataset:
    """Natural frequencies and damping ratios of the linear driveline of ``config``.

    Parameters
    ----------
    config : dict
        A full configuration dictionary (see :func:`hbtool.config.load_config`).
    fail : bool
        Raise on purpose (to exercise failure handling).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.study.tasks import modes_task
    >>> from hbtool.config import default_config
    >>> ds = modes_task(default_config())
    >>> ds.sizes["mode"], np.round(ds["natural_frequency"].values, 1).tolist(), ds["natural_frequency"].attrs["units"]
    (5, [7.6, 60.6, 272.8, 1846.5, 4487.1], 'Hz')
    """
    from hbtool.config import vehicle_from_config
    from hbtool.driveline.linear import driveline_modes

    if fail:
        raise RuntimeError("failing on purpose")
    v = vehicle_from_config(config)
    res = driveline_modes(v.driveline, v.damping)
    mode = np.arange(1, res.frequencies_hz.size + 1)
    return xr.Dataset(
        {
            "natural_frequency": (("mode",), res.frequencies_hz, {"units": "Hz", "long_name": "natural frequency"}),
            "damping_ratio": (("mode",), res.damping_ratios, {"units": "1", "long_name": "modal damping ratio"}),
        },
        coords={"mode": ("mode", mode, {"units": "1", "long_name": "flexible mode number"})},
    )


def sweep_task(
    config: dict,
    clutch: str,
    condition: str,
    rpm_start: float,
    rpm_end: float,
    options: dict | None = None,
    labels: dict | None = None,
) -> xr.Dataset:
    """Engine-speed sweep of one case (the dataset of :func:`hbtool.analysis.sweep.sweep_case`).

    Parameters
    ----------
    config : dict
        Full configuration dictionary of the vehicle.
    clutch, condition : str
    rpm_start, rpm_end : float
        Engine-speed range [r/min].
    options : dict, optional
        A ``[sweep]`` table (see :meth:`hbtool.analysis.sweep.SweepOptions.from_table`).
    labels : dict, optional
        Extra dataset attributes.

    A sweep that stops early returns its points with its ``status`` (``partial``, ``timeout``); only bad input
    raises (and is recorded as the task's error by the batch runner). ``solver = "exact"`` in
    ``options`` runs :func:`hbtool.analysis.sweep.exact.exact_case_sweep` instead of HB.

    Examples
    --------
    >>> from hbtool.study.tasks import sweep_task
    >>> from hbtool.config import default_config
    >>> # a short, coarse sweep (H = 12, no convergence check in H) of clutch B under WOT
    >>> ds = sweep_task(default_config(), "B", "wot", 1800.0, 1850.0,
    ...                 options={"harmonics": 12, "check_points": 0, "stability_harmonics": 4})
    >>> ds.attrs["status"], ds.attrs["clutch"], ds.attrs["condition"], ds["mesh"].values.tolist()
    ('complete', 'B', 'wot', ['engaged', 'unloaded'])
    >>> round(float(ds["rpm"].min()), 6), round(float(ds["rpm"].max()), 6), int(ds["impact"].max())   # no impacts
    (1800.0, 1850.0, 0)
    """
    from hbtool.analysis.sweep import SweepOptions, sweep_case
    from hbtool.analysis.sweep.exact import exact_case_sweep
    from hbtool.config import vehicle_from_config

    case = vehicle_from_config(config).case(clutch, condition, float(rpm_start))
    opt = SweepOptions.from_table(options or {})
    tags = {"clutch": clutch, "condition": condition, **(labels or {})}
    if opt.solver == "exact":
        return exact_case_sweep(case, float(rpm_start), float(rpm_end), opt, tags)
    return sweep_case(case, float(rpm_start), float(rpm_end), opt, labels=tags).dataset


def study_tasks(study: Study) -> list[Task]:
    """One batch task per case; the key is the case's full configuration and sweep options.

    Examples
    --------
    >>> from hbtool.study.spec import parse_study
    >>> from hbtool.study.tasks import study_tasks
    >>> s = parse_study({"variant": [{"name": "A", "clutch": "A"}, {"name": "B", "clutch": "B"}]})
    >>> tasks = study_tasks(s)
    >>> [t.name for t in tasks], len({t.key for t in tasks}), tasks[0].kwargs["options"]["harmonics"]
    (['A/wot', 'A/coast', 'B/wot', 'B/coast'], 4, 128)
    """
    from hbtool.study.tasks import sweep_task

    # every option spelled out (defaults included), so that the key changes with them
    opt = study.sweep_options()
    options = {k: getattr(opt, k) for k in SWEEP_KEYS}
    return [
        Task(
            c.name,
            sweep_task,
            {
                "config": c.config,
                "clutch": c.clutch,
                "condition": c.condition,
                "rpm_start": study.rpm[0],
                "rpm_end": study.rpm[1],
                "options": options,
                "labels": {"variant": c.variant},
            },
        )
        for c in study.cases
    ]
