"""The validation and benchmark scripts import, and every attribute they read from an hbtool
module alias exists (a moved function fails here, not hours into a regeneration)."""

from __future__ import annotations

import ast
import importlib
import runpy
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / "validation").glob("*.py")) + sorted((ROOT / "benchmarks").glob("*.py"))


@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_script_imports_and_reads_existing_names(path):
    runpy.run_path(str(path), run_name="not_main")  # top level only: imports and constants
    tree = ast.parse(path.read_text())
    aliases = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("hbtool"):
            for a in node.names:
                full = f"{node.module}.{a.name}"
                try:
                    aliases[a.asname or a.name] = importlib.import_module(full)
                except ModuleNotFoundError:
                    pass  # a name, not a module
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("hbtool") and a.asname:
                    aliases[a.asname] = importlib.import_module(a.name)
    missing = [
        f"{node.value.id}.{node.attr} (line {node.lineno})"
        for node in ast.walk(tree)
        if isinstance(node, ast.Attribute)
        and isinstance(node.value, ast.Name)
        and node.value.id in aliases
        and not hasattr(aliases[node.value.id], node.attr)
    ]
    assert not missing, missing
