"""Clutch-design studies: many engine-speed sweeps (variants x conditions), run as a batch.

A study file (TOML) names the variants of a base vehicle (each a clutch and a list of
``--set`` overrides), optional parameter grids that expand into variants, the conditions and
the engine-speed range. :func:`load_study` checks the whole file before any work starts and
reports every problem at once; :func:`study_tasks` turns it into one batch task per
(variant, condition) sweep, keyed by the case's full configuration, so that the local
process pool, a dask cluster and the cache of :mod:`hbtool.study.batch` apply unchanged;
:func:`study_dataset` combines the finished sweeps along a ``case`` dimension on a common
engine-speed grid, and :func:`ranking` orders the variants.

File format (every key but ``[[variant]]`` or ``[[grid]]`` optional)::

    [study]
    name = "clutch A, last stage"
    conditions = ["wot", "coast"]     # default both
    rpm = [1000.0, 4000.0]            # engine-speed range of every sweep [r/min]
    rpm_points = 121                  # common grid of the combined dataset
    config = "vehicle.toml"           # base vehicle (relative to the study file); default built-in
    set = ["damping.ratio=0.04"]      # overrides applied to every variant
    steps = ["linear", "sweeps"]      # steps of `hbtool run` (default all); `hbtool study`: sweeps only

    [sweep]                           # SweepOptions of every sweep (see hbtool.analysis.sweep)
    harmonics = 128
    stability = true
    check_points = 0
    max_wall_time = 600.0             # s per sweep (the sweep stops with status "timeout" beyond it)

    [[variant]]
    name = "A-stock"
    clutch = "A"
    set = ["clutch.A.hysteresis[3]=30.0"]

    [[grid]]                          # one variant per value (cartesian product over keys)
    name = "A-k4"                     # variant names "A-k4[stiffness[3]=900]" ...
    clutch = "A"
    vary = { "clutch.A.stiffness[3]" = [900.0, 1350.0, 1800.0] }
    # or   vary = { "clutch.A.stiffness[3]" = { range = [900.0, 1800.0], count = 10 } }
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from hbtool.analysis.sweep import SweepOptions
from hbtool.config import apply_override, load_config, read_toml, vehicle_from_config
from hbtool.exceptions import ConfigError, ModelError

CONDITIONS = ("wot", "coast")
STUDY_KEYS = ("name", "conditions", "rpm", "rpm_points", "config", "set", "steps")
#: Steps of the main study (``hbtool run``); ``hbtool study`` runs the sweeps only.
MAIN_STEPS = ("linear", "clutch", "criterion", "table4", "sweeps")
SWEEP_KEYS = tuple(f.name for f in fields(SweepOptions) if f.name != "continuation")
VARIANT_KEYS = ("name", "clutch", "set")
GRID_KEYS = ("name", "clutch", "set", "vary")
TOP_KEYS = ("study", "sweep", "variant", "grid")


@dataclass(frozen=True)
class DesignCase:
    """One sweep of a study.

    Attributes
    ----------
    name : str
        ``"<variant>/<condition>"``, the ``case`` coordinate.
    variant, condition, clutch : str
    config : dict
        The full configuration of the vehicle (base, study overrides, variant overrides).
    parameters : dict of str to float
        Values of the grid keys of this variant (empty for a plain variant).

    Examples
    --------
    >>> from hbtool.study.spec import parse_study
    >>> s = parse_study({"study": {"conditions": ["wot"], "rpm": [1500.0, 2500.0], "rpm_points": 11},
    ...                  "variant": [{"name": "A", "clutch": "A"}]})
    >>> s.variants, [c.name for c in s.cases], s.rpm_grid[:3].tolist()
    (('A',), ['A/wot'], [1500.0, 1600.0, 1700.0])
    >>> c = s.cases[0]
    >>> c.variant, c.condition, c.clutch, c.config["clutch"]["A"]["stiffness"][3]
    ('A', 'wot', 'A', 1838.0)
    """

    name: str
    variant: str
    condition: str
    clutch: str
    config: dict = field(repr=False)
    parameters: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Study:
    """A checked study file.

    Attributes
    ----------
    name : str
    rpm : (float, float)
        Engine-speed range [r/min].
    rpm_points : int
        Points of the common engine-speed grid.
    conditions : tuple of str
    sweep : dict
        Keyword arguments of :class:`SweepOptions`.
    variants : tuple of str
    cases : tuple of DesignCase
        Variants x conditions, variant-major.
    base : dict
        Configuration of the base vehicle (study ``config`` and ``set`` applied).
    steps : tuple of str
        Steps of the main study (:data:`MAIN_STEPS`).

    Examples
    --------
    >>> from hbtool.study.spec import parse_study
    >>> s = parse_study({"study": {"conditions": ["wot"], "rpm": [1500.0, 2500.0], "rpm_points": 11},
    ...                  "variant": [{"name": "A", "clutch": "A"}]})
    >>> s.variants, [c.name for c in s.cases], s.rpm_grid[:3].tolist()
    (('A',), ['A/wot'], [1500.0, 1600.0, 1700.0])
    >>> c = s.cases[0]
    >>> c.variant, c.condition, c.clutch, c.config["clutch"]["A"]["stiffness"][3]
    ('A', 'wot', 'A', 1838.0)
    >>> s.steps
    ('linear', 'clutch', 'criterion', 'table4', 'sweeps')
    """

    name: str
    rpm: tuple[float, float]
    rpm_points: int
    conditions: tuple[str, ...]
    sweep: dict
    variants: tuple[str, ...]
    cases: tuple[DesignCase, ...]
    base: dict = field(default_factory=dict, repr=False)
    steps: tuple[str, ...] = MAIN_STEPS

    @property
    def rpm_grid(self) -> np.ndarray:
        """The common engine-speed grid [r/min]."""
        return np.linspace(self.rpm[0], self.rpm[1], self.rpm_points)

    def sweep_options(self) -> SweepOptions:
        """The :class:`SweepOptions` of every sweep."""
        return SweepOptions.from_table(self.sweep)


def _unknown(errors: list[str], where: str, table: dict, allowed: tuple[str, ...]) -> None:
    for k in table:
        if k not in allowed:
            errors.append(f"{where}: unknown key {k!r} (allowed: {', '.join(allowed)})")


def _grid_values(errors: list[str], where: str, spec: Any) -> list[float]:
    if isinstance(spec, dict):
        if set(spec) != {"range", "count"}:
            errors.append(f"{where}: a range needs exactly the keys 'range' = [lo, hi] and 'count'")
            return []
        rng, cnt = spec["range"], spec["count"]
        if not (
            isinstance(rng, list)
            and len(rng) == 2
            and all(isinstance(v, (int, float)) for v in rng)
            and rng[0] < rng[1]
        ):
            errors.append(f"{where}: range must be [lo, hi] with lo < hi, got {rng!r}")
            return []
        if not (isinstance(cnt, int) and cnt >= 1):
            errors.append(f"{where}: count must be an integer >= 1, got {cnt!r}")
            return []
        return [float(v) for v in np.linspace(rng[0], rng[1], cnt)]
    if (
        isinstance(spec, list)
        and spec
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in spec)
    ):
        return [float(v) for v in spec]
    errors.append(
        f"{where}: values must be a non-empty list of numbers or {{range = [lo, hi], count = n}}, got {spec!r}"
    )
    return []


def _overrides(errors: list[str], where: str, value: Any) -> list[str]:
    if value is None:
        return []
    if not (isinstance(value, list) and all(isinstance(v, str) for v in value)):
        errors.append(f"{where}: set must be a list of 'key=value' strings, got {value!r}")
        return []
    return list(value)


def _short(key: str) -> str:
    return key.rsplit(".", 1)[-1]


def parse_study(
    data: dict, base_dir: str | Path | None = None, source: str = "study", base_config: dict | None = None
) -> Study:
    """Check a study table and expand it into cases; every problem is reported at once.

    Parameters
    ----------
    data : dict
        The parsed TOML (see the module docstring).
    base_dir : str or Path, optional
        Folder that ``study.config`` is relative to.
    source : str
        Name of the file, for the messages.
    base_config : dict, optional
        Base configuration when the study names no ``config`` file (default: built-in vehicle).

    Raises
    ------
    ConfigError
        Listing every problem found (unknown keys, bad values, variants whose vehicle is
        invalid, duplicate names), before any sweep runs.

    Examples
    --------
    >>> from hbtool.study.spec import parse_study
    >>> s = parse_study({"study": {"conditions": ["wot", "coast"]},
    ...                  "grid": [{"name": "Ak", "clutch": "A", "vary": {"clutch.A.stiffness[3]": [900.0, 1800.0]}}]})
    >>> s.variants
    ('Ak[stiffness[3]=900]', 'Ak[stiffness[3]=1800]')
    >>> len(s.cases), s.cases[0].parameters
    (4, {'clutch.A.stiffness[3]': 900.0})
    >>> try:
    ...     parse_study({"study": {"rpm": [0, 100]}, "variant": [{"name": "Z", "clutch": "Z", "colour": 1}]})
    ... except ValueError as exc:
    ...     print(exc)
    study: 3 problems:
      - [study] rpm must be [lo, hi] with 0 < lo < hi [r/min], got [0, 100]
      - [[variant]] #1: unknown key 'colour' (allowed: name, clutch, set)
      - variant 'Z': unknown clutch 'Z'; this vehicle has A, B, C
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a TOML table")
    errors: list[str] = []
    _unknown(errors, source, data, TOP_KEYS)
    st, sw = _table(errors, data, "study", STUDY_KEYS), _table(errors, data, "sweep", SWEEP_KEYS)
    head = _study_keys(errors, st, source)
    sweep_kw = {k: v for k, v in sw.items() if k in SWEEP_KEYS}
    try:
        SweepOptions.from_table(sweep_kw)
    except ValueError as exc:
        errors.append(f"[sweep]: {exc}")
    base = _base_config(errors, st, base_dir, base_config)
    variants, grids = data.get("variant", []), data.get("grid", [])
    if not isinstance(variants, list) or not isinstance(grids, list):
        errors.append("[[variant]] and [[grid]] must be arrays of tables")
        variants, grids = [], []
    if not variants and not grids:
        errors.append(f"{source}: no [[variant]] or [[grid]]: nothing to run")
    raw = _variants(errors, variants) + _grids(errors, grids)
    names, cases = _cases(errors, raw, base, head["conditions"], head["rpm"][0])
    if errors:
        raise ConfigError(
            f"{source}: {len(errors)} problem{'s' if len(errors) > 1 else ''}:\n"
            + "\n".join(f"  - {e}" for e in errors)
        )
    return Study(
        head["name"],
        (float(head["rpm"][0]), float(head["rpm"][1])),
        int(head["rpm_points"]),
        tuple(head["conditions"]),
        sweep_kw,
        tuple(names),
        tuple(cases),
        base,
        tuple(x for x in MAIN_STEPS if x in head["steps"]),
    )


