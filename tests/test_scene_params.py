"""One declaration per scene parameter: the scene model's fields carry type, default, range and the
kernel slot; the engine's slot layout and parameter buffer come from them, the kernels read exactly
the declared slots, and docs/scenes.md's table shows every field with its default."""
from __future__ import annotations

import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from clbox.engine import Renderer
from clbox.engine import program as P
from clbox.scene.loader import load_scene
from clbox.scene.model import Scene

ROOT = Path(__file__).resolve().parents[1]


def test_docs_table_is_the_model():
    """The TOML block of docs/scenes.md is every field with the model's default, nothing else."""
    block = re.search(r"```toml\n(.*?)```", (ROOT / "docs" / "scenes.md").read_text(), re.S).group(1)
    doc = tomllib.loads(block)
    model = Scene().to_dict()
    doc.pop("params")  # an example of a $param value, not a field
    model.pop("params")
    assert doc == model


def test_slots_are_declared_once_and_used_by_the_kernels():
    kernels = "\n".join(p.read_text() for p in (ROOT / "kernels").glob("*") if p.suffix in (".cl", ".h"))
    used = set(re.findall(r"CLBOX_SL_([A-Z0-9_]+)", kernels))
    declared = [d.name for d in P.declared_slots()]
    derived = list(P.DERIVED_SLOTS)
    assert len(set(declared + derived)) == len(declared) + len(derived)  # each slot has one source
    assert used == set(declared) | set(derived)  # no slot the kernels do not read, none undeclared
    assert set(P.LAYOUT_ORDER) <= set(declared) | set(derived)  # no stale name in the kept order
    names = [n for n, _ in P.engine_slots()]
    assert names[:len(P.LAYOUT_ORDER)] == list(P.LAYOUT_ORDER)


def test_a_declared_field_reaches_its_slot():
    """fill_values writes each declared field as it is (vectors of the scene's dimension padded to 4)."""
    s = load_scene(ROOT / "animations" / "paper" / "fig3d.toml").replace(
        **{"shading.fog": 0.123, "camera.aperture": 0.25, "fractal.julia": (1.0, 2.0, 3.0)})
    ep = P.build_source(s)
    buf = P.fill_values(ep, s, np.float64)
    off = {n: ep.layout.reserved[n][0] for n in ("FOG", "APERTURE", "JULIA")}
    assert buf[off["FOG"]] == 0.123 and buf[off["APERTURE"]] == 0.25
    assert list(buf[off["JULIA"]:off["JULIA"] + 4]) == [1.0, 2.0, 3.0, 0.0]


def test_python_built_scenes_get_the_declared_rules():
    r = Renderer()
    s = Scene()
    for key, value, message in (("render.height", 0, "render.height must be >= 1, got 0"),
                                ("camera.aperture", -0.1, "camera.aperture must be >= 0.0, got -0.1"),
                                ("shading.tone", "sepia", 'shading.tone must be one of "linear", "reinhard"')):
        with pytest.raises(Exception, match=re.escape(message)):
            r.render(s.replace(**{key: value}))
