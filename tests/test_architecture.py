"""The architecture as checks on the source: layers, import cycles, function size, private names, lint.

- ``hbtool/solvers/`` is generic: it imports nothing that knows the driveline or writes files
  (:data:`SOLVER_FORBIDDEN`);
- no import cycle among the package's modules, function-level imports included. An edge is an
  import statement naming a module (``import a.b``, ``from a import b`` with ``b`` a module,
  ``from a.b import name``), and the implicit import of the target's parent packages that are
  not the importer's own (importing ``a.b.c`` from outside ``a.b`` runs ``a/b/__init__``
  first: ``solvers.stability`` importing ``solvers.hb.basis`` ran ``solvers/hb/__init__``,
  which imports back into ``solvers.stability``, and importing ``solvers.stability`` first
  failed). A package's ``__init__`` that re-exports its own submodules is no cycle, but a
  submodule that imports names from its own package's ``__init__`` is;
- no function over :data:`MAX_LINES` lines of code (docstring, blank and comment lines not counted);
- no private name (``_x``) read from another module;
- ``ruff check`` passes.
"""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "hbtool"
SOLVER_FORBIDDEN = (
    "hbtool.model",
    "hbtool.eom.driveline",
    "hbtool.results",
    "hbtool.plots",
    "hbtool.analysis",
    "hbtool.config",
    "hbtool.driveline",
    "hbtool.study",
    "hbtool.cli",
)
MAX_LINES = 100


def _modules() -> dict[str, Path]:
    out = {}
    for p in PACKAGE.rglob("*.py"):
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


MODULES = _modules()


def _resolve(module: str, node: ast.ImportFrom, is_package: bool) -> str:
    if node.level == 0:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(module: str, path: Path) -> list[tuple[str, str, int]]:
    """(target module, imported name or "", line) of every import statement, at any depth."""
    tree = ast.parse(path.read_text())
    typing_only = {  # imports under `if TYPE_CHECKING:` do not run
        id(n)
        for t in ast.walk(tree)
        if isinstance(t, ast.If) and "TYPE_CHECKING" in ast.unparse(t.test)
        for b in t.body
        for n in ast.walk(b)
    }
    out = []
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            out += [(a.name, "", node.lineno) for a in node.names if a.name.startswith("hbtool")]
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(module, node, path.name == "__init__.py")
            if not target.startswith("hbtool"):
                continue
            for a in node.names:
                sub = f"{target}.{a.name}"
                out.append((sub, "", node.lineno) if sub in MODULES else (target, a.name, node.lineno))
    return out


def _parents(module: str) -> list[str]:
    parts = module.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def _graph() -> dict[str, set[str]]:
    g: dict[str, set[str]] = defaultdict(set)
    for m, p in MODULES.items():
        own = set(_parents(m)) | {m}
        for target, _, _ in _imports(m, p):
            if target in MODULES and target != m:
                g[m].add(target)
                g[m].update(a for a in _parents(target) if a in MODULES and a not in own)
    return g


def _cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10000))

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in g.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in MODULES:
        if v not in index:
            visit(v)
    return out


def _code_lines(node: ast.FunctionDef, lines: list[str]) -> int:
    body = node.body
    doc = 0
    if body and isinstance(body[0], ast.Expr) and isinstance(getattr(body[0], "value", None), ast.Constant):
        if isinstance(body[0].value.value, str):
            doc = body[0].end_lineno - body[0].lineno + 1
    text = lines[node.lineno - 1 : node.end_lineno]
    return sum(1 for s in text if s.strip() and not s.strip().startswith("#")) - doc


def test_the_solvers_are_generic():
    bad = []
    for m, p in MODULES.items():
        if m.startswith("hbtool.solvers"):
            for target, _, line in _imports(m, p):
                if target.startswith(SOLVER_FORBIDDEN):
                    bad.append(f"{p.relative_to(ROOT)}:{line} imports {target}")
    assert not bad, "\n".join(bad)


def test_no_import_cycles_function_level_imports_included():
    assert not _cycles(_graph())


def test_the_cycle_check_finds_a_cycle():
    """The check itself can fail: a function-level import back into the importer is a cycle."""
    g = _graph()
    g["hbtool.solvers.hb.basis"].add("hbtool.solvers.hb.solve")  # solve -> ... -> basis -> solve
    assert any("hbtool.solvers.hb.basis" in c and "hbtool.solvers.hb.solve" in c for c in _cycles(g))


def test_no_function_is_longer_than_the_limit():
    long = []
    for p in MODULES.values():
        text = p.read_text()
        lines = text.splitlines()
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = _code_lines(node, lines)
                if n > MAX_LINES:
                    long.append(f"{p.relative_to(ROOT)}:{node.lineno} {node.name}: {n} lines")
    assert not long, "\n".join(long)


def test_no_private_name_is_read_from_another_module():
    bad = []
    for m, p in MODULES.items():
        for target, name, line in _imports(m, p):
            private_module = any(part.startswith("_") and part != "__init__" for part in target.split("."))
            outside = not m.startswith(target.rsplit(".", 1)[0])
            if (name.startswith("_") and not name.startswith("__") and target != m) or (private_module and outside):
                bad.append(f"{p.relative_to(ROOT)}:{line} imports {target} {name}".rstrip())
        tree = ast.parse(p.read_text())
        defined = {n.name for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
        defined |= {
            t.attr
            for n in ast.walk(tree)
            if isinstance(n, ast.Assign)
            for t in n.targets
            if isinstance(t, ast.Attribute)
        }
        defined |= {
            n.target.id for n in ast.walk(tree) if isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name)
        }
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Attribute)
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
                and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))
                and node.attr not in defined
            ):
                bad.append(f"{p.relative_to(ROOT)}:{node.lineno} reads .{node.attr}")
    assert not bad, "\n".join(bad)


def test_ruff_check_passes():
    ruff = shutil.which("ruff") or str(Path(sys.executable).parent / "ruff")
    if not Path(ruff).exists():
        pytest.fail("ruff is not installed (it is in the test extra of pyproject.toml)")
    r = subprocess.run([ruff, "check", str(ROOT)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_the_package_exports_its_entry_points():
    import importlib

    import hbtool

    for name in (
        "solve_periodic",
        "continue_periodic",
        "sweep_case",
        "simulate_steady_state",
        "criterion_study",
        "run_study",
        "Status",
        "HBOptions",
        "SweepOptions",
    ):
        assert name in hbtool.__all__
    for name in hbtool.__all__:
        if name == "__version__":
            continue
        obj = getattr(hbtool, name)
        assert obj is getattr(importlib.import_module(hbtool._EXPORTS[name]), name)
    with pytest.raises(AttributeError, match="no attribute 'solve_everything'"):
        hbtool.solve_everything  # noqa: B018
