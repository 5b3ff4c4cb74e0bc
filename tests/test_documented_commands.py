"""Every command line shown in README.md and docs/*.md (in shell code blocks) is a valid
invocation of the CLI, and the quick ones run as written and succeed.

The long ones (full sweeps, studies, time-domain runs) are parsed here and run with smaller
ranges by the CLI tests of their command (tests/test_sweep.py, tests/test_designs.py,
tests/test_timedomain.py, tests/test_hb_driveline.py).
"""

import re
import shlex
from pathlib import Path

import pytest

from hbtool.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: commands that finish in seconds: run exactly as documented
QUICK = {"modes", "config", "frf", "clutch", "criterion", "frc"}


def documented_commands() -> list[tuple[str, str]]:
    out = []
    for path in DOCS:
        in_block = False
        for line in path.read_text().splitlines():
            if line.strip().startswith("```"):
                in_block = not in_block and line.strip() in ("```sh", "```bash", "```console")
                continue
            text = line.split(" #", 1)[0].strip()
            m = re.match(r"^(?:\.venv/bin/)?hbtool\s+(.*)$", text)
            if in_block and m:
                out.append((f"{path.name}: {text}", m.group(1)))
    return out


COMMANDS = documented_commands()
_PLACEHOLDER = re.compile(r"\[|\.\.\.|\b[A-Z][A-Z_]+\b")


def inline_commands() -> list[tuple[str, str]]:
    """`hbtool ...` spans in the running text and tables that are concrete invocations
    (no [optional] parts, no UPPERCASE placeholders such as FILE, LO:HI or DIR)."""
    out = []
    for path in DOCS:
        for span in re.findall(r"`((?:\.venv/bin/)?hbtool [^`]+)`", path.read_text()):
            body = span.split("hbtool ", 1)[1]
            if len(body.split()) > 1 and not _PLACEHOLDER.search(body):  # a bare name is a reference
                out.append((f"{path.name}: {span}", body.split(" (")[0]))
    return out


INLINE = inline_commands()


@pytest.mark.parametrize("where,command", INLINE, ids=[w for w, _ in INLINE])
def test_inline_documented_command_parses(where, command):
    args = build_parser().parse_args(shlex.split(command))
    assert callable(args.func)


def test_the_docs_show_commands():
    names = {shlex.split(c)[0] for _, c in COMMANDS}
    assert {"modes", "sweep", "run", "study", "map", "frc", "criterion"} <= names


@pytest.mark.parametrize("where,command", COMMANDS, ids=[w for w, _ in COMMANDS])
def test_documented_command_is_valid(where, command, run_cli, tmp_path, monkeypatch):
    argv = shlex.split(command.split(">")[0])
    if "--help" in argv:
        code, out, _ = run_cli(*argv)
        assert code == 0 and "usage:" in out
        return
    args = build_parser().parse_args(argv)  # every option exists and parses
    assert callable(args.func)
    if argv[0] not in QUICK and not (argv[0] == "study" and "--check" in argv):
        return
    monkeypatch.chdir(tmp_path)
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    (tmp_path / "my.toml").write_text("")  # `--config my.toml` of the user guide
    code, out, err = run_cli(*argv)
    assert code == 0, f"{where}: exit {code}: {err}"