def _table(errors: list[str], data: dict, key: str, allowed: tuple[str, ...]) -> dict:
    """The ``[key]`` table of a study file (empty, with an error, when it is not a table)."""
    t = data.get(key, {})
    if not isinstance(t, dict):
        errors.append(f"[{key}] must be a table")
        return {}
    _unknown(errors, f"[{key}]", t, allowed)
    return t


def _study_keys(errors: list[str], st: dict, source: str) -> dict[str, Any]:
    """name, conditions, rpm, rpm_points and steps of the ``[study]`` table (defaults where a
    value is bad, with the problem recorded)."""
    name = st.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        errors.append(f"[study] name must be a non-empty string, got {name!r}")
        name = "study"
    conds = st.get("conditions", list(CONDITIONS))
    if not (isinstance(conds, list) and conds and all(c in CONDITIONS for c in conds)) or len(set(conds)) != len(conds):
        errors.append(f"[study] conditions must be a list of distinct values from {list(CONDITIONS)}, got {conds!r}")
        conds = list(CONDITIONS)
    rpm = st.get("rpm", [1000.0, 4000.0])
    if not (
        isinstance(rpm, list)
        and len(rpm) == 2
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in rpm)
        and 0 < rpm[0] < rpm[1]
    ):
        errors.append(f"[study] rpm must be [lo, hi] with 0 < lo < hi [r/min], got {rpm!r}")
        rpm = [1000.0, 4000.0]
    npts = st.get("rpm_points", 121)
    if not (isinstance(npts, int) and not isinstance(npts, bool) and npts >= 2):
        errors.append(f"[study] rpm_points must be an integer >= 2, got {npts!r}")
        npts = 121
    steps = st.get("steps", list(MAIN_STEPS))
    if not (isinstance(steps, list) and steps and all(x in MAIN_STEPS for x in steps)):
        errors.append(f"[study] steps must be a non-empty list from {list(MAIN_STEPS)}, got {steps!r}")
        steps = list(MAIN_STEPS)
    return {"name": name, "conditions": conds, "rpm": rpm, "rpm_points": npts, "steps": steps}


