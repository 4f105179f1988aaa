"""kind = "formula" on the device: the OpenCL generated from a formula (clbox.codegen.formula, the
CLBOX_FORMULA fold loop of kernels/mandelbox.h) against the formula's float64 reference
(clbox.formula.reference) at points, for formulas of every transform in 3D and 4D; the Mandelbox written
as a formula renders the Mandelbox kernel's frame; packet = scalar; and a scene's formula mistakes are
located in its file."""
from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from clbox.cli import cli
from clbox.engine import Renderer
from clbox.engine import reference as ref
from clbox.engine.preset import generated
from clbox.errors import SceneError
from clbox.scene import Fractal, RenderSettings, Scene, Slice
from clbox.scene.loader import load_scene, scene_from_text

FIG3D = "animations/paper/fig3d.toml"
MANDELBOX = ("boxfold(1); shapefold(cube(2.528), sphere(1.502137), inner=2.528^2/1.502137^2); scale(1.913828); "
             "addc()")


def _formula(text, de="linear", dim=3, iterations=12, bailout=31.6227766, params=None, **extra):
    return Scene(fractal=Fractal(dim=dim, kind="formula", formula=text, formula_de=de, iterations=iterations,
                                 bailout=bailout), render=RenderSettings(precision="double"),
                 params=dict(params or {}), **extra)


FORMULAS = {
    "mandelbox": _formula(MANDELBOX, "mandelbox(S=1.913828)", iterations=17),
    "kifs": _formula("absfold; sortfold; planefold(x=1, y=-1, d=0.2); rotate(x=20, y=-35); scale(2, x=1, y=1, z=1); "
                     "translate(z=0.1)", "linear(C=1)", iterations=10, bailout=1000),
    "apollonian": _formula("wrap(2); shapeinvert(sphere(1.0488088))", "apollonian", iterations=8, bailout=1e6),
    "pseudo-kleinian": _formula("boxfold(1, x=0.97478, y=1.04202, z=0.97478); shapeinvert(sphere(1), inside=1); "
                                "addc(0, dr=0); translate(x=-0.05972, y=0.1492, z=-0.29852)", "plane(offset=-0.14546)",
                                iterations=5, bailout=1e6),
    "surf": _formula("boxfold(1, z=100); spherefold(0.5, 1); turn(30, x=1, y=0, z=1); scale($s); addc(swap=1)",
                     "linear(C=1)", params={"s": 2.1}),
    "octa-cube": _formula("boxfold(1); shapefold(rotate(octahedron(1.6), y=20), cube(0.6), inner=ratio); "
                          "scale(-1.8); addc()", "linear(C=2.8)"),
    "hybrid": _formula("boxfold(1); shapefold(cube(2), sphere(0.5), inner=4); scale(2); addc(); stage(2, start=1); "
                       "absfold; sortfold; planefold(x=1, y=-1); scale(1.5); addc(); repeat(1)", "linear(C=1)",
                       iterations=14),
    "kleinian": _formula("tile(x=2, y=1.9, z=2, oy=0); kleinturn(1.9, 0.073043); shapeinvert(sphere(1)); "
                         "rotate(x=180); translate(x=-0.073043, y=1.9)", "kleinian(a=1.9, cap=0.281385)",
                         iterations=20, bailout=645.654),
    "kleinian-cycle": _formula("tile(x=2, y=1.9, z=2, oy=0); kleinturn(1.9, 0.073043); shapeinvert(sphere(1)); "
                               "rotate(x=180); translate(x=-0.073043, y=1.9); cycle(1e-5)",
                               "kleinian(a=1.9, cap=0.281385)", iterations=40, bailout=645.654),
    "weighted": _formula("boxfold(1); shapefold(sphere(1), sphere(0.5), inner=4); scale(2); addc(); "
                         "stage(1, weight=0.6); absfold; sortfold; scale(1.7); addc()", "linear(C=1)"),
    "mandalay": _formula("absfold; sortfold; mandalayfold(1, 0.3, -0.2); spherefold(sqrt(0.4), 1); scale(2.3); "
                         "addc(0, dr=1); translate(x=-0.9, y=0.7)", "linear", iterations=16, bailout=100),
    "4d": _formula("boxfold(1); shapefold(hypercube(1.6), hypersphere(0.7)); rotate(xw=15, yz=5); scale(2); addc()",
                   "mandelbox(S=2)", dim=4, slice=Slice(w=0.3, xw=10.0)),
}


