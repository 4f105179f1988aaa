"""The package's shape holds: no import circle, no arrow running up a layer (the layers are
pyproject.toml's [tool.importlinter] contract), no module writing os.environ to carry a setting.
Imports inside functions count: grimp reads every import statement of a module."""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

grimp = pytest.importorskip("grimp")

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "clbox"


@pytest.fixture(scope="module")
def graph():
    sys.path.insert(0, str(ROOT))
    return grimp.build_graph("clbox", exclude_type_checking_imports=True)


def test_no_import_circle(graph):
    circles = sorted({tuple(sorted((m, i))) for m in graph.modules for i in graph.find_modules_directly_imported_by(m)
                      if graph.chain_exists(importer=i, imported=m)})
    assert circles == []


def test_nothing_imports_the_top_level_package(graph):
    """clbox/__init__ holds the public API (lazily): a module importing it would import upwards."""
    assert graph.find_modules_that_directly_import("clbox") == set()


def test_layers_contract_is_kept():
    exe = Path(sys.executable).parent / "lint-imports"
    if not exe.exists():
        pytest.skip("import-linter is not installed")
    out = subprocess.run([str(exe), "--config", str(ROOT / "pyproject.toml")], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    assert "1 kept, 0 broken" in out.stdout


def _environ_writes(tree: ast.AST) -> list[int]:
    """Lines that assign into, update or setdefault os.environ (or call os.putenv)."""
    lines = []
    for node in ast.walk(tree):
        target = None
        if isinstance(node, (ast.Assign, ast.AugAssign)):
            for t in node.targets if isinstance(node, ast.Assign) else [node.target]:
                if isinstance(t, ast.Subscript):
                    target = t.value
        elif isinstance(node, ast.Delete):
            target = next((t.value for t in node.targets if isinstance(t, ast.Subscript)), None)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            if node.func.attr in ("update", "setdefault", "pop", "clear") :
                target = node.func.value
            elif node.func.attr == "putenv":
                lines.append(node.lineno)
        if target is not None and ast.unparse(target) == "os.environ":
            lines.append(node.lineno)
    return lines


def test_os_environ_is_written_in_one_place_only():
    """Settings travel in clbox.config.Settings; the one write configures PoCL (whose only interface
    is its environment) in a farm worker before OpenCL starts: runtime.device.limit_pocl_threads."""
    writes = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        lines = _environ_writes(ast.parse(path.read_text()))
        if lines:
            writes[str(path.relative_to(ROOT))] = lines
    assert list(writes) == ["clbox/runtime/device.py"], writes
    source = (PACKAGE / "runtime" / "device.py").read_text().splitlines()
    (line,) = writes["clbox/runtime/device.py"]
    enclosing = [s for s in source[:line] if s.startswith("def ")][-1]
    assert enclosing.startswith("def limit_pocl_threads(")
