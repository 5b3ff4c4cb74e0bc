"""Small validators shared by the frozen model descriptions.

Each raises :class:`hbtool.exceptions.ModelError` with a one-line message that names
the field (its TOML-style path where known) and the bad value.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from hbtool.exceptions import ModelError


def finite(name: str, value: float) -> float:
    """Return ``value`` as float, or raise if it is not a finite real number.

    Examples
    --------
    >>> from hbtool.model.validate import finite
    >>> finite("driveline.inertia.flywheel", "0.138")
    0.138
    >>> finite("driveline.inertia.flywheel", float("nan"))
    Traceback (most recent call last):
    ...
    hbtool.exceptions.ModelError: driveline.inertia.flywheel must be finite, got nan
    """
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ModelError(f"{name} must be finite, got {value!r}")
    return x


def positive(name: str, value: float) -> float:
    """Return ``value`` as float, or raise unless it is finite and > 0.

    Examples
    --------
    >>> from hbtool.model.validate import positive
    >>> positive("rpm", 1800)
    1800.0
    >>> positive("rpm", 0)
    Traceback (most recent call last):
    ...
    hbtool.exceptions.ModelError: rpm must be > 0, got 0
    """
    x = finite(name, value)
    if x <= 0.0:
        raise ModelError(f"{name} must be > 0, got {value!r}")
    return x


def nonnegative(name: str, value: float) -> float:
    """Return ``value`` as float, or raise unless it is finite and >= 0.

    Examples
    --------
    >>> from hbtool.model.validate import nonnegative
    >>> nonnegative("driveline.mesh.backlash", 0)
    0.0
    """
    x = finite(name, value)
    if x < 0.0:
        raise ModelError(f"{name} must be >= 0, got {value!r}")
    return x


def sharpness(name: str, value: float) -> float:
    """A tanh sharpness: > 0, and ``inf`` is allowed (the exact, sharp law).

    Examples
    --------
    >>> from hbtool.model.validate import sharpness
    >>> sharpness("driveline.mesh.sharpness", "inf")
    inf
    """
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a number, got {value!r}") from None
    if math.isnan(x) or x <= 0.0:
        raise ModelError(f"{name} must be > 0 (inf for the sharp law), got {value!r}")
    return x


def float_tuple(name: str, values: Sequence[float]) -> tuple[float, ...]:
    """Return a tuple of finite floats, or raise naming the first bad entry.

    Examples
    --------
    >>> from hbtool.model.validate import float_tuple
    >>> float_tuple("engine.phases", [0, 1.5])
    (0.0, 1.5)
    """
    if isinstance(values, (str, bytes)) or not isinstance(values, Sequence):
        raise ModelError(f"{name} must be a list of numbers, got {values!r}")
    return tuple(finite(f"{name}[{i}]", v) for i, v in enumerate(values))


def choice(name: str, value: str, allowed: Sequence[str]) -> str:
    """Return ``value`` if it is one of ``allowed``, else raise listing the options.

    Examples
    --------
    >>> from hbtool.model.validate import choice
    >>> choice("driveline.mesh.law", "tanh", ("exact", "tanh"))
    'tanh'
    """
    if value not in allowed:
        raise ModelError(f"{name} must be one of {', '.join(map(repr, allowed))}; got {value!r}")
    return value
