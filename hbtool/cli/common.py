"""Options and helpers shared by the subcommands."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

from hbtool.exceptions import ModelError
from hbtool.runtime import available_memory, format_bytes


def add_model_options(parser: argparse.ArgumentParser) -> None:
    """``--config FILE`` and repeatable ``--set key=value``."""
    parser.add_argument("--config", metavar="FILE", help="TOML file merged over the built-in vehicle")
    parser.add_argument(
        "--set",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        dest="overrides",
        help="override one config key (dotted TOML path), e.g. driveline.inertia.flywheel=0.2; repeatable",
    )


def add_case_options(parser: argparse.ArgumentParser, rpm_default: float | None = None) -> None:
    """``--clutch``, ``--condition`` and ``--rpm`` of a single driveline case."""
    parser.add_argument("--clutch", default="A", help="clutch name from the config (default: A)")
    parser.add_argument("--condition", default="wot", help="wot or coast (default: wot)")
    parser.add_argument(
        "--rpm",
        type=float,
        default=rpm_default,
        help="engine speed [r/min] (default: the condition's reference speed)",
    )


def load_vehicle_from_args(args: argparse.Namespace):
    """The vehicle described by ``--config`` and ``--set``."""
    from hbtool.config import load_vehicle

    return load_vehicle(args.config, args.overrides)


#: Largest engine speed accepted [r/min]: beyond any engine, and far from where the firing
#: frequency (and the time step of a period) stops being representable.
MAX_RPM = 1e5


def check_speed(value: float, option: str = "--rpm") -> float:
    """An engine speed [r/min] in (0, :data:`MAX_RPM`], or a ModelError naming the option."""
    if not (math.isfinite(value) and 0 < value <= MAX_RPM):
        raise ModelError(f"{option} must be an engine speed in (0, {MAX_RPM:g}] r/min, got {value!r}")
    return float(value)


def add_wall_time_option(p: argparse.ArgumentParser, then: str) -> None:
    """``--max-wall-time S``, the same on every command that can run long."""
    p.add_argument("--max-wall-time", type=float, default=None, metavar="S", help=f"wall-time budget [s]: {then}")


def positive_seconds(value: float | None, option: str) -> float:
    """A wall-time budget [s] (None: no budget, inf), or a ModelError naming the option."""
    if value is None:
        return math.inf
    if not (value > 0 and not math.isnan(value)):
        raise ModelError(f"{option} must be a number of seconds > 0, got {value!r}")
    return float(value)


def case_from_args(args: argparse.Namespace):
    """The :class:`~hbtool.model.vehicle.DrivelineCase` of ``--clutch/--condition/--rpm``."""
    if args.rpm is not None:
        check_speed(args.rpm)
    return load_vehicle_from_args(args).case(args.clutch, args.condition, args.rpm)


def parse_range(text: str, name: str = "range") -> tuple[float, float]:
    """``LO:HI`` -> (lo, hi) with lo < hi."""
    try:
        lo, hi = (float(x) for x in text.split(":"))
    except ValueError:
        raise ModelError(f"{name} must be LO:HI, got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ModelError(f"{name} bounds must be finite numbers, got {text!r}")
    if lo >= hi:
        raise ModelError(f"{name} needs LO < HI, got {text!r}")
    return lo, hi


def parse_from_to(text: str, name: str = "--range") -> tuple[float, float]:
    """``FROM:TO`` -> (from, to): two different finite numbers, in either order (a
    continuation runs from FROM towards TO)."""
    try:
        v0, v1 = (float(x) for x in str(text).split(":"))
    except ValueError:
        raise ModelError(f"{name} must be FROM:TO (two numbers), got {text!r}") from None
    if not (math.isfinite(v0) and math.isfinite(v1)) or v0 == v1:
        raise ModelError(f"{name} needs two different finite values, got {text!r}")
    return v0, v1


def vary_key(vary: str, condition: str) -> str:
    """The config key of ``--vary``: ``load`` is the engine load of the WOT condition
    (``condition.wot.load``, a fraction of full load); any other value is a config key as is."""
    if vary != "load":
        return vary
    if condition != "wot":
        raise ModelError(
            f"--vary load applies to the wot condition (the coast torque is the tip-out's), not {condition}"
        )
    return "condition.wot.load"


def case_builder(args, rpm: float, checked_values):
    """``build(value) -> DrivelineCase``: the vehicle of ``--config``/``--set`` with ``args.vary``
    set to ``value``, as ``args.clutch``/``args.condition`` at ``rpm``; built first at every one of
    ``checked_values``, so that a key or a range that leaves the valid model fails before any work."""
    from hbtool.config import vehicle_builder

    vehicle_at = vehicle_builder(args.vary, args.config, args.overrides)

    def build(value: float):
        return vehicle_at(value).case(args.clutch, args.condition, rpm)

    for v in checked_values:
        build(v)
    return build


def _jsonable(x: Any) -> Any:
    import numpy as np

    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def print_json(obj: Any) -> None:
    """Print ``obj`` as JSON (numpy types converted; non-finite floats as null)."""
    json.dump(_jsonable(obj), sys.stdout, indent=2)
    sys.stdout.write("\n")


#: Figure formats ``--plot`` accepts (matplotlib's writers without extra dependencies).
FIGURE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff", ".webp")
#: Commands whose ``--out`` is a folder (the others write one file).
FOLDER_OUTPUT_COMMANDS = ("run", "study")


def check_outputs(args: argparse.Namespace) -> None:
    """Check ``--out`` and ``--plot`` before any work: a file where a folder is needed (or the
    other way round), an unwritable place, or a figure format matplotlib cannot write is a
    ModelError naming the option (exit 3), instead of a traceback after the computation."""
    plot, out = getattr(args, "plot", None), getattr(args, "out", None)
    if plot:
        _check_file(plot, "--plot")
        if Path(plot).suffix.lower() not in FIGURE_SUFFIXES:
            raise ModelError(f"--plot {plot!r}: unsupported figure format; use one of {', '.join(FIGURE_SUFFIXES)}")
    if out:
        if getattr(args, "command", None) in FOLDER_OUTPUT_COMMANDS:
            _check_folder(out, "--out")
        else:
            _check_file(out, "--out")


def _writable_folder(folder: Path, option: str, what: str) -> None:
    for parent in (folder, *folder.parents):
        if parent.exists():
            if not parent.is_dir():
                raise ModelError(f"{option} {what!r}: {str(parent)!r} is a file, not a folder")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise ModelError(f"{option} {what!r}: {str(parent)!r} is not writable")
            try:  # os.access says yes to root everywhere; creating a file is the real test
                with tempfile.TemporaryFile(dir=parent):
                    pass
            except OSError as exc:
                raise ModelError(f"{option} {what!r}: {str(parent)!r} is not writable ({exc.strerror})") from None
            return


def _check_file(path: str, option: str) -> None:
    p = Path(path)
    if p.is_dir():
        raise ModelError(f"{option} {path!r} is a folder; give a file name")
    if p.exists() and not os.access(p, os.W_OK):
        raise ModelError(f"{option} {path!r} exists and is not writable")
    _writable_folder(p.parent if str(p.parent) else Path("."), option, path)


def _check_folder(path: str, option: str) -> None:
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ModelError(f"{option} {path!r} is a file; give a folder (it is created if missing)")
    _writable_folder(p, option, path)


def check_memory(option: str, count: int, bytes_each: float, unit: str) -> None:
    """A ModelError naming ``option`` when ``count`` items of about ``bytes_each`` bytes each
    would not fit in the memory the machine has now (instead of a MemoryError, or swapping,
    deep inside numpy).

    Examples
    --------
    >>> from hbtool.cli.common import check_memory
    >>> check_memory("--points", 2000, 1e3, "frequency")
    >>> try:
    ...     check_memory("--points", 10**12, 1e3, "frequency")
    ... except Exception as exc:
    ...     print(str(exc).split(" of memory")[0])
    --points 1000000000000 needs about 909.5 TiB
    """
    need, avail = float(count) * bytes_each, available_memory()
    if need > avail:
        raise ModelError(
            f"{option} {count} needs about {format_bytes(need)} of memory ({format_bytes(bytes_each)} per "
            f"{unit}); this machine has {format_bytes(avail)} available: give a smaller {option}"
        )


def ensure_parent(path: str | Path) -> Path:
    """Create the parent folder of an output file and return the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    return p


