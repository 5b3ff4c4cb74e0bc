"""Configuration files (TOML) -> validated model descriptions.

The built-in default (``default.toml`` in this package, the paper's vehicle) is loaded by
the same loader as user files. A user file is merged over the default, so it may hold
only the keys it changes; ``--set key=value`` overrides are applied last. Keys are the
public interface: an unknown key is an error naming its dotted path.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from collections.abc import Callable, Iterable
from importlib import resources
from pathlib import Path
from typing import Any

from hbtool.exceptions import ConfigError, ModelError
from hbtool.model.backlash import GearMesh
from hbtool.model.clutch import ClutchDamper
from hbtool.model.drag import VehicleLoad
from hbtool.model.driveline import Driveline, GearRadii, Inertias
from hbtool.model.engine import EngineTorque, EngineTorqueMap, load_fraction
from hbtool.model.vehicle import Damping, Vehicle, build_conditions

__all__ = [
    "default_config_text",
    "default_config",
    "load_config",
    "load_vehicle",
    "vehicle_from_config",
    "apply_override",
    "dumps_toml",
]

CLUTCH_KEYS = (
    "stiffness",
    "hysteresis",
    "positive_angles",
    "negative_angles",
    "preload_positive",
    "preload_negative",
    "preload_angle",
    "stopper_positive",
    "stopper_negative",
    "stopper_stiffness",
    "hysteresis_law",
    "sharpness",
)
CLUTCH_REQUIRED = ("stiffness", "hysteresis", "positive_angles", "negative_angles")


def default_config_text() -> str:
    """The built-in configuration file (the paper's vehicle) as TOML text.

    Examples
    --------
    >>> from hbtool.config import default_config_text
    >>> text = default_config_text()
    >>> text.startswith("# hbtool built-in vehicle"), "[driveline.inertia]" in text
    (True, True)
    """
    return resources.files("hbtool.config").joinpath("default.toml").read_text(encoding="utf-8")


def default_config() -> dict[str, Any]:
    """The built-in configuration as a nested dictionary.

    Examples
    --------
    >>> from hbtool.config import default_config
    >>> cfg = default_config()
    >>> sorted(cfg)
    ['clutch', 'condition', 'damping', 'drag', 'driveline', 'engine']
    >>> cfg["engine"]
    {'cylinders': 4, 'strokes': 4}
    """
    return tomllib.loads(default_config_text())


def read_toml(path: str | Path, kind: str = "config file") -> dict[str, Any]:
    """The parsed TOML file; a missing, unreadable, binary, non-UTF-8 or malformed file (or a
    directory) is a :class:`ConfigError` naming ``kind`` and the file. A UTF-8 byte-order mark is
    accepted.

    Examples
    --------
    >>> import os, tempfile
    >>> from hbtool.config import dumps_toml, read_toml
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = os.path.join(tmp, "mine.toml")
    ...     with open(path, "w") as fh:
    ...         _ = fh.write(dumps_toml({"driveline": {"inertia": {"flywheel": 0.2}}}))
    ...     print(read_toml(path))
    {'driveline': {'inertia': {'flywheel': 0.2}}}
    >>> read_toml("no-such-file.toml")
    Traceback (most recent call last):
    ...
    hbtool.exceptions.ConfigError: config file 'no-such-file.toml' does not exist
    """
    p = Path(path)
    name = repr(str(p))
    if p.is_dir():
        raise ConfigError(f"{kind} {name} is a directory, not a TOML file")
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{kind} {name} does not exist") from None
    except OSError as exc:
        raise ConfigError(f"{kind} {name} cannot be read: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8-sig")  # a UTF-8 byte-order mark (some editors write one) is accepted
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{kind} {name} is not UTF-8 text (byte 0x{raw[exc.start]:02x} at position {exc.start}): "
            "is it a binary file?"
        ) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{kind} {name} is not valid TOML: {exc}") from None
    return data


def _merge(base: dict, extra: dict, where: str = "") -> dict:
    """Merge ``extra`` into a copy of ``base``; keys must exist in ``base`` (clutches excepted)."""
    out = copy.deepcopy(base)
    for key, value in extra.items():
        path = f"{where}.{key}" if where else key
        if where == "clutch":
            if not isinstance(value, dict):
                raise ConfigError(f"{path} must be a table of clutch keys")
            _check_clutch_keys(path, value)
            out[key] = {**out.get(key, {}), **value}
            continue
        if key not in out:
            raise ConfigError(f"unknown config key {path!r}")
        if isinstance(out[key], dict):
            if not isinstance(value, dict):
                raise ConfigError(f"{path} must be a table, got {value!r}")
            out[key] = _merge(out[key], value, path)
        else:
            out[key] = value
    return out


def _check_clutch_keys(path: str, table: dict) -> None:
    for k in table:
        if k not in CLUTCH_KEYS:
            raise ConfigError(f"unknown config key {path + '.' + k!r}; clutch keys are {', '.join(CLUTCH_KEYS)}")


_INDEXED = re.compile(r"^(?P<key>[A-Za-z0-9_]+)\[(?P<index>\d+)\]$")


def _parse_value(text: str) -> Any:
    """A ``--set`` value: a TOML literal (number, bool, string, array), else a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_override(config: dict[str, Any], assignment: str) -> dict[str, Any]:
    """Apply one ``key=value`` override (dotted TOML path) and return the new dictionary.

    The key must exist (for a clutch, any clutch key); ``key[i]`` sets one list entry.
    The value is read as a TOML literal: ``--set driveline.inertia.flywheel=0.2``,
    ``--set clutch.A.stiffness[3]=2000``, ``--set driveline.mesh.law=tanh``.

    Examples
    --------
    >>> cfg = apply_override(default_config(), "driveline.inertia.flywheel=0.2")
    >>> cfg["driveline"]["inertia"]["flywheel"]
    0.2
    """
    if "=" not in assignment:
        raise ConfigError(f"--set expects key=value, got {assignment!r}")
    key, text = (s.strip() for s in assignment.split("=", 1))
    parts = key.split(".")
    if not key or not all(parts):
        raise ConfigError(f"--set key {key!r} is not a dotted TOML path")
    out = copy.deepcopy(config)
    node = out
    for i, part in enumerate(parts[:-1]):
        if part not in node or not isinstance(node[part], dict):
            raise ConfigError(f"unknown config key {'.'.join(parts[: i + 1])!r} in --set {assignment!r}")
        node = node[part]
    last = parts[-1]
    m = _INDEXED.match(last)
    value = _parse_value(text)
    if m:
        name, index = m["key"], int(m["index"])
        if name not in node or not isinstance(node[name], list):
            raise ConfigError(f"{'.'.join(parts[:-1] + [name])!r} is not a list key (in --set {assignment!r})")
        if index >= len(node[name]):
            raise ConfigError(f"--set {assignment!r}: index {index} is beyond the {len(node[name])} entries")
        node[name][index] = value
        return out
    in_clutch = len(parts) == 3 and parts[0] == "clutch"
    if last not in node and not (in_clutch and last in CLUTCH_KEYS):
        raise ConfigError(f"unknown config key {key!r} in --set {assignment!r}")
    if isinstance(node.get(last), dict):
        raise ConfigError(f"{key!r} is a table; set one of its keys instead")
    node[last] = value
    return out


def load_config(path: str | Path | None = None, overrides: Iterable[str] = ()) -> dict[str, Any]:
    """The configuration dictionary: default, merged with ``path``, then ``overrides``.

    Examples
    --------
    >>> import os, tempfile
    >>> from hbtool.config import dumps_toml, load_config
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = os.path.join(tmp, "mine.toml")
    ...     with open(path, "w") as fh:
    ...         _ = fh.write(dumps_toml({"driveline": {"inertia": {"flywheel": 0.2}}}))
    ...     cfg = load_config(path, overrides=["engine.cylinders=6"])
    >>> inertia = cfg["driveline"]["inertia"]
    >>> inertia["flywheel"], inertia["vehicle"], cfg["engine"]["cylinders"]   # vehicle: the default
    (0.2, 3.28, 6)
    """
    cfg = default_config()
    if path is not None:
        cfg = _merge(cfg, read_toml(path))
    for item in overrides:
        cfg = apply_override(cfg, item)
    return cfg


def _get(table: dict, key: str, path: str) -> Any:
    if key not in table:
        raise ConfigError(f"missing config key {path}.{key}")
    return table[key]


def _number(value: Any, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{path} must be a number, got {value!r}")
    return float(value)


def _numbers(value: Any, path: str) -> tuple[float, ...]:
    if not isinstance(value, list):
        raise ConfigError(f"{path} must be a list of numbers, got {value!r}")
    return tuple(_number(x, f"{path}[{i}]") for i, x in enumerate(value))


def _integer(value: Any, path: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{path} must be an integer, got {value!r}")
    return value


def _engine_torque(table: dict, path: str) -> EngineTorque:
    return EngineTorque(
        _number(_get(table, "mean", path), f"{path}.mean"),
        _numbers(_get(table, "amplitudes", path), f"{path}.amplitudes"),
        _numbers(_get(table, "phases", path), f"{path}.phases"),
        path,
    )


def _bool(value: Any, path: str) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(f"{path} must be true or false, got {value!r}")
    return value


def _clutch(name: str, t: dict) -> ClutchDamper:
    path = f"clutch.{name}"
    _check_clutch_keys(path, t)
    for k in CLUTCH_REQUIRED:
        _get(t, k, path)
    kw: dict[str, Any] = {}
    for k, x in t.items():
        if k in ("stiffness", "hysteresis", "positive_angles", "negative_angles"):
            kw[k] = _numbers(x, f"{path}.{k}")
        elif k in ("stopper_positive", "stopper_negative"):
            kw[k] = _bool(x, f"{path}.{k}")
        elif k == "hysteresis_law":
            kw[k] = x
        else:
            kw[k] = _number(x, f"{path}.{k}")
    return ClutchDamper(name=name, **kw)


def _condition_args(cw: dict, cc: dict) -> tuple[tuple, tuple]:
    wot = (
        _number(cw["rpm"], "condition.wot.rpm"),
        _engine_torque(cw, "condition.wot").at_load(_wot_load(cw)),
        _bool(cw["stoppers"], "condition.wot.stoppers"),
    )
    coast = (
        _number(cc["idle"]["rpm"], "condition.coast.idle.rpm"),
        _engine_torque(cc["idle"], "condition.coast.idle"),
        _number(cc["drive"]["rpm"], "condition.coast.drive.rpm"),
        _engine_torque(cc["drive"], "condition.coast.drive"),
        _bool(cc["stoppers"], "condition.coast.stoppers"),
        cc["drag"],
    )
    return wot, coast


def _wot_load(cw: dict) -> float:
    """``condition.wot.load``: the fraction of full load (1 = the paper's WOT)."""
    return load_fraction("condition.wot.load", _number(cw.get("load", 1.0), "condition.wot.load"))


def _torque_map(table: dict, path: str) -> EngineTorqueMap | None:
    """The condition's torque map when ``torque = "map"``, else None."""
    source = table.get("torque", "constant")
    if source not in ("constant", "map"):
        raise ConfigError(f"{path}.torque must be 'constant' or 'map', got {source!r}")
    if source == "constant":
        return None
    m = table["map"]
    rows = {}
    for key in ("amplitudes", "phases"):
        if not isinstance(m[key], list) or not all(isinstance(r, list) for r in m[key]):
            raise ConfigError(f"{path}.map.{key} must be a list of rows (one per speed)")
        rows[key] = tuple(_numbers(r, f"{path}.map.{key}[{i}]") for i, r in enumerate(m[key]))
    return EngineTorqueMap(
        _numbers(m["rpm"], f"{path}.map.rpm"),
        _numbers(m["mean"], f"{path}.map.mean"),
        rows["amplitudes"],
        rows["phases"],
        f"{path}.map",
    )


def vehicle_from_config(cfg: dict[str, Any]) -> Vehicle:
    """Build and validate a :class:`~hbtool.model.vehicle.Vehicle` from a configuration dictionary.

    Raises
    ------
    ModelError
        Naming the first invalid field and its value.

    Examples
    --------
    >>> from hbtool.config import default_config, vehicle_from_config
    >>> cfg = default_config()
    >>> sorted(vehicle_from_config(cfg).clutches)
    ['A', 'B', 'C']
    >>> cfg["driveline"]["inertia"]["flywheel"] = -1.0
    >>> vehicle_from_config(cfg)
    Traceback (most recent call last):
    ...
    hbtool.exceptions.ModelError: driveline.inertia.flywheel must be > 0, got -1.0
    """
    d = cfg["driveline"]
    inertia = Inertias(**{k: _number(x, f"driveline.inertia.{k}") for k, x in d["inertia"].items()})
    radius = GearRadii(**{k: _number(x, f"driveline.radius.{k}") for k, x in d["radius"].items()})
    st = d["stiffness"]
    mesh = d["mesh"]
    driveline = Driveline(
        inertia=inertia,
        radius=radius,
        clutch_stiffness=_number(st["clutch"], "driveline.stiffness.clutch"),
        input_shaft_stiffness=_number(st["input_shaft"], "driveline.stiffness.input_shaft"),
        axle_stiffness=_number(st["axle"], "driveline.stiffness.axle"),
        mesh=GearMesh(
            stiffness=_number(mesh["stiffness"], "driveline.mesh.stiffness"),
            backlash=_number(mesh["backlash"], "driveline.mesh.backlash"),
            law=mesh["law"],
            sharpness=_number(mesh["sharpness"], "driveline.mesh.sharpness"),
        ),
    )
    dm = cfg["damping"]
    damping = Damping(
        model=dm["model"],
        ratio=_number(dm["ratio"], "damping.ratio"),
        element=_numbers(dm["element"], "damping.element"),
    )
    load = VehicleLoad(**{k: _number(x, f"drag.{k}") for k, x in cfg["drag"].items()})
    cw, cc = cfg["condition"]["wot"], cfg["condition"]["coast"]
    maps = {name: _torque_map(cfg["condition"][name], f"condition.{name}") for name in ("wot", "coast")}
    if maps["wot"] is not None:
        maps["wot"] = maps["wot"].at_load(_wot_load(cw))
    conditions = build_conditions(
        driveline,
        load,
        *_condition_args(cw, cc),
        maps=maps,
    )
    clutches = {name: _clutch(name, t) for name, t in cfg["clutch"].items()}
    if not clutches:
        raise ConfigError("the configuration defines no clutch ([clutch.NAME] tables)")
    eng = cfg["engine"]
    from hbtool.model.engine import OperatingCondition

    cyl = _integer(eng["cylinders"], "engine.cylinders")
    strokes = _integer(eng["strokes"], "engine.strokes")
    OperatingCondition("wot", 1.0, cyl, strokes)  # validates cylinders/strokes
    return Vehicle(driveline, damping, load, clutches, conditions, cyl, strokes, config=copy.deepcopy(cfg))


def load_vehicle(path: str | Path | None = None, overrides: Iterable[str] = ()) -> Vehicle:
    """Load the vehicle: the built-in default, optionally merged with a file and overrides.

    Parameters
    ----------
    path : str or Path, optional
        A TOML file merged over the default (it may hold only the keys it changes).
    overrides : iterable of str
        ``key=value`` assignments (dotted TOML paths), applied last.

    Returns
    -------
    Vehicle

    Examples
    --------
    >>> v = load_vehicle(overrides=["driveline.inertia.flywheel=0.2"])
    >>> v.driveline.inertia.flywheel
    0.2
    """
    return _vehicle(lambda: load_config(path, overrides), path)


def vehicle_builder(
    key: str, path: str | Path | None = None, overrides: Iterable[str] = ()
) -> Callable[[float], Vehicle]:
    """``at(value) -> Vehicle``: :func:`load_vehicle` of ``path`` and ``overrides`` with ``key``
    set to ``value``, the files and overrides read once (a continuation in ``key`` builds the
    vehicle at every iterate; parsing the TOML each time was half of its cost).

    Examples
    --------
    >>> at = vehicle_builder("driveline.inertia.flywheel", overrides=["driveline.inertia.vehicle=3.0"])
    >>> v = at(0.2)
    >>> v.driveline.inertia.flywheel, v.driveline.inertia.vehicle
    (0.2, 3.0)
    """
    base = load_config(path, overrides)

    def at(value: float) -> Vehicle:
        return _vehicle(lambda: apply_override(base, f"{key}={float(value)!r}"), path)

    return at


def _vehicle(config: Callable[[], dict[str, Any]], path: str | Path | None) -> Vehicle:
    """The vehicle of ``config()``, a file's error named by the file."""
    try:
        return vehicle_from_config(config())
    except ModelError as exc:
        if path is None or str(path) in str(exc) or _file_error(path) != str(exc):
            raise  # the default, a message that names the file already, or an override's (named by its key)
        raise type(exc)(f"config file {str(path)!r}: {exc}") from None


def _file_error(path: str | Path) -> str | None:
    """The message of the error the file alone gives (None when it is valid on its own)."""
    try:
        vehicle_from_config(load_config(path, ()))
    except ModelError as exc:
        return str(exc)
    return None


def _toml_value(x: Any) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        if math.isnan(x):
            return "nan"
        return repr(x)
    if isinstance(x, str):
        return '"' + x.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_toml_value(i) for i in x) + "]"
    raise ConfigError(f"cannot write {x!r} to TOML")


def dumps_toml(cfg: dict[str, Any]) -> str:
    """Write a nested dictionary of scalars and lists as TOML (tables for sub-dictionaries).

    Examples
    --------
    >>> import tomllib
    >>> from hbtool.config import default_config, dumps_toml
    >>> print(dumps_toml({"title": "demo", "engine": {"cylinders": 4, "strokes": 4}}))
    title = "demo"
    <BLANKLINE>
    [engine]
    cylinders = 4
    strokes = 4
    <BLANKLINE>
    >>> tomllib.loads(dumps_toml(default_config())) == default_config()
    True
    """
    lines: list[str] = []

    def table(node: dict, prefix: str) -> None:
        scalars = {k: x for k, x in node.items() if not isinstance(x, dict)}
        subs = {k: x for k, x in node.items() if isinstance(x, dict)}
        if prefix and scalars:
            lines.append(f"[{prefix}]")
        for k, x in scalars.items():
            lines.append(f"{k} = {_toml_value(x)}")
        if scalars:
            lines.append("")
        for k, x in subs.items():
            table(x, f"{prefix}.{k}" if prefix else k)

    table(cfg, "")
    return "\n".join(lines).rstrip() + "\n"
