"""Exceptions of hbtool.

Bad *input* raises; numerical failure never does (solvers return a result whose
``status``/``message`` say what failed). The classes subclass builtins so callers can
catch either the hbtool class or the builtin one.
"""

from __future__ import annotations


class HBToolError(Exception):
    """Base class of every hbtool exception."""


class ModelError(HBToolError, ValueError):
    """A model description, an operating condition or a solver option is invalid.

    The message names the offending field and its value.
    """


class ConfigError(ModelError):
    """A configuration file or a ``--set`` override is malformed or names an unknown key."""
