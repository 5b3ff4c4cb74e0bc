"""Options and helpers shared by the subcommands."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from hbtool.exceptions import ModelError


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


def case_from_args(args: argparse.Namespace):
    """The :class:`~hbtool.model.vehicle.DrivelineCase` of ``--clutch/--condition/--rpm``."""
    if args.rpm is not None and not (math.isfinite(args.rpm) and args.rpm > 0):
        raise ModelError(f"rpm must be > 0, got {args.rpm!r}")
    return load_vehicle_from_args(args).case(args.clutch, args.condition, args.rpm)


def parse_range(text: str, name: str = "range") -> tuple[float, float]:
    """``LO:HI`` -> (lo, hi) with lo < hi."""
    try:
        lo, hi = (float(x) for x in text.split(":"))
    except ValueError:
        raise ModelError(f"{name} must be LO:HI, got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
        raise ModelError(f"{name} needs LO < HI, got {text!r}")
    return lo, hi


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


def ensure_parent(path: str | Path) -> Path:
    """Create the parent folder of an output file and return the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    return p


def progress_bar(lo: float, hi: float, desc: str, disabled: bool):
    """(update(rpm), close()) of a tqdm bar over an engine-speed range, on a terminal only."""
    if disabled or not sys.stderr.isatty():
        return (lambda rpm: None), (lambda: None)
    from tqdm import tqdm

    bar = tqdm(total=round(hi - lo), desc=desc, unit="r/min", file=sys.stderr)

    def update(rpm: float) -> None:
        bar.n = int(max(0, min(bar.total, rpm - lo)))
        bar.set_postfix(rpm=f"{rpm:.0f}")
        bar.refresh()

    return update, bar.close


def count_bar(total: int, desc: str, disabled: bool):
    """(update(), close()) of a tqdm bar counting ``total`` items, on a terminal only."""
    if disabled or not sys.stderr.isatty():
        return (lambda *a: None), (lambda: None)
    from tqdm import tqdm

    bar = tqdm(total=total, desc=desc, unit="case", file=sys.stderr)
    return (lambda *a: bar.update(1)), bar.close
