"""The package's shape: imports run ui → chain → stages → core, io; no private name crosses a
module wall; ruff (lint and import order) is clean.

The rules are read from the source with :mod:`ast`, imports inside functions included, so a
late import cannot hide an arrow the wrong way.
"""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "adcpkit"

# layer -> the layers it may import (besides itself, the package root's small modules and simulate)
ALLOWED = {
    "core": {"core"},
    "io": {"io", "core"},
    "stages": {"stages", "core", "io"},
    "chain": {"chain", "stages", "core", "io", "report"},
    "report": {"report", "stages", "core", "io"},
    "ui": {"ui", "chain", "report", "stages", "core", "io", "simulate"},
    "simulate": {"simulate", "core", "io"},
}
ROOT_MODULES = {"adcpkit", "adcpkit._version", "adcpkit.exceptions", "adcpkit._lazy"}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path):
    """(line, imported module, names) of every import in `path`, relative ones resolved."""
    tree = ast.parse(path.read_text(), str(path))
    here = _module_name(path).split(".")
    package = here if path.name == "__init__.py" else here[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name, []
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            yield node.lineno, module, [a.name for a in node.names]


def _layer(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "adcpkit" or len(parts) < 2:
        return None
    return parts[1] if parts[1] in ALLOWED else None


def _package_files():
    return sorted(p for p in PKG.rglob("*.py") if "_sample" not in p.parts and "_notebooks" not in p.parts)


def test_imports_run_one_way():
    """No module imports a layer its own layer may not (a stage never imports report, chain or
    ui; core and io import no stage)."""
    wrong = []
    for path in _package_files():
        mine = _layer(_module_name(path))
        if mine is None:
            continue
        for line, module, _ in _imports(path):
            if not module.startswith("adcpkit") or module in ROOT_MODULES:
                continue
            theirs = _layer(module)
            if theirs is None:
                if module.split(".")[:2] == ["adcpkit"] or module == "adcpkit":
                    continue
                wrong.append(f"{path.relative_to(ROOT)}:{line} imports {module} (not in a layer)")
            elif theirs not in ALLOWED[mine]:
                wrong.append(f"{path.relative_to(ROOT)}:{line}: {mine} imports {module}")
    assert not wrong, "\n".join(wrong)


def test_no_import_cycles_between_modules():
    """The module-level import graph of the package has no cycle (late imports in functions are
    allowed to point back, and are checked for direction above)."""
    graph: dict[str, set[str]] = {}
    files = {_module_name(p): p for p in _package_files()}
    for name, path in files.items():
        tree = ast.parse(path.read_text())
        edges = set()
        here = name.split(".")
        package = here if path.name == "__init__.py" else here[:-1]
        for node in tree.body:
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package[: len(package) - (node.level - 1)]
                    module = ".".join(base + ([node.module] if node.module else []))
                else:
                    module = node.module or ""
                for alias in node.names:
                    full = f"{module}.{alias.name}"
                    edges.add(full if full in files else module)
            elif isinstance(node, ast.Import):
                edges.update(a.name for a in node.names)
        graph[name] = {e for e in edges if e in files and e != name}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in sorted(graph[n]):
            # importing a package from inside it is how submodules reach their siblings' names
            if n.startswith(m + "."):
                continue
            if state.get(m) == 1:
                cycle = stack[stack.index(m):] + [m]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)


def test_no_private_name_crosses_a_module_wall():
    """``from X import _name`` only inside one subpackage (its ``_helpers`` or siblings), never
    from another module's privates."""
    wrong = []
    files = {_module_name(p): p for p in _package_files()}
    for name, path in files.items():
        here = name.split(".")
        package = ".".join(here if path.name == "__init__.py" else here[:-1])
        for line, module, names in _imports(path):
            if not module.startswith("adcpkit"):
                continue
            private = [n for n in names if n.startswith("_") and not n.startswith("__")]
            if not private:
                continue
            target_pkg = module if (PKG.parent / module.replace(".", "/")).is_dir() else module.rsplit(".", 1)[0]
            # shared privates live in a private module of the same subpackage (``_helpers.py``)
            helper_module = module.rsplit(".", 1)[-1].startswith("_") and target_pkg != module
            same_subpackage = target_pkg == package and package != "adcpkit" and helper_module
            if not same_subpackage:
                wrong.append(f"{path.relative_to(ROOT)}:{line} takes {private} from {module}")
    assert not wrong, "\n".join(wrong)


def test_no_private_attribute_of_another_module():
    """``plot._axis_helper(...)`` through an imported module counts as crossing the wall too."""
    wrong = []
    files = {_module_name(p): p for p in _package_files()}
    for name, path in files.items():
        tree = ast.parse(path.read_text())
        aliases = {}
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("adcpkit"):
                for a in node.names:
                    full = f"{node.module}.{a.name}"
                    if full in files:
                        aliases[a.asname or a.name] = full
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.startswith("adcpkit") and a.asname:
                        aliases[a.asname] = a.name
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in aliases and node.attr.startswith("_")
                    and not node.attr.startswith("__")):
                wrong.append(f"{path.relative_to(ROOT)}:{node.lineno} uses {aliases[node.value.id]}.{node.attr}")
    assert not wrong, "\n".join(wrong)


@pytest.mark.skipif(shutil.which("ruff") is None and not (Path(sys.executable).parent / "ruff").exists(),
                    reason="ruff is not installed (pip install -e .[test])")
def test_ruff_is_clean():
    """``ruff check`` with the project's pyproject settings (pyflakes, pycodestyle errors, import
    order) finds nothing in the package, the tests, the benchmarks and the docs scripts."""
    exe = Path(sys.executable).parent / "ruff"
    cmd = [str(exe) if exe.exists() else "ruff", "check", "adcpkit", "tests", "benchmarks", "docs/conf.py",
           "docs/build_docs.py"]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