@pytest.mark.parametrize("name", list(FORMULAS))
def test_the_generated_kernel_is_the_formulas_reference_at_points(renderer, name):
    if not renderer.runtime.has_fp64:
        pytest.skip("the OpenCL device has no fp64")
    scene = FORMULAS[name]
    rng = np.random.default_rng(5)
    pts = np.concatenate([rng.uniform(-3, 3, size=(1500, 3)), rng.normal(scale=0.6, size=(500, 3))])
    with generated():  # the Mandelbox written out is recognised and rendered by its own kernel otherwise
        got = renderer.de_points(scene, pts)
    want = ref.scene_de(scene)(ref.lift(scene, pts))
    ok = np.isfinite(want) & np.isfinite(got[:, 0])
    assert ok.mean() > 0.95
    rel = np.abs(got[ok, 0] - want[ok]) / (1e-9 + np.abs(want[ok]))
    assert np.quantile(rel, 0.99) < 1e-6, (name, np.quantile(rel, [0.5, 0.99, 1.0]))
    assert np.median(rel) < 1e-9


def test_the_mandelbox_as_a_formula_renders_the_mandelbox_kernels_frame(renderer):
    """Through the generated loop (within ``generated()``), the Mandelbox's pipeline is its kernel's frame
    to rounding; recognised (the default) it is that kernel's frame bit for bit."""
    if not renderer.runtime.has_fp64:
        pytest.skip("the OpenCL device has no fp64")
    size = ["render.width=48", "render.height=27", "render.precision=double"]
    base = load_scene(FIG3D, size)
    as_formula = load_scene(FIG3D, size + ['fractal.kind="formula"', f'fractal.formula="{MANDELBOX}"',
                                           'fractal.formula_de="mandelbox(S=1.913828)"'])
    a = renderer.render(base)
    with generated():
        b = renderer.render(as_formula)
    assert np.array_equal(np.isfinite(a.passes["Z"]), np.isfinite(b.passes["Z"]))
    hit = np.isfinite(a.passes["Z"])
    assert hit.mean() > 0.5
    assert np.abs(a.passes["Z"][hit] - b.passes["Z"][hit]).max() < 1e-6
    assert np.abs(a.passes["RGBA"] - b.passes["RGBA"]).max() < 1e-5
    c = renderer.render(as_formula)
    assert all(np.array_equal(a.passes[p], c.passes[p], equal_nan=True) for p in a.passes)


@pytest.mark.parametrize("fig, sets", [("fig3d", []), ("fig4b", []), ("fig4c", []), ("fig5a", []), ("fig5c", []),
                                       ("fig3d", ["fractal.rotation_angle=30", "fractal.rotation_axis=[1, 0.5, 0.2]"]),
                                       ("fig3d", ["fractal.kind=juliabox"])])
