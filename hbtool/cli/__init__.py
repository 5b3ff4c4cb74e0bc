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
import warnings

from hbtool import __version__
from hbtool import provenance as _provenance  # noqa: F401  (records the code this run loaded, at start)
from hbtool.cli.common import check_outputs
from hbtool.exceptions import ModelError
from hbtool.runtime import single_threaded_blas

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
EXIT_CODES = "Exit codes: 0 ok, 1 a solver did not succeed, 2 usage error, 3 model/input error, 130 interrupted."
#: Options whose value may start with "-" (a negative number or range such as -100:100).
NUMERIC_VALUE_OPTIONS = ("--rpm", "--range", "--at", "--values")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one JSON object on stdout under ``--json``."""

    json_errors = False

    def format_help(self) -> str:  # noqa: D102 - every --help page ends with the exit codes, on their own line
        text = super().format_help()
        return text if EXIT_CODES in text else f"{text.rstrip()}\n\n{EXIT_CODES}\n"

    def error(self, message: str):  # noqa: D102 - argparse's hook
        if _Parser.json_errors:
            _json_error("usage", f"{self.prog}: {message}")
        super().error(message)


def _json_error(kind: str, message: str) -> None:
    from hbtool.cli.common import print_json

    print_json({"status": "error", "error": kind, "message": message})


def _negative_number(text: str) -> bool:
    """``-100``, ``-.5:2``, ``-inf:1000``, ``-nan``: a value, not an option."""
    head = text[1:].split(":")[0].lower()
    return text.startswith("-") and len(text) > 1 and (text[1].isdigit() or text[1] == "." or head in ("inf", "nan"))


def _joined_values(argv: list[str]) -> list[str]:
    """``--rpm -100:100`` as ``--rpm=-100:100``: argparse would take the value for an option and
    report "expected one argument" instead of checking the value."""
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else ""
        if a in NUMERIC_VALUE_OPTIONS and _negative_number(nxt):
            out.append(f"{a}={nxt}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every subcommand of :mod:`hbtool.cli.commands`."""
    parser = _Parser(
        prog="hbtool",
        description="Gear-rattle prediction for a manual-transmission driveline: linear analysis, "
        "time-domain validation, harmonic balance, continuation and the linear rattle criterion.",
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


def _warning_line(command: str):
    """Warnings as one line each on stderr, like the errors (not Python's file:line format)."""

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        print(f"hbtool {command}: warning: {message}", file=sys.stderr)

    return show


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit code (also used as the console-script entry point)."""
    argv = _joined_values(list(sys.argv[1:] if argv is None else argv))
    _Parser.json_errors = "--json" in argv
    parser = build_parser()
    args = parser.parse_args(argv)
    as_json = bool(getattr(args, "json", False))
    try:
        check_outputs(args)
        with single_threaded_blas(), warnings.catch_warnings():
            warnings.showwarning = _warning_line(args.command)
            return int(args.func(args))
    except ModelError as exc:
        print(f"hbtool {args.command}: error: {exc}", file=sys.stderr)
        if as_json:
            _json_error("input", str(exc))
        return EXIT_INPUT
    except KeyboardInterrupt:
        print(f"hbtool {args.command}: interrupted", file=sys.stderr)
        if as_json:
            _json_error("interrupted", "interrupted")
        return EXIT_INTERRUPTED
    except MemoryError:
        # the size checks refuse what cannot fit before any work; this is the safety net for a
        # request they did not foresee (or memory taken by other processes meanwhile)
        message = (
            "ran out of memory: the request does not fit this machine; reduce the option that sets its size "
            "(--harmonics, --samples, --points, --values, --samples-per-period, --max-periods)"
        )
        print(f"hbtool {args.command}: error: {message}", file=sys.stderr)
        if as_json:
            _json_error("memory", message)
        return EXIT_INPUT
    except Exception as exc:
        if as_json:  # scripts still get one object; the traceback (a bug) goes to stderr
            _json_error("internal", f"{type(exc).__name__}: {exc}")
        raise


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
