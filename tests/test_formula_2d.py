"""2D formulas (issue 23, item 1: the pipeline "for 2D, 3D and 4D where a transform makes sense"): the
escape-time loop of kernels/render2d.cl runs a formula's generated stages (clbox.codegen.formula) in place
of the Mandelbox fold, coloured as the 2D Mandelbox is. Its iterations pass against the formula's
independent float64 reference (clbox.formula.reference, with the picture's pre-iterations), the Mandelbox
kind's 2D kernel for the same pipeline, packet = scalar, the shipped 2D Kleinian as the 3D one's plane
z = 0, and the located errors of a 2D formula scene."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _support import assert_2d_iterations_match
from click.testing import CliRunner

from clbox.cli import cli
from clbox.engine import reference as ref
from clbox.errors import SceneError
from clbox.formula.reference import iterate
from clbox.scene import Fractal, RenderSettings, Scene, View
from clbox.scene.loader import load_scene, scene_from_text

ROOT = Path(__file__).resolve().parents[1]
FIG3A_VIEW = View(center=(0.0476488, -0.01421), width=4.4982)
FIG3A = ("boxfold(0.9479554); shapefold(polygon(4, 0.7818182), circle(0.3127413), inner=0.7818182^2/0.3127413^2); "
         "scale(-1.446541); addc()")


def _scene(text, view=FIG3A_VIEW, iterations=7, bailout=4.786301, size=(48, 40), precision="double", **extra):
    return Scene(fractal=Fractal(dim=2, kind="formula", formula=text, iterations=iterations, bailout=bailout),
                 view=view, render=RenderSettings(width=size[0], height=size[1], precision=precision), **extra)


# every transform that exists in 2D, stages (a weighted one, a repeat), per-axis keywords and a 2-cycle stop
CASES = {
    "fig3a": _scene(FIG3A),
    "folds": _scene("absfold; sortfold; planefold(x=1, y=-1, d=0.2); boxfold(1, x=0.8); "
                    "shapefold(rotate(square(0.9), 20), circle(0.35), x=0.05); scale(-1.6, x=0.1); addc(swap=1)",
                    iterations=9, bailout=6.0),
    "turns": _scene("turn(25); rotate(a=-10); boxfold(1); spherefold(0.4, 1); scale(1.8); "
                    "translate(x=0.05, y=-0.1); addc(0.9, dr=1)", iterations=10, bailout=8.0,
                    view=View(center=(0.0, 0.0), width=7.0)),
    "tiles": _scene("tile(x=2, y=1.5); shapeinvert(polygon(6, 1.1), inside=1); mirror(x=1, y=0.3); scale(1.3); "
                    "addc()", iterations=12, bailout=30.0, view=View(center=(0.1, 0.0), width=5.0)),
    "hybrid": _scene("boxfold(1); shapefold(square(0.8), circle(0.3)); scale(-1.5); addc(); stage(2, start=1); "
                     "absfold; wrap(3); shapeinvert(squircle(1.2, 0.5)); scale(1.4); addc(); stage(1, weight=0.6); "
                     "turn(15); scale(1.2); addc(); repeat(1)", iterations=12, bailout=10.0,
                     view=View(center=(0.0, 0.0), width=5.0)),
    "kleinian": load_scene(ROOT / "animations" / "formulas" / "kleinian_2d.toml",
                           ["render.width=48", "render.height=24", "render.precision=double", "render.aa=1"]),
}


def _need_fp64(renderer):
    if not renderer.runtime.has_fp64:
        pytest.skip("the OpenCL device has no fp64")


@pytest.mark.parametrize("name", list(CASES))
def test_a_2d_formulas_escape_time_is_its_float64_reference(renderer, name):
    _need_fp64(renderer)
    assert_2d_iterations_match(renderer, CASES[name], bands=4, what=name)


def test_a_2d_formula_in_float_mostly_matches(renderer):
    scene = CASES["fig3a"].replace(**{"render.precision": "float"})
    got = renderer.render(scene, passes=("iterations",)).passes["iterations"]
    assert np.mean(got == ref.iterations_2d(scene)) >= 0.97


def test_the_2d_mandelbox_written_as_a_formula_is_the_mandelbox_kinds_picture(renderer):
    """Fig. 3a's pipeline (without its z terms, which only the Mandelbox kind has) through the generated
    stages gives the 2D Mandelbox kernel's escape bands, and its colours to rounding."""
    formula = CASES["fig3a"].replace(**{"render.precision": "float", "render.aa": 2})
    box = formula.replace(**{"fractal.kind": "mandelbox", "fractal.formula": "", "fractal.fold": 0.9479554,
                             "fractal.scale": -1.446541, "fractal.shape": "polygon(4, 0.7818182)",
                             "fractal.min_shape": "circle(0.3127413)",
                             "fractal.min_scale": "0.7818182^2/0.3127413^2"})
    a = renderer.render(formula, passes=("RGBA", "iterations"))
    b = renderer.render(box, passes=("RGBA", "iterations"))
    assert np.mean(a.passes["iterations"] == b.passes["iterations"]) >= 0.995
    close = np.abs(a.passes["RGBA"] - b.passes["RGBA"]).max(axis=-1) < 1e-3
    assert close.mean() >= 0.99


