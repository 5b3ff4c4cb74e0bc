"""Where a stored result came from: the code (commit and a hash of the package source), the
options, the date.

Every stored result carries this: NetCDF attributes (``provenance_*``, :func:`stamp`), a
``"provenance"`` object in JSON files, a line under the title of every Markdown table
(:func:`provenance_line`). Cache keys include :func:`source_hash`, so any change to the
package's code (a comment included) invalidates every cached result.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import json
import subprocess
from functools import lru_cache
from pathlib import Path
from typing import Any

PACKAGE_DIR = Path(__file__).resolve().parent
#: Files of the package whose content makes the source hash.
SOURCE_SUFFIXES = (".py", ".toml")


def source_hash(root: str | Path | None = None) -> str:
    """SHA-256 (hex, 16 characters) of every ``.py`` and ``.toml`` file under the package
    (their relative paths and contents, in sorted order).

    Parameters
    ----------
    root : path, optional
        The package folder (default: this installed package).

    Examples
    --------
    >>> from hbtool.provenance import source_hash
    >>> h = source_hash()
    >>> len(h), h == source_hash()
    (16, True)
    """
    return _source_hash(str(Path(root).resolve() if root is not None else PACKAGE_DIR))


def code_hash(*parts: str) -> str:
    """SHA-256 (hex, 16 characters) of the package files under the given relative paths (files
    or folders, e.g. ``"solvers/timedomain", "eom/system.py"``): the key of a cache whose
    results depend on those modules only.

    Raises
    ------
    ValueError
        When a part names no source file (a renamed module must not leave a key that never
        changes again).

    Examples
    --------
    >>> from hbtool.provenance import code_hash
    >>> len(code_hash("solvers/timedomain", "eom")), code_hash("eom") == code_hash("eom")
    (16, True)
    """
    return _source_hash(str(PACKAGE_DIR), tuple(parts))


def _in_part(relative: str, part: str) -> bool:
    part = part.rstrip("/")
    return relative == part or relative.startswith(part + "/")


@lru_cache(maxsize=32)
def _source_hash(root: str, parts: tuple[str, ...] = ()) -> str:
    base = Path(root)
    h = hashlib.sha256()
    files = [q for q in base.rglob("*") if q.suffix in SOURCE_SUFFIXES and "__pycache__" not in q.parts]
    if parts:
        unmatched = [p for p in parts if not any(_in_part(q.relative_to(base).as_posix(), p) for q in files)]
        if unmatched:
            raise ValueError(f"code_hash: no source file under {', '.join(map(repr, unmatched))} in {base}")
        files = [q for q in files if any(_in_part(q.relative_to(base).as_posix(), p) for p in parts)]
    for p in sorted(files):
        h.update(p.relative_to(base).as_posix().encode())
        h.update(b"\0")
        h.update(p.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


@lru_cache(maxsize=1)
def git_commit() -> str:
    """The commit of the checkout the package runs from, ``"<sha>+dirty"`` when its files
    differ from that commit, or ``"unknown"`` outside a git checkout; taken once, when this
    module is first imported.

    Examples
    --------
    >>> from hbtool.provenance import git_commit
    >>> c = git_commit()
    >>> c == "unknown" or len(c.split("+")[0]) == 40
    True
    """
    repo = PACKAGE_DIR.parent

    def git(*args: str) -> str:
        out = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True, timeout=10)
        if out.returncode != 0:
            raise OSError(out.stderr.strip())
        return out.stdout.strip()

    try:
        sha = git("rev-parse", "HEAD")
        dirty = bool(git("status", "--porcelain", "--", PACKAGE_DIR.name))
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return sha + ("+dirty" if dirty else "")


def _jsonable(options: Any) -> Any:
    if dataclasses.is_dataclass(options) and not isinstance(options, type):
        return {k: _jsonable(v) for k, v in dataclasses.asdict(options).items()}
    if isinstance(options, dict):
        return {str(k): _jsonable(v) for k, v in options.items()}
    if isinstance(options, (list, tuple)):
        return [_jsonable(v) for v in options]
    return options


def provenance(options: Any = None) -> dict[str, Any]:
    """The provenance record: hbtool version, commit, source hash, UTC date, options.

    Parameters
    ----------
    options : dataclass, dict or None
        The options the result was computed with (stored as JSON).

    Examples
    --------
    >>> from hbtool.provenance import provenance
    >>> p = provenance({"harmonics": 64})
    >>> sorted(p), p["options"]
    (['commit', 'created', 'hbtool_version', 'options', 'source_hash'], {'harmonics': 64})
    """
    from hbtool import __version__

    return {
        "hbtool_version": __version__,
        "commit": git_commit(),
        "source_hash": source_hash(),
        "created": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "options": _jsonable(options) if options is not None else None,
    }


def provenance_attrs(options: Any = None) -> dict[str, str]:
    """The provenance as NetCDF-safe attributes (``provenance_<key>``, strings)."""
    p = provenance(options)
    return {
        f"provenance_{k}": (json.dumps(v, default=str) if k == "options" else str(v))
        for k, v in p.items()
        if v is not None
    }


def stamp(ds, options: Any = None):
    """``ds`` with provenance attributes (those it already has are kept: a dataset read back
    from a cache keeps the record of the run that made it).

    Examples
    --------
    >>> import xarray as xr
    >>> from hbtool.provenance import stamp
    >>> ds = stamp(xr.Dataset(), {"tol": 1e-9})
    >>> sorted(k for k in ds.attrs if k.startswith("provenance_"))[:3]
    ['provenance_commit', 'provenance_created', 'provenance_hbtool_version']
    """
    for k, v in provenance_attrs(options).items():
        ds.attrs.setdefault(k, v)
    return ds


def provenance_line(options: Any = None) -> str:
    """One Markdown line for the head of a stored table.

    Examples
    --------
    >>> from hbtool.provenance import provenance_line
    >>> provenance_line({"points": 20}).startswith("Provenance: hbtool ")
    True
    """
    p = provenance(options)
    opts = f"; options: `{json.dumps(p['options'], default=str)}`" if p["options"] is not None else ""
    return (
        f"Provenance: hbtool {p['hbtool_version']}, commit {p['commit']}, source hash {p['source_hash']}, "
        f"generated {p['created']}{opts}."
    )


# Taken when this module is first imported, which every layer that stores results (the
# sweeps, the study layer, the CLI, the validation and benchmark scripts) does at its own
# import, before any work: a checkout edited or committed while a long run goes on must not
# relabel that run's results with code it did not run.
git_commit()
source_hash()
