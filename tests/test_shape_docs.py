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


def test_every_shape_has_its_picture_beside_the_page():
    """docs/shapes.md shows each shape and each formula transform (scripts/shape_docs.py --pictures draws
    them): the files it names are there, readable, 192 pixels square."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import shape_docs

    from clbox.output import image_info

    doc = (ROOT / "docs" / "shapes.md").read_text()
    assert set(shape_docs.PICTURES) == {p.name for p in registry.REGISTRY.values()}
    for name in shape_docs.PICTURES:
        assert f"](shapes/{name}.png)" in doc
        info = image_info(ROOT / "docs" / "shapes" / f"{name}.png")
        assert (info["width"], info["height"]) == (192, 192), name
    from clbox.formula import TRANSFORMS

    assert set(shape_docs.TRANSFORM_PICTURES) == set(TRANSFORMS)  # and every transform its own
    for name in TRANSFORMS:
        assert f"](shapes/t-{name}.png)" in doc
        info = image_info(ROOT / "docs" / "shapes" / f"t-{name}.png")
        assert (info["width"], info["height"]) == (192, 192), name


def test_a_spheres_solid_view_is_a_disc_of_the_size_its_camera_sees():
    import math

    import numpy as np

    from clbox.dsl import compile_shape
    from clbox.plotting import solid_view

    img = solid_view(compile_shape("sphere(1)", 3), size=96)
    lit = np.any(np.abs(img - img[0, 0]) > 1e-6, axis=2)
    D = 3.4 * 1.05  # the eye at 3.4 x the bounding radius (the ball's, x 1.05)
    expected = math.pi * (math.tan(math.asin(1.0 / D)) / math.tan(math.radians(19.0))) ** 2 / 4
    assert abs(lit.mean() - expected) < 0.01
    centre = img[48, 48]
    assert centre.max() > img[48, 90].max()  # lit towards the light, darker at the limb