def test_every_paper_mandelbox_written_as_its_preset_formula_renders_bit_for_bit(renderer, fig, sets):
    """kind = "mandelbox" is its pipeline (clbox.formula.presets.scene_formula); that pipeline written as a
    formula is recognised (clbox.engine.preset) and renders the Mandelbox kind's pixels exactly, the
    rotation of the fold included; a Julia box (c the constant, which addc() is not) stays a formula."""
    from clbox.engine.preset import as_mandelbox
    from clbox.formula.presets import scene_formula

    scene = load_scene(f"animations/paper/{fig}.toml", ["render.width=40", "render.height=24", *sets])
    formula, julia = scene_formula(scene)
    text = "; ".join(t.text() for t in formula.stages[0].transforms)
    as_formula = scene.replace(**{"fractal.kind": "formula", "fractal.formula": text,
                                  "fractal.formula_de": f"mandelbox(S={scene.fractal.scale!r})"})
    if julia is not None:
        assert as_mandelbox(as_formula).fractal.kind == "mandelbox"  # its pipeline adds the point, not c
        return
    a, b = renderer.render(scene), renderer.render(as_formula)
    assert as_mandelbox(as_formula).fractal.kind == "mandelbox"
    assert all(np.array_equal(a.passes[p], b.passes[p], equal_nan=True) for p in a.passes)


@pytest.mark.parametrize("change", ["; translate(x=0.1)", "boxfold(1, x=2); ", "scale(1.5); ", "stage(2); "])
def test_a_formula_that_is_not_the_preset_stays_a_formula(change):
    from clbox.engine.preset import as_mandelbox

    text = MANDELBOX + change if change.startswith(";") else change + MANDELBOX
    scene = _formula(text, "mandelbox(S=1.913828)")
    assert as_mandelbox(scene) is None
    assert as_mandelbox(_formula(MANDELBOX, "mandelbox(S=2)")) is None  # another S in the final DE
    assert as_mandelbox(_formula(MANDELBOX, "linear")) is None


def test_packet_and_scalar_kernels_give_a_formulas_frame_bit_for_bit():
    scene = FORMULAS["octa-cube"].replace(**{"render.width": 40, "render.height": 24, "render.precision": "float",
                                             "camera.eye": (0.0, 0.0, -6.0)})
    a = Renderer(kernel="packet").render(scene)
    b = Renderer(kernel="scalar").render(scene)
    assert np.isfinite(a.passes["Z"]).any()
    for p in a.passes:
        assert np.array_equal(a.passes[p], b.passes[p], equal_nan=True), p


SCENE = """[fractal]
dim = 3
kind = "formula"
formula = "boxfold(1); shapefold(cube(2.5), sphere(1)); scale(2); addc()"
formula_de = "linear(C=1)"
"""


@pytest.mark.parametrize("edit, message, where", [
    (('scale(2)', 'scael(2)'), "fractal.formula: unknown transform 'scael' (did you mean scale?)", "x.toml:4:"),
    (('linear(C=1)', 'linaer'), "fractal.formula_de: unknown final DE 'linaer' (did you mean linear?)", "x.toml:5:"),
    (('scale(2)', 'scale($s)'), "unbound $s", "x.toml:4:"),
    (('dim = 3', 'dim = 2'), 'fractal.formula_de: a 2D formula is an escape-time picture', "x.toml:5:"),
])
def test_a_scenes_formula_mistakes_are_located_in_its_file(edit, message, where):
    with pytest.raises(SceneError) as info:
        scene_from_text(SCENE.replace(*edit), "x.toml")
    assert message in str(info.value) and where in str(info.value), str(info.value)


