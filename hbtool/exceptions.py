"""Exceptions of hbtool.

Bad *input* raises; numerical failure never does (solvers return a result whose
``status``/``message`` say what failed). The classes subclass builtins so callers can
catch either the hbtool class or the builtin one.
"""

from __future__ import annotations


class HBToolError(Exception):
    """Base class of every hbtool exception.

    Examples
    --------
    >>> from hbtool.exceptions import ConfigError, HBToolError, ModelError
    >>> issubclass(ModelError, HBToolError), issubclass(ConfigError, ModelError)
    (True, True)
    """


class ModelError(HBToolError, ValueError):
    """A model description, an operating condition or a solver option is invalid.

    The message names the offending field and its value.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> try:
    ...     load_vehicle().case("B", "wot", -5.0)
    ... except ValueError as exc:
    ...     print(type(exc).__name__)
    ModelError
    """


class ConfigError(ModelError):
    """A configuration file or a ``--set`` override is malformed or names an unknown key.

    Examples
    --------
    >>> from hbtool.config import apply_override, default_config
    >>> try:
    ...     apply_override(default_config(), "driveline.inertia.flywhel=0.2")
    ... except ValueError as exc:
    ...     print(type(exc).__name__, exc)
    ConfigError unknown config key 'driveline.inertia.flywhel' in --set 'driveline.inertia.flywhel=0.2'
    """