@pytest.mark.parametrize("name", ["folds", "hybrid", "kleinian"])
def test_a_2d_formula_packet_equals_scalar(scalar, packet, name):
    scene = CASES[name].replace(**{"render.precision": "float", "render.aa": 2, "render.width": 13,
                                   "render.height": 11})
    a, b = scalar.render(scene), packet.render(scene)
    assert b.meta["kernel"] == "packet" and a.meta["kernel"] == "scalar"
    for key in a.passes:
        assert np.array_equal(a.passes[key].view(np.uint32), b.passes[key].view(np.uint32)), key


def test_the_2d_kleinian_is_the_3d_kleinians_plane_z0():
    """kleinturn and the inversion restricted to z = 0, rotate(x=180) there the conjugation mirror(y=1):
    the shipped 2D Kleinian's float64 iteration is the 3D one's at (x, y, 0), point for point."""
    from clbox.engine.program import scene_formula_of

    flat = load_scene(ROOT / "animations" / "formulas" / "kleinian_2d.toml")
    solid = load_scene(ROOT / "animations" / "formulas" / "kleinian.toml")
    assert flat.params == solid.params
    rng = np.random.default_rng(3)
    pts = rng.uniform([-2.0, -0.2], [2.0, 2.1], size=(3000, 2))
    n, bail = int(flat.fractal.iterations), float(flat.fractal.bailout)
    _, i2, z2, _ = iterate(scene_formula_of(flat), pts, n, bail, flat.params)
    _, i3, z3, _ = iterate(scene_formula_of(solid), np.column_stack([pts, np.zeros(len(pts))]), n, bail,
                           solid.params)
    assert len(np.unique(i2)) > 10
    assert np.mean(i2 == i3) >= 0.999
    same = i2 == i3
    np.testing.assert_allclose(z2[same], z3[same, :2], rtol=1e-6, atol=1e-6)


def test_the_shipped_2d_kleinian_and_its_morph_render(tmp_path):
    out = tmp_path / "k.png"
    r = CliRunner().invoke(cli, ["render", str(ROOT / "animations" / "formulas" / "kleinian_2d.toml"), "-o",
                                 str(out), "--set", "render.width=64", "--set", "render.height=32"])
    assert r.exit_code == 0, r.output
    assert out.is_file()
    frames = tmp_path / "m"
    r = CliRunner().invoke(cli, ["animate", str(ROOT / "animations" / "formulas" / "kleinian_2d_morph.toml"),
                                 "-o", str(frames / "f.%04d.exr"), "--frames", "0,24", "-q",
                                 "--set", "render.width=32", "--set", "render.height=16"])
    assert r.exit_code == 0, r.output
    from clbox.output import read_image

    a, b = (read_image(frames / f"f.{i:04d}.exr")["RGBA"] for i in (0, 24))
    assert np.abs(a - b).mean() > 0.01, "the morph's middle frame should differ from its first"


def test_a_2d_formula_scenes_mistakes_are_located():
    text = ('[fractal]\ndim = 2\nkind = "formula"\nformula = "boxfold(1); shapefold(square(1), circle(0.4)); '
            'scale(2); addc()"\nformula_de = "apollonian"\n')
    with pytest.raises(SceneError) as info:
        scene_from_text(text, "s.toml")
    assert "no final DE rule" in str(info.value) and "s.toml:5:" in str(info.value)
    text3d_only = '[fractal]\ndim = 2\nkind = "formula"\nformula = "absfold; mandalayfold(1, 0.3, -0.2)"\n'
    with pytest.raises(SceneError) as info:
        scene_from_text(text3d_only, "t.toml")
    assert "mandalayfold" in str(info.value) and "2D" in str(info.value) and "t.toml:4:" in str(info.value)
    for formula, message in [("mirror()", "mirror needs the plane's normal"),
                             ("mirror(x=0, y=0)", "mirror: the plane's normal is zero"),
                             ("planefold(y=0, d=1)", "planefold: the plane's normal is zero")]:
        with pytest.raises(SceneError) as info:
            scene_from_text(f'[fractal]\ndim = 2\nkind = "formula"\nformula = "{formula}"\n', "u.toml")
        assert message in str(info.value) and "u.toml:4:" in str(info.value), str(info.value)


def test_formula_check_in_2d_names_each_rule():
    r = CliRunner().invoke(cli, ["formula", "check", "--dim", "2",
                                 "tile(x=2, y=1.9, oy=0); kleinturn(1.9, 0.073043); shapeinvert(circle(1)); "
                                 "mirror(y=1); translate(x=-0.073043, y=1.9)"])
    assert r.exit_code == 0, r.output
    assert "mirror" in r.output and "a reflection: 1" in r.output and "kleinturn" in r.output
    assert "2D: an escape-time picture" in r.output and "final DE:" not in r.output and "warning" not in r.output
    assert "y=1.9," in r.output  # numbers as written (the shortest text that reads back exactly)