def _base_config(errors: list[str], st: dict, base_dir, base_config: dict | None) -> dict | None:
    """The base vehicle's configuration: the study's ``config`` file (relative to the study
    file) or the given / built-in one, with the study's ``set`` overrides (None on error)."""

    cfg_path = st.get("config")
    try:
        if cfg_path is not None:
            if not isinstance(cfg_path, str):
                raise ConfigError(f"[study] config must be a file name, got {cfg_path!r}")
            p = Path(cfg_path)
            if base_dir is not None and not p.is_absolute():
                p = Path(base_dir) / p
            cfg_path = p
        base = load_config(cfg_path) if cfg_path is not None or base_config is None else base_config
        for item in _overrides(errors, "[study]", st.get("set")):
            base = apply_override(base, item)
        return base
    except ModelError as exc:
        errors.append(f"[study]: {exc}")
        return None


#: A variant before its vehicle is built: (name, clutch, overrides, grid parameters, where).
RawVariant = tuple[str, str, list[str], dict, str]


def _named(errors: list[str], where: str, t: Any, allowed: tuple[str, ...], kind: str) -> tuple[str, str] | None:
    """(name, clutch) of a ``[[variant]]`` or ``[[grid]]`` table, or None (problem recorded)."""
    if not isinstance(t, dict):
        errors.append(f"{where} must be a table")
        return None
    _unknown(errors, where, t, allowed)
    name, clutch = t.get("name"), t.get("clutch")
    if not isinstance(name, str) or not name:
        errors.append(f"{where}: name must be a non-empty string, got {name!r}")
        return None
    if not isinstance(clutch, str):
        errors.append(f"{kind} {name!r}: clutch must be a clutch name, got {clutch!r}")
        return None
    return name, clutch


