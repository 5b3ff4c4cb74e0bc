"""The ``hbtool`` command line.

Each subcommand lives in its own module of :mod:`hbtool.cli.commands` and provides
``register(subparsers)``, which adds its parser and sets ``func`` to a handler
``handler(args) -> int``. Exit codes: 0 ok, 1 ran but a solver did not succeed, 2 usage
error (argparse), 3 model or input error, 130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from hbtool import __version__
from hbtool.exceptions import ModelError
from hbtool.runtime import single_threaded_blas

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every subcommand of :mod:`hbtool.cli.commands`."""
    parser = argparse.ArgumentParser(
        prog="hbtool",
        description="Gear-rattle prediction for a manual-transmission driveline: linear analysis, "
        "time-domain validation, harmonic balance, continuation and the linear rattle criterion.",
        epilog="Exit codes: 0 ok, 1 a solver did not succeed, 2 usage error, 3 model/input error.",
    )
    parser.add_argument("--version", action="version", version=f"hbtool {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    from hbtool.cli import commands

    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        importlib.import_module(f"hbtool.cli.commands.{info.name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit code (also used as the console-script entry point)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with single_threaded_blas():
            return int(args.func(args))
    except ModelError as exc:
        print(f"hbtool {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print(f"hbtool {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