def save_plot(fig, path: str | Path) -> Path:
    """Write a figure (format from the extension) and say so on stderr."""
    from hbtool.plots.style import save_figure

    out = ensure_parent(path)
    save_figure(fig, out)
    print(f"wrote {out}", file=sys.stderr)
    return out


def save_dataset(ds, path: str | Path) -> Path:
    """Write a Dataset as NetCDF (with its provenance) and say so on stderr."""
    from hbtool.results.timeseries import write_netcdf

    out = ensure_parent(path)
    write_netcdf(ds, out)
    print(f"wrote {out}", file=sys.stderr)
    return out


def progress_bar(lo: float, hi: float, desc: str, disabled: bool):
    """(update(rpm), close()) of a tqdm bar over an engine-speed range, on a terminal only."""
    if disabled or not sys.stderr.isatty():
        return (lambda rpm: None), (lambda: None)
    from tqdm import tqdm

    bar = tqdm(total=round(hi - lo), desc=desc, unit="r/min", file=sys.stderr)
    # the first point takes the cold start (homotopy, maybe a time-domain warm-up): say so
    bar.set_postfix_str(f"cold start at {lo:.0f} r/min")
    bar.refresh()

    def update(rpm: float) -> None:
        bar.n = int(max(0, min(bar.total, rpm - lo)))
        bar.set_postfix(rpm=f"{rpm:.0f}")
        bar.refresh()

    return update, bar.close


def period_bar(max_periods: int, desc: str, disabled: bool):
    """(update(periods), close()) of a tqdm bar of excitation periods integrated, on a terminal
    only (the run usually ends well before ``max_periods``, when it is periodic)."""
    if disabled or not sys.stderr.isatty():
        return (lambda periods: None), (lambda: None)
    from tqdm import tqdm

    bar = tqdm(total=max_periods, desc=desc, unit="period", file=sys.stderr)

    def update(periods: int) -> None:
        bar.update(periods - bar.n)

    return update, bar.close


def count_bar(total: int, desc: str, disabled: bool):
    """(update(), close()) of a tqdm bar counting ``total`` items, on a terminal only."""
    if disabled or not sys.stderr.isatty():
        return (lambda *a: None), (lambda: None)
    from tqdm import tqdm

    bar = tqdm(total=total, desc=desc, unit="case", file=sys.stderr)
    return (lambda *a: bar.update(1)), bar.close