def _variants(errors: list[str], variants: list) -> list[RawVariant]:
    out = []
    for i, v in enumerate(variants):
        named = _named(errors, f"[[variant]] #{i + 1}", v, VARIANT_KEYS, "variant")
        if named is not None:
            where = f"variant {named[0]!r}"
            out.append((named[0], named[1], _overrides(errors, where, v.get("set")), {}, where))
    return out


def _grids(errors: list[str], grids: list) -> list[RawVariant]:
    """One variant per point of each grid's cartesian product."""
    out = []
    for i, g in enumerate(grids):
        named = _named(errors, f"[[grid]] #{i + 1}", g, GRID_KEYS, "grid")
        if named is None:
            continue
        gname, clutch = named
        where, vary = f"grid {gname!r}", g.get("vary")
        if not isinstance(vary, dict) or not vary:
            errors.append(f"{where}: vary must be a table of config key -> values")
            continue
        axes = [(k, _grid_values(errors, f"{where} {k}", spec)) for k, spec in vary.items()]
        if any(not vals for _, vals in axes):
            continue
        extra = _overrides(errors, where, g.get("set"))
        for combo in itertools.product(*(vals for _, vals in axes)):
            params = {k: val for (k, _), val in zip(axes, combo)}
            label = ",".join(f"{_short(k)}={val:g}" for k, val in params.items())
            sets = extra + [f"{k}={val!r}" for k, val in params.items()]
            out.append((f"{gname}[{label}]", clutch, sets, params, f"{where} at {label}"))
    return out


def _cases(errors: list[str], raw: list[RawVariant], base: dict | None, conds, rpm0: float):
    """Variant names and the cases (variants x conditions) whose vehicle builds."""

    seen: set[str] = set()
    cases: list[DesignCase] = []
    names: list[str] = []
    for vname, clutch, sets, params, where in raw:
        if vname in seen:
            errors.append(f"{where}: duplicate variant name {vname!r}")
            continue
        seen.add(vname)
        if base is None:
            continue
        try:
            cfg = base
            for item in sets:
                cfg = apply_override(cfg, item)
            vehicle = vehicle_from_config(cfg)
            for cond in conds:
                vehicle.case(clutch, cond, float(rpm0))
        except ModelError as exc:
            errors.append(f"{where}: {exc}")
            continue
        names.append(vname)
        cases += [DesignCase(f"{vname}/{cond}", vname, cond, clutch, cfg, params) for cond in conds]
    return names, cases


def load_study(path: str | Path, base_config: dict | None = None) -> Study:
    """Read and check a study file (see :func:`parse_study`).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from hbtool.study.spec import load_study
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = Path(tmp) / "s.toml"
    ...     _ = path.write_text('[study]\\nconditions = ["wot"]\\n[[variant]]\\nname = "B"\\nclutch = "B"\\n')
    ...     load_study(path).cases[0].name
    'B/wot'
    """

    p = Path(path)
    return parse_study(read_toml(p, "study file"), p.parent, str(p), base_config)


def default_study(base_config: dict | None = None) -> Study:
    """The built-in main study (``hbtool/config/study.toml``): clutches A, B, C, WOT and coast.

    Examples
    --------
    >>> from hbtool.study.spec import default_study
    >>> s = default_study()
    >>> s.variants, s.conditions, s.rpm, s.sweep_options().solver, s.sweep_options().max_wall_time
    (('A', 'B', 'C'), ('wot', 'coast'), (1000.0, 4000.0), 'exact', inf)
    """
    from importlib.resources import as_file, files

    with as_file(files("hbtool.config") / "study.toml") as path:
        return load_study(path, base_config)
