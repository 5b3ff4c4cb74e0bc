"""Generic MDOF problems from TOML (``hbtool frc PROBLEM.toml``).

Schema::

    [system]
    mass = [[1.0, 0.0], [0.0, 1.0]]          # n x n
    damping = [[0.03, -0.03], [-0.03, 0.06]]
    stiffness = [[1.0, -1.0], [-1.0, 2.0]]
    dof_names = ["q1", "q2"]                  # optional

    [[nonlinearity]]                           # repeatable; acts on z = direction . q
    type = "unilateral_spring"                 # cubic_spring | unilateral_spring | backlash | tanh_friction
    direction = [1.0, 0.0]
    stiffness = 100.0
    gap = 1.0

    [forcing]
    cos = [0.0, 0.1]                           # amplitude of cos(w t) per DOF
    sin = [0.0, 0.0]                           # optional
    mean = [0.0, 0.0]                          # optional static force

    [continuation]
    omega_start = 0.8
    omega_end = 0.5
    harmonics = 21                             # optional: convergence control when omitted
    time_samples = 1024                        # optional

Every problem (unknown keys, wrong shapes, bad values) is collected and reported at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hbtool.eom.elements import Backlash, CubicSpring, TanhFriction, UnilateralSpring
from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
from hbtool.exceptions import ConfigError, ModelError

ELEMENT_TYPES = {
    "cubic_spring": (CubicSpring, ("coefficient",)),
    "unilateral_spring": (UnilateralSpring, ("stiffness", "gap")),
    "backlash": (Backlash, ("stiffness", "gap")),
    "tanh_friction": (TanhFriction, ("force", "eps")),
}
SECTIONS = {
    "system": {"mass", "damping", "stiffness", "dof_names"},
    "forcing": {"cos", "sin", "mean"},
    "continuation": {"omega_start", "omega_end", "harmonics", "time_samples"},
}


@dataclass(frozen=True)
class FrequencySweep:
    """Continuation range and discretisation of a generic problem.

    Attributes
    ----------
    omega_start, omega_end : float
        Excitation angular frequencies [rad/s] (any order), > 0.
    harmonics : int or None
        H; None asks for convergence control.
    time_samples : int or None
        AFT samples N; None for the default rule.

    Examples
    --------
    >>> from hbtool.config.problem import FrequencySweep
    >>> sweep = FrequencySweep(omega_start=0.8, omega_end=0.5)
    >>> sweep.harmonics is None, sweep.time_samples is None
    (True, True)
    """

    omega_start: float
    omega_end: float
    harmonics: int | None = None
    time_samples: int | None = None


def _matrix(errors: list[str], where: str, value: Any, n: int | None) -> np.ndarray | None:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        errors.append(f"{where} must be a numeric matrix (list of rows)")
        return None
    if a.ndim != 2 or a.shape[0] != a.shape[1] or (n is not None and a.shape[0] != n):
        errors.append(f"{where} must be {'n x n' if n is None else f'{n} x {n}'}, got shape {a.shape}")
        return None
    if not np.all(np.isfinite(a)):
        errors.append(f"{where} has non-finite entries")
        return None
    return a


def _vector(errors: list[str], where: str, value: Any, n: int) -> np.ndarray | None:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        errors.append(f"{where} must be a list of {n} numbers")
        return None
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        errors.append(f"{where} must be a list of {n} finite numbers, got {value!r}")
        return None
    return a


def _names(errors: list[str], value: Any, n: int | None) -> tuple[str, ...]:
    """system.dof_names: a list of n distinct strings (default q1..qn)."""
    if n is None:
        return ()
    if value is None:
        return tuple(f"q{i + 1}" for i in range(n))
    if not (isinstance(value, list) and len(value) == n and all(isinstance(v, str) and v for v in value)) or len(
        set(value)
    ) != len(value):
        errors.append(f"system.dof_names must be a list of {n} distinct names, got {value!r}")
        return tuple(f"q{i + 1}" for i in range(n))
    return tuple(value)


def problem_from_dict(data: dict[str, Any]) -> tuple[MechanicalSystem, FrequencySweep]:
    """Build and validate a generic problem; raises one ConfigError listing every problem.

    Examples
    --------
    >>> from hbtool.config.problem import problem_from_dict
    >>> data = {
    ...     "system": {"mass": [[1.0]], "damping": [[0.02]], "stiffness": [[1.0]]},
    ...     "nonlinearity": [{"type": "cubic_spring", "direction": [1.0], "coefficient": 0.5}],
    ...     "forcing": {"cos": [0.1]},
    ...     "continuation": {"omega_start": 0.5, "omega_end": 2.0, "harmonics": 5},
    ... }
    >>> system, sweep = problem_from_dict(data)
    >>> system.n_dof, [e.name for e in system.elements], sweep.harmonics
    (1, ['cubic_spring_0'], 5)
    >>> problem_from_dict({"system": {"mass": [[1.0]]},
    ...                    "continuation": {"omega_start": 1.0, "omega_end": 1.0}})
    Traceback (most recent call last):
    ...
    hbtool.exceptions.ConfigError: invalid problem: missing system.stiffness; continuation.omega_start/omega_end ...
    """
    errors: list[str] = []
    for key in data:
        if key not in SECTIONS and key != "nonlinearity":
            errors.append(f"unknown section [{key}]")
    for sec, allowed in SECTIONS.items():
        if not isinstance(data.get(sec, {}), dict):
            errors.append(f"[{sec}] must be a table, got {data[sec]!r}")
            data = {**data, sec: {}}
        for key in data.get(sec, {}):
            if key not in allowed:
                errors.append(f"unknown key {sec}.{key}")
    nonlin = data.get("nonlinearity", [])
    if not (isinstance(nonlin, list) and all(isinstance(el, dict) for el in nonlin)):
        errors.append(
            f"nonlinearity must be an array of tables ([[nonlinearity]], one per element), got {type(nonlin).__name__}"
        )
        nonlin = []
    sysd = data.get("system", {})
    m = _matrix(errors, "system.mass", sysd.get("mass"), None) if "mass" in sysd else None
    if "mass" not in sysd:
        errors.append("missing system.mass")
    n = m.shape[0] if m is not None else None
    c = _matrix(errors, "system.damping", sysd.get("damping", np.zeros((n or 1, n or 1)).tolist()), n)
    k = _matrix(errors, "system.stiffness", sysd.get("stiffness"), n) if "stiffness" in sysd else None
    if "stiffness" not in sysd:
        errors.append("missing system.stiffness")
    elements = []
    for i, el in enumerate(nonlin):
        where = f"nonlinearity[{i}]"
        kind = el.get("type")
        if kind not in ELEMENT_TYPES:
            errors.append(f"{where}.type must be one of {', '.join(ELEMENT_TYPES)}, got {kind!r}")
            continue
        cls, keys = ELEMENT_TYPES[kind]
        for key in el:
            if key not in (*keys, "type", "direction"):
                errors.append(f"unknown key {where}.{key} (a {kind} takes {', '.join(keys)}, direction)")
        missing = [key for key in (*keys, "direction") if key not in el]
        if missing:
            errors.append(f"{where} ({kind}) is missing {', '.join(missing)}")
            continue
        if n is None:
            continue
        w = _vector(errors, f"{where}.direction", el["direction"], n)
        if w is None:
            continue
        try:
            elements.append(cls(w, *(el[key] for key in keys), name=f"{kind}_{i}"))
        except ModelError as exc:
            errors.append(f"{where}: {exc}")
    fd = data.get("forcing", {})
    exc = None
    if n is not None:
        vecs = {key: _vector(errors, f"forcing.{key}", fd.get(key, [0.0] * n), n) for key in ("cos", "sin", "mean")}
        if all(v is not None for v in vecs.values()):
            exc = HarmonicExcitation(vecs["mean"], vecs["cos"][None, :], vecs["sin"][None, :])
    cd = data.get("continuation", {})
    sweep = None
    try:
        w0, w1 = float(cd["omega_start"]), float(cd["omega_end"])
        if not (math.isfinite(w0) and math.isfinite(w1) and w0 > 0 and w1 > 0 and w0 != w1):
            errors.append(f"continuation.omega_start/omega_end must be distinct and > 0, got {w0}, {w1}")
        h = cd.get("harmonics")
        nt = cd.get("time_samples")
        for key, val in (("harmonics", h), ("time_samples", nt)):
            if val is not None and (isinstance(val, bool) or not isinstance(val, int) or val < 1):
                errors.append(f"continuation.{key} must be a positive integer, got {val!r}")
        sweep = FrequencySweep(w0, w1, h, nt)
    except KeyError as missing:
        errors.append(f"missing continuation.{missing.args[0]}")
    except (TypeError, ValueError):
        errors.append("continuation.omega_start and omega_end must be numbers")
    names = _names(errors, sysd.get("dof_names"), n)
    system = None
    if not errors and m is not None and k is not None and exc is not None:
        try:
            system = MechanicalSystem(m, c, k, tuple(elements), exc, dof_names=names)
        except ModelError as err:
            errors.append(str(err))
    if errors:
        raise ConfigError("invalid problem: " + "; ".join(errors))
    return system, sweep


def load_problem(path: str | Path) -> tuple[MechanicalSystem, FrequencySweep]:
    """Read a generic problem TOML file (see the module docstring).

    Returns
    -------
    system : MechanicalSystem
    sweep : FrequencySweep

    Examples
    --------
    >>> import os, tempfile
    >>> from hbtool.config import dumps_toml
    >>> from hbtool.config.problem import load_problem
    >>> problem = {"system": {"mass": [[1.0]], "stiffness": [[1.0]]}, "forcing": {"cos": [0.1]},
    ...            "continuation": {"omega_start": 0.5, "omega_end": 2.0}}
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = os.path.join(tmp, "problem.toml")
    ...     with open(path, "w") as fh:
    ...         _ = fh.write(dumps_toml(problem))
    ...     system, sweep = load_problem(path)
    >>> system.dof_names, system.excitation.cos.tolist(), (sweep.omega_start, sweep.omega_end)
    (('q1',), [[0.1]], (0.5, 2.0))
    """
    from hbtool.config import read_toml

    data = read_toml(path, "problem file")
    try:
        return problem_from_dict(data)
    except ModelError as exc:
        raise type(exc)(f"problem file {str(path)!r}: {exc}") from None