def test_a_formula_scene_renders_from_the_command_line(tmp_path):
    scene = tmp_path / "f.toml"
    scene.write_text(SCENE + "[camera]\neye = [0, 0, -6]\n")
    r = CliRunner().invoke(cli, ["render", str(scene), "-o", str(tmp_path / "f.png"), "--size", "32x18", "-q"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "f.png").is_file()


def test_a_formulas_structure_changes_with_its_code_not_its_numbers():
    from clbox.engine.program import structure_of

    a = structure_of(_formula("boxfold(1); shapefold(cube(2), sphere(1), inner=3); scale(2)"))
    b = structure_of(_formula("boxfold(1.5); shapefold(cube(2.2), sphere(0.9), inner=4); scale(-2)"))
    ratio = structure_of(_formula("boxfold(1); shapefold(cube(2), sphere(1)); scale(2)"))
    other = structure_of(_formula("boxfold(1); shapefold(octahedron(2), sphere(1), inner=3); scale(2)"))
    assert a == b and a != ratio and a != other


SHIPPED = ["apollonian", "apollonian_cube", "pseudo_kleinian", "amazing_surf", "amazing_surf_cube", "kleinian",
           "mandalay_kifs", "mandalay_kifs_cube"]


@pytest.mark.parametrize("name", SHIPPED)
def test_the_shipped_formula_scenes_render_their_structure(renderer, name):
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "animations" / "formulas" / f"{name}.toml"
    scene = load_scene(path, ["render.width=48", "render.height=27"])
    assert scene.fractal.kind == "formula"
    f = renderer.render(scene, passes=("RGBA", "Z"))
    hit = np.isfinite(f.passes["Z"])
    assert 0.1 < hit.mean() and f.passes["RGBA"][..., :3].std() > 0.02  # a structure, not a blank frame


def test_the_shipped_morph_animation_lists_its_frames():
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "animations" / "formulas" / "pseudo_kleinian_morph.toml"
    r = CliRunner().invoke(cli, ["animate", str(path), "--dry-run"])
    assert r.exit_code == 0, r.output
    assert "48 frames" in r.output and "64" in r.output


def _host_march(scene, width, height):
    """The scene's rays sphere-traced on the host by the formula's float64 reference DE, with the kernel's
    march rule (stop where DE x fudge < t' x detail, t' = t + DE x fudge, backed off to t' - (t' x detail -
    DE x fudge); else step DE x step): camera-space depth, inf where a ray misses."""
    from clbox.engine.fudge import fudge_value, step_value
    from clbox.engine.program import camera_frame
    from clbox.studio.sketch import rays

    fold = ref.scene_de(scene)
    eye, d = rays(scene, width, height)
    fwd = camera_frame(scene.camera)[1]
    fudge, step, detail = fudge_value(scene), step_value(scene), float(scene.render.detail)
    t, hit, live = np.zeros(len(d)), np.zeros(len(d), bool), np.ones(len(d), bool)
    for _ in range(int(scene.render.max_steps)):
        idx = np.nonzero(live)[0]
        if not len(idx):
            break
        de = fold(ref.lift(scene, eye + t[idx, None] * d[idx]))
        nt = t[idx] + de * fudge
        ne = nt * detail
        h = de * fudge < ne
        t[idx] = np.where(h, nt - (ne - de * fudge), t[idx] + de * step)
        hit[idx[h]] = True
        live[idx[h | (t[idx] > scene.render.max_distance)]] = False
    return np.where(hit, t * (d @ fwd), np.inf).reshape(height, width)


@pytest.mark.parametrize("family", ["amazing_surf", "mandalay_kifs", "pseudo_kleinian", "apollonian", "kleinian"])
def test_each_family_renders_its_float64_reference_hits_and_depths(renderer, family):
    """Issue 23, item 5: each shipped family's frame (16x9, double) against the same rays marched on the host
    by the formula's independent float64 reference: the same hits, depths to the Z pass's float32."""
    if not renderer.runtime.has_fp64:
        pytest.skip("the OpenCL device has no fp64")
    scene = load_scene(f"animations/formulas/{family}.toml",
                       ["render.width=16", "render.height=9", "render.precision=double", "render.aa=1",
                        "render.noise=0", "render.denoise=false"])
    z = renderer.render(scene, passes=("Z",)).passes["Z"].astype(np.float64)
    want = _host_march(scene, 16, 9)
    assert np.array_equal(np.isfinite(z), np.isfinite(want)) and np.isfinite(z).sum() > 30
    both = np.isfinite(z)
    assert np.max(np.abs(z[both] - want[both]) / want[both]) < 3e-7
