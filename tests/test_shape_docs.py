"""docs/shapes.md is generated from the registries (scripts/shape_docs.py) and current: every shape,
function and alias is in it, so the language's reference cannot drift from the code."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from clbox.shapes import registry

ROOT = Path(__file__).resolve().parents[1]


def test_docs_shapes_md_is_the_generators_output():
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "shape_docs.py"), "--check"], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    doc = (ROOT / "docs" / "shapes.md").read_text()
    assert all(f"`{name}" in doc for name in registry.all_names())
    assert "docs/shapes.md" in (ROOT / "docs" / "scenes.md").read_text()  # the page scenes.md points at exists
